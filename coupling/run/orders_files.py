"""The order tracking's files (`gears orders`, and `gears run` when the run sweeps a speed
range): per tracked signal a picture of its order map and its frequency map against
speed (orders_<signal>.png), the order cuts and overall levels in dB against speed
(order_cuts.png, order_cuts.csv) and the maps themselves (orders.h5). What is computed and
how: coupling/run/orders.py, docs/numerics.md "Order tracking".
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from coupling.errors import GearsInputError
from coupling.run.files import written
from coupling.run.orders import (db_reference, frequency_map, order_map, overall_level,
                                 shaft_angle, to_db)

RPM = 60.0 / (2 * math.pi)


@dataclass
class OrderRequest:
    """What to track: the reference shaft, the signals, the orders (each mesh's by default)
    and fixed lines [Hz] (the motor's torque pulsation 2 f_m)."""

    shaft: str
    signals: list
    orders: list
    lines_Hz: list = field(default_factory=list)
    revs_per_block: int = 8


def default_request(result, orders=(), signals=None, shaft: Optional[str] = None,
                    mains_Hz: Optional[float] = 50.0) -> OrderRequest:
    """The first mesh's pinion shaft as the reference, its mesh order (teeth) and
    ``orders``; the housing accelerations, the mesh forces and S by default; the 2 f_m line
    when ``mains_Hz`` is given."""
    meta = result.meta
    gears = result.gear_names()
    speeds = [k[len("speed_"):-len("_rad_per_s")] for k in result.signals
              if k.startswith("speed_")]
    if shaft is None:
        shaft = next((meta.get(f"{g}_pinion_shaft") for g in gears
                      if meta.get(f"{g}_pinion_shaft")), speeds[0] if speeds else None)
    if shaft is None or f"speed_{shaft}_rad_per_s" not in result.signals:
        raise GearsInputError(f"--shaft: expected one of the run's shafts "
                              f"({', '.join(speeds) or 'none recorded'}), got {shaft!r}")
    mesh_orders = [float(meta[f"{g}_pinion_teeth"]) for g in gears
                   if f"{g}_pinion_teeth" in meta and meta.get(f"{g}_pinion_shaft") == shaft]
    if signals is None:
        signals = [k for k in result.signals if k.startswith("housing_") and "_accel_" in k]
        signals += [f"{g}_impact_force_N" for g in gears] + [f"{g}_S_m" for g in gears]
    missing = [s for s in signals if s not in result.signals]
    if missing:
        raise GearsInputError(f"--signals: {', '.join(missing)} not in the result (it has "
                              f"{', '.join(k for k in result.signals if k != 'time_s')})")
    order_list = sorted(set(mesh_orders) | {float(o) for o in orders})
    return OrderRequest(shaft, list(signals), order_list,
                        [2.0 * mains_Hz] if mains_Hz else [])


def sweeps(result, shaft: str, fraction: float = 0.3) -> bool:
    """Whether the run sweeps a speed range: the shaft's speed changes by more than
    ``fraction`` of its largest value."""
    w = np.abs(result.signals.get(f"speed_{shaft}_rad_per_s", np.zeros(1)))
    return w.size > 1 and float(w.max() - w.min()) > fraction * float(w.max())


def write_orders(result, out_dir: Path, request: OrderRequest) -> list[Path]:
    """Every file of the order tracking in ``out_dir``; returns their paths."""
    from coupling.run.plots import _pyplot

    plt = _pyplot()
    out_dir = Path(out_dir)
    t = result.t
    speed = result.signals[f"speed_{request.shaft}_rad_per_s"]
    phi = shaft_angle(t, speed)
    files, cuts, maps = [], {}, {}
    for name in request.signals:
        x = result.signals[name]
        om = order_map(t, phi, x, request.revs_per_block)
        fm = frequency_map(t, speed, x)
        ref, ref_text = db_reference(name)
        maps[name] = (om, fm, ref_text)
        for order in request.orders:
            cuts[(name, f"order_{order:g}")] = (om.speed, to_db(om.cut(order)[0], ref))
        for line in request.lines_Hz:
            cuts[(name, f"{line:g}_Hz")] = (fm.speed, to_db(fm.cut(line), ref))
        sp, rms = overall_level(t, speed, x)
        cuts[(name, "overall")] = (sp, to_db(rms * math.sqrt(2.0), ref))
        files.append(_map_figure(plt, out_dir, name, om, fm, ref, ref_text, request))
    files.append(_cuts_figure(plt, out_dir, cuts, maps))
    files.append(_cuts_csv(out_dir, cuts, maps))
    files.append(_maps_h5(out_dir, maps, request))
    return files


def _save(plt, fig, path: Path) -> Path:
    fig.tight_layout()
    with written(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path


def _map_figure(plt, out_dir, name, om, fm, ref, ref_text, request) -> Path:
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.5))
    if len(om.speed):
        top = min(float(om.orders[-1]), 4.0 * max(request.orders or [10.0]))
        sel = om.orders <= top
        img = a1.pcolormesh(om.orders[sel], om.speed * RPM, to_db(om.amplitude[:, sel], ref),
                            shading="auto", cmap="viridis")
        fig.colorbar(img, ax=a1, label=f"dB re {ref_text}")
        for o in request.orders:
            a1.axvline(o, color="w", ls="--", lw=0.6)
    a1.set_xlabel("Order (cycles per revolution of " + request.shaft + ")")
    a1.set_ylabel("Speed (rpm)")
    a1.set_title(f"Order map of {name}")
    if len(fm.speed):
        fmax = min(float(fm.frequency[-1]), 10000.0)
        sel = fm.frequency <= fmax
        img = a2.pcolormesh(fm.frequency[sel], fm.speed * RPM, to_db(fm.amplitude[:, sel], ref),
                            shading="auto", cmap="viridis")
        fig.colorbar(img, ax=a2, label=f"dB re {ref_text}")
        w = np.linspace(0.0, float(fm.speed.max()), 50)
        for o in request.orders:
            a2.plot(o * w / (2 * math.pi), w * RPM, "w--", lw=0.6)
        a2.set_xlim(0, fmax)
    a2.set_xlabel("Frequency (Hz)")
    a2.set_ylabel("Speed (rpm)")
    a2.set_title(f"Short-time spectra of {name}")
    return _save(plt, fig, out_dir / f"orders_{name}.png")


def _cuts_figure(plt, out_dir, cuts, maps) -> Path:
    names = list(maps)
    fig, axes = plt.subplots(len(names), 1, figsize=(9, 3.0 * len(names)), squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        for (sig, label), (sp, db) in cuts.items():
            if sig == name:
                ax.plot(sp * RPM, db, lw=0.9, label=label.replace("_", " "),
                        ls=":" if label == "overall" else "-")
        ax.set_title(f"Order cuts of {name}")
        ax.set_xlabel("Speed (rpm)")
        ax.set_ylabel(f"dB re {maps[name][2]}")
        ax.legend(fontsize=7)
        ax.grid(True, alpha=0.3)
    return _save(plt, fig, out_dir / "order_cuts.png")


def _cuts_csv(out_dir, cuts, maps) -> Path:
    """One row per (signal, cut, block): its speed and level."""
    path = out_dir / "order_cuts.csv"
    with written(path) as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(["signal", "cut", "speed_rad_per_s", "speed_rpm", "level_dB",
                        "dB_reference"])
            for (sig, label), (sp, db) in cuts.items():
                for s, d in zip(sp, db):
                    w.writerow([sig, label, f"{s:.6g}", f"{s * RPM:.6g}", f"{d:.4f}",
                                maps[sig][2]])
    return path


def _maps_h5(out_dir, maps, request) -> Path:
    import h5py

    path = out_dir / "orders.h5"
    with written(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["reference_shaft"] = request.shaft
            f.attrs["revs_per_block"] = request.revs_per_block
            for name, (om, fm, ref_text) in maps.items():
                g = f.create_group(name)
                g.attrs["amplitude_unit"] = name.rsplit("_", 1)[-1] if "_" in name else ""
                for key, data, unit in (("order_speed_rad_per_s", om.speed, "rad/s"),
                                        ("orders", om.orders, "cycles per revolution"),
                                        ("order_amplitude", om.amplitude, "signal's unit"),
                                        ("frequency_speed_rad_per_s", fm.speed, "rad/s"),
                                        ("frequency_Hz", fm.frequency, "Hz"),
                                        ("frequency_amplitude", fm.amplitude, "signal's unit")):
                    g.create_dataset(key, data=data).attrs["unit"] = unit
    return path

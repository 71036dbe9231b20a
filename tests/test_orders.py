"""Order tracking (coupling/run/orders.py) against signals whose orders are known.

1. A synthetic run-up: the reference shaft sweeps 50 to 1000 rad/s in 2 s; the signal
   holds order 3 at a constant 2 units, order 14 through a single-degree-of-freedom
   resonance at 2000 Hz (damping ratio 0.05: 14 x speed crosses it at 898 rad/s) and a
   fixed 100 Hz line (the torque pulsation 2 f_m of a 50 Hz motor). Reference: the
   signal's own construction. Each order's amplitude comes back within 0.5 dB in every
   block, its position within 0.01 orders of the instantaneous order (14 + d psi / d phi,
   psi the resonance's phase, up to 0.019 orders off 14 at the crossing), the 100 Hz line
   within 0.5 dB.
2. A real run: grinder-rigid's start-up with grinder-whine's mesh stiffness (contact
   ratio, 14 pinion teeth), its grinding load and steady drive, so that the teeth stay
   loaded: wherever the pinion turns above 600 rad/s, the mesh force's strongest whole order
   between 12 and 16 is 14, and where no passing resonance outshines it, its refined
   position is 14 within 0.01 orders.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from coupling.run.orders import frequency_map, order_map, shaft_angle, to_db

F_RES, ZETA = 2000.0, 0.05


def synthetic_runup(dt=2e-5, t_end=2.0):
    t = np.arange(0.0, t_end, dt)
    speed = 50.0 + (1000.0 - 50.0) * t / t_end
    phi = 50.0 * t + 0.5 * (950.0 / t_end) * t ** 2          # exact angle [rad]

    def H(omega):                       # the resonance seen by order 14 [-]
        r = 14 * omega / (2 * math.pi * F_RES)
        return 1.0 / (1 - r ** 2 + 2j * ZETA * r)

    x = (2.0 * np.cos(3 * phi) + np.real(0.1 * H(speed) * np.exp(1j * 14 * phi))
         + 0.5 * np.cos(2 * math.pi * 100.0 * t))
    def shift(omega):                   # d arg(H) / d phi = d arg(H) / d omega * alpha / omega
        h = 1e-3 * omega
        dpsi = (np.angle(H(omega + h)) - np.angle(H(omega - h))) / (2 * h)
        return dpsi * (950.0 / t_end) / omega

    return t, speed, x, lambda omega: 0.1 * abs(H(omega)), shift


def test_synthetic_runup_orders_come_back_within_half_a_db():
    t, speed, x, a14, order_shift = synthetic_runup()
    om = order_map(t, shaft_angle(t, speed), x, revs_per_block=4)
    assert len(om.speed) > 50
    for order, truth, shift in ((3, lambda w: 2.0 + 0 * w, lambda w: 0 * w),
                                (14, a14, order_shift)):
        # blocks above 100 rad/s, away from where the fixed 100 Hz line passes the order
        # (within one order of it: at 209 rad/s for order 3), where the two add
        inside = (om.speed > 100.0) & (np.abs(2 * math.pi * 100.0 / om.speed - order) > 1.0)
        amp, where = om.cut(order)
        err_db = np.abs(to_db(amp[inside], 1.0) - to_db(truth(om.speed[inside]), 1.0))
        # the instantaneous order: 14 + d psi / d phi where the resonance turns the phase
        off = np.abs(where[inside] - order - shift(om.speed[inside]))
        print(f"order {order}: largest error {err_db.max():.3f} dB, position within "
              f"{off.max():.4f} orders")
        assert err_db.max() <= 0.5
        assert off.max() <= 0.01
    # the resonance's crossing: the order-14 cut peaks at the speed 2 pi F_RES / 14
    amp, _ = om.cut(14)
    peak = om.speed[np.argmax(amp)]
    assert peak == pytest.approx(2 * math.pi * F_RES / 14, rel=0.02)
    fm = frequency_map(t, speed, x, block_s=0.1)
    line = fm.cut(100.0)
    # away from where an order passes it (the flat-top window's main lobe is +-5 bins,
    # +-50 Hz at 0.1 s blocks)
    f_shaft = fm.speed / (2 * math.pi)
    apart = np.all([np.abs(n * f_shaft - 100.0) > 60.0 for n in (3, 14)], axis=0)
    assert apart.sum() > 10
    assert np.abs(to_db(line[apart], 1.0) - to_db(0.5, 1.0)).max() <= 0.5


def test_the_mesh_order_of_a_grinder_runup_is_teeth_times_speed():
    from coupling.run.simulate import simulate
    from coupling.scene.load import load_scene

    scene, whine = load_scene("grinder-rigid"), load_scene("grinder-whine")
    scene = dataclasses.replace(scene, gears=whine.gears, losses=whine.losses,
                                motor=whine.motor, solver=dataclasses.replace(
                                    scene.solver, t_end_s=0.6),
                                output=dataclasses.replace(scene.output,
                                                           sample_interval_s=1e-5))
    result, _ = simulate(scene, engine="auto")
    t = result.t
    speed = result.signals["speed_armature_rad_per_s"]
    om = order_map(t, shaft_angle(t, speed), result.signals["bevel_impact_force_N"],
                   revs_per_block=8)
    fast = om.speed > 600.0
    assert fast.sum() > 5
    whole = np.isin(om.orders, (12.0, 13.0, 14.0, 15.0, 16.0))
    strongest_whole = om.orders[whole][np.argmax(om.amplitude[fast][:, whole], axis=1)]
    assert np.all(strongest_whole == 14.0)
    # where no passing resonance (a fixed frequency, not an order) outshines it in the
    # band, the line's refined position is the mesh order
    band = (om.orders >= 12) & (om.orders <= 16)
    clear = om.orders[band][np.argmax(om.amplitude[fast][:, band], axis=1)] == 14.0
    _, where = om.cut(14)
    print(f"{clear.sum()} of {fast.sum()} blocks clear; refined positions "
          f"{where[fast][clear].min():.4f} to {where[fast][clear].max():.4f}")
    assert clear.sum() >= 0.8 * fast.sum()
    assert np.abs(where[fast][clear] - 14.0).max() <= 0.01


def test_gears_run_writes_the_order_tracking_of_a_startup_and_gears_orders_redoes_it(
        tmp_path):
    """A start-up sweeps the armature's speed: `gears run` writes the order tracking (order
    cuts of the mesh order 14 and of the 100 Hz torque pulsation, in the CSV with their dB
    reference); `gears orders` on the same folder with --orders 28 adds that cut; a bad
    option names itself."""
    import csv

    from coupling.cli.main import main

    scene = tmp_path / "short.toml"
    text = open_builtin("grinder-rigid").replace("t_end_s = 2.0", "t_end_s = 0.3")
    scene.write_text(text, encoding="utf-8")
    assert main(["run", str(scene), "-o", str(tmp_path / "run")]) == 0
    rows = list(csv.DictReader(open(tmp_path / "run" / "order_cuts.csv", encoding="utf-8")))
    cuts = {(r["signal"], r["cut"]) for r in rows}
    assert ("bevel_impact_force_N", "order_14") in cuts
    assert ("bevel_impact_force_N", "100_Hz") in cuts
    assert all(r["dB_reference"] == "1 N" for r in rows if r["signal"].endswith("_N"))
    for name in ("order_cuts.png", "orders.h5", "orders_bevel_impact_force_N.png"):
        assert (tmp_path / "run" / name).is_file(), name
    assert main(["orders", str(tmp_path / "run"), "-o", str(tmp_path / "again"),
                 "--orders", "28"]) == 0
    rows = list(csv.DictReader(open(tmp_path / "again" / "order_cuts.csv", encoding="utf-8")))
    assert ("bevel_S_m", "order_28") in {(r["signal"], r["cut"]) for r in rows}
    assert main(["orders", str(tmp_path / "run"), "--orders", "x"]) == 2
    assert main(["orders", str(tmp_path / "run"), "--signals", "nope"]) == 2
    assert main(["orders", str(tmp_path / "nowhere")]) == 2


def open_builtin(name: str) -> str:
    from pathlib import Path

    return (Path(__file__).resolve().parents[1] / "coupling" / "scene" / "builtin"
            / f"{name}.toml").read_text(encoding="utf-8")

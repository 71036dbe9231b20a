"""`gears campbell`: a scene's Campbell diagram, its excitation lines, critical speeds and
files (rotor.campbell does the physics; docs/numerics.md, "Campbell diagram").

Files in the output folder: campbell.csv (one row per speed and mode), critical_speeds.csv
(the crossings), campbell.json (the summary), modes.h5 (frequencies, damping, whirl and
mode shapes per speed, units as attributes) and campbell.png.
"""
from __future__ import annotations

import csv
import dataclasses
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from coupling.errors import GearsInputError
from coupling.run.files import write_json, written
from coupling.scene.build import build_rotor
from coupling.scene.spec import Scene
from rotor import campbell as cb

log = logging.getLogger(__name__)

DEFAULT_MAX_SPEED = 2000.0      # rad/s, when the scene gives no speed to scale from
RPM = 60.0 / (2 * math.pi)


@dataclass(frozen=True)
class CampbellOptions:
    """What `gears campbell` computes: reference speed up to ``max_speed`` [rad/s] (None:
    from the scene, see :func:`default_max_speed`) at ``points`` speeds, ``n_modes`` modes,
    the mesh 'contact' or 'open', extra ``orders`` of the reference shaft, gyroscopic terms
    on every shaft ('all') or as the scene's shafts say ('scene'), ``damped`` False for
    C = 0, ``reference`` the shaft whose speed is the parameter (None: the motor's, else
    the first)."""

    max_speed: Optional[float] = None
    points: int = 61
    n_modes: int = 12
    mesh: str = "contact"
    orders: tuple = ()
    gyroscopic: str = "all"
    damped: bool = True
    reference: Optional[str] = None

    def check(self) -> None:
        if self.max_speed is not None and not (math.isfinite(self.max_speed)
                                               and self.max_speed > 0):
            raise GearsInputError(f"--max-speed: expected a speed > 0 rad/s, got "
                                  f"{self.max_speed!r}")
        if not 2 <= self.points <= 100000:
            raise GearsInputError(f"--points: expected 2 to 100000 speeds, got {self.points}")
        if self.n_modes < 1:
            raise GearsInputError(f"--n-modes: expected at least 1 mode, got {self.n_modes}")
        if self.mesh not in ("contact", "open"):
            raise GearsInputError(f"--mesh: expected 'contact' or 'open', got {self.mesh!r}")
        if self.gyroscopic not in ("all", "scene"):
            raise GearsInputError(f"--gyroscopic: expected 'all' or 'scene', got "
                                  f"{self.gyroscopic!r}")
        for n in self.orders:
            if not (math.isfinite(n) and n > 0):
                raise GearsInputError(f"--orders: expected orders > 0, got {n!r}")


def parse_orders(text: Optional[str]) -> tuple:
    """'2,3,0.5' -> (2.0, 3.0, 0.5); the error names --orders."""
    if not text:
        return ()
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise GearsInputError(f"--orders: expected numbers separated by commas, got "
                              f"{text!r}") from None


def reference_shaft(scene: Scene, name: Optional[str]) -> str:
    names = [s.name for s in scene.shafts]
    if name is not None:
        if name not in names:
            raise GearsInputError(f"--reference: expected a shaft of {scene.source} "
                                  f"({', '.join(names)}), got {name!r}")
        return name
    return scene.motor.shaft if scene.motor is not None else names[0]


def default_max_speed(scene: Scene, reference: str) -> float:
    """1.2 x the motor's no-load speed (its table's last speed), when the motor drives the
    reference shaft; else 1.5 x the reference shaft's initial speed; else 2000 rad/s."""
    mo = scene.motor
    if mo is not None and mo.shaft == reference:
        top = mo.no_load_speed_rad_per_s or (max(mo.speed_table_rad_per_s)
                                            if mo.speed_table_rad_per_s else None)
        if top:
            return 1.2 * top
    shaft = next(s for s in scene.shafts if s.name == reference)
    if shaft.initial_speed_rad_per_s:
        return 1.5 * abs(shaft.initial_speed_rad_per_s)
    return DEFAULT_MAX_SPEED


def campbell_model(scene: Scene, options: CampbellOptions, modes=None):
    """The rotor model for the diagram: every shaft gyroscopic unless 'scene'."""
    if options.gyroscopic == "all":
        scene = dataclasses.replace(scene, shafts=tuple(
            dataclasses.replace(s, gyroscopic=True) for s in scene.shafts))
    return build_rotor(scene, modes)


def excitation_lines(scene: Scene, model, ratios: dict, reference: str, orders=()) -> list:
    """1x of each shaft, 2 f_m of a pulsating motor, each mesh's order (teeth x speed),
    and the extra orders of the reference shaft."""
    lines = [cb.order_line(f"1x {name}", 1.0, ratios[name]) for name in ratios]
    mo = scene.motor
    if mo is not None and mo.pulsating:
        lines.append(cb.Line(f"2 f_m = {2 * mo.mains_frequency_Hz:g} Hz", 0.0,
                             2.0 * mo.mains_frequency_Hz))
    for g in cb.gear_impacts(model):
        p = g.pair
        lines.append(cb.order_line(f"{p.name} mesh ({p.pinion_teeth}x {p.pinion_shaft})",
                                   p.pinion_teeth, ratios[p.pinion_shaft]))
    for n in orders:
        lines.append(cb.order_line(f"{n:g}x {reference}", n, 1.0))
    return lines


@dataclass
class CampbellStudy:
    scene: str
    options: CampbellOptions
    reference: str
    speeds: np.ndarray
    result: cb.Campbell
    lines: list
    crossings: list
    dof_names: list


def run_campbell(scene: Scene, options: CampbellOptions, modes=None,
                 say: Callable[[str], None] = log.info) -> CampbellStudy:
    """Linearise the scene, follow its modes over the speeds, find the crossings. Says one
    line per ~10 % of the speeds."""
    options.check()
    reference = reference_shaft(scene, options.reference)
    top = options.max_speed or default_max_speed(scene, reference)
    model = campbell_model(scene, options, modes)
    system = cb.linearise(model, reference, mesh=options.mesh, damped=options.damped)
    speeds = np.linspace(0.0, top, options.points)
    say(f"gears campbell: {scene.name}: {model.n} DOF, {options.n_modes} modes, "
        f"{options.points} speeds of {reference} up to {top:g} rad/s "
        f"({top * RPM:.0f} rpm), mesh {options.mesh}")
    def progress(i, N):
        if 10 * i // N > 10 * (i - 1) // N:
            say(f"  {i:5d} of {N} speeds ({100 * i / N:3.0f}%)")
    try:
        result = cb.campbell(system, speeds, options.n_modes, progress=progress)
    except ValueError as exc:        # nothing oscillates: free rotations only
        raise GearsInputError(f"{scene.source}: {exc} with --mesh {options.mesh} (a "
                              "torsion-only scene with the mesh open has only free "
                              "rotations)") from None
    lines = excitation_lines(scene, model, system.ratios, reference, options.orders)
    return CampbellStudy(scene.name, options, reference, speeds, result, lines,
                         cb.crossings(result, lines), list(model.dof_names))


# ------------------------------------------------------------------------------ files
def write_campbell(study: CampbellStudy, out_dir: Path, plot: bool = True) -> list[Path]:
    """Write the study's files into ``out_dir``; returns their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    r = study.result
    files = [out_dir / "campbell.csv", out_dir / "critical_speeds.csv", out_dir / "modes.h5"]
    with written(files[0]) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["speed_rad_per_s", "speed_rpm", "mode", "frequency_Hz", "damping_ratio",
                    "whirl"])
        for i, s in enumerate(r.speeds):
            for j in range(r.frequency_hz.shape[1]):
                w.writerow([f"{s:.10g}", f"{s * RPM:.10g}", j + 1, f"{r.frequency_hz[i, j]:.10g}",
                            f"{r.damping_ratio[i, j]:.6g}", r.whirl[i, j]])
    with written(files[1]) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["line", "mode", "whirl", "speed_rad_per_s", "speed_rpm", "frequency_Hz"])
        for c in study.crossings:
            w.writerow([c.line, c.mode, c.whirl, f"{c.speed_rad_per_s:.10g}", f"{c.rpm:.10g}",
                        f"{c.frequency_hz:.10g}"])
    _write_h5(study, files[2])
    if plot:
        files.append(out_dir / "campbell.png")
        plot_campbell(study, files[-1])
    summary = out_dir / "campbell.json"
    write_json({"scene": study.scene, "reference_shaft": study.reference,
                "speed_ratios": r.ratios, "mesh": study.options.mesh,
                "gyroscopic": study.options.gyroscopic, "damped": study.options.damped,
                "max_speed_rad_per_s": float(r.speeds[-1]), "points": len(r.speeds),
                "modes": r.frequency_hz.shape[1],
                "frequencies_at_zero_speed_Hz": [float(f) for f in r.frequency_hz[0]],
                "lines": [{"name": ln.name, "slope_Hz_per_rad_per_s": ln.slope,
                           "offset_Hz": ln.offset_hz} for ln in study.lines],
                "critical_speeds": [{"line": c.line, "mode": c.mode, "whirl": c.whirl,
                                     "speed_rad_per_s": c.speed_rad_per_s, "rpm": c.rpm,
                                     "frequency_Hz": c.frequency_hz} for c in study.crossings],
                "files": [p.name for p in files] + [summary.name]}, summary)
    return files + [summary]


def _write_h5(study: CampbellStudy, path: Path) -> None:
    import h5py

    r = study.result
    codes = np.vectorize(lambda t: cb.WHIRL_CODE[t])(r.whirl).astype(np.int8)
    with written(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["scene"] = study.scene
        f.attrs["reference_shaft"] = study.reference
        f.attrs["mesh"] = study.options.mesh
        for name, ratio in r.ratios.items():
            f.attrs[f"speed_ratio_{name}"] = ratio

        def put(name, data, unit, doc):
            d = f.create_dataset(name, data=data)
            d.attrs["unit"] = unit
            d.attrs["description"] = doc
        put("speed_rad_per_s", r.speeds, "rad/s", "speed of the reference shaft")
        put("frequency_Hz", r.frequency_hz, "Hz", "damped natural frequency (speed, mode)")
        put("damping_ratio", r.damping_ratio, "1", "-Re(lambda)/|lambda| (speed, mode)")
        put("whirl_code", codes, "1", "(speed, mode): " + ", ".join(
            f"{i} {t}" for i, t in enumerate(cb.WHIRL)))
        put("whirl_index", r.whirl_index, "1", "+1 circular forward orbit, -1 backward")
        put("mac_with_previous_speed", r.mac, "1", "MAC of each tracked mode with itself at "
                                                    "the previous speed")
        put("mode_shapes", r.shapes, "1", "complex displacement shapes (speed, DOF, mode), "
                                          "unit norm; DOFs in SI (m, rad)")
        f.create_dataset("dof_names", data=np.array(study.dof_names, dtype="S"))


def plot_campbell(study: CampbellStudy, path: Optional[Path] = None, ax=None):
    """The diagram: each mode coloured by its whirl, the excitation lines dashed, the
    crossings marked. Returns the figure; writes it to ``path`` if given."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = study.result
    if ax is None:
        fig, ax = plt.subplots(figsize=(11, 6), dpi=110)
    else:
        fig = ax.figure
    colours = {"forward": "tab:red", "backward": "tab:blue", "torsional": "tab:green",
               "axial": "tab:purple", "housing": "tab:gray"}
    x = r.speeds * RPM
    fmax = 1.1 * float(np.max(r.frequency_hz))
    seen = set()
    for j in range(r.frequency_hz.shape[1]):
        tags = list(r.whirl[:, j])
        tag = max(set(tags), key=tags.count)
        ax.plot(x, r.frequency_hz[:, j], color=colours[tag], lw=1.6,
                label=None if tag in seen else tag)
        seen.add(tag)
    line_colours = ("black", "tab:orange", "tab:olive", "tab:cyan", "tab:brown", "tab:pink")
    for k, ln in enumerate(study.lines):
        ax.plot(x, ln(r.speeds), ls="--", lw=0.9, color=line_colours[k % len(line_colours)],
                alpha=0.8, label=ln.name)
    if study.crossings:
        ax.plot([c.rpm for c in study.crossings], [c.frequency_hz for c in study.crossings],
                "ko", ms=4, mfc="none", label="critical speeds")
    ax.set_ylim(0.0, fmax)
    ax.set_xlim(x[0], x[-1])
    ax.set_xlabel(f"speed of {study.reference} [rpm]")
    ax.set_ylabel("natural frequency [Hz]")
    ax.set_title(f"Campbell diagram: {study.scene} (mesh {study.options.mesh})")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    top = ax.secondary_xaxis("top", functions=(lambda v: v / RPM, lambda v: v * RPM))
    top.set_xlabel(f"speed of {study.reference} [rad/s]")
    fig.tight_layout()
    if path is not None:
        with written(path) as tmp:
            fig.savefig(tmp, format="png")
        plt.close(fig)
    return fig

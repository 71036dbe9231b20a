"""How the coupled results converge with the number of housing modes (``gears study modes``).

One modes file with many modes is computed (or taken from the cache) once; each case keeps
its first n modes (coupling.modal_housing.select_modes, which moves the dropped modes into
the seats' residual flexibility) and runs the scene's start-up, with and without the
residual flexibility in series with the bearings. Measured per case, in the window
[t_end - window, t_end]:

- the largest bearing force of each bearing [N] (radial resultant, and axial);
- the largest lateral (y, z) housing acceleration at the first sensor [m/s^2];
- the largest gear impact force [N].

Each figure is compared with the case that keeps the most modes with the residual
flexibility, the reference. Results: ``mode_study.json`` and ``mode_study.md``.
"""
from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Callable

import numpy as np

from coupling.housing_source import ensure_modes, modes_request
from coupling.modal_housing import select_modes
from coupling.run.simulate import simulate, tell
from coupling.scene.spec import Scene


def case_figures(result, t_from: float) -> dict:
    """Peak figures of one run over t >= t_from."""
    t = result.t
    sel = t >= t_from - 1e-12
    sig = result.signals
    out = {}
    bearings = sorted({k[len("bearing_"):].rsplit("_", 2)[0] for k in sig
                       if k.startswith("bearing_") and k.endswith("_N")})
    for b in bearings:
        lat = [sig[k][sel] for k in sig if k.startswith(f"bearing_{b}_") and k.endswith("_N")
               and "axial" not in k]
        if lat:
            out[f"bearing_{b}_radial_max_N"] = float(np.max(np.sqrt(sum(x * x for x in lat))))
        if f"bearing_{b}_axial_N" in sig:
            out[f"bearing_{b}_axial_max_N"] = float(np.max(np.abs(sig[f"bearing_{b}_axial_N"][sel])))
    acc = [k for k in sig if k.startswith("housing_") and (k.endswith("_accel_y_m_per_s2")
                                                          or k.endswith("_accel_z_m_per_s2"))]
    if acc:
        sensor = acc[0][:-len("_accel_y_m_per_s2")]
        y, z = sig[f"{sensor}_accel_y_m_per_s2"][sel], sig[f"{sensor}_accel_z_m_per_s2"][sel]
        out["housing_lateral_accel_max_mps2"] = float(np.max(np.hypot(y, z)))
    for k in sig:
        if k.endswith("_impact_force_N"):
            out[k.replace("_impact_force_N", "_impact_force_max_N")] = float(np.max(sig[k][sel]))
    return out


def study_modes(scene: Scene, counts, t_end: float, window: float, cache_dir: Path,
                say: Callable[[str], None] = tell) -> dict:
    """Run the cases and return {"cases": [...], "reference": ..., "settings": ...}."""
    if scene.housing is None:
        raise ValueError("the scene has no [housing]: no modes to count")
    counts = sorted(set(int(c) for c in counts))
    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    request = modes_request(scene, cache_dir, n_modes=max(counts))
    full, _ = ensure_modes(request, cache_dir / f"housing-modes-{max(counts)}.h5", say=say)
    scene = dataclasses.replace(scene, solver=dataclasses.replace(scene.solver, t_end_s=t_end),
                                output=dataclasses.replace(scene.output, state_interval_s=0.0))
    cases = []
    for residual in (True, False):
        for n in counts:
            modes = select_modes(full, n_modes=n)
            case_scene = dataclasses.replace(scene, housing=dataclasses.replace(
                scene.housing, residual_flexibility=residual))
            wall = time.perf_counter()
            result, stats = simulate(case_scene, modes=modes, say=say, engine="auto")
            figures = case_figures(result, t_end - window)
            cases.append({"n_modes": modes.n_modes, "f_max_Hz": float(modes.frequencies_hz[-1]),
                          "residual_flexibility": residual, "status": stats.status,
                          "wall_time_s": time.perf_counter() - wall, **figures})
            say(f"{modes.n_modes:3d} modes (to {modes.frequencies_hz[-1]:7.0f} Hz), residual "
                f"flexibility {'on ' if residual else 'off'}: "
                + ", ".join(f"{k} {v:.4g}" for k, v in figures.items() if "max" in k)[:200])
    ref = next(c for c in cases if c["residual_flexibility"] and c["n_modes"] == max(
        c["n_modes"] for c in cases))
    for c in cases:
        c["relative_to_reference"] = {k: (c[k] - ref[k]) / ref[k] for k in ref
                                      if k.endswith(("_N", "_mps2")) and ref[k]}
    return {"cases": cases, "reference": {"n_modes": ref["n_modes"], "residual_flexibility": True},
            "settings": {"t_end_s": t_end, "window_s": window, "scene": scene.name,
                         "modes_available": full.n_modes}}


def markdown_table(study: dict) -> str:
    """The convergence table: each figure as its deviation from the reference [%]."""
    cases = study["cases"]
    keys = [k for k in cases[0]["relative_to_reference"]]
    short = [k.replace("bearing_", "").replace("_max_N", "").replace("_max_mps2", "")
             .replace("housing_lateral_accel", "housing accel") for k in keys]
    lines = ["| modes | f_max [Hz] | residual flex. | " + " | ".join(short) + " |",
             "|---|---|---|" + "---|" * len(keys)]
    for c in cases:
        cells = [f"{c[k]:.4g} ({100 * c['relative_to_reference'][k]:+.1f} %)" for k in keys]
        lines.append(f"| {c['n_modes']} | {c['f_max_Hz']:.0f} | "
                     f"{'on' if c['residual_flexibility'] else 'off'} | " + " | ".join(cells) + " |")
    s = study["settings"]
    lines.append("")
    span = (f"the first {s['t_end_s']} s" if s["window_s"] >= s["t_end_s"] else
            f"the last {s['window_s']} s of a {s['t_end_s']} s")
    lines.append(f"Peaks over {span} start-up of '{s['scene']}'; in brackets, the deviation "
                 f"from {study['reference']['n_modes']} modes with the residual flexibility.")
    return "\n".join(lines) + "\n"


def write_study(study: dict, out_dir: Path) -> list[Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    js, md = out_dir / "mode_study.json", out_dir / "mode_study.md"
    js.write_text(json.dumps(study, indent=2) + "\n")
    md.write_text(markdown_table(study))
    return [js, md]

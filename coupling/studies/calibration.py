"""Calibration of at most two least-known parameters against the paper's two impact-force
figures (``gears study calibrate``; docs/grinder.md: the motor's stall torque T_s and one loss
coefficient, against about 240 N just after switch-on and about 30 N in steady rotation).

A grid of (T_s, loss coefficient) is run in full; each case is scored by
    score = ln(peak / 240 N)^2 + ln(steady / 30 N)^2
(a factor off counts the same either way). Nothing else is tuned: the housing acceleration
and the contact pattern of the chosen case are predictions. Results: ``calibration.json``
and ``calibration.md``, one row per case.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from coupling.scene.spec import Scene

PAPER_PEAK_N, PAPER_STEADY_N = 240.0, 30.0


def with_parameters(scene: Scene, stall_torque_Nm: float, loss: str, coefficient: float) -> Scene:
    """The scene with motor.stall_torque_Nm and losses[loss].coefficient replaced."""
    names = [l.name for l in scene.losses]
    if loss not in names:
        raise ValueError(f"{scene.source}: losses: no loss named {loss!r} (it has "
                         f"{', '.join(names)})")
    key = {"linear": "damping_Nm_s_per_rad", "quadratic": "coefficient_Nm_s2_per_rad2"}
    losses = tuple(dataclasses.replace(l, **{key[l.kind]: coefficient}) if l.name == loss
                   else l for l in scene.losses)
    return dataclasses.replace(scene, losses=losses,
                               motor=dataclasses.replace(scene.motor, stall_torque_Nm=stall_torque_Nm))


def score(peak: float, steady: float) -> float:
    return math.log(peak / PAPER_PEAK_N) ** 2 + math.log(steady / PAPER_STEADY_N) ** 2


def _run_case(args):
    scene, T_s, loss, c, modes_file = args
    from housing.modes_file import read_modes

    from coupling.run.results import summarize
    from coupling.run.simulate import simulate

    case = with_parameters(scene, T_s, loss, c)
    case = dataclasses.replace(case, output=dataclasses.replace(case.output, state_interval_s=0.0))
    modes = read_modes(modes_file) if modes_file else None
    result, stats = simulate(case, modes=modes, say=lambda m: None, engine="auto")
    s = summarize(result, stats)
    keep = ("peak_impact_force_N", "steady_impact_force_N", "max_housing_accel_mps2",
            "contact_time_fraction", "forward_impacts", "reverse_impacts", "wall_time_s")
    out = {"stall_torque_Nm": T_s, "loss": loss, "coefficient": c,
           **{k: s[k] for k in keep if k in s}}
    speeds = {k: float(v[-1]) for k, v in result.signals.items() if k.startswith("speed_")}
    out.update(final_speeds_rad_per_s=speeds,
               score=score(out["peak_impact_force_N"], out["steady_impact_force_N"]))
    return out


def calibrate(scene: Scene, stall_torques, loss: str, coefficients, modes_file=None,
              workers: int = 0, say=print) -> dict:
    """Run the grid (in ``workers`` processes; 0: one per core) and rank it."""
    jobs = [(scene, T, loss, c, modes_file) for T in stall_torques for c in coefficients]
    workers = workers or min(len(jobs), os.cpu_count() or 1)
    cases = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for out in pool.map(_run_case, jobs):
            cases.append(out)
            say(f"T_s = {out['stall_torque_Nm']:.3g} N m, {loss} = {out['coefficient']:.3g}: "
                f"peak {out['peak_impact_force_N']:.0f} N, steady "
                f"{out['steady_impact_force_N']:.0f} N, housing "
                f"{out.get('max_housing_accel_mps2', float('nan')):.0f} m/s^2, "
                f"score {out['score']:.3f}")
    cases.sort(key=lambda c: c["score"])
    return {"targets": {"peak_impact_force_N": PAPER_PEAK_N,
                        "steady_impact_force_N": PAPER_STEADY_N},
            "parameters": ["motor.stall_torque_Nm", f"losses[{loss}].coefficient"],
            "best": cases[0], "cases": cases}


def write_calibration(study: dict, out_dir: Path) -> list[Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    js, md = out_dir / "calibration.json", out_dir / "calibration.md"
    js.write_text(json.dumps(study, indent=2) + "\n")
    rows = ["| T_s [N m] | loss coefficient | peak [N] | steady [N] | housing accel [m/s^2] "
            "| contact | score |", "|---|---|---|---|---|---|---|"]
    for c in study["cases"]:
        rows.append(f"| {c['stall_torque_Nm']:.3g} | {c['coefficient']:.3g} | "
                    f"{c['peak_impact_force_N']:.0f} | {c['steady_impact_force_N']:.0f} | "
                    f"{c.get('max_housing_accel_mps2', float('nan')):.0f} | "
                    f"{c.get('contact_time_fraction', float('nan')):.2f} | {c['score']:.3f} |")
    md.write_text("\n".join(rows) + "\n")
    return [js, md]

"""Part 7 of coupling.bench.suite: `gears sweep`'s throughput, variants per minute of
grinder-rigid start-ups on a local dask cluster of 1 and of 2 worker processes, and the
scaling between them (target >= 1.8x on a machine with 2 cores or more).

The rate counts from the moment the workers are up and have loaded the kernel to the last
result (coupling.studies.sweep.runner.Progress): what a long sweep sees per variant.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

from coupling.bench.common import _short

TARGET_SCALING = 1.8


def sweep_throughput(quick: bool, say, workers=(1, 2), per_worker: int = 4) -> dict:
    """Variants per minute on ``workers`` local worker processes (grinder-rigid, its 2 s
    start-up; quick: 50 ms), ``per_worker`` variants of the backlash per worker."""
    from coupling.scene.load import load_scene
    from coupling.studies.sweep.design import make_design, parse_vary
    from coupling.studies.sweep.runner import run_sweep

    scene = load_scene("grinder-rigid")
    t_end = 0.05 if quick else scene.solver.t_end_s
    scene = _short(scene, t_end)
    runs = {}
    for n in workers:
        count = per_worker * n
        p = parse_vary(f"gears[0].backlash_m=0.2e-3:0.4e-3:{count}", scene)
        variants = make_design([p], "grid")
        with tempfile.TemporaryDirectory() as tmp:
            run = run_sweep(scene, variants, [p], Path(tmp), metrics=["peak_impact_force_N"],
                            workers=n, say=lambda m: None)
        if run.ran != count or run.failed:
            raise RuntimeError(f"gears bench: the sweep on {n} workers ran {run.ran} of "
                               f"{count} variants, {run.failed} failed")
        runs[str(n)] = {"workers": n, "variants": count, "variants_per_min": run.rate_per_min,
                        "wall_s": run.wall_s}
        say(f"  {n} workers: {count} variants, {run.rate_per_min:.1f} variants/min")
    lo, hi = str(min(workers)), str(max(workers))
    scaling = runs[hi]["variants_per_min"] / runs[lo]["variants_per_min"]
    return {"scene": "grinder-rigid", "t_end_s": t_end, "runs": runs, "scaling": scaling,
            "target_scaling": TARGET_SCALING}


def markdown_row(s: dict) -> str:
    """The row of bench.md."""
    r = s["runs"]
    one, two = r[min(r, key=int)], r[max(r, key=int)]
    return (f"| gears sweep, grinder-rigid {s['t_end_s']:g} s start-ups on a local dask "
            f"cluster: {one['workers']} / {two['workers']} workers | "
            f"{one['variants_per_min']:.1f} / {two['variants_per_min']:.1f} variants/min, "
            f"{s['scaling']:.2f}x | >= {s['target_scaling']:g}x |")

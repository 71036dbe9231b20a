"""`gears bench -o DIR`: the native engine's performance, measured in one run on this
machine, written to DIR/bench.json and DIR/bench.md.

What is measured (medians of ``repeats`` timed runs after a warm-up; wall times of the
time loop unless said otherwise):

1. **Accuracy ladder** (the accuracy study's ``grinder`` problem: grinder-rigid with
   sinusoidal pitch errors, 20 ms through the first impacts): the native Newmark at
   dt = 40, 20, 10, 5, 2.5 us against a tight solve_ivp reference (DOP853, rtol 1e-10,
   events; coupling.studies.ivp_reference), whose agreement with a fine native run (dt = 0.31 us)
   is reported. The recommended dt is the largest one whose peak impact force is within
   1 % (the study's rule: the fastest run reaching it).
2. **solve_ivp at the same accuracy**: DOP853 along its tolerance on the same problem; the
   fastest run within the same 1 % of the peak force against the native run at the
   recommended dt: ``speedup_vs_solve_ivp``.
3. **The coupled grinder 2 s start-up** (the grinder scene with the modes file that
   coupling.run.simulate.housing_modes gives; FEniCSx computes it once) at the recommended dt and at
   the scene's dt: wall time of the whole simulate() call and of the loop, us/step,
   iterations/step, and the peak memory (ru_maxrss) of a process that runs only that,
   against one that stops after one step (the difference is what the run itself holds).
4. **Native against Python** on the coupled grinder: the Python engine is run on the first
   ``python_window_s`` of the start-up only (its cost per step is scaled to the 2 s); the
   native engine on the same window gives ``native_speedup_vs_python`` like for like; the
   two runs' largest signal difference, and native-exact's bit-identity, are reported.
5. **A linear rotor of 54 DOF** (one shaft of 9 beam and 3 torsion elements, a disk with
   unbalance, two bearings, constant speed, as the peer's benchmark): us/step.
6. **Scaling** of the cost per step with the rotor's beam elements (grinder-rigid with
   10 to 400 armature elements) and with the housing's modes (the grinder on a synthetic
   housing of 10 to 400 modes), for the Woodbury and the dense solver.
7. **Sweep throughput** (coupling.bench.sweep): `gears sweep`'s grinder-rigid start-ups per
   minute on a local dask cluster of 1 and of 2 worker processes, and their ratio.

``quick`` runs everything on short windows and small sizes with a synthetic housing (a
check that the benchmark runs, not a measurement).
"""
from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path
from typing import Callable

from coupling.bench.common import _short, synthetic_housing
from coupling.bench.ladder import accuracy
from coupling.bench.report import _cpu, markdown
from coupling.bench.scaling import linear_rotor_bench, scaling
from coupling.bench.startup import against_python, every_scheme, mesh_stiffness_cost, startup
from coupling.bench.sweep import sweep_throughput
from rotor import native


TARGETS = {"native_speedup_vs_python": ">= 20", "linear_rotor_us_per_step": "<= 5",
           "grinder_wall_s": "< 10", "sweep_scaling_2_workers": ">= 1.8"}


# ------------------------------------------------------------------------- the run
def run_bench(out: Path, repeats: int = 3, quick: bool = False, python_window_s: float = 0.05,
              say: Callable[[str], None] = print) -> list[Path]:
    from coupling.run.simulate import housing_modes, modes_path
    from coupling.scene.load import load_scene

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ok, why = native.available()
    if not ok:
        from coupling.errors import GearsRunError

        raise GearsRunError(f"gears bench: {why}")
    t0 = time.perf_counter()
    report = {"machine": {"cpu": _cpu(), "cores": os.cpu_count(),
                          "python": platform.python_version(),
                          "kernel": str(native.library_path())},
              "repeats": repeats, "quick": quick, "targets": TARGETS}
    say("gears bench: 1-2. accuracy ladder and solve_ivp at the same accuracy")
    acc = accuracy(quick, repeats, say)
    report["accuracy"] = acc
    dt_rec = acc["recommended_dt_s"]
    scene = load_scene("grinder")
    if quick:
        modes_file, n_modes = None, 30
        modes = synthetic_housing(scene, n_modes)
    else:
        modes = housing_modes(scene, out, say=lambda m: say(f"  {m}"))
        modes_file, n_modes = str(modes_path(scene, out)), int(modes.n_modes)
    t_end = 0.05 if quick else scene.solver.t_end_s
    say(f"gears bench: 3. the coupled grinder start-up, {t_end:g} s, "
        f"{'synthetic' if quick else 'FEniCSx'} housing of {n_modes} modes")
    runs = {"recommended_dt": startup(modes_file, dt_rec, t_end, repeats, n_modes, say)}
    if scene.solver.dt_s != dt_rec:
        runs["scene_dt"] = startup(modes_file, scene.solver.dt_s, t_end, repeats, n_modes, say)
    report["grinder"] = dict(runs, t_end_s=t_end, recommended_dt_s=dt_rec,
                             scene_dt_s=scene.solver.dt_s, modes=n_modes, modes_file=modes_file)
    dt_schemes = 1e-5
    say(f"gears bench: 3b. every scheme on the same start-up at dt = {dt_schemes:g} s")
    report["schemes"] = {"dt_s": dt_schemes, "t_end_s": t_end,
                         "runs": every_scheme(modes_file, dt_schemes, t_end, repeats,
                                              n_modes, say)}
    say("gears bench: 3c. the mesh stiffness along the mesh cycle, the same start-up")
    report["mesh_stiffness"] = mesh_stiffness_cost(modes_file, dt_schemes, t_end, repeats,
                                                   n_modes, say)
    window = min(python_window_s, t_end) if not quick else 0.005
    say(f"gears bench: 4. native against Python on the first {window * 1e3:g} ms")
    vs = against_python(_short(scene, window, dt_rec), modes, window, repeats, say)
    steps_2s = runs["recommended_dt"]["steps"]
    vs["python_estimated_full_run_s"] = vs["engines"]["python"]["us_per_step"] * steps_2s * 1e-6
    report["against_python"] = vs
    say("gears bench: 5. linear rotor, 54 DOF")
    report["linear_rotor"] = linear_rotor_bench(quick, repeats, say)
    say("gears bench: 6. scaling with beam elements and housing modes")
    report["scaling"] = scaling(quick, repeats, say)
    say("gears bench: 7. gears sweep throughput on 1 and 2 dask workers")
    report["sweep"] = sweep_throughput(quick, say)
    g = runs["recommended_dt"]
    report.update(native_speedup_vs_python=vs["native_speedup_vs_python"],
                  linear_rotor_us_per_step=report["linear_rotor"]["us_per_step"],
                  grinder_wall_s=g["wall_s"], grinder_us_per_step=g["us_per_step"],
                  speedup_vs_solve_ivp=acc["speedup_vs_solve_ivp"],
                  sweep_scaling_2_workers=report["sweep"]["scaling"],
                  bench_wall_s=time.perf_counter() - t0)
    files = [out / "bench.json", out / "bench.md"]
    files[0].write_text(json.dumps(report, indent=2) + "\n")
    files[1].write_text(markdown(report) + "\n")
    say("\n" + markdown(report))
    return files


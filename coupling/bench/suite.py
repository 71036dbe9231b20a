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

``quick`` runs everything on short windows and small sizes with a synthetic housing (a
check that the benchmark runs, not a measurement).
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

from rotor import native

TARGETS = {"native_speedup_vs_python": ">= 20", "linear_rotor_us_per_step": "<= 5",
           "grinder_wall_s": "< 10"}


def _median_run(fn, repeats: int):
    """fn() -> (value, extra) timed ``repeats`` times after one warm-up; the median value and
    the extra of the median run."""
    fn()
    out = sorted((fn() for _ in range(max(1, repeats))), key=lambda x: x[0])
    return out[len(out) // 2]


def _short(scene, t_end, dt=None, **output):
    solver = dataclasses.replace(scene.solver, t_end_s=t_end, **({"dt_s": dt} if dt else {}))
    return dataclasses.replace(scene, solver=solver,
                               output=dataclasses.replace(scene.output, **output))


# ----------------------------------------------------------------- synthetic housings
def synthetic_housing(scene, n_modes: int, mass: float = 0.75, seed: int = 0):
    """A ModesData for ``scene``'s seats and sensors: a rigid block of ``mass`` [kg] (six
    rigid-body modes) and n_modes - 6 elastic modes from 700 Hz up, with random seat and
    sensor shapes of the block's scale; a ring of mesh points where the stator is."""
    from housing.modes_file import ModesData

    rng = np.random.default_rng(seed)
    seats = {s.name: np.asarray(s.center_m, float) for s in scene.housing.seats}
    sensors = {s.name: np.asarray(s.position_m, float) for s in scene.housing.sensors}
    ring = {f"ring{j}": np.array([0.06, 0.03 * math.cos(a), 0.03 * math.sin(a)])
            for j, a in enumerate(np.linspace(0, 2 * math.pi, 8, endpoint=False))}
    points = {**seats, **sensors, **ring}
    c, inertia = np.array([0.08, 0.0, 0.0]), mass * 0.05 ** 2
    n = max(int(n_modes), 6)
    shape = {}
    for p, x in points.items():
        phi = np.zeros((3, n))
        for k in range(3):
            e = np.eye(3)[k]
            phi[:, k] = e / math.sqrt(mass)
            phi[:, 3 + k] = np.cross(e, x - c) / math.sqrt(inertia)
        phi[:, 6:] = rng.standard_normal((3, n - 6)) / math.sqrt(mass)
        shape[p] = phi
    freqs = np.concatenate([np.zeros(6), 700.0 + 25.0 * np.arange(n - 6)])
    names = tuple(seats)
    return ModesData(
        frequencies_hz=freqs, modal_masses_kg=np.ones(n), damping_ratios=np.full(n, 0.02),
        seat_names=names, phi_seats=np.array([shape[s] for s in names]),
        residual_flexibility_m_per_N=np.zeros((3 * len(names), 3 * len(names))),
        sensor_names=tuple(sensors),
        phi_sensors=np.array([shape[s] for s in sensors]).reshape(len(sensors), 3, n),
        points=np.array(list(ring.values())), cells=np.zeros((0, 4), int), cell_type="tetra",
        mode_shapes=np.array([shape[p].T for p in ring]).transpose(1, 0, 2),
        n_rigid_modes=6, total_mass_kg=mass)


# ------------------------------------------------------------- 1, 2: accuracy ladder
def _native_trace(model, t_end, dt, rtol=1e-10):
    """The accuracy study's Trace of a native run (every step), and the run's loop wall."""
    from rotor.gear import GearImpact

    from coupling.studies.accuracy import Trace

    gear = next(e for e in model.nonlinear if isinstance(e, GearImpact))
    plan = native.prepare(model, probes=[("S_rot_m", gear.w_S, "displacement")], rtol=rtol,
                          dt=dt)
    rec, stats = plan.run(t_end, dt, sample_interval=0.0)
    c, g = rec.columns, gear.name
    pen = np.column_stack([c[f"{g}_S_m"] - c[f"{g}_backlash_forward_m"],
                           -c[f"{g}_S_m"] - c[f"{g}_backlash_reverse_m"]])
    trace = Trace(c["time_s"], c["S_rot_m"], np.abs(c[f"{g}_impact_force_N"]), pen)
    return trace, stats


def accuracy(quick: bool, repeats: int, say) -> dict:
    from coupling.studies.accuracy import _errors, ivp_trace, onsets, problems

    p = next(x for x in problems(quick=False) if x.name == "grinder")
    t_end = 0.005 if quick else p.t_end
    dts = p.dts[:3] if quick else p.dts
    dt_ref = p.dt_ref * (8 if quick else 1)
    fine = np.arange(int(round(t_end / dt_ref)) + 1) * dt_ref
    say(f"  accuracy: {p.name} ({p.note}), {t_end * 1e3:g} ms; reference solve_ivp "
        f"DOP853 rtol 1e-10")
    ref, ref_wall = ivp_trace(p.build(), t_end, fine, rtol=1e-8 if quick else 1e-10)
    ref_S = lambda t: np.interp(t, ref.t, ref.S)      # noqa: E731
    ref_peak, ref_on = float(ref.F.max()), onsets(ref.t, ref.pen)
    fine_trace, _ = _native_trace(p.build(), t_end, dt_ref)
    conf = _errors(fine_trace, ref_S, ref_peak, ref_on, p.B0, t_end)
    rows = []
    for dt in dts:
        model = p.build()
        wall, (trace, stats) = _median_run(lambda: _timed_trace(model, t_end, dt), repeats)
        e_S, e_F, e_on = _errors(trace, ref_S, ref_peak, ref_on, p.B0, t_end)
        rows.append({"dt_s": dt, "wall_s": wall, "err_S_over_B0": e_S, "err_peak_force_rel": e_F,
                     "err_onset_s": e_on, "iterations_per_step": stats.mean_iterations,
                     "steps": stats.steps})
        say(f"    native dt = {dt:8.3g} s: S {e_S:8.2e} B0, peak force {e_F:8.2e}, "
            f"{wall * 1e3:7.2f} ms")
    ok = [r for r in rows if r["err_peak_force_rel"] <= 1e-2]
    rec = max(ok, key=lambda r: r["dt_s"]) if ok else min(rows, key=lambda r: r["dt_s"])
    ivp_rows = []
    grid = np.arange(int(round(t_end / rec["dt_s"])) + 1) * rec["dt_s"]
    for rtol in ((1e-5,) if quick else (1e-3, 1e-4, 1e-5, 1e-6)):
        walls, trace = [], None
        for _ in range(1):                           # stable: one run each
            trace, wall = ivp_trace(p.build(), t_end, grid, rtol=rtol)
            walls.append(wall)
        e_S, e_F, e_on = _errors(trace, ref_S, ref_peak, ref_on, p.B0, t_end)
        ivp_rows.append({"rtol": rtol, "wall_s": statistics.median(walls), "err_S_over_B0": e_S,
                         "err_peak_force_rel": e_F, "err_onset_s": e_on})
        say(f"    solve_ivp DOP853 rtol = {rtol:7.0e}: S {e_S:8.2e} B0, peak force "
            f"{e_F:8.2e}, {statistics.median(walls):7.2f} s")
    target = max(1e-2, rec["err_peak_force_rel"])
    ivp_ok = [r for r in ivp_rows if r["err_peak_force_rel"] <= target]
    ivp_best = min(ivp_ok or ivp_rows, key=lambda r: r["wall_s"])
    # A stricter measure: the native wall time at the S error of solve_ivp's loosest run,
    # interpolated log-log along the native dt ladder (solve_ivp's cost hardly depends on
    # its tolerance: the contact stiffness limits its explicit steps).
    loose = max(ivp_rows, key=lambda r: r["err_S_over_B0"])
    pts = sorted((r["err_S_over_B0"], r["wall_s"]) for r in rows if r["err_S_over_B0"] > 0)
    e, w = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    inside = pts[0][0] <= loose["err_S_over_B0"] <= pts[-1][0]
    native_wall_at_S = float(np.exp(np.interp(math.log(loose["err_S_over_B0"]), e, w))) \
        if inside else math.nan
    return {"problem": p.name, "note": p.note, "t_end_s": t_end, "reference": {
                "method": "solve_ivp DOP853 with events", "rtol": 1e-8 if quick else 1e-10,
                "wall_s": ref_wall, "fine_native_dt_s": dt_ref,
                "fine_native_err_S_over_B0": conf[0], "fine_native_err_peak_rel": conf[1]},
            "native": rows, "recommended_dt_s": rec["dt_s"], "recommended": rec,
            "solve_ivp": ivp_rows, "solve_ivp_at_same_accuracy": ivp_best,
            "speedup_vs_solve_ivp": ivp_best["wall_s"] / rec["wall_s"],
            "at_equal_S_error": {"err_S_over_B0": loose["err_S_over_B0"],
                                 "solve_ivp_rtol": loose["rtol"],
                                 "solve_ivp_wall_s": loose["wall_s"],
                                 "native_wall_s": native_wall_at_S,
                                 "speedup": loose["wall_s"] / native_wall_at_S}}


def _timed_trace(model, t_end, dt):
    trace, stats = _native_trace(model, t_end, dt)
    return stats.wall_time_s, (trace, stats)


# ------------------------------------------------------------- 3: the 2 s start-up
def _child(spec: dict) -> dict:
    """One run in this (fresh) process; what bench.py's parent reads back."""
    from housing.modes_file import read_modes

    from coupling.run.simulate import simulate
    from coupling.scene.load import load_scene

    scene = load_scene("grinder")
    scene = _short(scene, spec["t_end"], spec["dt"])
    modes = read_modes(spec["modes"]) if spec["modes"] else \
        synthetic_housing(scene, spec["n_modes"])
    w0 = time.perf_counter()
    result, stats = simulate(scene, modes=modes, engine=spec["engine"], say=lambda m: None)
    wall = time.perf_counter() - w0
    held = sum(a.nbytes for a in result.signals.values()) + \
        sum(a.nbytes for a in result.states.values())
    return {"wall_s": wall, "loop_s": stats.wall_time_s, "steps": stats.steps,
            "iterations_per_step": stats.mean_iterations, "factorizations": stats.factorizations,
            "energy_residual": stats.energy_residual, "engine": result.meta["engine"],
            "peak_impact_force_N": float(np.max(np.abs(result.signals["bevel_impact_force_N"]))),
            "maxrss_MB": _peak_rss_MB(),
            "recorded_MB": held / 2 ** 20, "n_dof": len(result.layout.get("dof_names", []))}


def _peak_rss_MB() -> float:
    """This process's peak resident memory [MB]: VmHWM (Linux keeps ru_maxrss across exec,
    so a child would report its parent's peak), else ru_maxrss."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _in_child(spec: dict) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).resolve().parents[2]),
                                         env.get("PYTHONPATH", "")])
    out = subprocess.run([sys.executable, "-m", "coupling.bench.suite", json.dumps(spec)],
                         capture_output=True, text=True, env=env, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"gears bench: the child run failed: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def startup(modes_file, dt: float, t_end: float, repeats: int, n_modes: int, say) -> dict:
    spec = {"engine": "native", "dt": dt, "t_end": t_end, "modes": modes_file,
            "n_modes": n_modes}
    runs = [_in_child(spec) for _ in range(max(1, repeats))]
    runs.sort(key=lambda r: r["wall_s"])
    med = runs[len(runs) // 2]
    base = _in_child({**spec, "t_end": dt})
    med = dict(med, baseline_maxrss_MB=base["maxrss_MB"],
               run_memory_MB=med["maxrss_MB"] - base["maxrss_MB"],
               us_per_step=1e6 * med["loop_s"] / med["steps"],
               wall_s_all=[r["wall_s"] for r in runs])
    say(f"    dt = {dt:g} s, {t_end:g} s: {med['wall_s']:.2f} s in all ({med['loop_s']:.2f} s "
        f"loop), {med['us_per_step']:.2f} us/step, {med['iterations_per_step']:.2f} "
        f"iterations/step, peak memory {med['maxrss_MB']:.0f} MB (one step: "
        f"{base['maxrss_MB']:.0f} MB)")
    return med


# -------------------------------------------------------------- 4: against Python
def against_python(scene, modes, window: float, repeats: int, say) -> dict:
    from coupling.run.simulate import simulate

    sc = _short(scene, window)
    per, results = {}, {}
    for engine, reps in (("python", min(repeats, 2)), ("native", repeats),
                         ("native-exact", min(repeats, 2))):
        def once(engine=engine):
            r, st = simulate(sc, modes=modes, engine=engine, say=lambda m: None)
            assert r.meta["engine"] == engine, r.meta
            return 1e6 * st.wall_time_s / st.steps, (r, st)
        if engine != "python":
            once()                                   # warm-up (Python's runs are long)
        runs = sorted((once() for _ in range(max(1, reps))), key=lambda x: x[0])
        us, (r, st) = runs[len(runs) // 2]
        per[engine] = {"us_per_step": us, "iterations_per_step": st.mean_iterations,
                       "steps": st.steps}
        results[engine] = r
        say(f"    {engine:13s} {window * 1e3:g} ms window: {us:8.2f} us/step, "
            f"{st.mean_iterations:.3f} iterations/step")
    py = results["python"]
    worst = 0.0
    for k, ref in py.signals.items():
        peak = float(np.max(np.abs(ref)))
        if peak > 0:
            worst = max(worst, float(np.max(np.abs(results["native"].signals[k] - ref))) / peak)
    exact_states = bool(np.array_equal(results["native-exact"].states.get("q"),
                                       py.states.get("q")))
    return {"window_s": window, "engines": per,
            "native_speedup_vs_python": per["python"]["us_per_step"] / per["native"]["us_per_step"],
            "native_exact_speedup_vs_python":
                per["python"]["us_per_step"] / per["native-exact"]["us_per_step"],
            "largest_signal_difference_over_peak": worst,
            "iterations_identical": bool(np.array_equal(results["native"].signals["iterations"],
                                                        py.signals["iterations"])),
            "native_exact_states_bit_identical": exact_states}


# ----------------------------------------------------------------- 5: linear rotor
def linear_rotor(speed: float = 300.0):
    """One steel shaft (0.5 m, 20 mm; 9 beam and 3 torsion elements), a 5 kg disk with a
    1e-4 kg m unbalance at 5/9 of its length, bearings at both ends (1e7 N/m, 100 N s/m),
    spinning at ``speed`` [rad/s] with nothing driving or braking it: 54 DOF."""
    from rotor.elements import Bearing, Disk
    from rotor.model import assemble
    from rotor.shaft import Shaft

    L = 0.5
    shaft = Shaft("shaft", L, 0.02, 2.06e11, 7.9e10, rho=7850.0, beam_elements=9,
                  torsion_elements=3, initial_speed=speed)
    return assemble([shaft], [Disk("disk", "shaft", 5 * L / 9, 5.0, 0.02, 0.01, unbalance=1e-4),
                              Bearing("left", "shaft", 0.0, 1e7, 100.0, k1=1e7),
                              Bearing("right", "shaft", L, 1e7, 100.0)])


def linear_rotor_bench(quick: bool, repeats: int, say) -> dict:
    from coupling.run.results import Recorder
    from rotor.integrators import NewmarkStepper, integrate

    model = linear_rotor()
    dt, t_end = 1e-4, (0.2 if quick else 10.0)
    plan = native.prepare(model, dt=dt)
    us, st = _median_run(lambda: _us(plan.run(t_end, dt, sample_interval=0.0)[1]), repeats)
    t_py = min(t_end, 0.2)
    stats = integrate(model, NewmarkStepper(model), t_py, dt, on_step=Recorder(model, 0.0))
    py_us = 1e6 * stats.wall_time_s / stats.steps
    say(f"    {model.n} DOF, dt = {dt:g} s, {st.steps} steps: native {us:.2f} us/step "
        f"({plan.solver}), {st.mean_iterations:.2f} iterations/step; Python {py_us:.1f} us/step")
    return {"dof": model.n, "dt_s": dt, "steps": st.steps, "us_per_step": us,
            "iterations_per_step": st.mean_iterations, "solver": plan.solver,
            "python_us_per_step": py_us, "recorded": "every step"}


def _us(stats):
    return 1e6 * stats.wall_time_s / stats.steps, stats


# ------------------------------------------------------------------------ 6: scaling
def scaling(quick: bool, repeats: int, say) -> dict:
    from coupling.scene.build import build_rotor
    from coupling.scene.load import load_scene

    elements = (10, 40) if quick else (10, 25, 50, 100, 200, 400)
    modes_n = (10, 40) if quick else (10, 25, 50, 100, 200, 400)
    t_end, dt = (0.002 if quick else 0.01), 1e-5
    out = {"window_s": t_end, "dt_s": dt, "beam_elements": [], "housing_modes": []}
    rigid = load_scene("grinder-rigid")
    for N in elements:
        shafts = tuple(dataclasses.replace(s, beam_elements=N) if s.name == "armature" else s
                       for s in rigid.shafts)
        model = build_rotor(dataclasses.replace(rigid, shafts=shafts))
        out["beam_elements"].append({"beam_elements": N, **_cost(model, t_end, dt, repeats)})
        say(f"    armature beam elements {N:4d}: {_line(out['beam_elements'][-1])}")
    housed = load_scene("grinder")
    for N in modes_n:
        model = build_rotor(housed, synthetic_housing(housed, N))
        out["housing_modes"].append({"modes": N, **_cost(model, t_end, dt, repeats)})
        say(f"    housing modes {N:4d}: {_line(out['housing_modes'][-1])}")
    return out


def _cost(model, t_end, dt, repeats) -> dict:
    row = {"dof": model.n}
    for solver in ("woodbury", "dense"):
        plan = native.prepare(model, dt=dt, solver=solver)
        us, st = _median_run(lambda: _us(plan.run(t_end, dt, sample_interval=2e-5)[1]),
                             repeats if solver == "woodbury" else 1)
        row[f"{solver}_us_per_step"] = us
        row[f"{solver}_us_per_iteration"] = us / max(st.mean_iterations, 1e-300)
        row["iterations_per_step"] = st.mean_iterations
    return row


def _line(r):
    return (f"{r['dof']:5d} DOF: Woodbury {r['woodbury_us_per_step']:9.2f} us/step, dense "
            f"{r['dense_us_per_step']:9.2f} us/step ({r['iterations_per_step']:.2f} it/step)")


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
    g = runs["recommended_dt"]
    report.update(native_speedup_vs_python=vs["native_speedup_vs_python"],
                  linear_rotor_us_per_step=report["linear_rotor"]["us_per_step"],
                  grinder_wall_s=g["wall_s"], grinder_us_per_step=g["us_per_step"],
                  speedup_vs_solve_ivp=acc["speedup_vs_solve_ivp"],
                  bench_wall_s=time.perf_counter() - t0)
    files = [out / "bench.json", out / "bench.md"]
    files[0].write_text(json.dumps(report, indent=2) + "\n")
    files[1].write_text(markdown(report) + "\n")
    say("\n" + markdown(report))
    return files


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def markdown(r: dict) -> str:
    g = r["grinder"]["recommended_dt"]
    vs, lin, acc = r["against_python"], r["linear_rotor"], r["accuracy"]
    ivp = acc["solve_ivp_at_same_accuracy"]
    py = vs["engines"]["python"]
    quick = "; QUICK: not a measurement" if r["quick"] else ""
    lines = [f"GEARS native engine benchmark ({r['machine']['cpu']}, {r['machine']['cores']} "
             f"cores; medians of {r['repeats']} runs{quick})",
             "", "| figure | value | target |", "|---|---|---|",
             f"| coupled grinder {r['grinder']['t_end_s']:g} s start-up at dt = "
             f"{r['grinder']['recommended_dt_s']:g} s ({r['grinder']['modes']} modes, "
             f"{g['n_dof']} DOF): wall time | {g['wall_s']:.2f} s ({g['loop_s']:.2f} s in the "
             f"time loop) | < 10 s |",
             f"| its cost per step | {g['us_per_step']:.2f} us, {g['iterations_per_step']:.2f} "
             f"iterations, {g['factorizations']} factorizations | |",
             f"| its peak memory (a process running only that; one that stops after one step) | "
             f"{g['maxrss_MB']:.0f} MB ({g['baseline_maxrss_MB']:.0f} MB; the recorded arrays "
             f"{g['recorded_MB']:.1f} MB) | |",
             f"| native / Python on the first {vs['window_s'] * 1e3:g} ms | "
             f"{vs['native_speedup_vs_python']:.1f}x ({py['us_per_step']:.0f} against "
             f"{vs['engines']['native']['us_per_step']:.2f} us/step; Python's 2 s run scaled "
             f"per step: {vs['python_estimated_full_run_s']:.0f} s) | >= 20x |",
             f"| native and Python results | largest signal difference "
             f"{vs['largest_signal_difference_over_peak']:.1e} of its peak; iterations "
             f"{'identical' if vs['iterations_identical'] else 'NOT identical'}; native-exact "
             f"{'bit for bit' if vs['native_exact_states_bit_identical'] else 'NOT bit-identical'}"
             f" ({vs['native_exact_speedup_vs_python']:.1f}x Python) | |",
             f"| linear rotor, {lin['dof']} DOF, constant speed | {lin['us_per_step']:.2f} "
             f"us/step ({lin['iterations_per_step']:.2f} iterations/step; Python "
             f"{lin['python_us_per_step']:.0f}) | <= 5 us |",
             f"| solve_ivp (DOP853, rtol {ivp['rtol']:g}) at the same 1 % peak force, "
             f"{acc['t_end_s'] * 1e3:g} ms of grinder-rigid | {r['speedup_vs_solve_ivp']:.0f}x "
             f"slower ({ivp['wall_s']:.2f} s against {acc['recommended']['wall_s'] * 1e3:.1f} ms)"
             " | |",
             f"| solve_ivp at the same S error ({acc['at_equal_S_error']['err_S_over_B0']:.1e} "
             f"B0: rtol {acc['at_equal_S_error']['solve_ivp_rtol']:g}; native interpolated "
             f"along its dt ladder) | {acc['at_equal_S_error']['speedup']:.0f}x slower "
             f"({acc['at_equal_S_error']['solve_ivp_wall_s']:.2f} s against "
             f"{acc['at_equal_S_error']['native_wall_s'] * 1e3:.1f} ms) | |"]
    if "scene_dt" in r["grinder"]:
        s = r["grinder"]["scene_dt"]
        lines.insert(6, f"| the same at the scene's dt = {r['grinder']['scene_dt_s']:g} s | "
                        f"{s['wall_s']:.2f} s, {s['us_per_step']:.2f} us/step | |")
    lines += ["", f"Accuracy ladder ({acc['note']}; {acc['t_end_s'] * 1e3:g} ms; reference "
              f"{acc['reference']['method']} at rtol {acc['reference']['rtol']:g}, which a "
              f"native run at dt = {acc['reference']['fine_native_dt_s']:.3g} s matches to "
              f"{acc['reference']['fine_native_err_S_over_B0']:.1e} B0 in S and "
              f"{acc['reference']['fine_native_err_peak_rel']:.1e} in the peak force):", "",
              "| method | dt or rtol | S error / B0 | peak force error | wall [s] |",
              "|---|---|---|---|---|"]
    for row in acc["native"]:
        mark = " (recommended)" if row["dt_s"] == acc["recommended_dt_s"] else ""
        lines.append(f"| native Newmark | {row['dt_s']:.3g} s{mark} | {row['err_S_over_B0']:.2e} | "
                     f"{row['err_peak_force_rel']:.2e} | {row['wall_s']:.4f} |")
    for row in acc["solve_ivp"]:
        lines.append(f"| solve_ivp DOP853 | {row['rtol']:g} | {row['err_S_over_B0']:.2e} | "
                     f"{row['err_peak_force_rel']:.2e} | {row['wall_s']:.2f} |")
    sc = r["scaling"]
    lines += ["", f"Cost per step against the model's size ({sc['window_s'] * 1e3:g} ms from "
              f"rest at dt = {sc['dt_s']:g} s):", "",
              "| model | DOF | Woodbury [us/step] | dense LU [us/step] | iterations/step |",
              "|---|---|---|---|---|"]
    for row in sc["beam_elements"]:
        lines.append(f"| grinder-rigid, {row['beam_elements']} armature beam elements | "
                     f"{row['dof']} | {row['woodbury_us_per_step']:.2f} | "
                     f"{row['dense_us_per_step']:.2f} | {row['iterations_per_step']:.2f} |")
    for row in sc["housing_modes"]:
        lines.append(f"| grinder, {row['modes']} synthetic housing modes | {row['dof']} | "
                     f"{row['woodbury_us_per_step']:.2f} | {row['dense_us_per_step']:.2f} | "
                     f"{row['iterations_per_step']:.2f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(json.dumps(_child(json.loads(sys.argv[1]))))

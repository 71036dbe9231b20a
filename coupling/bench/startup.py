"""The coupled grinder's 2 s start-up in a process of its own (wall time, cost per step,
peak memory), and the native engine against the Python one on its first window (parts 3
and 4 of coupling.bench.suite). ``python -m coupling.bench.startup SPEC`` is the child.
"""
from __future__ import annotations

import dataclasses
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from coupling.bench.common import _short, synthetic_housing
from coupling.errors import GearsRunError


# ------------------------------------------------------------- 3: the 2 s start-up
def _child(spec: dict) -> dict:
    """One run in this (fresh) process; what bench.py's parent reads back."""
    from housing.modes_file import read_modes

    from coupling.run.simulate import simulate
    from coupling.scene.load import load_scene

    scene = load_scene("grinder")
    scene = _short(scene, spec["t_end"], spec["dt"])
    if spec.get("scheme"):
        scene = dataclasses.replace(scene, solver=dataclasses.replace(
            scene.solver, scheme=spec["scheme"]))
    if spec.get("coupling"):
        scene = dataclasses.replace(scene, housing=dataclasses.replace(
            scene.housing, coupling=spec["coupling"],
            residual_flexibility=spec.get("residual_flexibility", True)))
    if spec.get("mesh_from"):
        # the mesh stiffness of another scene's first mesh (grinder-whine's contact ratio)
        source = load_scene(spec["mesh_from"]).gears[0]
        scene = dataclasses.replace(scene, gears=(dataclasses.replace(
            scene.gears[0], mesh_stiffness=source.mesh_stiffness,
            contact_stiffness_N_per_m=source.contact_stiffness_N_per_m),) + scene.gears[1:])
    modes = read_modes(spec["modes"]) if spec["modes"] else \
        synthetic_housing(scene, spec["n_modes"])
    w0 = time.perf_counter()
    try:
        result, stats = simulate(scene, modes=modes, engine=spec["engine"], say=lambda m: None)
    except GearsRunError as exc:          # a strategy that cannot run it: reported as such
        result, stats = exc.partial
        return {"status": "failed", "message": str(exc), "t_stop_s": stats.t_end,
                "engine": result.meta["engine"], "wall_s": time.perf_counter() - w0}
    wall = time.perf_counter() - w0
    held = sum(a.nbytes for a in result.signals.values()) + \
        sum(a.nbytes for a in result.states.values())
    return {"wall_s": wall, "loop_s": stats.wall_time_s, "steps": stats.steps,
            "iterations_per_step": stats.mean_iterations, "factorizations": stats.factorizations,
            "energy_residual": stats.energy_residual, "engine": result.meta["engine"],
            "peak_impact_force_N": float(np.max(np.abs(result.signals["bevel_impact_force_N"]))),
            "events_per_step": stats.extra.get("events", 0) / max(stats.steps, 1),
            "scheme": scene.solver.scheme, "coupling": scene.housing.coupling,
            "exchanges_per_step": stats.extra.get("mean_interface_iterations_per_step"),
            "status": "ok", "maxrss_MB": _peak_rss_MB(),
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
    out = subprocess.run([sys.executable, "-m", "coupling.bench.startup", json.dumps(spec)],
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


# ------------------------------------------------- 3b: every scheme, the same start-up
#: The schemes the bench compares, and what issue 19 asks of each against native newmark
#: at the same dt (its cost ratio at most).
SCHEME_TARGETS = {"newmark": 1.0, "newmark-events": 3.0, "generalized-alpha": 1.5,
                  "bathe": 2.5}


#: The partitioned exchanges (housing.coupling, with newmark), and issue 19's cost target
#: against the condensed newmark (None: none asked). Each runs the scene as it is, and
#: without the residual flexibility, whose massless seat DOFs the exchange solves on the
#: rotor's side: see docs/numerics.md, "Rotor-housing coupling".
COUPLING_TARGETS = {"fixed-point": None, "aitken": 4.0}


def every_scheme(modes_file, dt: float, t_end: float, repeats: int, n_modes: int,
                 say) -> dict:
    """Each scheme's start-up (condensed coupling) and each partitioned exchange's (with
    newmark) on the native engine, median of ``repeats`` child runs: wall time [s], cost
    per step [us], iterations, located events and exchanges per step, and the cost against
    native newmark at the same dt. A run that stops (an exchange that diverges) is kept
    with its message."""
    variants = [(scheme, {"scheme": scheme}, target) for scheme, target in
                SCHEME_TARGETS.items()]
    for c, target in COUPLING_TARGETS.items():
        variants += [(f"newmark/{c}", {"coupling": c}, target),
                     (f"newmark/{c}, no residual flexibility",
                      {"coupling": c, "residual_flexibility": False}, None)]
    out = {}
    for name, extra, target in variants:
        spec = {"engine": "native", "dt": dt, "t_end": t_end, "modes": modes_file,
                "n_modes": n_modes, **extra}
        runs = sorted((_in_child(spec) for _ in range(max(1, repeats))),
                      key=lambda r: r["wall_s"])
        med = runs[len(runs) // 2]
        if med["engine"] != "native":
            raise RuntimeError(f"gears bench: {name} did not run natively")
        med["target_cost_vs_newmark"] = target
        if med["status"] == "ok":
            med["us_per_step"] = 1e6 * med["loop_s"] / med["steps"]
        out[name] = med
    base = out["newmark"]["us_per_step"]
    for name, med in out.items():
        if med["status"] != "ok":
            say(f"    {name:20s} stopped at t = {med['t_stop_s']:.6g} s: {med['message']}")
            continue
        med["cost_vs_newmark"] = med["us_per_step"] / base
        exchanges = med.get("exchanges_per_step")
        say(f"    {name:20s} {med['wall_s']:6.2f} s in all, {med['us_per_step']:7.2f} "
            f"us/step ({med['cost_vs_newmark']:.2f}x newmark), "
            f"{med['iterations_per_step']:.2f} iterations, {med['events_per_step']:.4f} "
            "located events" + (f", {exchanges:.2f} exchanges" if exchanges else "") +
            " per step")
    return out


#: Issue 20's bound on the cost per step of a mesh stiffness that varies along the cycle,
#: against the paper's constant spring.
MESH_STIFFNESS_TARGET = 1.2


def mesh_stiffness_cost(modes_file, dt: float, t_end: float, repeats: int, n_modes: int,
                        say) -> dict:
    """The coupled grinder's start-up with the contact-ratio mesh stiffness of grinder-whine
    against the constant spring, both newmark on the native engine (medians of
    ``repeats`` child runs): wall time [s], us per step and their ratio."""
    spec = {"engine": "native", "dt": dt, "t_end": t_end, "modes": modes_file,
            "n_modes": n_modes}
    out = {}
    for name, extra in (("constant", {}), ("contact-ratio", {"mesh_from": "grinder-whine"})):
        runs = sorted((_in_child({**spec, **extra}) for _ in range(max(1, repeats))),
                      key=lambda r: r["wall_s"])
        med = runs[len(runs) // 2]
        med["us_per_step"] = 1e6 * med["loop_s"] / med["steps"]
        out[name] = med
    ratio = out["contact-ratio"]["us_per_step"] / out["constant"]["us_per_step"]
    say(f"    constant k: {out['constant']['us_per_step']:.2f} us/step; contact-ratio k: "
        f"{out['contact-ratio']['us_per_step']:.2f} us/step ({ratio:.3f}x, bound "
        f"{MESH_STIFFNESS_TARGET:g}x), {out['contact-ratio']['iterations_per_step']:.2f} "
        "iterations/step")
    return {"runs": out, "cost_ratio": ratio, "target": MESH_STIFFNESS_TARGET, "dt_s": dt,
            "t_end_s": t_end}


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


if __name__ == "__main__":
    print(json.dumps(_child(json.loads(sys.argv[1]))))

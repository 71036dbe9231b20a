"""The benchmark's linear 54-DOF rotor and the cost per step against the model's size (beam
elements, housing modes) for both linear solvers (parts 5 and 6 of coupling.bench.suite).
"""
from __future__ import annotations

import dataclasses

from coupling.bench.common import _median_run, synthetic_housing
from rotor import native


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
    from coupling.run.steppers import make_stepper
    from rotor.integrators import integrate

    model = linear_rotor()
    dt, t_end = 1e-4, (0.2 if quick else 10.0)
    plan = native.prepare(model, dt=dt)
    us, st = _median_run(lambda: _us(plan.run(t_end, dt, sample_interval=0.0)[1]), repeats)
    t_py = min(t_end, 0.2)
    stats = integrate(model, make_stepper(model), t_py, dt, on_step=Recorder(model, 0.0))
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

"""The accuracy study's runs on the native engine (``gears study accuracy``, the default
``--engine native``; docs/numerics.md, "Error against run time").

A run is the compiled kernel's (rotor.native): the model is built and serialised once per
(problem, scheme, dt) by :func:`rotor.native.prepare`, then :meth:`Plan.run` integrates
it with every step recorded (sample_interval 0: the initial state and every step, the
grid the Python engine's ``on_step`` sees). What is timed is ``Plan.run`` alone (the
kernel's loop, its output buffers and the ctypes call): the plan is a one-off per
(problem, scheme, dt), and its cost (about 0.5 ms on the 2-DOF problems) is reported
apart as ``prepare_s``.

The study's Trace from the kernel's recording: S without its pitch-error term is the
probe w_S . q [m] (the kernel records probes beside the Recorder's signals; the Python
engine computes the same as S - E(q)); the impact force [N] and the flanks' penetrations
[m] from the gear's recorded signals, as accuracy._observe does from gear.signals.
"""
from __future__ import annotations

import time

import numpy as np

from coupling.studies.accuracy import Trace
from rotor import native
from rotor.gear import GearImpact

#: The probe of S without the pitch-error term (w_S . q [m]).
S_PROBE = "S_without_pitch_error_m"


def _gear(model) -> GearImpact:
    return next(e for e in model.nonlinear if isinstance(e, GearImpact))


def trace_of(recording, gear_name: str) -> Trace:
    """The accuracy study's Trace from a native Recording (every step recorded)."""
    c, g = recording.columns, gear_name
    S = c[f"{g}_S_m"]
    pen = np.column_stack([S - c[f"{g}_backlash_forward_m"],
                           -S - c[f"{g}_backlash_reverse_m"]])
    return Trace(np.array(c["time_s"]), np.array(c[S_PROBE]),
                 np.abs(c[f"{g}_impact_force_N"]), pen)


def prepared(problem, scheme: str, dt: float, rtol: float = 1e-10):
    """(plan, gear name, seconds the model build and prepare took) for one (problem,
    scheme, dt [s]); ``rtol`` [-] is the Newton core's, as the Python study's stepper."""
    w0 = time.perf_counter()
    model = problem.build()
    gear = _gear(model)
    plan = native.prepare(model, scheme=scheme, probes=[(S_PROBE, gear.w_S, "displacement")],
                          rtol=rtol, dt=dt)
    return plan, gear.name, time.perf_counter() - w0


def run(problem, scheme: str, dt: float):
    """One native run of ``problem`` at ``dt`` [s], untimed: (Trace, RunStats)."""
    plan, gear, _ = prepared(problem, scheme, dt)
    recording, stats = plan.run(problem.t_end, dt, sample_interval=0.0)
    return trace_of(recording, gear), stats


def timed_run(problem, scheme: str, dt: float, repeats: int):
    """(Trace, RunStats, wall [s], prepare [s]): one warm-up run of the plan, then the
    median wall time of ``repeats`` more, and of as many more as make 0.2 s of timed runs
    (accuracy.timed_median; the warm-up's alone when ``repeats`` is 0). A failed run
    raises the kernel's IntegrationError, as the Python engine's does."""
    from coupling.studies.accuracy import MIN_TIMED_S, timed_median

    plan, gear, prepare_s = prepared(problem, scheme, dt)
    (recording, stats), wall = timed_median(
        lambda: plan.run(problem.t_end, dt, sample_interval=0.0), repeats, MIN_TIMED_S)
    return trace_of(recording, gear), stats, wall, prepare_s

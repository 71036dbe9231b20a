"""The output grid of a run: when a sample is due, and how many samples a run can take.

One rule for both engines: the Python Recorder (coupling/run/results.py) samples with
:func:`due`, the native engine sizes its preallocated recording with :func:`max_samples`,
and the kernel's recorder (rotor/kernel/recorder.cpp) applies the same test.
"""
from __future__ import annotations

import math

#: Relative round-off tolerance of the sampling test [-]: a grid of steps that lands on a
#: planned sample time within 1e-12 max(1, t) samples there.
TIME_TOLERANCE = 1e-12


def due(t: float, next_t: float) -> bool:
    """Whether a sample is due at ``t`` [s] when the next one was planned at ``next_t`` [s]:
    within the round-off tolerance, so that a grid of steps that lands on next_t samples
    there."""
    return t >= next_t - TIME_TOLERANCE * max(1.0, t)


def max_samples(n_calls: int, span: float, interval: float, t_end: float) -> int:
    """Most samples a run of ``n_calls`` recorder calls over ``span`` [s] ending at
    ``t_end`` [s] can take at ``interval`` [s] (0: every call): by :func:`due`, samples
    are at least interval - 1e-12 max(1, t) apart."""
    if interval <= 0.0:
        return n_calls
    gap = interval - TIME_TOLERANCE * max(1.0, abs(t_end))
    if gap <= 0.0:
        return n_calls
    return int(min(n_calls, math.floor(span / gap) + 2))


def step_grid(t_end: float, dt: float, t0: float = 0.0) -> tuple[int, float]:
    """The time grid both engines step on from ``t0`` to ``t_end`` [s] at ``dt`` [s]: the
    number of whole steps of dt, and the shorter last step to t_end [s] (0 when t_end is a
    multiple of dt within round-off), as rotor/integrators/base.py ``integrate`` and
    rotor/native/run.py take them."""
    n_steps = int(math.floor((t_end - t0) / dt * (1 + 1e-12)))
    last_h = t_end - (t0 + n_steps * dt)
    return n_steps, (last_h if last_h > 1e-9 * dt else 0.0)


def recorder_calls(t_end: float, dt: float, t0: float = 0.0) -> int:
    """How many times a run's recorder is called: once at the initial state and after every
    step of :func:`step_grid`."""
    n_steps, last_h = step_grid(t_end, dt, t0)
    return n_steps + (1 if last_h > 0.0 else 0) + 1

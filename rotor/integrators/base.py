"""The integrator contract and the time loop.

A stepper advances ``(t, q, v, a)`` by one step ``dt``; it raises :class:`StepFailure` when
its iteration does not converge. :func:`integrate` owns the loop: it halves failing steps,
keeps the energy audit, calls the output callback after every step and stops with an
:class:`IntegrationError` (carrying the time and the reason) when a step still fails.

Energy audit (docs/numerics.md): E = T + V (linear springs and nonlinear potentials), and
W = integral of the non-conservative forces (damping, motor, losses) by the trapezoidal
rule; the residual E(t) - E(0) - W(t) is zero for an exact solution.
"""
from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from .. import stop
from ..sampling import step_grid


#: A run whose mechanical energy exceeds this multiple of its budget (initial energy plus
#: the positive work put in) is stopped as numerically unstable: no physical motion can
#: exceed 1, and a margin of 2 leaves room for the audit's own O(dt^2) error.
ENERGY_GAIN_LIMIT = 2.0


class StepFailure(Exception):
    """A step's iteration failed (no convergence, or a non-finite state)."""


class IntegrationError(Exception):
    """The run cannot go on; ``t`` [s] is where it stopped."""

    def __init__(self, message: str, t: float):
        super().__init__(message)
        self.t = t


@dataclass
class State:
    t: float
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    f_n: np.ndarray          # non-conservative generalized forces at this state
    states: tuple = ()       # discrete states of the nonlinear elements


@dataclass
class StepInfo:
    """Diagnostics of one completed step."""

    iterations: int = 0
    halvings: int = 0
    factorizations: int = 0
    work: Optional[float] = None   # work of f_n - C v booked by the stepper itself [J]
    pieces: list = field(default_factory=list)   # (s0, s1, stepper's work or None) per sub-step


@dataclass
class RunStats:
    steps: int = 0
    iterations: int = 0
    halvings: int = 0
    factorizations: int = 0
    max_iterations: int = 0
    wall_time_s: float = 0.0
    energy_residual_J: float = 0.0       # at the end of the run
    energy_residual_max_J: float = 0.0   # largest |residual| over the run
    energy_scale_J: float = 0.0
    status: str = "ok"
    message: str = ""
    t_end: float = 0.0
    extra: dict = field(default_factory=dict)

    @property
    def mean_iterations(self) -> float:
        return self.iterations / self.steps if self.steps else 0.0

    @property
    def energy_residual(self) -> float:
        """Largest |energy-balance residual| over the run, relative to the energy scale
        (the positive work put in, or the largest mechanical energy)."""
        return self.energy_residual_max_J / self.energy_scale_J if self.energy_scale_J else 0.0


class EnergyAudit:
    """T + V - W bookkeeping, one call per step."""

    def __init__(self, model, s0: State):
        self.model = model
        self.E0 = self._energy(s0)
        self.E = self.E0
        self.W = 0.0
        self.W_in = 0.0            # positive work, for scaling
        self.E_max = abs(self.E0)
        self.residual = 0.0
        self.residual_max = 0.0

    def _energy(self, s: State) -> float:
        return 0.5 * s.v @ (self.model.M @ s.v) + self.model.potential(s.q)

    def update(self, s0: State, s1: State, work: Optional[float] = None):
        """Book the step s0 -> s1. ``work`` [J], when the stepper booked it piece by piece
        (a switch located inside the step), replaces the trapezoid over the whole step,
        which across a force jump inside the step is off by O(jump x dt)."""
        C = self.model.C
        if work is None:
            g0 = s0.f_n - C @ s0.v
            g1 = s1.f_n - C @ s1.v
            dW = 0.5 * (g0 + g1) @ (s1.q - s0.q)
        else:
            dW = work
        self.W += dW
        self.W_in += max(dW, 0.0)
        E = self._energy(s1)
        self.E = E
        self.E_max = max(self.E_max, abs(E))
        self.residual = E - self.E0 - self.W
        self.residual_max = max(self.residual_max, abs(self.residual))

    def gain(self) -> float:
        """Mechanical energy over its budget, E / (|E0| + positive work put in): no motion
        can exceed 1 (damping only takes energy out); 0 while nothing was put in."""
        budget = abs(self.E0) + self.W_in
        return self.E / budget if budget > 0.0 else 0.0

    @property
    def scale(self) -> float:
        return max(self.W_in, self.E_max)


# -- why a run stopped: one wording for both engines (rotor/native reads these too) ------
def non_finite_state(t1: float) -> IntegrationError:
    return IntegrationError(f"non-finite state at t = {t1:.6g} s", t1)


def non_finite_energy(t1: float) -> IntegrationError:
    return IntegrationError(f"non-finite energy at t = {t1:.6g} s (an element's force or "
                            "potential overflowed)", t1)


def unstable(t1: float, E: float, gain: float, scheme: str) -> IntegrationError:
    """The energy audit's stop: E [J] is ``gain`` times its budget (ENERGY_GAIN_LIMIT)."""
    others = [n for n in ("newmark-events", "bathe") if n != scheme]
    return IntegrationError(
        f"numerically unstable at t = {t1:.6g} s: the mechanical energy ({E:.3g} J) is "
        f"{gain:.3g} times what the initial state and the work put in can supply; the "
        "scheme is making energy (a stiff switch stepped over: use "
        f"{' or '.join(others)}, or a smaller dt)", t1)


def step_failed(t0: float, dt: float, depth: int, why: str) -> IntegrationError:
    """A step from t0 [s] that failed at the sub-step dt [s] after ``depth`` halvings,
    ``why`` the Newton core's message."""
    tried = (f"even at dt = {dt:.3g} s after {depth} halvings" if depth
             else f"at dt = {dt:.3g} s (halving is off)")
    return IntegrationError(f"the step from t = {t0:.9g} s did not converge {tried}: {why}",
                            t0)


def initial_state(model, t0: float, q0, v0, forces: Optional[Callable] = None) -> State:
    """Consistent initial acceleration a0 = M^-1 (f - C v0 - K q0), f from ``forces``
    (default the model's own law; the periodic solver adds a holding torque).

    DOFs without mass (the seats' static corrections) are algebraic: their acceleration
    starts at zero and their rows must already balance."""
    f_c, f_n, states = (forces or model.forces)(t0, q0, v0)
    rhs = f_c + f_n - model.C @ v0 - model.K @ q0
    massive = np.any(model.M != 0.0, axis=1)
    a0 = np.zeros(model.n)
    a0[massive] = np.linalg.solve(model.M[np.ix_(massive, massive)], rhs[massive])
    return State(t0, np.array(q0, float), np.array(v0, float), a0, f_n, states)


def integrate(model, stepper, t_end: float, dt: float, q0=None, v0=None, t0: float = 0.0,
              max_halvings: int = 8, on_step: Optional[Callable] = None,
              progress: Optional[Callable] = None, progress_every_s: float = 2.0) -> RunStats:
    """Advance ``model`` from t0 to t_end with ``stepper`` at fixed ``dt`` [s].

    ``on_step(state, info)`` is called after every step (and once for the initial state
    with ``info = None``). ``progress(t, stats)`` is called about every
    ``progress_every_s`` seconds of wall time. Raises :class:`IntegrationError` with the time
    and reason when a step fails even after ``max_halvings`` halvings; ``stats`` up to then
    is attached as ``.stats``. A stop request (rotor.stop) raises :class:`rotor.stop.Interrupted`
    after the step in progress, with ``stats`` attached the same way.
    """
    if q0 is None or v0 is None:
        q0, v0 = model.initial_state()
    s = initial_state(model, t0, q0, v0)
    stats = RunStats()
    audit = EnergyAudit(model, s)
    if on_step is not None:
        on_step(s, None)
    # Whole steps of the nominal dt (so that factorizations are reused), and a shorter
    # last step if t_end is not a multiple of dt.
    n_steps, last_h = step_grid(t_end, dt, t0)
    # A generator, not a list: the step count is checked before a run starts
    # (coupling/run/limits.py), but the loop itself must not set memory aside per step.
    steps = itertools.chain(itertools.repeat(dt, n_steps), [last_h] if last_h else [])
    wall0 = last_report = time.perf_counter()
    try:
        for k, h in enumerate(steps, start=1):
            stop.check(s.t)
            t1 = t0 + k * dt if k <= n_steps else t_end
            info = StepInfo()
            s_new = _advance(stepper, s, h, max_halvings, 0, info)
            info.work = _booked_work(model, info.pieces)
            s_new.t = t1      # no drift of the time grid
            if not (np.all(np.isfinite(s_new.q)) and np.all(np.isfinite(s_new.v))):
                raise non_finite_state(t1)
            audit.update(s, s_new, info.work)
            if not math.isfinite(audit.E):
                raise non_finite_energy(t1)
            if audit.gain() > ENERGY_GAIN_LIMIT:
                raise unstable(t1, audit.E, audit.gain(), getattr(stepper, "name", ""))
            s = s_new
            stats.steps += 1
            stats.iterations += info.iterations
            stats.halvings += info.halvings
            stats.factorizations += info.factorizations
            stats.max_iterations = max(stats.max_iterations, info.iterations)
            if on_step is not None:
                on_step(s, info)
            now = time.perf_counter()
            if progress is not None and now - last_report > progress_every_s:
                last_report = now
                stats.t_end = s.t
                progress(s.t, stats)
    except IntegrationError as exc:
        stats.status, stats.message = "failed", str(exc)
        exc.stats = stats
        raise
    except stop.Interrupted as exc:
        stats.status, stats.message = "interrupted", str(exc)
        exc.stats = stats
        raise
    finally:
        stats.wall_time_s = time.perf_counter() - wall0
        stats.t_end = s.t
        stats.energy_residual_J = audit.residual
        stats.energy_residual_max_J = audit.residual_max
        stats.energy_scale_J = audit.scale
        stats.factorizations = getattr(stepper, "factorizations", stats.factorizations)
        if hasattr(stepper, "extra_stats"):
            stats.extra.update(stepper.extra_stats())
    return stats


def _advance(stepper, s: State, dt: float, halvings_left: int, depth: int,
             info: StepInfo) -> State:
    """One step, or two half steps (recursively) when the iteration fails."""
    try:
        s1, iterations = stepper.step(s, dt)
        info.iterations += iterations
        info.pieces.append((s, s1, getattr(stepper, "step_work", None)))
        return s1
    except StepFailure as why:
        if halvings_left == 0:
            raise step_failed(s.t, dt, depth, str(why)) from None
        info.halvings += 1
        half = 0.5 * dt
        s_mid = _advance(stepper, s, half, halvings_left - 1, depth + 1, info)
        return _advance(stepper, s_mid, half, halvings_left - 1, depth + 1, info)


def _booked_work(model, pieces) -> Optional[float]:
    """The work [J] of f_n - C v over a step's pieces when the stepper booked any of them
    itself (a switch located inside a piece, or a piece that ended on a switching surface
    and restarts past it); the other pieces by the trapezoidal rule. None when it booked
    none: the audit then takes the trapezoid over the whole step."""
    if all(work is None for _, _, work in pieces):
        return None
    C, total = model.C, 0.0
    for s0, s1, work in pieces:
        if work is None:
            work = 0.5 * ((s0.f_n - C @ s0.v) + (s1.f_n - C @ s1.v)) @ (s1.q - s0.q)
        total += work
    return total

"""An independent integrator for the accuracy study: scipy's ``solve_ivp`` with events.

The rotor model M q'' + C q' + K q = f(t, q, q') is written in first-order form and
integrated by an adaptive method (Radau, or DOP853) at a tight tolerance. Between two
switches of the nonlinear elements' discrete states (a gear flank's onset or lift-off, a
bearing's knee) the force law is smooth: each such segment is integrated with the states
*held* (``Nonlinear.evaluate_in``), and the switching functions (``Nonlinear.switching``),
signed so that they are positive in the held regime, are terminal events crossing
downwards. At an event the new states are those a tiny step past the root gives, and the
next segment starts there. Nothing here shares code with the Newmark family of steppers
beyond the model's own force laws, which is what makes it a check on them.

Units: SI throughout (time [s], the model's DOFs).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from rotor.elements import Nonlinear


@dataclass
class IvpRun:
    t: np.ndarray            # output times [s]
    q: np.ndarray            # (n_t, n) displacements at t
    v: np.ndarray            # (n_t, n) velocities at t
    segments: int            # smooth pieces (events + 1)
    rhs_evaluations: int
    wall_s: float


def _held_force(model, states, t, q, v):
    f_c, f_n = np.zeros(model.n), np.zeros(model.n)
    for e, s in zip(model.nonlinear, states):
        e.evaluate_in(s, t, q, v, f_c, f_n)
    return f_c + f_n


def _switching(switchers, q, v):
    parts = [e.switching(q, v) for e in switchers]
    return np.concatenate(parts) if parts else np.zeros(0)


def integrate_ivp(model, t_end: float, t_eval, q0=None, v0=None, method: str = "Radau",
                  rtol: float = 1e-10, atol: float | None = None,
                  max_segments: int = 1_000_000) -> IvpRun:
    """Integrate ``model`` from rest (or q0, v0) at t = 0 to ``t_end`` [s], output at the
    sorted times ``t_eval``. ``atol`` defaults to rtol times a scale per DOF (1e-6 m for
    displacements, the initial speeds for velocities)."""
    system = _FirstOrder(model)
    n = model.n
    if q0 is None or v0 is None:
        q0, v0 = model.initial_state()
    y = np.concatenate([q0, v0]).astype(float)
    t_eval = np.asarray(t_eval, float)
    if atol is None:
        scale = np.concatenate([np.full(n, 1e-6), np.maximum(np.abs(v0), 1e-3)])
        atol = rtol * scale
    wall0 = time.perf_counter()
    out_t, out_y, segments = _segments(system, y, t_end, t_eval, method, rtol, atol,
                                       max_segments)
    if t_eval.size and t_eval[0] == 0.0:
        out_t.insert(0, np.array([0.0]))
        out_y.insert(0, np.concatenate([q0, v0])[None, :])
    T = np.concatenate(out_t) if out_t else np.zeros(0)
    Y = np.concatenate(out_y) if out_y else np.zeros((0, 2 * n))
    return IvpRun(T, Y[:, :n], Y[:, n:], segments, system.evaluations,
                  time.perf_counter() - wall0)


class _FirstOrder:
    """The model in first-order form, y = (q, v), y' = (v, M^-1 (f - C v - K q)), with the
    nonlinear elements' discrete states held; counts its right-hand side's evaluations."""

    def __init__(self, model):
        M = np.asarray(model.M, float)
        if np.any(~np.any(M != 0.0, axis=1)):
            raise ValueError("solve_ivp reference: the model has massless DOFs (static "
                             "corrections); it needs M invertible")
        self.model, self.n = model, model.n
        self.Minv = np.linalg.inv(M)
        self.MK, self.MC = self.Minv @ model.K, self.Minv @ model.C
        self.switchers = [e for e in model.nonlinear
                          if type(e).switching is not Nonlinear.switching]
        self.evaluations = 0

    def rhs(self, t, y, states):
        """y' at (t [s], y) under the held ``states``."""
        self.evaluations += 1
        n = self.n
        q, v = y[:n], y[n:]
        return np.concatenate([v, self.Minv @ _held_force(self.model, states, t, q, v)
                               - self.MC @ v - self.MK @ q])

    def jacobian(self, states, t, y):
        """d y' / d y under the held ``states``: the held regime's rank-one tangent terms
        (exact for the contact springs and the bearing branches); the slowly varying
        terms are left to Radau's Newton."""
        n, model = self.n, self.model
        q, v = y[:n], y[n:]
        _held_force(model, states, t, q, v)
        Kt, Ct = model.K.copy(), model.C.copy()
        for e in model.nonlinear:
            for u, w, k, c in e.tangent():
                Kt += k * np.outer(u, w)
                Ct += c * np.outer(u, w)
        J = np.zeros((2 * n, 2 * n))
        J[:n, n:] = np.eye(n)
        J[n:, :n] = -self.Minv @ Kt
        J[n:, n:] = -self.Minv @ Ct
        return J

    def step_past(self, t, y, t_end):
        """(t + h, y + h y', states there): a tiny explicit step past a located switch.

        The root of a switching function is found to the solver's tolerance, on either
        side of the surface; restarting *at* it can leave the new regime's function at
        -1e-14 instead of +0, and its next crossing would then go unseen. A step of
        h = 1e-9 t_end (a state error of O(h^2)) puts the restart strictly inside the
        new regime, whose states and signs are read there."""
        n, model = self.n, self.model
        q, v = y[:n], y[n:]
        h = 1e-9 * max(t_end, 1e-12)
        # Which regime lies ahead (the position part of the step is h v in any regime),
        # then the step itself under that regime's law: under the old one, a force that
        # jumps at the switch (contact damping) would leave an O(h) error in v.
        ahead = y + h * self.rhs(t, y, model.forces(t, q, v)[2])
        states = model.forces(t + h, ahead[:n], ahead[n:])[2]
        yn = y + h * self.rhs(t, y, states)
        return t + h, yn, model.forces(t + h, yn[:n], yn[n:])[2]


def _events(switchers, y, n):
    """The terminal events of the regime held at ``y``: each switching function, signed
    positive in that regime (+1 where it is positive now), crossing downwards."""
    g = _switching(switchers, y[:n], y[n:])
    signs = np.where(g > 0, 1.0, -1.0)

    def make_event(i):
        def event(tt, yy, states=None):          # solve_ivp passes the held states too
            return signs[i] * _switching(switchers, yy[:n], yy[n:])[i]
        event.terminal, event.direction = True, -1.0
        return event
    return [make_event(i) for i in range(len(g))]


def _segments(system: _FirstOrder, y, t_end: float, t_eval, method: str, rtol, atol,
              max_segments: int):
    """Integrate from y at t = 0 to ``t_end`` [s] one smooth segment at a time, each
    with the states held and ended by the first switch; returns (the output times of
    each segment, their states y, the number of segments)."""
    model, n = system.model, system.n
    t, out_t, out_y, segments = 0.0, [], [], 0
    states = model.forces(0.0, y[:n], y[n:])[2]
    while t < t_end * (1 - 1e-15) and segments < max_segments:
        segments += 1
        events = _events(system.switchers, y, n)
        inside = t_eval[(t_eval > t) & (t_eval <= t_end)]
        sol = solve_ivp(system.rhs, (t, t_end), y, method=method, t_eval=inside,
                        events=events or None, rtol=rtol, atol=atol, args=(states,),
                        **({"jac": lambda tt, yy, st: system.jacobian(st, tt, yy)}
                           if method in ("Radau", "BDF", "LSODA") else {}))
        if sol.status < 0:
            raise RuntimeError(f"solve_ivp ({method}) failed at t = {t:.9g} s: {sol.message}")
        if np.size(sol.t):                # (a list, when t_eval has no point left)
            out_t.append(np.asarray(sol.t))
            out_y.append(np.asarray(sol.y).T)
        if sol.status == 1:              # an event: switch the regime and go on
            hit = min((te[0], k) for k, te in enumerate(sol.t_events) if te.size)[1]
            t, y, states = system.step_past(float(sol.t_events[hit][0]),
                                            sol.y_events[hit][0], t_end)
        else:
            t = t_end
    return out_t, out_y, segments

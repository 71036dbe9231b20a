"""One period of the Newmark step map and its exact Jacobian, the monodromy matrix
(docs/periodic.md, "The monodromy matrix").

The step map x_n = (q, v, a) -> x_n+1 is the converged Newmark step. Its Jacobian follows
from the step's balance r(q1; x_n) = 0 by implicit differentiation:

    K_eff dq1 = -(C_t dv1* + M da1*) + w dtau,   K_eff = K_t + gamma/(beta dt) C_t + M/(beta dt^2)

where dv1*, da1* are the kinematics' explicit parts (q1 held) and K_t, C_t the exact
tangent at the step's end, every slope included (Nonlinear.add_jacobian), not the Newton
iteration's per-state approximation. A damped contact's onset makes the force jump; the
fixed step does not move the switch, so for the multipliers of the flow the saltation matrix
S = I + [0 0; -c M^-1 m g^T 0] is applied at the step where a flank closes, while Newton
on the step map's fixed point uses the step map's own derivative (docs/periodic.md).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from scipy.linalg import lu_factor, lu_solve

from .. import stop
from ..integrators.base import StepFailure, initial_state
from ..integrators.newmark import NewmarkStepper
from .problem import PeriodicError, PeriodicProblem, holding_forces


@dataclass
class PeriodRun:
    """One period from (q0, v0): the end state, the monodromy ``Phi`` (rows q_N, v_N; columns
    q0, v0 and, held mode, tau) when asked for, and the states at every step when
    recorded (``t`` (N+1,), ``q``, ``v``, ``a`` (N+1, n)) and the elements' discrete states."""

    qN: np.ndarray
    vN: np.ndarray
    Phi: Optional[np.ndarray] = None
    t: Optional[np.ndarray] = None
    q: Optional[np.ndarray] = None
    v: Optional[np.ndarray] = None
    a: Optional[np.ndarray] = None
    states: list = field(default_factory=list)
    iterations: int = 0


def exact_tangent(model, t, q, v):
    """(K_t, C_t): K + C and every element's exact slope at (t, q, v) [SI]."""
    K_t, C_t = model.K.copy(), model.C.copy()
    for e in model.nonlinear:
        e.add_jacobian(t, q, v, K_t, C_t)
    return K_t, C_t


class PeriodMap:
    """The period map of a :class:`PeriodicProblem` (one Newmark stepper, its factor cache
    kept across calls)."""

    def __init__(self, problem: PeriodicProblem, rtol: float = 1e-9):
        self.problem = problem
        self.stepper = NewmarkStepper(problem.model, rtol=rtol, max_iterations=40)
        M = problem.model.M
        # DOFs without mass (the seats' static corrections) are algebraic in the steps:
        # their acceleration is not a state (the stepper starts and restarts it at zero),
        # so M^-1 acts on the rows with mass only
        # (docs/periodic.md, "The monodromy matrix").
        self._massive = np.any(M != 0.0, axis=1)
        if not self._massive.any():
            raise PeriodicError("the model has no DOF with mass: nothing in it moves "
                                "dynamically, so there is no periodic orbit to seek")
        self._M_lu = lu_factor(M[np.ix_(self._massive, self._massive)])
        # Damped gear meshes (a force that jumps at onset): each with both flanks' onset
        # surface, whose rows give the penetration, its gradient and the load rows.
        self._onsets = [(e, e.surface((False, False), (True, True)))
                        for e in problem.model.nonlinear
                        if hasattr(e, "pen_rows") and getattr(e, "c", 0.0) > 0.0]

    def run(self, q0, v0, tau: float = 0.0, jacobian: bool = True, record: bool = False,
            saltation: bool = False) -> PeriodRun:
        """Integrate one period from (q0, v0) at t0 with the holding torque ``tau`` [N m].
        ``saltation``: apply the flow's saltation at damped onsets (the monodromy of the
        ODE's orbit, for its multipliers) rather than the step map's own derivative (what
        Newton on the step map's fixed point needs). Raises PeriodicError naming the time
        when a step does not converge."""
        pb, model, st = self.problem, self.problem.model, self.stepper
        n, N, dt = pb.n, pb.steps, pb.dt
        held = pb.mode == "held"
        row = pb.motor_row if held else None
        forces = holding_forces(model, tau, row)
        s = initial_state(model, pb.t0, q0, v0, forces)
        b, g = st.beta, st.gamma
        cq, cv, ca = g / (b * dt), 1.0 - g / b, dt * (1.0 - g / (2.0 * b))
        dq_, dv_, da_ = 1.0 / (b * dt * dt), 1.0 / (b * dt), 0.5 / b - 1.0
        cols = 2 * n + (1 if held else 0)
        if jacobian:
            Phi_q = np.hstack([np.eye(n), np.zeros((n, n + cols - 2 * n))])
            Phi_v = np.hstack([np.zeros((n, n)), np.eye(n), np.zeros((n, cols - 2 * n))])
            K_t, C_t = exact_tangent(model, s.t, s.q, s.v)
            rhs = -(K_t @ Phi_q + C_t @ Phi_v)
            if held:
                rhs[:, -1] += row
            Phi_a = self._accel(rhs)
        out = PeriodRun(s.q, s.v)
        if record:
            T, Q, V, A = [s.t], [s.q], [s.v], [s.a]
            out.states.append(s.states)
        iterations = 0
        for k in range(N):
            stop.check(s.t)
            t1 = pb.t0 + (k + 1) * dt
            try:
                sol = st.newton.solve(st.equations(s, t1 - s.t, forces=forces),
                                      st.predict(s, t1 - s.t))
            except StepFailure as exc:
                raise PeriodicError(f"the period map's step to t = {t1:.9g} s failed: "
                                    f"{exc}") from None
            s1 = st.end_state(s, t1, sol)
            iterations += sol.iterations
            if jacobian:
                K_t, C_t = exact_tangent(model, s1.t, s1.q, s1.v)
                K_eff = K_t + cq * C_t + dq_ * model.M
                Vx = -cq * Phi_q + cv * Phi_v + ca * Phi_a
                Ax = -dq_ * Phi_q - dv_ * Phi_v - da_ * Phi_a
                rhs = -(C_t @ Vx + model.M @ Ax)
                if held:
                    rhs[:, -1] += row
                if sol.switch is not None and sol.switch.hold is not None:
                    Phi_q = _held_step(sol.switch.hold, s1, K_eff, rhs, cq)
                else:
                    Phi_q = lu_solve(lu_factor(K_eff), rhs)
                Phi_v = cq * Phi_q + Vx
                Phi_a = dq_ * Phi_q + Ax
                if sol.switch is not None:
                    # Restarted past the surface: the acceleration is the new regime's.
                    rhs = -(K_t @ Phi_q + C_t @ Phi_v)
                    if held:
                        rhs[:, -1] += row
                    Phi_a = self._accel(rhs)
                if saltation and self._onsets and self._saltation(s, s1, Phi_q, Phi_v):
                    rhs = -(K_t @ Phi_q + C_t @ Phi_v)
                    if held:
                        rhs[:, -1] += row
                    Phi_a = self._accel(rhs)
            s = s1
            if record:
                T.append(s.t)
                Q.append(s.q)
                V.append(s.v)
                A.append(s.a)
                out.states.append(s.states)
        out.qN, out.vN, out.iterations = s.q, s.v, iterations
        if jacobian:
            out.Phi = np.vstack([Phi_q, Phi_v])
        if record:
            out.t, out.q, out.v, out.a = (np.array(x) for x in (T, Q, V, A))
        return out

    def _accel(self, rhs):
        """M^-1 rhs on the rows with mass, zero on the massless ones (as the stepper's
        consistent acceleration), for a vector or an (n, k) matrix."""
        out = np.zeros_like(rhs)
        out[self._massive] = lu_solve(self._M_lu, rhs[self._massive])
        return out

    def _saltation(self, s0, s1, Phi_q, Phi_v) -> bool:
        """Apply the saltation of every damped flank that closed in this step (its
        penetration g <= 0 at the step's start, > 0 at its end): dv -= c M^-1 m (w . dq),
        with g, its gradient w and the load rows n = -m from the flanks' onset surface
        (GearImpact.surface). Returns whether any did."""
        any_ = False
        for e, flanks in self._onsets:
            g0 = flanks.rows(s0.q, s0.v)[0]
            g1, W, N, _ = flanks.rows(s1.q, s1.v)
            for i in range(flanks.size):
                if g0[i] <= 0.0 < g1[i]:
                    jump = self._accel(-N[i])
                    Phi_v -= e.c * np.outer(jump, W[i] @ Phi_q)
                    any_ = True
        return any_

def _held_step(hold, s1, K_eff, rhs, cq):
    """dq1 of a step that ended held on a switching surface (the Filippov solution): the
    balance with the loads as unknowns and g(q1) = 0, differentiated,

        [K_eff  -N] [dq1]   [rhs]
        [W^T     0] [dlam] = [ 0 ]

    with K_eff in the held regime (the loads replace the jumping force)."""
    g, W, N, _ = hold._surface_rows(s1.q, s1.v)
    # The held elements carry no force of their own there, only the loads: take out the
    # tangent exact_tangent gave them at the end state (which lies on their surface).
    K_e, C_e = np.zeros_like(K_eff), np.zeros_like(K_eff)
    for j in hold.surfaces:
        hold.model.nonlinear[j].add_jacobian(s1.t, s1.q, s1.v, K_e, C_e)
    K_eff = K_eff - K_e - cq * C_e
    n, m = K_eff.shape[0], len(W)
    A = np.zeros((n + m, n + m))
    A[:n, :n] = K_eff
    for i in range(m):
        A[:n, n + i] = -N[i]
        A[n + i, :n] = W[i]
    b = np.vstack([rhs, np.zeros((m, rhs.shape[1]))])
    return np.linalg.solve(A, b)[:n]

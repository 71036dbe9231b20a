"""Newmark's method, iterated each step until the unbalanced force is small (paper Sec. 2.5).

Kinematics, written in the step increment Delta = q1 - q0 (round-off then stays at the
size of the step, not of the accumulated rotation angle; see docs/numerics.md):

    a1 = (Delta - dt v0) / (beta dt^2) - (1 / (2 beta) - 1) a0
    v1 = v0 + dt ((1 - gamma) a0 + gamma a1)

Unbalanced force r = f_c(q1) + f_n(t1, q1, v1) - M a1 - C v1 - K q1, driven to zero by
Newton's method with K_eff = K + K_t + gamma/(beta dt) (C + C_t) + M/(beta dt^2). The
tangent's rank-one terms come from the nonlinear elements' discrete states (gear contact
regime, bearing branch); one LU factorization is kept per combination of states, so a
contact switch costs a factorization once and a lookup afterwards. Terms that vary
continuously with the state (fan loss, motor slope, gyroscopic, pitch-error slopes) stay
out of K_eff: a modified Newton iteration, which still converges fast because they are
small beside M / (beta dt^2).

Convergence is relative (docs/numerics.md): per DOF group (translations, bending rotations,
torsion), the residual is compared with the largest force term of that group, and the last
correction with the step increment.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import lu_factor, lu_solve

from .base import State, StepFailure


class NewmarkStepper:
    """Newmark average acceleration (beta = 1/4, gamma = 1/2) by default.

    Parameters
    ----------
    model : RotorModel
    rtol : float
        Relative tolerance of the unbalanced force and of the correction.
    max_iterations : int
        Newton iterations before the step is declared failed (and halved).
    """

    name = "newmark"

    def __init__(self, model, rtol: float = 1e-8, max_iterations: int = 30,
                 beta: float = 0.25, gamma: float = 0.5):
        self.model, self.rtol, self.max_iterations = model, rtol, max_iterations
        self.beta, self.gamma = beta, gamma
        self._factors: dict = {}
        self.factorizations = 0
        # DOF groups judged separately: translations [m, N], bending rotations and
        # torsion [rad, N m] (torsion carries the run-up's large increments).
        kind = np.array([n.rsplit(".", 1)[-1] for n in model.dof_names])
        translations = np.isin(kind, ("u", "v", "w"))
        bending = np.isin(kind, ("theta_y", "theta_z"))
        torsion = kind == "theta_x"
        # Anything else (the housing's modal coordinates) is a group of its own.
        groups = (translations, bending, torsion, ~(translations | bending | torsion))
        self._groups = [g for g in groups if g.any()]
        self._scale_floor = [0.0 for _ in self._groups]
        self._abs = (np.abs(model.M), np.abs(model.C), np.abs(model.K))

    # -- scheme ---------------------------------------------------------------------
    def kinematics(self, delta, s0: State, dt):
        b, g = self.beta, self.gamma
        a1 = (delta - dt * s0.v) / (b * dt * dt) - (0.5 / b - 1.0) * s0.a
        v1 = s0.v + dt * ((1.0 - g) * s0.a + g * a1)
        return v1, a1

    def predict(self, s0: State, dt):
        """Increment for a1 = a0 (constant acceleration)."""
        return dt * s0.v + 0.5 * dt * dt * s0.a

    def _factor(self, dt, states, tangent_terms, rows=None):
        """LU of K_eff for (dt, discrete states); ``rows``: only those rows and columns
        (a partitioned solve that holds the other DOFs, coupling.partitioned)."""
        key = (dt, states, rows is not None)
        lu = self._factors.get(key)
        if lu is None:
            m = self.model
            cC = self.gamma / (self.beta * dt)
            cM = 1.0 / (self.beta * dt * dt)
            K_eff = m.K + cC * m.C + cM * m.M
            for u, w, k, c in tangent_terms:
                K_eff = K_eff + (k + cC * c) * np.outer(u, w)
            if rows is not None:
                K_eff = K_eff[np.ix_(rows, rows)]
            lu = lu_factor(K_eff, check_finite=False)
            if len(self._factors) > 256:      # many dt values (halvings) or states
                self._factors.clear()
            self._factors[key] = lu
            self.factorizations += 1
        return lu

    # -- nonlinear step ---------------------------------------------------------------
    def step(self, s0: State, dt: float):
        m = self.model
        t1 = s0.t + dt
        delta = self.predict(s0, dt)
        correction = None
        for it in range(self.max_iterations + 1):
            q1 = s0.q + delta
            v1, a1 = self.kinematics(delta, s0, dt)
            f_c, f_n, states = m.forces(t1, q1, v1)
            Ma, Cv, Kq = m.M @ a1, m.C @ v1, m.K @ q1
            r = f_c + f_n - Ma - Cv - Kq
            if not np.all(np.isfinite(r)):
                raise StepFailure(f"non-finite unbalanced force at t = {t1:.9g} s")
            if self._converged(r, (f_c, f_n, Ma, Cv, Kq), correction, delta,
                               self._roundoff(delta, s0, q1, v1, dt)):
                return State(t1, q1, v1, a1, f_n, states), it
            if it == self.max_iterations:
                break
            terms = [term for e in m.nonlinear for term in e.tangent()]
            correction = lu_solve(self._factor(dt, states, terms), r, check_finite=False)
            delta = delta + correction
        raise StepFailure(f"no convergence in {self.max_iterations} iterations at "
                          f"t = {t1:.9g} s (dt = {dt:.3g} s)")

    def _roundoff(self, delta, s0, q1, v1, dt):
        """Round-off level of the residual, row by row: eps times the size of the terms
        before they cancel (docs/numerics.md: it grows like m eps |x| / (beta dt^2))."""
        aM, aC, aK = self._abs
        b = self.beta
        acc = (np.abs(delta) + dt * np.abs(s0.v)) / (b * dt * dt) + (0.5 / b) * np.abs(s0.a)
        # |q0| + |delta| rather than |q1|: q0 + delta carries eps |q0| even when it cancels.
        q_size = np.abs(s0.q) + np.abs(delta)
        return 64 * np.finfo(float).eps * (aM @ acc + aC @ np.abs(v1) + aK @ q_size)

    def _converged(self, r, terms, correction, delta, roundoff) -> bool:
        """Residual and correction tests per DOF group; see the module docstring.

        As in Abaqus's rule, a residual already far below the tolerance (1e-3 rtol) is
        accepted whatever the last correction was, so a linear step costs one solve. A
        residual at the round-off level of its terms counts as converged: no tolerance
        can ask for less.
        """
        r = np.where(np.abs(r) <= roundoff, 0.0, r)
        scale = np.zeros_like(r)
        for x in terms:
            scale = np.maximum(scale, np.abs(x))
        floors = list(self._scale_floor)
        for i, g in enumerate(self._groups):
            s = scale[g].max()
            # Remember the force level seen so far, so that a group at rest (all forces
            # ~0 at this instant) is judged against the run's scale, not against zero.
            # Only accepted states raise it: a diverging iterate must not loosen the test.
            floors[i] = max(floors[i], 1e-6 * s)
            tol = self.rtol * max(s, floors[i]) + 1e-300
            res = np.abs(r[g]).max()
            if res > tol:
                return False
            if correction is not None and res > 1e-3 * tol:
                if np.abs(correction[g]).max() > self.rtol * np.abs(delta[g]).max():
                    return False
        self._scale_floor = floors
        return True

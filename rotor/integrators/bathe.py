"""Bathe's composite scheme (Bathe & Baig 2005; docs/numerics.md, "Schemes worth having beside it").

Each step dt is two sub-steps:

1. the trapezoidal rule (Newmark average acceleration) from t0 to t_h = t0 + dt/2, with
   K_eff = K + 16 M / dt^2 + 4 C / dt: :meth:`NewmarkStepper.step` over dt/2;
2. three-point backward Euler from (t0, t_h) to t1 = t0 + dt:

       v1 = (q0 - 4 q_h + 3 q1) / dt,    a1 = (v0 - 4 v_h + 3 v1) / dt,

   with the equation of motion at t1, M a1 + C v1 + K q1 = f_c + f_n, solved by Newton on
   the increment delta = q1 - q_h (so that q0 - 4 q_h + 3 q1 = 3 delta - (q_h - q0) keeps
   round-off at the size of the step) with K_eff = K + K_t + 9 M / dt^2 + 3 (C + C_t) / dt.

Both sub-steps use Newmark's relative convergence tests; one LU is kept per (dt, discrete
states) and sub-step. The scheme is second order, and L-stable: its spectral radius tends
to 0 as omega dt -> infinity, so it damps a stiff contact mode, at the price of some
dissipation at large steps. M is never inverted (massless rows are algebraic).

The iteration count of a step is the sum over both sub-steps.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import lu_factor, lu_solve

from .base import State, StepFailure
from .newmark import NewmarkStepper


class BatheStepper(NewmarkStepper):
    """Bathe's composite trapezoidal / three-point backward Euler scheme.

    Parameters
    ----------
    model : RotorModel
    rtol : float
        Relative tolerance of the unbalanced force and of the correction (both sub-steps).
    max_iterations : int
        Newton iterations per sub-step before the step is declared failed (and halved).
    """

    name = "bathe"

    def __init__(self, model, rtol: float = 1e-8, max_iterations: int = 30):
        super().__init__(model, rtol=rtol, max_iterations=max_iterations, beta=0.25,
                         gamma=0.5)
        self._factors_bdf: dict = {}

    # -- sub-step 2: three-point backward Euler ------------------------------------------
    @staticmethod
    def _bdf_kinematics(delta, s0: State, sh: State, dt):
        v1 = (3.0 * delta - (sh.q - s0.q)) / dt
        a1 = (s0.v - 4.0 * sh.v + 3.0 * v1) / dt
        return v1, a1

    def _factor_bdf(self, dt, states, tangent_terms):
        key = (dt, states)
        lu = self._factors_bdf.get(key)
        if lu is None:
            m = self.model
            cC, cM = 3.0 / dt, 9.0 / (dt * dt)
            K_eff = m.K + cC * m.C + cM * m.M
            for u, w, k, c in tangent_terms:
                K_eff = K_eff + (k + cC * c) * np.outer(u, w)
            lu = lu_factor(K_eff, check_finite=False)
            if len(self._factors_bdf) > 256:
                self._factors_bdf.clear()
            self._factors_bdf[key] = lu
            self.factorizations += 1
        return lu

    def _roundoff(self, delta, s0, q1, v1, dt):
        """Sub-step 1's round-off floor: Newmark's, with |q0| + |Delta| in place of |q1|
        (q1 = q0 + Delta carries eps |q0| even when the sum nearly cancels)."""
        aM, aC, aK = self._abs
        b = self.beta
        acc = (np.abs(delta) + dt * np.abs(s0.v)) / (b * dt * dt) + (0.5 / b) * np.abs(s0.a)
        pos = np.abs(s0.q) + np.abs(delta)
        return 64 * np.finfo(float).eps * (aM @ acc + aC @ np.abs(v1) + aK @ pos)

    def _roundoff_bdf(self, delta, s0, sh, q1, v1, dt):
        """Sub-step 2's: eps times the size of the residual's terms before they cancel."""
        aM, aC, aK = self._abs
        vel = (3.0 * np.abs(delta) + np.abs(sh.q - s0.q)) / dt
        acc = (np.abs(s0.v) + 4.0 * np.abs(sh.v) + 3.0 * vel) / dt
        pos = np.abs(sh.q) + np.abs(delta)
        return 64 * np.finfo(float).eps * (aM @ acc + aC @ vel + aK @ pos)

    # -- one composite step -----------------------------------------------------------
    def step(self, s0: State, dt: float):
        m = self.model
        with np.errstate(over="ignore", invalid="ignore"):
            try:
                sh, n1 = super().step(s0, 0.5 * dt)
            except StepFailure as why:
                # Newmark's own message; a non-finite residual there means divergence.
                tail = ": the Newton iteration diverged" if "non-finite" in str(why) else ""
                raise StepFailure(f"{self.name}, trapezoidal sub-step (dt/2 = {0.5 * dt:.3g} s):"
                                  f" {why}{tail}") from None
            t1 = s0.t + dt
            h = 0.5 * dt
            # Quadratic extrapolation from the half step.
            delta = h * sh.v + 0.5 * h * h * sh.a
            correction = None
            for it in range(self.max_iterations + 1):
                if not np.all(np.isfinite(delta)):
                    raise StepFailure(f"{self.name}, backward-Euler sub-step: non-finite "
                                      f"Newton iterate at t = {t1:.9g} s (dt = {dt:.3g} s): "
                                      "the Newton iteration diverged")
                q1 = sh.q + delta
                v1, a1 = self._bdf_kinematics(delta, s0, sh, dt)
                f_c, f_n, states = m.forces(t1, q1, v1)
                Ma, Cv, Kq = m.M @ a1, m.C @ v1, m.K @ q1
                r = f_c + f_n - Ma - Cv - Kq
                if not np.all(np.isfinite(r)):
                    raise StepFailure(f"{self.name}, backward-Euler sub-step: non-finite "
                                      f"unbalanced force at t = {t1:.9g} s (dt = {dt:.3g} s): "
                                      "the Newton iteration diverged")
                if self._converged(r, (f_c, f_n, Ma, Cv, Kq), correction, delta,
                                   self._roundoff_bdf(delta, s0, sh, q1, v1, dt)):
                    return State(t1, q1, v1, a1, f_n, states), n1 + it
                if it == self.max_iterations:
                    break
                tangent = [term for e in m.nonlinear for term in e.tangent()]
                correction = lu_solve(self._factor_bdf(dt, states, tangent), r,
                                      check_finite=False)
                delta = delta + correction
        raise StepFailure(f"{self.name}, backward-Euler sub-step: no convergence in "
                          f"{self.max_iterations} iterations at t = {t1:.9g} s "
                          f"(dt = {dt:.3g} s)")

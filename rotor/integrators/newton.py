"""The Newton iteration of an implicit step, one for every scheme (docs/numerics.md, "The
paper's scheme" and "Convergence tests are relative").

A scheme poses each (sub-)step as :class:`Equations`: the unknown is an increment delta
(q1 = q_ref + delta), the scheme's kinematics give v1 and a1 from it, and its residual is
the sum of five terms r = t_c + t_n - t_M - t_C - t_K (the weighted f_c, f_n, M a1, C v1,
K q1 of its balance). :class:`NewtonCore` owns what every scheme shares:

- the iteration: Newton on delta with K_eff = cK (K + K_t) + cC (C + C_t) + cM M, the
  tangent's rank-one terms from the nonlinear elements' discrete states (a modified
  Newton: the slopes that vary continuously with the state stay out of K_eff);
- one LU of K_eff per (scheme's tag, step length, discrete states), kept across steps;
- the relative convergence test per DOF group (translations, bending rotations, torsion,
  the rest): the residual against the group's largest force term, the last correction
  against the increment, a residual at the round-off level of its own terms counted as
  zero, and the groups' force levels remembered from accepted states only;
- the failure messages, the same words for every scheme.

Each scheme then supplies only its hooks (prediction, kinematics, coefficients, residual
terms, round-off sizes): rotor.integrators.newmark, generalized_alpha, bathe (two calls,
one per sub-step), events (the held sub-steps) and coupling.partitioned (the rotor's rows
with the seats held).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
from scipy.linalg import lu_factor, lu_solve

from .base import StepFailure

#: Factorizations kept per scheme tag before the cache is cleared (many dt values from
#: halvings, or many discrete states).
CACHE_LIMIT = 256


@dataclass
class Equations:
    """One implicit (sub-)step as a scheme poses it. Units: SI (s, the model's DOFs).

    ``q_ref + delta`` is q1; ``kinematics(delta)`` gives (v1, a1); ``terms(f_c, f_n, q1,
    v1, a1)`` the five terms of the residual r = t_c + t_n - t_M - t_C - t_K;
    ``roundoff(delta, q1, v1)`` the round-off level of each residual entry;
    ``coefficients`` (cK, cC, cM) of K_eff; ``tag`` and ``h`` [s] key the factor cache;
    ``forces(t1, q1, v1)`` the elements' law (model.forces, or a held law); ``rows``
    restricts the unknowns to those DOFs (the others held, their residual not the step's
    to balance); ``keep_factor`` False drops this step's factors after it (a one-off
    length); ``label`` opens the failure messages (the scheme and sub-step).
    """

    t1: float
    h: float
    q_ref: np.ndarray
    kinematics: Callable
    terms: Callable
    roundoff: Callable
    coefficients: tuple
    tag: str
    forces: Callable
    label: str
    rows: Optional[np.ndarray] = None
    keep_factor: bool = True


@dataclass
class Solution:
    """The converged iterate of one (sub-)step."""

    delta: np.ndarray
    q1: np.ndarray
    v1: np.ndarray
    a1: np.ndarray
    f_c: np.ndarray
    f_n: np.ndarray
    states: tuple
    iterations: int


def diverged(label: str, what: str, t1: float, h: float) -> str:
    """Why a step's iteration stopped on a non-finite iterate or residual (both engines)."""
    return (f"{label}{what} at t = {t1:.9g} s (dt = {h:.3g} s): the Newton iteration "
            "diverged")


def no_convergence(label: str, max_iterations: int, t1: float, h: float) -> str:
    """Why a step's iteration stopped unconverged (both engines)."""
    return (f"{label}no convergence in {max_iterations} iterations at t = {t1:.9g} s "
            f"(dt = {h:.3g} s)")


def dof_groups(dof_names) -> list[np.ndarray]:
    """The DOF groups judged apart by the convergence test (boolean masks): translations
    [m, N], bending rotations and torsion [rad, N m] (torsion carries the run-up's large
    increments), and anything else (the housing's modal coordinates)."""
    kind = np.array([n.rsplit(".", 1)[-1] for n in dof_names])
    translations = np.isin(kind, ("u", "v", "w"))
    bending = np.isin(kind, ("theta_y", "theta_z"))
    torsion = kind == "theta_x"
    groups = (translations, bending, torsion, ~(translations | bending | torsion))
    return [g for g in groups if g.any()]


class NewtonCore:
    """Newton's method on one implicit (sub-)step; see the module docstring.

    Parameters
    ----------
    model : RotorModel
    rtol : float
        Relative tolerance of the unbalanced force and of the correction.
    max_iterations : int
        Newton iterations before the step is declared failed (and halved by the loop).
    """

    def __init__(self, model, rtol: float = 1e-8, max_iterations: int = 30):
        self.model, self.rtol, self.max_iterations = model, rtol, max_iterations
        self.groups = dof_groups(model.dof_names)
        self._scale_floor = [0.0 for _ in self.groups]
        self.abs = (np.abs(model.M), np.abs(model.C), np.abs(model.K))
        self._factors: dict = {}
        self.factorizations = 0

    # -- the iteration --------------------------------------------------------------
    def solve(self, eq: Equations, delta: np.ndarray) -> Solution:
        """Iterate from the predicted increment ``delta`` until converged; raises
        :class:`StepFailure` with the scheme's label, the time and the reason."""
        m = self.model
        correction = None
        used = []
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                for it in range(self.max_iterations + 1):
                    if not np.all(np.isfinite(delta)):
                        raise StepFailure(diverged(eq.label, "non-finite Newton iterate",
                                                   eq.t1, eq.h))
                    q1 = eq.q_ref + delta
                    v1, a1 = eq.kinematics(delta)
                    f_c, f_n, states = eq.forces(eq.t1, q1, v1)
                    terms = eq.terms(f_c, f_n, q1, v1, a1)
                    r = terms[0] + terms[1] - terms[2] - terms[3] - terms[4]
                    if not np.all(np.isfinite(r)):
                        raise StepFailure(diverged(eq.label, "non-finite unbalanced force",
                                                   eq.t1, eq.h))
                    if eq.rows is not None:
                        r[self._held(eq.rows)] = 0.0    # the held rows are not this solve's
                    if self.converged(r, terms, correction, delta,
                                      eq.roundoff(delta, q1, v1)):
                        return Solution(delta, q1, v1, a1, f_c, f_n, states, it)
                    if it == self.max_iterations:
                        break
                    tangent = [term for e in m.nonlinear for term in e.tangent()]
                    key = self._key(eq, states)
                    used.append(key)
                    correction = self._correct(eq, key, tangent, r)
                    delta = delta + correction
        finally:
            if not eq.keep_factor:
                for key in used:
                    self._factors.get(key[0], {}).pop(key[1:], None)
        raise StepFailure(no_convergence(eq.label, self.max_iterations, eq.t1, eq.h))

    def _held(self, rows) -> np.ndarray:
        held = np.ones(self.model.n, bool)
        held[rows] = False
        return held

    def _correct(self, eq: Equations, key, tangent, r) -> np.ndarray:
        lu = self.factor(key, eq.coefficients, tangent, eq.rows)
        if eq.rows is None:
            return lu_solve(lu, r, check_finite=False)
        correction = np.zeros_like(r)
        correction[eq.rows] = lu_solve(lu, r[eq.rows], check_finite=False)
        return correction

    @staticmethod
    def _key(eq: Equations, states):
        return (eq.tag, eq.h, states, eq.rows is not None)

    # -- K_eff and its factors ------------------------------------------------------
    def factor(self, key, coefficients, tangent_terms, rows=None):
        """LU of K_eff = cK (K + K_t) + cC (C + C_t) + cM M for ``key`` = (tag, h,
        discrete states, restricted), on ``rows`` only when given."""
        cache = self._factors.setdefault(key[0], {})
        lu = cache.get(key[1:])
        if lu is None:
            m = self.model
            cK, cC, cM = coefficients
            K_eff = (m.K if cK == 1.0 else cK * m.K) + cC * m.C + cM * m.M
            for u, w, k, c in tangent_terms:
                K_eff = K_eff + ((k if cK == 1.0 else cK * k) + cC * c) * np.outer(u, w)
            if rows is not None:
                K_eff = K_eff[np.ix_(rows, rows)]
            lu = lu_factor(K_eff, check_finite=False)
            if len(cache) > CACHE_LIMIT:
                cache.clear()
            cache[key[1:]] = lu
            self.factorizations += 1
        return lu

    # -- the convergence test -------------------------------------------------------
    def converged(self, r, terms, correction, delta, roundoff) -> bool:
        """Residual and correction tests per DOF group.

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
        for i, g in enumerate(self.groups):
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

    def roundoff_sizes(self, acc, vel, pos) -> np.ndarray:
        """64 eps (|M| acc + |C| vel + |K| pos): the round-off level of each residual entry
        from the sizes of the accelerations, velocities and positions before their terms
        cancel (numerics: it grows like m eps |x| / (beta dt^2))."""
        aM, aC, aK = self.abs
        return 64 * np.finfo(float).eps * (aM @ acc + aC @ vel + aK @ pos)

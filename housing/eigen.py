"""Generalized eigenproblem K x = lambda M x of the housing, by SLEPc, and its self-checks.

Krylov-Schur with shift-and-invert about a small negative shift sigma: K - sigma M is then
symmetric positive definite even when K is singular (free-free), so MUMPS factors it by
Cholesky (cheaper than LU). lambda = omega^2 [rad^2/s^2]; the eigenvectors are normalised
to x^T M x = 1 [kg] explicitly.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np
from petsc4py import PETSc
from slepc4py import SLEPc

from .errors import HousingCheckError

log = logging.getLogger(__name__)

#: The shift is -(2 pi SHIFT_HZ)^2: well below the first elastic mode of any housing, and
#: far enough from zero that K - sigma M factors stably for a free-free K.
SHIFT_HZ = 10.0
#: A model whose first elastic mode lies below the shift's frequency (a large, soft
#: structure: the NAFEMS plates' modes are 0.4 to 12 Hz) is solved again with the shift at
#: that mode's frequency / SHIFT_MARGIN. With the modes that close to the shift, the
#: six-fold rigid-body cluster and the first elastic modes are nearly equal in
#: shift-and-invert (1 / (lambda - sigma): 1.6 Hz against 10 Hz differ by 2.6 %), and
#: Krylov-Schur can miss a copy of the cluster.
SHIFT_MARGIN = 10.0
#: ... but never below this shift [Hz] (K - sigma M must stay well conditioned)
MIN_SHIFT_HZ = 1e-3
#: A rigid-body mode: |lambda| below this fraction of the first elastic lambda (1 % in f).
RIGID_REL = 1e-4
#: Largest accepted scaled residual ||K x - lambda M x|| / (max(lambda, lambda_1) ||M x||),
#: above the round-off floor eps ||K|| ||x|| / (max(lambda, lambda_1) ||M x||) times
#: ROUNDOFF_FACTOR: a slender or finely meshed part has ||K|| / lambda_1 large, and there
#: the product K x alone carries that much rounding error.
RESIDUAL_MAX = 1e-6
ROUNDOFF_FACTOR = 1e3
#: Modes solved for beyond those kept, so that a degenerate pair is not cut in half.
EXTRA_MODES = 4
OPTIONS_PREFIX = "gears_modes_"


@dataclass
class Eigenpairs:
    """Sorted eigenpairs. ``vectors`` are PETSc Vecs, M-normalised; ``eps`` keeps SLEPc's
    solver alive, whose KSP holds the Cholesky factor of K - shift M."""

    eigenvalues: np.ndarray
    vectors: list
    backward_errors: np.ndarray
    residuals: np.ndarray
    residual_floors: np.ndarray
    n_rigid: int
    shift: float
    n_converged: int
    solves: int
    seconds: float
    eps: object

    @property
    def frequencies_hz(self) -> np.ndarray:
        """sign(lambda) sqrt|lambda| / 2 pi [Hz] (rigid-body modes come out near zero)."""
        lam = self.eigenvalues
        return np.sign(lam) * np.sqrt(np.abs(lam)) / (2 * np.pi)

    def factor_solver(self):
        """The KSP that solves (K - shift M) y = b with the factor already computed."""
        return self.eps.getST().getKSP()


def solve_modes(K, M, n_modes=None, f_max_hz=None, shift_hz: float = SHIFT_HZ,
                tol: float = 1e-10, max_modes: int = 3000) -> Eigenpairs:
    """The ``n_modes`` lowest modes, or every mode below ``f_max_hz`` [Hz] (with both: those
    below f_max_hz, at most n_modes). With f_max_hz the solver asks for more modes until the
    highest converged one lies above f_max_hz."""
    if n_modes is None and f_max_hz is None:
        raise ValueError("give n_modes or f_max_hz")
    t0 = time.perf_counter()
    eps, lams, vecs, errs, solves, converged = _solve_kept(K, M, n_modes, f_max_hz, shift_hz,
                                                           tol, max_modes)
    # Count the rigid-body modes among all converged ones: the kept set may hold no elastic
    # mode to compare with (f_max below the first elastic frequency).
    n_rigid = min(count_rigid_modes(converged), len(lams))
    if n_rigid < len(lams) and lams[n_rigid] > 0:
        f_first = math.sqrt(lams[n_rigid]) / (2 * np.pi)
        if f_first < shift_hz:
            shift_hz = max(f_first / SHIFT_MARGIN, MIN_SHIFT_HZ)
            log.info("first elastic mode %.4g Hz: solving again with the shift at %.4g Hz",
                     f_first, shift_hz)
            eps.destroy()
            for x in vecs:
                x.destroy()
            eps, lams, vecs, errs, more, converged = _solve_kept(K, M, n_modes, f_max_hz,
                                                                 shift_hz, tol, max_modes)
            solves += more
            n_rigid = min(count_rigid_modes(converged), len(lams))
    sigma = -(2 * np.pi * shift_hz) ** 2
    res, floor = scaled_residuals(K, M, lams, vecs, n_rigid)
    seconds = time.perf_counter() - t0
    pairs = Eigenpairs(eigenvalues=lams, vectors=vecs, backward_errors=errs, residuals=res,
                       residual_floors=floor,
                       n_rigid=n_rigid, shift=sigma, n_converged=eps.getConverged(),
                       solves=solves, seconds=seconds, eps=eps)
    allowed = RESIDUAL_MAX + ROUNDOFF_FACTOR * floor
    if np.any(res > allowed):
        i = int(np.argmax(res / allowed))
        raise HousingCheckError(f"eigenpair {i + 1} ({pairs.frequencies_hz[i]:.6g} Hz) has a "
                                f"scaled residual {res[i]:.2e} > {allowed[i]:.2e}: the modes "
                                "cannot be trusted (is the mesh valid?)")
    return pairs


def _solve_kept(K, M, n_modes, f_max_hz, shift_hz, tol, max_modes):
    """(eps, eigenvalues, vectors, errors, solves) of the kept modes at one shift, and all
    converged eigenvalues."""
    sigma = -(2 * np.pi * shift_hz) ** 2
    nev = n_modes + EXTRA_MODES if f_max_hz is None else max(24, (n_modes or 0) + EXTRA_MODES)
    solves = 0
    while True:
        eps, lams, vecs, errs = _solve(K, M, nev, sigma, tol)
        solves += 1
        if f_max_hz is None:
            if len(lams) < n_modes:
                raise HousingCheckError(f"SLEPc converged {len(lams)} of the {n_modes} modes "
                                        "asked for")
            keep = n_modes
            break
        f = np.sign(lams) * np.sqrt(np.abs(lams)) / (2 * np.pi)
        if len(lams) >= nev and f.max() > f_max_hz:
            keep = int(np.sum(f <= f_max_hz))
            if n_modes is not None:
                keep = min(keep, n_modes)
            break
        if n_modes is not None and len(lams) >= n_modes + EXTRA_MODES:
            # the cap on the count is reached before f_max_hz
            keep = min(n_modes, int(np.sum(f <= f_max_hz)))
            break
        if nev >= max_modes:
            raise HousingCheckError(f"more than {max_modes} modes lie below f_max = "
                                    f"{f_max_hz:g} Hz; lower f_max or give n_modes")
        log.info("highest of %d converged modes is %.4g Hz < f_max %.4g Hz: asking for %d",
                 len(lams), f.max() if len(f) else 0.0, f_max_hz, 2 * nev)
        nev = min(2 * nev, max_modes)
        eps.destroy()
    # Never cut a degenerate pair (axisymmetric parts) in half: its orientation within the
    # pair is arbitrary, so half of it would be an arbitrary half.
    while (0 < keep < len(lams) and lams[keep - 1] > 0
           and abs(lams[keep] - lams[keep - 1]) <= 1e-6 * lams[keep - 1]):
        keep += 1
    for x in vecs[keep:]:
        x.destroy()
    return eps, lams[:keep], vecs[:keep], errs[:keep], solves, lams


def _solve(K, M, nev: int, sigma: float, tol: float):
    """One SLEPc solve for ``nev`` eigenpairs nearest ``sigma``; sorted, M-normalised."""
    eps = SLEPc.EPS().create(K.getComm())
    eps.setOptionsPrefix(OPTIONS_PREFIX)
    eps.setOperators(K, M)
    eps.setProblemType(SLEPc.EPS.ProblemType.GHEP)
    eps.setType(SLEPc.EPS.Type.KRYLOVSCHUR)
    eps.setDimensions(nev=nev)
    eps.setTarget(sigma)
    eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_REAL)
    eps.setTolerances(tol=tol, max_it=500)
    eps.setPurify(False)        # M is SPD on the free DOFs: purification costs a solve
    st = eps.getST()
    st.setType(SLEPc.ST.Type.SINVERT)
    st.setShift(sigma)
    ksp = st.getKSP()
    ksp.setType(PETSc.KSP.Type.PREONLY)
    pc = ksp.getPC()
    pc.setType(PETSc.PC.Type.CHOLESKY)
    pc.setFactorSolverType("mumps")
    eps.setFromOptions()
    eps.solve()
    nconv = eps.getConverged()
    lams, vecs, errs = [], [], []
    Mx = M.createVecRight()
    for i in range(nconv):
        x = K.createVecRight()
        lams.append(eps.getEigenpair(i, x).real)
        errs.append(eps.computeError(i, SLEPc.EPS.ErrorType.BACKWARD))
        M.mult(x, Mx)
        x.scale(1.0 / math.sqrt(x.dot(Mx)))     # explicit M-normalisation
        vecs.append(x)
    Mx.destroy()
    order = np.argsort(lams, kind="stable")
    return (eps, np.asarray(lams)[order], [vecs[i] for i in order], np.asarray(errs)[order])


def count_rigid_modes(lams: np.ndarray, rel: float = RIGID_REL) -> int:
    """The number of leading (sorted) eigenvalues that are zero next to the next one: the
    smallest k with max|lambda_0..k-1| < rel lambda_k (0 if there is none)."""
    lams = np.asarray(lams)
    for k in range(1, len(lams)):
        if lams[k] > 0 and np.abs(lams[:k]).max() < rel * lams[k]:
            return k
    return 0


def scaled_residuals(K, M, lams, vecs, n_rigid: int):
    """Per pair, ||K x - lambda M x|| / (max(|lambda|, lambda_first_elastic) ||M x||) and
    its round-off floor eps ||K||_inf ||x|| / (the same denominator)."""
    if not len(lams):
        return np.zeros(0), np.zeros(0)
    ref = lams[n_rigid] if n_rigid < len(lams) else np.abs(lams).max()
    k_norm = K.norm(PETSc.NormType.INFINITY)
    r, Mx = K.createVecRight(), M.createVecRight()
    out, floor = [], []
    for lam, x in zip(lams, vecs):
        K.mult(x, r)
        M.mult(x, Mx)
        r.axpy(-lam, Mx)
        scale = max(abs(lam), ref) * Mx.norm()
        out.append(r.norm() / scale)
        floor.append(np.finfo(float).eps * k_norm * x.norm() / scale)
    r.destroy()
    Mx.destroy()
    return np.asarray(out), np.asarray(floor)


def participation_factors(M, vecs, translations) -> np.ndarray:
    """(n_modes, 3) participation factors q = x^T M r_k [sqrt(kg)] of M-normalised modes for
    the unit rigid translations r_x, r_y, r_z (PETSc Vecs); the effective masses are q^2."""
    Mr = []
    for r in translations:
        y = M.createVecRight()
        M.mult(r, y)
        Mr.append(y)
    q = np.array([[x.dot(y) for y in Mr] for x in vecs]).reshape(len(vecs), len(Mr))
    for y in Mr:
        y.destroy()
    return q

"""A housed model split into its rotor and its housing (the partitioned couplings of
coupling/partitioned.py, in either engine; docs/numerics.md, "Rotor-housing coupling").

The housing's step solves for its DOFs with mass (the modal coordinates, H); the rotor's
for all the others (R): the shafts' DOFs and the housing's massless ones, the residual
flexibility's static corrections at the seats, which carry no inertia for the housing's
step and couple to the modes only through springs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Partition:
    """The matrices a partitioned exchange works with, C-ordered (numpy's products with
    them are then dgemv 'T', which the native kernel's exact mode calls too).

    rotor : the DOFs the rotor's step solves for [indices, ascending]: the shafts' and the
        housing's massless ones (the residual flexibility's static-correction DOFs)
    housing : the DOFs the housing's step solves for: its DOFs with mass (modal
        coordinates) [indices, ascending]
    Mb, Cb, Kb : the housing's own M [kg], C [N s/m], K [N/m] on its DOFs with mass
        (n_h x n_h)
    K_HX, C_HX : what the rotor's side puts on the housing's rows of K and C (n_h x n): the
        bearings' springs and dampers acting on the seats, and the massless DOFs' coupling to
        the modes; the housing's own block on H removed
    S : the seats' rows of the housing's DOFs (seat displacement [m] per coordinate,
        n_seat_rows x n_h), seat after seat
    """

    rotor: np.ndarray
    housing: np.ndarray
    Mb: np.ndarray
    Cb: np.ndarray
    Kb: np.ndarray
    K_HX: np.ndarray
    C_HX: np.ndarray
    S: np.ndarray


def partition(model) -> Partition:
    """The Partition of a model with a housing block (``model.block``)."""
    if model.block is None:
        raise ValueError("a partitioned coupling needs a model with a housing block")
    lay = model.layout
    extra = lay.extra_indices
    # The housing's massless DOFs (its seats' static corrections) answer a bearing force at
    # once: exchanged across the interface they make the plain exchange's factor k_b G_res,
    # whatever dt, and Aitken's slow; solved with the rotor they are part of its spring in
    # series with the bearing (docs/numerics.md, "Rotor-housing coupling").
    M = np.asarray(model.M, float)
    massive = np.any(M[extra] != 0.0, axis=1) | np.any(M[:, extra] != 0.0, axis=0)
    H = extra[massive]
    R = np.setdiff1d(np.arange(model.n), H)
    b, own = model.block, np.ix_(massive, massive)      # the housing's own block on H
    Mb, Cb, Kb = (np.ascontiguousarray(np.asarray(x, float)[own]) for x in (b.M, b.C, b.K))
    rows = np.ix_(H, np.arange(model.n))
    K_HX = model.K[rows].copy()
    C_HX = model.C[rows].copy()
    K_HX[:, H] -= Kb
    C_HX[:, H] -= Cb
    S = np.vstack([r[:, H] for r in lay.seat_rows.values()])
    return Partition(R, H, Mb, Cb, Kb, np.ascontiguousarray(K_HX),
                     np.ascontiguousarray(C_HX), np.ascontiguousarray(S))


def interface_failure(t1: float, dt: float, relaxation: str, first: float, last: float,
                      exchanges: int) -> str:
    """Why a step's exchanges did not converge (both engines): the seat-motion residual's
    first and last sizes [m] over ``exchanges`` exchanges, and what to do about it."""
    rate = ((last / first) ** (1.0 / max(exchanges - 1, 1))
            if first > 0 and np.isfinite(last) else np.inf)
    why = (f"the rotor-housing interface did not converge in {exchanges} exchanges at "
           f"t = {t1:.9g} s (dt = {dt:.3g} s, {relaxation}): the seat-motion "
           f"residual went from {first:.3g} m to {last:.3g} m")
    if rate > 1.0:
        why += (f", growing x{rate:.3g} per exchange: the exchange diverges (bearings "
                "too stiff for the seats' inertia at this dt); use housing.coupling = "
                "'aitken' or 'condensed', or a smaller dt")
    else:
        why += f", shrinking x{rate:.3g} per exchange: raise max_interface_iterations"
    return why

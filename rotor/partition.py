"""A housed model split into its rotor and its housing (the partitioned couplings of
coupling/partitioned.py, in either engine; docs/numerics.md, "Rotor-housing coupling").

The housing's DOFs are the model's extra DOFs, after the shafts' (layout.extra0 on): the
rotor's rows R = 0..extra0-1, the housing's H = extra0..n-1.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Partition:
    """The matrices a partitioned exchange works with, C-ordered (numpy's products with
    them are then dgemv 'T', which the native kernel's exact mode calls too).

    n_rotor : the housing's first DOF (layout.extra0)
    Mb, Cb, Kb : the housing's own M [kg], C [N s/m], K [N/m] (n_h x n_h, per modal
        coordinate and seat DOF)
    K_HX, C_HX : what the rotor's bearings put on the housing's rows of K and C
        (n_h x n): their springs and dampers acting on the seats, the housing's block removed
    S : the seats' rows of the housing's DOFs (seat displacement [m] per coordinate,
        n_seat_rows x n_h), seat after seat
    """

    n_rotor: int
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
    H = lay.extra_indices
    b = model.block
    Mb, Cb, Kb = (np.ascontiguousarray(np.asarray(x, float)) for x in (b.M, b.C, b.K))
    rows = np.ix_(H, np.arange(model.n))
    K_HX = model.K[rows].copy()
    C_HX = model.C[rows].copy()
    K_HX[:, H] -= Kb
    C_HX[:, H] -= Cb
    S = np.vstack([r[:, H] for r in lay.seat_rows.values()])
    return Partition(lay.extra0, Mb, Cb, Kb, np.ascontiguousarray(K_HX),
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

"""Assembly of shafts and elements into one rotor model (paper Eqs. 20-21).

    M qdd + C qd + K q = f_c(q) + f_n(t, q, qd)

M, C and K hold the linear parts (shaft elements, disks, linear bearing and loss terms).
The nonlinear parts (gear impact, bilinear bearings, fan loss, motor, unbalance,
gyroscopic terms at the current speed) are runtime objects evaluated each iteration.

A :class:`LinearBlock` appends more linear DOFs after the shafts' ones (the coupling layer
uses it for the modal housing): its M, C, K go into the global matrices, and its seats
are where bearings attach (see :class:`rotor.layout.Layout`). The rotor knows nothing else
about what the block stands for.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .beam import beam_element, torsion_element
from .elements import Gyroscopic, Nonlinear
from .layout import Layout
from .shaft import Shaft, polar_moment


@dataclass(frozen=True)
class LinearBlock:
    """Linear DOFs appended after the shafts' ones.

    names : their DOF names; M, C, K : (n_b, n_b) matrices;
    seats : dict seat name -> (3, n_b) matrix giving the seat's global x, y, z translation.
    """

    names: tuple
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    seats: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.names)


@dataclass
class RotorModel:
    """The assembled model; plain arrays plus the nonlinear element objects."""

    layout: Layout
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    nonlinear: list[Nonlinear]
    reporters: list[Nonlinear]
    elements: list = field(default_factory=list)
    block: LinearBlock | None = None       # the appended linear DOFs, as given

    @property
    def n(self) -> int:
        return self.layout.n

    @property
    def dof_names(self) -> list[str]:
        return self.layout.names

    def initial_state(self):
        """q0 = 0 and v0 from each shaft's initial speed [rad/s]."""
        q0, v0 = np.zeros(self.n), np.zeros(self.n)
        for name, shaft in self.layout.shafts.items():
            v0[self.layout.shaft_torsion_indices(name)] = shaft.initial_speed
        return q0, v0

    def forces(self, t, q, v):
        """(f_c, f_n, states): nonlinear forces and the discrete state of each element."""
        f_c, f_n = np.zeros(self.n), np.zeros(self.n)
        states = tuple(e.evaluate(t, q, v, f_c, f_n) for e in self.nonlinear)
        return f_c, f_n, states

    def potential(self, q) -> float:
        """Elastic energy [J]: linear springs plus the nonlinear elements' potentials."""
        return 0.5 * q @ (self.K @ q) + sum(e.potential(q) for e in self.nonlinear)

    def signals(self, t, q, v, a) -> dict:
        out = {}
        for e in self.reporters:
            out.update(e.signals(t, q, v, a))
        return out

    def shaft_speeds(self, v) -> dict[str, float]:
        """Mean torsional speed of each shaft [rad/s]."""
        return {name: float(v[self.layout.shaft_torsion_indices(name)].mean())
                for name in self.layout.shafts}


def shaft_matrices(shaft: Shaft, layout: Layout):
    """Global M, K and gyroscopic G (per unit spin) of one shaft's elements."""
    n = layout.n
    M, K, G = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    d = layout.dofs[shaft.name]
    if not layout.torsion_only:
        for i in range(len(d.beam_x) - 1):
            L = d.beam_x[i + 1] - d.beam_x[i]
            Ke, Me, Ge = beam_element(shaft.E, shaft.G, shaft.rho, shaft.d_outer,
                                      shaft.d_inner, L, shaft.shear, shaft.nu)
            idx = np.arange(d.beam0 + 5 * i, d.beam0 + 5 * i + 10)
            M[np.ix_(idx, idx)] += Me
            K[np.ix_(idx, idx)] += Ke
            G[np.ix_(idx, idx)] += Ge
    J = polar_moment(shaft.d_outer, shaft.d_inner)
    tx = d.torsion_x
    if len(tx) == 1:   # rigid in torsion: the whole shaft's polar inertia on one DOF
        M[d.torsion0, d.torsion0] += shaft.rho * J * shaft.length
    for j in range(len(tx) - 1):
        Kt, Mt = torsion_element(shaft.G, shaft.rho, J, tx[j + 1] - tx[j])
        idx = np.arange(d.torsion0 + j, d.torsion0 + j + 2)
        M[np.ix_(idx, idx)] += Mt
        K[np.ix_(idx, idx)] += Kt
    return M, K, G


def assemble(shafts: list[Shaft], elements: list, torsion_only: bool = False,
             extra_stations=(), block: LinearBlock | None = None) -> RotorModel:
    """Mesh the shafts with nodes at every element's stations and assemble the model.

    ``elements`` are Disk, Bearing, Loss, Motor, GearPair objects (anything with
    ``stations``, ``add_linear`` and ``nonlinear``); ``extra_stations`` are more
    (shaft, station) pairs that need beam nodes, such as probes; ``block`` appends linear
    DOFs with seats for the bearings (see :class:`LinearBlock`).
    """
    attachments: dict[str, list[float]] = {s.name: [] for s in shafts}
    for e in elements:
        for shaft, s in e.stations():
            attachments[shaft].append(s)
    for shaft, s in extra_stations:
        attachments[shaft].append(s)
    if block is None:
        layout = Layout(shafts, attachments, torsion_only)
    else:
        layout = Layout(shafts, attachments, torsion_only, extra_dofs=block.names,
                        seats=block.seats)
    n = layout.n
    M, C, K = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    if block is not None:
        idx = np.ix_(layout.extra_indices, layout.extra_indices)
        M[idx] += block.M
        C[idx] += block.C
        K[idx] += block.K
    nonlinear, reporters = [], []
    for shaft in shafts:
        Ms, Ks, Gs = shaft_matrices(shaft, layout)
        M += Ms
        K += Ks
        C += shaft.beta * Ks
        if shaft.gyroscopic and not torsion_only:
            for e in elements:
                if hasattr(e, "gyroscopic") and e.shaft == shaft.name:
                    Gs = Gs + e.gyroscopic(layout)
            nonlinear.append(Gyroscopic(shaft.name, Gs, layout.shaft_torsion_indices(shaft.name)))
    for e in elements:
        e.add_linear(layout, M, C, K)
        nl = e.nonlinear(layout)
        if nl is not None:
            nonlinear.append(nl)
        rep = e.reporter(layout) if hasattr(e, "reporter") else None
        if rep is not None:
            reporters.append(rep)
    reporters = [e for e in nonlinear if type(e).signals is not Nonlinear.signals] + reporters
    return RotorModel(layout, M, C, K, nonlinear, reporters, list(elements), block)

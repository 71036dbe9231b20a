"""Where the rotor meets the housing: seat rows, sensor rows and the seats' residual flexibility.

A bearing seat is the patch of bore surface (centre, axis, radius, axial width) that holds a
bearing. Its translation is the area-weighted mean of the patch's displacement, an
RBE3-style distributing coupling: u_seat,k = W_k^T u with W_k = (1/A) int_patch e_k . v ds.
A seat force F_k is spread over the same patch as the load vector F_k W_k, so the seat rows
Phi_b = W^T Phi serve both ways. A rigid translation reads exactly 1 (W_k^T r_l = delta_kl).

On a shell (mid-surface) model the patch is the set of cells of the surface mesh on the
seat's cylinder (the boss's mid-surface, coaxial with the seat, nearest the bore's radius)
within the band, and the weights act on the displacement part of the shell's unknowns.

The residual flexibility [m/N] is the seats' static flexibility minus what the kept elastic
modes carry, sum_i Phi_b,i Phi_b,i^T / lambda_i. Free-free, the static problem is posed with
inertia relief: the load is balanced by rigid-body inertia forces and the rigid-body part of
the displacement is removed.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

from . import fem_compat as fc
from .eigen import Eigenpairs
from .errors import HousingCheckError, HousingInputError
from .solid import SolidModel

log = logging.getLogger(__name__)

STATIC_TOL = 1e-10          # ||K u - g|| / ||g|| aimed at by the static solves
STATIC_ACCEPT = 1e-7        # ... and the worst accepted
#: Facet quadrature degree for the seat band's indicator (a facet straddling the band's edge
#: is cut at the quadrature points: about 1/20 of its area at worst at degree 8)
BAND_QUADRATURE_DEGREE = 8


@dataclass
class SeatWeights:
    """W[3 j + k]: the weight vector of seat j, direction k (x, y, z), as PETSc Vecs."""

    names: tuple
    vectors: list
    areas: np.ndarray        # [m^2]
    n_facets: np.ndarray

    def rows(self, vecs) -> np.ndarray:
        """(3 n_seats, n_vectors) seat translations of the given vectors."""
        return np.array([[w.dot(x) for x in vecs] for w in self.vectors]).reshape(
            len(self.vectors), len(vecs))


def is_shell(model) -> bool:
    return getattr(model, "formulation", "solid") == "shell"


def rigid_translations(model):
    """Unit rigid translations x, y, z of a solid's or shell's model (or of a P2 vector
    space V): (Functions, their PETSc Vecs). Keep the Functions alive while the Vecs are
    used (the Vecs share their arrays)."""
    if is_shell(model):
        return model.translations()
    V = getattr(model, "V", model)
    funcs = []
    for k in range(3):
        r = fc.function(V)
        r.x.array.reshape(-1, 3)[:, k] = 1.0
        funcs.append(r)
    return funcs, [fc.petsc_vec(r) for r in funcs]


def seat_weights(solid: SolidModel, seats, mesh_size: float, cad: str = "") -> SeatWeights:
    """The RBE3-style weight vectors of every seat (collective).

    The patch is the bore surface inside the axial band |s| <= width/2. Mesh facets that
    straddle the band's edges count with the part of them inside it (the band indicator is
    integrated by a high-order facet quadrature), so the patch area does not jump with the
    mesh. W_k^T r_l = delta_kl holds exactly all the same: A is the same integral.
    """
    msh, V = solid.mesh, solid.V
    shell = is_shell(solid)
    fdim = msh.topology.dim if shell else msh.topology.dim - 1
    v = ufl.split(ufl.TestFunction(V))[0] if shell else ufl.TestFunction(V)
    x = ufl.SpatialCoordinate(msh)
    # constants, not numbers, so that one compiled form serves every seat
    e, c, a = (fc.constant(msh, np.zeros(3)) for _ in range(3))
    half_width = fc.constant(msh, 0.0)
    band = ufl.conditional(ufl.le(abs(ufl.dot(x - c, a)), half_width), 1.0, 0.0)
    vectors, areas, counts = [], [], []
    for seat in seats:
        if seat.group and shell:
            raise HousingInputError(f"{cad}: seat '{seat.name}': a seat given by a physical "
                                    "group is for solid housings; give a shell seat its "
                                    "centre, axis, radius and width")
        if seat.group:
            facets = solid.facet_tags.find(solid.surfaces[seat.group]).astype(np.int32)
        elif shell:
            facets = locate_seat_cells(msh, seat, solid.seat_radii.get(seat.name), mesh_size)
        else:
            facets = locate_seat_facets(msh, seat, mesh_size)
        tags = fc.meshtags(msh, fdim, facets, np.ones(len(facets), np.int32))
        ds = ufl.Measure("dx" if shell else "ds", domain=msh, subdomain_data=tags,
                         metadata={"quadrature_degree": BAND_QUADRATURE_DEGREE})
        c.value[:] = seat.center
        a.value[:] = np.asarray(seat.axis, float) / np.linalg.norm(seat.axis)
        # A group is the whole patch: the band then takes all of it.
        half_width.value = 1e30 if seat.group else seat.width / 2
        area = fc.assemble_scalar(fc.form(band * ds(1)), msh.comm)
        n = msh.comm.allreduce(len(facets), op=MPI.SUM)
        if area <= 0.0:
            where = (f"the mid-surface cylinder of radius {solid.seat_radii.get(seat.name)} m"
                     if shell else f"the bore of radius {seat.radius:g} m")
            raise HousingInputError(
                f"{cad}: seat '{seat.name}': no mesh {'cell' if shell else 'facet'} lies on "
                f"{where} about {seat.axis} through {seat.center} m")
        L = fc.form(band * ufl.inner(e, v) * ds(1))
        for k in range(3):
            e.value[:] = np.eye(3)[k]
            w = fc.assemble_vector(L)
            w.scale(1.0 / area)
            _zero_rows(w, solid.constrained_rows)   # a clamped node passes its load on
            vectors.append(w)
        areas.append(area)
        counts.append(n)
        radius = solid.seat_radii.get(seat.name) if shell else seat.radius
        log.info("seat %s: %d %s, area %.4g m^2 (2 pi r w = %.4g m^2)", seat.name, n,
                 "cells" if shell else "facets", area, 2 * np.pi * (radius or 0) * seat.width)
    return SeatWeights(tuple(s.name for s in seats), vectors, np.array(areas), np.array(counts))


def locate_seat_facets(msh, seat, mesh_size: float) -> np.ndarray:
    """Local boundary facets on the seat's bore that reach into its axial band: all
    vertices on the cylinder, the normal at right angles to the axis."""
    c = np.asarray(seat.center, float)
    a = np.asarray(seat.axis, float) / np.linalg.norm(seat.axis)
    tol = 1e-3 * seat.radius

    def on_cylinder(X):
        p = X.T - c
        s = p @ a
        rad = np.linalg.norm(p - np.outer(s, a), axis=1)
        return (np.abs(rad - seat.radius) < tol) & (np.abs(s) <= seat.width / 2 + mesh_size)

    fdim = msh.topology.dim - 1
    facets = fc.locate_entities_boundary(msh, fdim, on_cylinder)
    if len(facets) == 0:
        return facets.astype(np.int32)
    xyz = fc.entity_vertex_coordinates(msh, fdim, facets)
    s = (xyz - c) @ a
    n = np.cross(xyz[:, 1] - xyz[:, 0], xyz[:, 2] - xyz[:, 0])
    n /= np.linalg.norm(n, axis=1)[:, None]
    keep = (s.min(axis=1) < seat.width / 2) & (s.max(axis=1) > -seat.width / 2) \
        & (np.abs(n @ a) < 0.5)
    return facets[keep].astype(np.int32)


def locate_seat_cells(msh, seat, radius, mesh_size: float) -> np.ndarray:
    """Local cells of a surface mesh on the cylinder of ``radius`` [m] (the seat's
    mid-surface, found on the CAD model) about the seat's axis that reach into its axial
    band: all vertices on the cylinder, the normal at right angles to the axis."""
    if radius is None:
        return np.zeros(0, np.int32)
    c = np.asarray(seat.center, float)
    a = np.asarray(seat.axis, float) / np.linalg.norm(seat.axis)
    tol = 1e-3 * radius

    def on_cylinder(X):
        p = X.T - c
        s = p @ a
        rad = np.linalg.norm(p - np.outer(s, a), axis=1)
        return (np.abs(rad - radius) < tol) & (np.abs(s) <= seat.width / 2 + mesh_size)

    cells = fc.locate_entities(msh, 2, on_cylinder)
    cells = cells[cells < fc.n_owned_cells(msh)]    # each cell counted once over the ranks
    if len(cells) == 0:
        return cells.astype(np.int32)
    xyz = fc.entity_vertex_coordinates(msh, 2, cells)[:, :3]
    s = (xyz - c) @ a
    n = np.cross(xyz[:, 1] - xyz[:, 0], xyz[:, 2] - xyz[:, 0])
    n /= np.linalg.norm(n, axis=1)[:, None]
    keep = (s.min(axis=1) < seat.width / 2) & (s.max(axis=1) > -seat.width / 2) \
        & (np.abs(n @ a) < 0.5)
    return cells[keep].astype(np.int32)


@dataclass
class SensorPoints:
    """Where each sensor is evaluated: the point [m], this rank's cell holding it (-1 when
    another rank evaluates it), and how far it was moved onto the mesh [m]."""

    names: tuple
    points: np.ndarray
    cells: np.ndarray
    moved: np.ndarray


def locate_sensors(solid: SolidModel, sensors, mesh_size: float, cad: str = "") -> SensorPoints:
    """Find each sensor's cell (collective). A point just off the straight-sided mesh (on a
    curved surface, between the chords) moves to the nearest mesh vertex; one farther than
    ``mesh_size`` [m] from the housing is an error."""
    msh, comm = solid.mesh, solid.mesh.comm
    n_owned = fc.n_owned_cells(msh)
    where = np.zeros((len(sensors), 3))
    moved = np.zeros(len(sensors))
    cells = np.full(len(sensors), -1, np.int32)
    if is_shell(solid):
        return _locate_on_midsurface(solid, sensors, mesh_size, cad)
    for i, s in enumerate(sensors):
        p = np.asarray(s.position, float)
        cell = fc.colliding_cells(msh, p[None])[0]
        owner = comm.allreduce(comm.rank if 0 <= cell < n_owned else comm.size, op=MPI.MIN)
        if owner == comm.size:      # in no cell: the nearest vertex over all ranks
            X = msh.geometry.x
            d = np.linalg.norm(X - p, axis=1)
            j = int(np.argmin(d)) if len(d) else -1
            best, owner = comm.allreduce((d[j] if j >= 0 else np.inf, comm.rank), op=MPI.MINLOC)
            if best > mesh_size:
                raise HousingInputError(f"{cad}: sensor '{s.name}' at {tuple(p)} m is "
                                        f"{best:.3g} m from the housing")
            p = comm.bcast(X[j].copy() if comm.rank == owner else None, root=owner)
            cell = fc.colliding_cells(msh, p[None])[0] if comm.rank == owner else -1
            moved[i] = best
            log.info("sensor %s: evaluated at the nearest mesh vertex, %.3g m away", s.name,
                     best)
        where[i] = p
        if comm.rank == owner:
            cells[i] = cell
    return SensorPoints(tuple(s.name for s in sensors), where, cells, moved)


def _locate_on_midsurface(shell, sensors, mesh_size: float, cad: str) -> SensorPoints:
    """A shell's sensors go to the nearest point of the mid-surface mesh (a sensor on the
    outer skin is half a thickness away); one farther than ``mesh_size`` [m] is an error."""
    from .shell import closest_points_on_cells

    msh, comm = shell.mesh, shell.mesh.comm
    where = np.zeros((len(sensors), 3))
    moved = np.zeros(len(sensors))
    cells = np.full(len(sensors), -1, np.int32)
    for i, s in enumerate(sensors):
        p = np.asarray(s.position, float)
        d, cell, q = closest_points_on_cells(msh, p)
        best, owner = comm.allreduce((d, comm.rank), op=MPI.MINLOC)
        if best > mesh_size:
            raise HousingInputError(f"{cad}: sensor '{s.name}' at {tuple(p)} m is {best:.3g} m "
                                    "from the housing's mid-surface")
        where[i] = comm.bcast(q if comm.rank == owner else None, root=owner)
        moved[i] = best
        if comm.rank == owner:
            cells[i] = cell
        log.info("sensor %s: evaluated on the mid-surface, %.3g m away", s.name, best)
    return SensorPoints(tuple(s.name for s in sensors), where, cells, moved)


class DisplacementReader:
    """Reads the displacement field of a model's vectors: ``reader(x)`` is a Function on
    the P2 displacement space (ghosts up to date). For a solid that is the whole vector;
    for a shell, its displacement part."""

    def __init__(self, model):
        self.model = model
        self.shell = is_shell(model)
        self.u = fc.function(model.U if self.shell else model.V)
        self._target = None if self.shell else fc.petsc_vec(self.u)

    @property
    def space(self):
        return self.u.function_space

    def __call__(self, x):
        if self.shell:
            return self.model.displacement(x, out=self.u)
        x.copy(self._target)
        self.u.x.scatter_forward()
        return self.u


def sensor_rows(solid: SolidModel, located: SensorPoints, vecs) -> np.ndarray:
    """(n_sensors, 3, n_vectors) displacements of the given vectors at the sensors, by P2
    evaluation in the cell that holds each point (collective)."""
    read = DisplacementReader(solid)
    rows = np.zeros((len(located.names), 3, len(vecs)))
    mine = np.flatnonzero(located.cells >= 0)
    for m, x in enumerate(vecs):
        u = read(x)
        if len(mine):
            rows[mine, :, m] = u.eval(located.points[mine], located.cells[mine])
    return solid.mesh.comm.allreduce(rows, op=MPI.SUM)


def residual_flexibility(solid: SolidModel, weights: SeatWeights, pairs: Eigenpairs):
    """(G_res, G_static, info): seat flexibilities [m/N], 3 per seat, seat-major.

    G_static = W^T u_b with K u_b = W_b (free-free: inertia relief); G_res = G_static minus
    the kept elastic modes' sum Phi_b Phi_b^T / lambda.
    """
    W = weights.vectors
    nr = pairs.n_rigid
    if nr:
        solve = _inertia_relief_solver(solid, pairs)
    else:
        solve = _static_solver(solid)
    G = np.zeros((len(W), len(W)))
    sweeps, worst = [], 0.0
    for b, w in enumerate(W):
        u, n, rel = solve(w)
        G[:, b] = [wa.dot(u) for wa in W]
        u.destroy()
        sweeps.append(n)
        worst = max(worst, rel)
    asym = np.abs(G - G.T).max() / max(np.abs(G).max(), 1e-300)
    if asym > 1e-8:
        raise HousingCheckError(f"the seats' static flexibility is not symmetric (relative "
                                f"asymmetry {asym:.2e})")
    G = 0.5 * (G + G.T)
    el = slice(nr, len(pairs.eigenvalues))
    phi = weights.rows(pairs.vectors[el])
    G_modes = (phi / pairs.eigenvalues[el]) @ phi.T
    G_res = 0.5 * ((G - G_modes) + (G - G_modes).T)
    ev = np.linalg.eigvalsh(G_res) if len(G_res) else np.zeros(0)
    if len(ev) and ev.min() <= 0:
        log.warning("the residual flexibility is not positive definite (eigenvalues %.3g .. "
                    "%.3g m/N)", ev.min(), ev.max())
    info = {"static_asymmetry": float(asym), "static_residual_max": float(worst),
            "sweeps": sweeps, "eig_min_m_per_N": float(ev.min()) if len(ev) else None,
            "eig_max_m_per_N": float(ev.max()) if len(ev) else None,
            "inertia_relief": bool(nr)}
    return G_res, G, info


def _inertia_relief_solver(solid: SolidModel, pairs: Eigenpairs):
    """u = P K^+ P^T f with P = I - Phi_r Phi_r^T M, by the factor SLEPc already holds:
    (K - s M) u_{n+1} = g - s M u_n, then the rigid part is projected out. Each sweep shrinks
    the error of mode i by |s| / (lambda_i - s)."""
    K, M = solid.K, solid.M
    ksp, s = pairs.factor_solver(), pairs.shift
    rb = pairs.vectors[:pairs.n_rigid]
    Mrb = []
    for x in rb:
        y = M.createVecRight()
        M.mult(x, y)
        Mrb.append(y)

    def solve(f):
        g = f.copy()
        for x, y in zip(rb, Mrb):
            g.axpy(-x.dot(f), y)            # self-equilibrated: P^T f
        gn = g.norm()
        u, rhs, tmp = g.duplicate(), g.duplicate(), g.duplicate()
        u.set(0.0)
        prev, rel = np.inf, np.inf
        for n in range(1, 40):
            M.mult(u, tmp)
            g.copy(rhs)
            rhs.axpy(-s, tmp)
            ksp.solve(rhs, u)
            for x, y in zip(rb, Mrb):
                u.axpy(-y.dot(u), x)        # remove the rigid-body part
            K.mult(u, tmp)
            tmp.axpy(-1.0, g)
            rel = tmp.norm() / gn
            if rel < STATIC_TOL or rel > 0.5 * prev:   # converged, or at round-off
                break
            prev = rel
        for v in (g, rhs, tmp):
            v.destroy()
        if rel > STATIC_ACCEPT:
            raise HousingCheckError(f"inertia-relief static solve did not converge: "
                                    f"||K u - g|| / ||g|| = {rel:.2e}")
        return u, n, rel
    return solve


def _static_solver(solid: SolidModel):
    """Plain K u = f for a supported housing (MUMPS Cholesky of K)."""
    K = solid.K
    ksp = PETSc.KSP().create(K.getComm())
    ksp.setOperators(K)
    ksp.setType(PETSc.KSP.Type.PREONLY)
    ksp.getPC().setType(PETSc.PC.Type.CHOLESKY)
    ksp.getPC().setFactorSolverType("mumps")

    def solve(f):
        u, r = f.duplicate(), f.duplicate()
        ksp.solve(f, u)
        K.mult(u, r)
        r.axpy(-1.0, f)
        rel = r.norm() / f.norm()
        r.destroy()
        if rel > STATIC_ACCEPT:
            raise HousingCheckError(f"static solve for the seats' flexibility failed: "
                                    f"||K u - f|| / ||f|| = {rel:.2e}")
        return u, 1, rel
    return solve


def _zero_rows(w, rows) -> None:
    """Zero this rank's owned entries ``rows`` (global indices) of ``w`` (collective)."""
    w.setValues(rows, np.zeros(len(rows)), addv=PETSc.InsertMode.INSERT_VALUES)
    w.assemble()

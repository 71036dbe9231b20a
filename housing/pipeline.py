"""CAD -> gmsh mesh -> dolfinx K, M -> SLEPc modes -> seat and sensor rows -> ModesData.

>>> data, report = compute_modes(request)            # serial or under mpirun
>>> K, M, info = assemble_matrices(request)          # scipy CSR, for a benchmark

gmsh runs on rank 0; dolfinx distributes the mesh over the communicator; everything after
that is collective, and the results are gathered to rank 0, whose ModesData is the whole
housing (the other ranks get None). The stages, in order, and what each one checks:

1. ``mesh``: import, units, heal, fragment, name, mesh (cad.py; Jacobian signs, or for a
   shell triangle quality and connectedness);
2. ``distribute``: the mesh to dolfinx;
3. ``assemble``: K and M (solid.py, or shell.py for ``formulation = "shell"``), seat
   patches and sensor cells (seats.py);
4. ``eigensolve``: SLEPc (eigen.py; residual of every pair);
5. ``checks``: rigid-body modes and effective masses (free-free: six, summing to the mass);
6. ``seats``: Phi_b, Phi_s, residual flexibility (seats.py; W^T r = I);
7. ``gather``: mode shapes at the mesh vertices, to rank 0.
"""
from __future__ import annotations

import contextlib
import logging
import time

import numpy as np
from mpi4py import MPI

from . import fem_compat as fc
from .cad import MeshedModel, mesh_cad
from .gmsh_session import gmsh_session
from .eigen import Eigenpairs, participation_factors, solve_modes
from .modes_file import ModesData
from .errors import HousingCheckError, HousingInputError
from .request import ModesRequest, request_provenance, require_supported
from .seats import (DisplacementReader, locate_sensors, residual_flexibility,
                    rigid_translations, seat_weights, sensor_rows)
from .solid import SolidModel, build_solid

log = logging.getLogger(__name__)

N_RIGID_FREE = 6
MASS_TOL = 1e-3             # effective masses over the rigid modes vs the total mass
WTR_TOL = 1e-10             # a rigid translation read at a seat: |W^T r - I|


class _Stages:
    """Wall time per stage; ``progress(stage, seconds)`` on rank 0 after each one."""

    def __init__(self, progress, comm):
        self.progress, self.comm = progress, comm
        self.seconds = {}
        self._t = time.perf_counter()

    def done(self, name: str) -> None:
        now = time.perf_counter()
        self.seconds[name] = now - self._t
        self._t = now
        log.info("stage %s: %.2f s", name, self.seconds[name])
        if self.progress is not None and self.comm.rank == 0:
            self.progress(name, self.seconds[name])


def compute_modes(req: ModesRequest, progress=None, comm=None):
    """The housing's modes for ``req``: (ModesData on rank 0 / None elsewhere, report).

    ``progress(stage, seconds)`` is called on rank 0 after each stage. The report (the same
    on every rank) holds the stage times, sizes, the rigid-body checks and the residuals.
    """
    require_supported(req)
    comm = comm or MPI.COMM_WORLD
    n_modes = req.effective_n_modes
    if req.free_free and n_modes is not None and n_modes <= N_RIGID_FREE:
        raise HousingInputError(f"n_modes = {n_modes}: a free-free housing has "
                                f"{N_RIGID_FREE} rigid-body modes; ask for more than that")
    stages = _Stages(progress, comm)
    with fc.quiet_jit():
        model, msh, cell_tags, facet_tags = _distributed_mesh(req, comm, stages)
        solid = build_model(msh, cell_tags, facet_tags, model, req)
        # the seats and sensors are found before the solve, so that a wrong one fails early
        weights = seat_weights(solid, req.seats, req.mesh_size, req.cad)
        sensors = locate_sensors(solid, req.sensors, req.mesh_size, req.cad)
        stages.done("assemble")
        pairs = solve_modes(solid.K, solid.M, n_modes=n_modes, f_max_hz=req.f_max_hz)
        stages.done("eigensolve")
        checks, modal_masses = _check_modes(req, solid, pairs)
        stages.done("checks")
        rows = _coupling_rows(req, solid, weights, sensors, pairs)
        stages.done("seats")
        points, cells, shapes = gather_mode_shapes(solid, pairs.vectors)
        stages.done("gather")
    report = _report(comm, stages, model, solid, pairs, checks, weights, sensors, rows)
    data = None
    if comm.rank == 0:
        freqs = pairs.frequencies_hz.copy()
        freqs[:pairs.n_rigid] = 0.0          # rigid-body modes: exactly zero by physics
        data = ModesData(
            frequencies_hz=freqs, modal_masses_kg=modal_masses,
            damping_ratios=np.full(len(freqs), float(req.damping_ratio)),
            seat_names=weights.names,
            phi_seats=rows["phi_b"].reshape(len(weights.names), 3, len(freqs)),
            residual_flexibility_m_per_N=rows["G_res"], sensor_names=sensors.names,
            phi_sensors=rows["phi_s"], points=points, cells=cells, cell_type=model.cell_type,
            mode_shapes=shapes, n_rigid_modes=pairs.n_rigid,
            total_mass_kg=float(solid.total_mass), provenance=request_provenance(req))
    _release(pairs, weights, solid)
    return data, report


def assemble_matrices(req: ModesRequest):
    """K [N/m] and M [kg] of ``req`` as scipy CSR matrices, on this process alone.

    Clamped DOFs are removed (so M is positive definite). ``info`` has the sizes, the total
    mass, the number of rigid-body modes to expect and the stage times.
    """
    import scipy.sparse as sp

    require_supported(req)
    comm = MPI.COMM_SELF
    stages = _Stages(None, comm)
    with fc.quiet_jit():
        model, msh, cell_tags, facet_tags = _distributed_mesh(req, comm, stages)
        solid = build_model(msh, cell_tags, facet_tags, model, req)
        stages.done("assemble")
    mats = []
    for A in (solid.K, solid.M):
        ai, aj, av = A.getValuesCSR()
        mats.append(sp.csr_matrix((av, aj, ai), shape=A.getSize()))
    free = np.setdiff1d(np.arange(mats[0].shape[0]), solid.constrained_rows)
    K, M = (A[free][:, free].tocsr() for A in mats)
    info = {"n_dofs": int(K.shape[0]), "n_constrained_dofs": int(solid.n_constrained),
            "n_cells": model.n_cells, "n_vertices": model.n_nodes,
            "total_mass_kg": solid.total_mass,
            "n_rigid_expected": N_RIGID_FREE if req.free_free else 0,
            "stages_s": dict(stages.seconds)}
    solid.K.destroy()
    solid.M.destroy()
    return K, M, info


def build_model(msh, cell_tags, facet_tags, model: MeshedModel, req: ModesRequest):
    """The assembled solid (P2 tetrahedra) or shell (mid-surface) model of ``req``."""
    if req.formulation == "shell":
        from .shell import build_shell

        return build_shell(msh, cell_tags, facet_tags, model, req)
    return build_solid(msh, cell_tags, facet_tags, model, req)


# ----------------------------------------------------------------------------- stages
def _distributed_mesh(req: ModesRequest, comm, stages: _Stages):
    """Mesh on rank 0 with gmsh, then hand it to dolfinx on every rank."""
    root = comm.rank == 0
    with (gmsh_session() if root else contextlib.nullcontext()) as gmsh:
        model, error = None, None
        if root:
            try:
                model = mesh_cad(req.cad, req.mesh_size, req.effective_seat_mesh_size,
                                 req.seats, formulation=req.formulation)
            except Exception as exc:        # every rank must learn of it, not just rank 0
                error = exc
        if comm.size > 1:
            error = comm.bcast(error, root=0)
        if error is not None:
            raise error
        model: MeshedModel = comm.bcast(model, root=0) if comm.size > 1 else model
        stages.done("mesh")
        msh, cell_tags, facet_tags = fc.model_to_mesh(gmsh.model if root else None, comm, 0)
    stages.done("distribute")
    return model, msh, cell_tags, facet_tags


def _check_modes(req: ModesRequest, solid: SolidModel, pairs: Eigenpairs):
    """Rigid-body count, effective masses and elastic positivity; fail loudly. Returns the
    checks (for the report) and the modal masses x^T M x [kg]."""
    M = solid.M
    funcs, r = rigid_translations(solid)
    nr = pairs.n_rigid
    q = participation_factors(M, pairs.vectors[:nr], r)
    meff = q ** 2
    rMr = []
    for rk in r:
        y = M.createVecRight()
        M.mult(rk, y)
        rMr.append(rk.dot(y))
        y.destroy()
    del funcs
    lams = pairs.eigenvalues
    mm = []
    y = M.createVecRight()
    for x in pairs.vectors:
        M.mult(x, y)
        mm.append(x.dot(y))
    y.destroy()
    sums = meff.sum(axis=0) if nr else np.zeros(3)
    rel = np.abs(sums / solid.total_mass - 1.0)
    out = {"n_rigid": nr, "rigid_eigenvalues": lams[:nr].tolist(),
           "first_elastic_eigenvalue": float(lams[nr]) if nr < len(lams) else None,
           "participation_factors": q.tolist(),
           "effective_mass_sums_kg": sums.tolist(), "effective_mass_rel_error": rel.tolist(),
           "rMr_kg": [float(v) for v in rMr]}
    if req.free_free:
        if nr != N_RIGID_FREE:
            raise HousingCheckError(
                f"{req.cad}: a free-free housing must have {N_RIGID_FREE} rigid-body modes "
                f"near zero; found {nr} (lowest eigenvalues {np.round(lams[:8], 3).tolist()} "
                "rad^2/s^2). Is the model one connected solid, and the mesh valid?")
        if rel.max() > MASS_TOL:
            raise HousingCheckError(
                f"{req.cad}: the rigid-body modes' effective masses {sums.tolist()} kg do not "
                f"sum to the total mass {solid.total_mass:.6g} kg (x, y, z relative errors "
                f"{rel.tolist()}; tolerance {MASS_TOL:g})")
    if np.any(lams[nr:] <= 0):
        raise HousingCheckError(f"{req.cad}: elastic eigenvalues <= 0 "
                                f"({lams[nr:][lams[nr:] <= 0].tolist()}): K is not positive "
                                "semi-definite (inverted elements?)")
    return out, np.asarray(mm)


def _coupling_rows(req, solid, weights, sensors, pairs) -> dict:
    """Seat rows Phi_b (3 n_seats, n_modes), sensor rows Phi_s (n_sensors, 3, n_modes),
    the residual flexibility G_res and the static one; W^T r = I is checked first."""
    funcs, r = rigid_translations(solid)
    dev = 0.0
    if weights.vectors:
        wr = weights.rows(r).reshape(len(weights.names), 3, 3)
        dev = float(np.abs(wr - np.eye(3)).max())
    del funcs
    if dev > WTR_TOL:
        raise HousingCheckError(f"{req.cad}: the seat weights do not reproduce a rigid "
                                f"translation (max |W^T r - I| = {dev:.2e})")
    out = {"phi_b": weights.rows(pairs.vectors), "WTr_max_deviation": dev,
           "phi_s": sensor_rows(solid, sensors, pairs.vectors),
           "G_res": np.zeros((0, 0)), "G_static": np.zeros((0, 0)), "flex": {}}
    if weights.vectors:
        out["G_res"], out["G_static"], out["flex"] = residual_flexibility(solid, weights, pairs)
    return out


def _report(comm, stages, model, solid, pairs, checks, weights, sensors, rows) -> dict:
    """What was computed and how well, as JSON-able data."""
    return {
        "stages_s": dict(stages.seconds),
        "n_processes": comm.size,
        "formulation": getattr(solid, "formulation", "solid"),
        "n_cells": int(model.n_cells), "n_vertices": int(model.n_nodes),
        "n_dofs": int(solid.n_dofs), "n_constrained_dofs": int(solid.n_constrained),
        "mesh": {"bbox_m": list(model.bbox), "min_jacobian_ratio": model.min_jacobian_ratio,
                 "volumes": model.volumes, "seat_faces": model.seat_faces,
                 "seat_radii_m": dict(model.seat_radii),
                 **{k: v for k, v in model.info.items() if k != "bbox"}},
        "total_mass_kg": solid.total_mass, "structural_mass_kg": solid.structural_mass,
        "added_masses": solid.added_masses,
        "eigen": {"shift": pairs.shift, "n_converged": pairs.n_converged,
                  "solves": pairs.solves, "seconds": pairs.seconds,
                  "eigenvalues": pairs.eigenvalues.tolist(),
                  "frequencies_hz_raw": pairs.frequencies_hz.tolist(),
                  "backward_error_max": float(np.max(pairs.backward_errors, initial=0.0)),
                  "residual_max": float(np.max(pairs.residuals, initial=0.0)),
                  "residuals": pairs.residuals.tolist(),
                  "residual_floors": pairs.residual_floors.tolist()},
        "rigid_body": checks,
        "seats": {"names": list(weights.names), "areas_m2": weights.areas.tolist(),
                  "n_facets": weights.n_facets.tolist(),
                  "WTr_max_deviation": rows["WTr_max_deviation"], **rows["flex"],
                  "static_flexibility_m_per_N": rows["G_static"].tolist()},
        "sensors": {"names": list(sensors.names), "moved_to_vertex_m": sensors.moved.tolist()},
    }


def gather_mode_shapes(solid: SolidModel, vecs):
    """(points (N, 3) [m], cells (C, 4 or 3), shapes (n_modes, N, 3)) on rank 0, the P2
    displacements at the mesh vertices (a shell's rotations are left out); the points in
    gmsh's node order and the cells in gmsh's element order, whatever the number of
    processes. Other ranks get Nones."""
    msh, comm = solid.mesh, solid.mesh.comm
    read = DisplacementReader(solid)
    nv = msh.topology.dim + 1             # vertices per tetrahedron or triangle
    gdm = fc.geometry_dofmap(msh)[:, :nv]
    cdofs = fc.cell_dofs(read.space)[:, :nv]   # P2: the first dofs sit at the vertices
    vertex_dof = np.empty(len(msh.geometry.x), np.int64)
    vertex_dof[gdm.ravel()] = cdofs.ravel()
    node_ids = fc.input_node_indices(msh)
    n_owned = fc.n_owned_cells(msh)
    cell_ids = fc.original_cell_indices(msh)[:n_owned]
    cells = node_ids[gdm[:n_owned]]
    values = np.zeros((len(vecs), len(node_ids), 3))
    for m, x in enumerate(vecs):
        u = read(x)
        values[m] = u.x.array.reshape(-1, 3)[vertex_dof]
    parts = comm.gather((node_ids, msh.geometry.x[:, :3].copy(), values, cell_ids, cells), root=0)
    if comm.rank != 0:
        return None, None, None
    ids = np.unique(np.concatenate([p[0] for p in parts]))
    points = np.zeros((len(ids), 3))
    shapes = np.zeros((len(vecs), len(ids), 3))
    for nid, X, vals, _, _ in parts:
        pos = np.searchsorted(ids, nid)
        points[pos] = X
        shapes[:, pos] = vals
    order = np.argsort(np.concatenate([p[3] for p in parts]), kind="stable")
    cells = np.searchsorted(ids, np.concatenate([p[4] for p in parts])[order])
    return points, cells.astype(np.int64), shapes


def _release(pairs: Eigenpairs, weights, solid: SolidModel) -> None:
    """PETSc objects are freed explicitly: their destructors run at no defined time."""
    for v in list(pairs.vectors) + list(weights.vectors):
        v.destroy()
    pairs.eps.destroy()
    solid.K.destroy()
    solid.M.destroy()

"""Linear elasticity of the housing solid: P2 displacements on straight-sided tetrahedra.

Stiffness K [N/m] and consistent mass M [kg] as PETSc matrices, a material per physical
volume, non-structural mass spread over a region (the stator: mass, no stiffness), and
either a clamp on a named physical group (surface, curve or point; all or some displacement
components) or no support at all (free-free).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import ufl
from petsc4py import PETSc

from . import fem_compat as fc
from .cad import MeshedModel
from .errors import HousingInputError
from .request import ModesRequest

log = logging.getLogger(__name__)

DEGREE = 2
_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass
class SolidModel:
    """The assembled solid. ``K`` [N/m] and ``M`` [kg] act on the P2 space ``V`` (3 DOFs per
    node, node-major); ``constrained_rows`` are this rank's owned global rows held by the
    clamp (K has 1, M 0 on their diagonal, so they go to infinite eigenvalues)."""

    mesh: object
    cell_tags: object
    facet_tags: object
    V: object
    K: object
    M: object
    total_mass: float
    structural_mass: float
    added_masses: dict
    constrained_rows: np.ndarray
    n_constrained: int
    keep: list = field(default_factory=list)   # Functions that PETSc objects point into
    surfaces: dict = field(default_factory=dict)   # physical surface name -> facet tag

    @property
    def n_dofs(self) -> int:
        im = self.V.dofmap.index_map
        return im.size_global * self.V.dofmap.index_map_bs


def build_solid(msh, cell_tags, facet_tags, model: MeshedModel, req: ModesRequest) -> SolidModel:
    """Assemble K and M for ``req`` on the distributed mesh (collective)."""
    comm = msh.comm
    Q = fc.dg0_space(msh)
    qdof = fc.cell_dofs(Q)[:, 0]
    E, nu, rho, rho_added = (fc.function(Q) for _ in range(4))
    _assign_materials(req, model, cell_tags, qdof, E, nu, rho)
    added = add_masses(req, model, msh, cell_tags, qdof, Q, rho_added)
    for f in (E, nu, rho, rho_added):
        f.x.scatter_forward()

    V = fc.vector_space(msh, DEGREE)
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    mu = E / (2 * (1 + nu))
    lmbda = E * nu / ((1 + nu) * (1 - 2 * nu))

    def eps(w):
        return ufl.sym(ufl.grad(w))

    def sigma(w):
        return 2 * mu * eps(w) + lmbda * ufl.tr(eps(w)) * ufl.Identity(3)

    K = fc.assemble_matrix(fc.form(ufl.inner(sigma(u), eps(v)) * ufl.dx))
    M = fc.assemble_matrix(fc.form((rho + rho_added) * ufl.inner(u, v) * ufl.dx))
    structural = fc.assemble_scalar(fc.form(rho * ufl.dx), comm)
    total = fc.assemble_scalar(fc.form((rho + rho_added) * ufl.dx), comm)

    rows = [np.zeros(0, PETSc.IntType)]
    for sup in req.all_supports:
        r = _support_rows(req.cad, sup, model, msh, facet_tags, V)
        if comm.allreduce(len(r)) == 0:
            raise HousingInputError(f"{req.cad}: support region '{sup.region}' holds no node")
        rows.append(r)
    rows = np.unique(np.concatenate(rows)).astype(PETSc.IntType)
    n_constrained = comm.allreduce(len(rows))
    K.zeroRowsColumns(rows, diag=1.0)
    M.zeroRowsColumns(rows, diag=0.0)
    for A in (K, M):
        A.setOption(A.Option.SYMMETRIC, True)
    log.info("P2 solid: %d DOF, mass %.6g kg (structure %.6g kg), %d constrained DOF",
             V.dofmap.index_map.size_global * 3, total, structural, n_constrained)
    return SolidModel(mesh=msh, cell_tags=cell_tags, facet_tags=facet_tags, V=V, K=K, M=M,
                      total_mass=total, structural_mass=structural, added_masses=added,
                      constrained_rows=rows, n_constrained=n_constrained,
                      keep=[E, nu, rho, rho_added], surfaces=dict(model.surfaces))


def _assign_materials(req, model, cell_tags, qdof, E, nu, rho) -> None:
    named = [m for m in req.materials if m.volume != "*"]
    rest = [m for m in req.materials if m.volume == "*"]
    unknown = [m.volume for m in named if m.volume not in model.volumes]
    if unknown:
        raise HousingInputError(f"{req.cad}: materials name volumes {unknown} that the model "
                                f"does not have; its volumes: {sorted(model.volumes)}")
    given = {m.volume: m for m in named}
    for vol, tag in model.volumes.items():
        mat = given.get(vol, rest[0] if rest else None)
        if mat is None:
            raise HousingInputError(f"{req.cad}: volume '{vol}' has no material; give one "
                                    "for it, or one for volume '*'")
        d = qdof[cell_tags.find(tag)]
        E.x.array[d], nu.x.array[d], rho.x.array[d] = mat.E, mat.nu, mat.rho


def add_masses(req, model, msh, cell_tags, qdof, Q, rho_added, region: str = "volume",
               measure: str = "volume") -> dict:
    """Spread each added mass uniformly over the measure (volume of a solid [m^3], area of
    a shell [m^2]) of its carrying cells: the cells of its region whose centroids lie in
    its box. Adds to the DG0 ``rho_added`` [kg/m^3 or kg/m^2] and reports each mass."""
    out = {}
    if not req.added_masses:
        return out
    n_cells = len(qdof)
    mid = fc.compute_midpoints(msh, msh.topology.dim, np.arange(n_cells, dtype=np.int32))
    for am in req.added_masses:
        if am.volume == "*":
            cells = np.arange(n_cells, dtype=np.int32)
        elif am.volume in model.volumes:
            cells = cell_tags.find(model.volumes[am.volume])
        else:
            raise HousingInputError(f"{req.cad}: added mass '{am.name}': no {region} "
                                    f"'{am.volume}'; the model's {region}s: "
                                    f"{sorted(model.volumes)}")
        inside = np.all((mid[cells] >= am.box_min) & (mid[cells] <= am.box_max), axis=1)
        indicator = fc.function(Q)
        indicator.x.array[qdof[cells[inside]]] = 1.0
        indicator.x.scatter_forward()
        size = fc.assemble_scalar(fc.form(indicator * ufl.dx), msh.comm)
        if size <= 0.0:
            raise HousingInputError(
                f"{req.cad}: added mass '{am.name}': no cell of {region} '{am.volume}' has "
                f"its centroid in the box {am.box_min}..{am.box_max} m")
        rho_added.x.array[:] += indicator.x.array * (am.mass / size)
        unit = "m3" if measure == "volume" else "m2"
        out[am.name] = {"mass_kg": am.mass, f"{measure}_{unit}": size,
                        f"mass_per_{measure}_kg_per_{unit}": am.mass / size}
    return out


def _support_rows(cad, sup, model, msh, facet_tags, V) -> np.ndarray:
    """Owned global rows of the DOFs that the Support ``sup`` holds."""
    name = sup.region
    X = V.tabulate_dof_coordinates()
    tol = 1e-9 * model.extent
    if name in model.surfaces:
        nodes = fc.locate_node_dofs_topological(V, msh.topology.dim - 1,
                                                facet_tags.find(model.surfaces[name]))
    elif name in model.curves:
        nodes = np.flatnonzero(_on_segments(X, model.curves[name], tol))
    elif name in model.points:
        P = model.points[name]
        d = np.min(np.linalg.norm(X[:, None, :] - P[None, :, :], axis=2), axis=1)
        nodes = np.flatnonzero(d < tol)
    else:
        raise HousingInputError(
            f"{cad}: support region '{name}' is not a physical group of the model; its "
            f"surfaces: {sorted(model.surfaces)}, curves: {sorted(model.curves)}, "
            f"points: {sorted(model.points)}")
    im = V.dofmap.index_map
    nodes = np.asarray(nodes, np.int64)
    nodes = nodes[nodes < im.size_local]            # each owner sets its own rows
    first = im.local_range[0]
    comps = [_AXES[c] for c in sup.directions]
    rows = ((first + nodes)[:, None] * 3 + np.array(comps)[None, :]).ravel()
    return np.sort(rows).astype(PETSc.IntType)


def _on_segments(X: np.ndarray, segs: np.ndarray, tol: float) -> np.ndarray:
    """Which points X (n, 3) lie on any segment (m, 2, 3), within ``tol`` [m]."""
    hit = np.zeros(len(X), bool)
    lo = np.minimum(segs[:, 0], segs[:, 1]).min(axis=0) - tol
    hi = np.maximum(segs[:, 0], segs[:, 1]).max(axis=0) + tol
    near = np.flatnonzero(np.all((X >= lo) & (X <= hi), axis=1))
    for a, b in segs:
        ab = b - a
        t = np.clip((X[near] - a) @ ab / (ab @ ab), 0.0, 1.0)
        d = np.linalg.norm(X[near] - (a + t[:, None] * ab), axis=1)
        hit[near[d < tol]] = True
    return hit

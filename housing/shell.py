"""Reissner-Mindlin shell of a housing's mid-surface: flat triangles, P2 displacements and
Crouzeix-Raviart rotations, a local frame per cell.

The unknowns are the displacement u (P2, 3 global components) and the rotation vector
theta (CR, 3 global components, one per edge midpoint), so faces meeting at any angle, and
three or more faces along one line (ribs, flanges), need nothing special. Each flat cell has
an orthonormal frame (e1, e2 tangent, e3 normal; DG0). With G = grad u (the 3 x 3 surface
gradient) and beta = theta x e3 (the change of the director), in that frame:

    membrane   eps_ab   = sym(e_a . G e_b)
    bending    kappa_ab = sym(e_a . grad(beta) e_b)
    shear      gamma_a  = e3 . G e_a + e_a . beta
    drilling   d        = (e2 . G e1 - e1 . G e2) / 2 - theta . e3

and the strain energy density per unit area is

    h C:eps eps + h^3/12 C:kappa kappa + 5/6 G h gamma.gamma + alpha E h^3 / h_K^2 d^2

with C plane stress, G = E / 2 (1 + nu), h the thickness and h_K the cell's longest edge.
The drilling term ties the rotation about the normal, which the shell otherwise leaves
free, to the in-plane rotation of the displacement field (alpha = DRILLING_FACTOR: 1 to
100 is a plateau; much smaller values soften faceted curved shells). All four strains vanish
for a rigid motion u = a + w x X, theta = w, so a free-free shell has six exact rigid-body
modes. The consistent mass is rho h u.u + rho h^3/12 theta.theta (rotary inertia), plus the
added masses as mass per unit area on u.

Supports: the clamp (``ModesRequest.clamped``) holds u and theta; a partial Support holds
the displacement components it names (theta stays free: a simple support). Regions are
physical curves (mesh edges), points (mesh vertices; CR rotations have no vertex dofs, so a
clamped point holds u only) or physical surfaces (every dof of their cells).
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
from .request import ModesRequest, Support
from .solid import _on_segments, add_masses

log = logging.getLogger(__name__)

#: alpha of the drilling stiffness alpha E h^3 / h_K^2 (see the module docstring)
DRILLING_FACTOR = 1.0
#: Reissner-Mindlin shear correction factor
SHEAR_CORRECTION = 5.0 / 6.0
_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass
class ShellModel:
    """The assembled shell. ``K`` [N/m, N m/rad] and ``M`` [kg, kg m^2] act on the mixed
    space ``V`` (displacements, sub-space 0, and rotations, sub-space 1). ``U`` is the
    displacement space on its own (P2, 3 components per node) and ``u_parent`` maps its
    local dofs (unrolled) to V's: what the seats, sensors and mode shapes read.
    ``constrained_rows`` are this rank's owned global rows held by the supports."""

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
    U: object
    u_parent: np.ndarray
    seat_radii: dict
    area: float
    keep: list = field(default_factory=list)
    formulation: str = "shell"

    @property
    def n_dofs(self) -> int:
        im = self.V.dofmap.index_map
        return im.size_global * self.V.dofmap.index_map_bs

    def displacement(self, x, out=None):
        """The displacement part of the vector ``x`` (a PETSc Vec on V) as a Function on U
        (ghosts up to date)."""
        w = fc.function(self.V)
        x.copy(fc.petsc_vec(w))
        w.x.scatter_forward()
        out = out if out is not None else fc.function(self.U)
        out.x.array[:] = w.x.array[self.u_parent]
        return out

    def translations(self):
        """Unit rigid translations x, y, z on V (u = e_k, theta = 0): (Functions, Vecs)."""
        U0, parent = fc.collapse(self.V.sub(0))
        funcs = []
        for k in range(3):
            r = fc.function(self.V)
            r.x.array[parent.reshape(-1, 3)[:, k]] = 1.0
            funcs.append(r)
        return funcs, [fc.petsc_vec(r) for r in funcs]

    def rigid_body_vectors(self):
        """The six rigid motions (x, y, z translations, rotations about x, y, z through the
        origin): u = a + w x X, theta = w, as (Functions, Vecs)."""
        U0, pu = fc.collapse(self.V.sub(0))
        T0, pt = fc.collapse(self.V.sub(1))
        Xu = U0.tabulate_dof_coordinates()
        funcs = []
        for k in range(6):
            a, w = np.zeros(3), np.zeros(3)
            (a if k < 3 else w)[k % 3] = 1.0
            r = fc.function(self.V)
            r.x.array[pu] = (a + np.cross(w, Xu)).ravel()
            r.x.array[pt] = np.tile(w, len(pt) // 3)
            funcs.append(r)
        return funcs, [fc.petsc_vec(r) for r in funcs]


def build_shell(msh, cell_tags, facet_tags, model: MeshedModel, req: ModesRequest) -> ShellModel:
    """Assemble K and M of the shell for ``req`` on the distributed surface mesh
    (collective)."""
    comm = msh.comm
    if msh.topology.dim != 2:
        raise HousingInputError(f"{req.cad}: the shell formulation needs a surface mesh")
    Q = fc.dg0_space(msh)
    qdof = fc.cell_dofs(Q)[:, 0]
    E, nu, rho, h, rho_added = (fc.function(Q) for _ in range(5))
    _assign_materials(req, model, cell_tags, qdof, E, nu, rho, h)
    (e1, e2, e3), h_cell = cell_frames(msh)
    added = add_masses(req, model, msh, cell_tags, qdof, Q, rho_added, region="surface",
                       measure="area")
    for f in (E, nu, rho, h, rho_added):
        f.x.scatter_forward()

    W = fc.shell_space(msh)
    k_form, m_form = shell_forms(W, (e1, e2, e3), h_cell, E, nu, rho, h, rho_added)
    K = fc.assemble_matrix(fc.form(k_form))
    M = fc.assemble_matrix(fc.form(m_form))
    structural = fc.assemble_scalar(fc.form(rho * h * ufl.dx), comm)
    total = fc.assemble_scalar(fc.form((rho * h + rho_added) * ufl.dx), comm)
    area = fc.assemble_scalar(fc.form(fc.constant(msh, 1.0) * ufl.dx), comm)

    rows = [np.zeros(0, PETSc.IntType)]
    supports = [(Support(req.clamped), True)] if req.clamped else []
    supports += [(s, False) for s in req.supports]
    for sup, rotations in supports:
        r = _support_rows(req.cad, sup, rotations, model, msh, cell_tags, facet_tags, W)
        if comm.allreduce(len(r)) == 0:
            raise HousingInputError(f"{req.cad}: support region '{sup.region}' holds no node")
        rows.append(r)
    rows = np.unique(np.concatenate(rows)).astype(PETSc.IntType)
    n_constrained = comm.allreduce(len(rows))
    K.zeroRowsColumns(rows, diag=1.0)
    M.zeroRowsColumns(rows, diag=0.0)
    for A in (K, M):
        A.setOption(A.Option.SYMMETRIC, True)
    U, u_parent = fc.collapse(W.sub(0))
    n_dofs = W.dofmap.index_map.size_global * W.dofmap.index_map_bs
    log.info("shell: %d DOF, area %.6g m^2, mass %.6g kg (structure %.6g kg), %d constrained "
             "DOF", n_dofs, area, total, structural, n_constrained)
    return ShellModel(mesh=msh, cell_tags=cell_tags, facet_tags=facet_tags, V=W, K=K, M=M,
                      total_mass=total, structural_mass=structural, added_masses=added,
                      constrained_rows=rows, n_constrained=n_constrained, U=U,
                      u_parent=u_parent, seat_radii=dict(model.seat_radii), area=area,
                      keep=[E, nu, rho, h, rho_added, e1, e2, e3, h_cell])


def cell_frames(msh):
    """((e1, e2, e3), h_K): per cell an orthonormal frame as DG0 vector Functions and the
    longest edge [m] as a DG0 Function. e3 is the normal of the flat cell (its sign follows
    the vertex order: the energies do not depend on it), e1 the global x axis projected on
    the cell's plane (y where x is within 25 degrees of the normal), e2 = e3 x e1."""
    x = msh.geometry.x
    nodes = fc.geometry_dofmap(msh)[:, :3]          # the vertices of each (P1) triangle
    p0, p1, p2 = x[nodes[:, 0]], x[nodes[:, 1]], x[nodes[:, 2]]
    n = np.cross(p1 - p0, p2 - p0)
    norm = np.linalg.norm(n, axis=1)
    edges = np.stack([np.linalg.norm(p1 - p0, axis=1), np.linalg.norm(p2 - p1, axis=1),
                      np.linalg.norm(p0 - p2, axis=1)])
    h_k = edges.max(axis=0)
    if np.any(norm <= 1e-12 * h_k ** 2):
        raise HousingInputError("the surface mesh has degenerate (zero-area) triangles")
    e3 = n / norm[:, None]
    ref = np.zeros_like(e3)
    ref[:, 0] = 1.0
    along_x = np.abs(e3[:, 0]) > 0.9
    ref[along_x] = [0.0, 1.0, 0.0]
    e1 = ref - np.sum(ref * e3, axis=1)[:, None] * e3
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    e2 = np.cross(e3, e1)
    V0 = fc.dg0_vector_space(msh)
    vdof = fc.cell_dofs(V0)[:, 0]
    frame = []
    for e in (e1, e2, e3):
        f = fc.function(V0)
        f.x.array.reshape(-1, 3)[vdof] = e
        f.x.scatter_forward()
        frame.append(f)
    Q = fc.dg0_space(msh)
    hk = fc.function(Q)
    hk.x.array[fc.cell_dofs(Q)[:, 0]] = h_k
    hk.x.scatter_forward()
    return tuple(frame), hk


def shell_forms(W, frame, h_cell, E, nu, rho, h, rho_added=None,
                drilling: float = DRILLING_FACTOR, kappa: float = SHEAR_CORRECTION):
    """UFL stiffness and mass forms of the shell on the mixed space W (see the module
    docstring); the material fields may be DG0 Functions or numbers."""
    e1, e2, e3 = frame
    ea = (e1, e2)
    w, w_ = ufl.TrialFunction(W), ufl.TestFunction(W)
    u, th = ufl.split(w)
    u_, th_ = ufl.split(w_)

    def strains(u, th):
        G = ufl.grad(u)
        beta = ufl.cross(th, e3)
        Gb = ufl.grad(beta)
        eps = ufl.as_matrix([[0.5 * (ufl.dot(ea[a], G * ea[b]) + ufl.dot(ea[b], G * ea[a]))
                              for b in range(2)] for a in range(2)])
        kap = ufl.as_matrix([[0.5 * (ufl.dot(ea[a], Gb * ea[b]) + ufl.dot(ea[b], Gb * ea[a]))
                              for b in range(2)] for a in range(2)])
        gam = ufl.as_vector([ufl.dot(e3, G * ea[a]) + ufl.dot(ea[a], beta) for a in range(2)])
        drl = 0.5 * (ufl.dot(e2, G * e1) - ufl.dot(e1, G * e2)) - ufl.dot(th, e3)
        return eps, kap, gam, drl

    mu = E / (2 * (1 + nu))
    lmbda = 2 * mu * nu / (1 - nu)                  # plane stress

    def C(e):
        return lmbda * ufl.tr(e) * ufl.Identity(2) + 2 * mu * e

    eps, kap, gam, drl = strains(u, th)
    eps_, kap_, gam_, drl_ = strains(u_, th_)
    k = (h * ufl.inner(C(eps), eps_) + h ** 3 / 12 * ufl.inner(C(kap), kap_)
         + kappa * mu * h * ufl.dot(gam, gam_)
         + drilling * E * h ** 3 / h_cell ** 2 * drl * drl_) * ufl.dx
    m_u = rho * h if rho_added is None else rho * h + rho_added
    m = (m_u * ufl.dot(u, u_) + rho * h ** 3 / 12 * ufl.dot(th, th_)) * ufl.dx
    return k, m


def _assign_materials(req, model, cell_tags, qdof, E, nu, rho, h) -> None:
    named = [m for m in req.materials if m.volume != "*"]
    rest = [m for m in req.materials if m.volume == "*"]
    unknown = [m.volume for m in named if m.volume not in model.volumes]
    if unknown:
        raise HousingInputError(f"{req.cad}: materials name surfaces {unknown} that the "
                                f"mid-surface model does not have; its physical surfaces: "
                                f"{sorted(model.volumes)}")
    given = {m.volume: m for m in named}
    for region, tag in model.volumes.items():
        mat = given.get(region, rest[0] if rest else None)
        if mat is None:
            raise HousingInputError(f"{req.cad}: surface '{region}' has no material; give one "
                                    "for it, or one for '*'")
        if mat.thickness is None:
            raise HousingInputError(f"material '{mat.volume}': the shell formulation needs its "
                                    "thickness [m] (thickness_m)")
        d = qdof[cell_tags.find(tag)]
        E.x.array[d], nu.x.array[d], rho.x.array[d] = mat.E, mat.nu, mat.rho
        h.x.array[d] = mat.thickness


def _support_rows(cad, sup, rotations: bool, model, msh, cell_tags, facet_tags, W) -> np.ndarray:
    """Owned global rows of the dofs that the Support ``sup`` holds (with ``rotations`` the
    three rotation components too)."""
    name = sup.region
    tol = 1e-9 * model.extent
    if name in model.curves:
        # mesh edges along the curve: both vertices and the midpoint on its segments (the
        # facet tags are not used: gmsh gives an edge in two physical curves twice, and
        # dolfinx keeps one of its tags)
        segs = model.curves[name]
        msh.topology.create_entities(1)
        edges = fc.locate_entities(msh, 1, lambda X: _on_segments(X.T, segs, tol))
        mid = fc.compute_midpoints(msh, 1, edges)
        dim, entities = 1, edges[_on_segments(mid, segs, tol)]
    elif name in model.points:
        P = model.points[name]

        def near(X):
            d = np.min(np.linalg.norm(X.T[:, None, :] - P[None, :, :], axis=2), axis=1)
            return d < tol
        dim, entities = 0, fc.locate_entities(msh, 0, near)
    elif name in model.volumes:
        dim, entities = 2, cell_tags.find(model.volumes[name])
    else:
        raise HousingInputError(
            f"{cad}: support region '{name}' is not a physical group of the mid-surface "
            f"model; its curves: {sorted(model.curves)}, points: {sorted(model.points)}, "
            f"surfaces: {sorted(model.volumes)}")
    subs = [W.sub(0).sub(_AXES[c]) for c in sup.directions]
    if rotations:
        subs += [W.sub(1).sub(k) for k in range(3)]
    dofs = np.unique(np.concatenate([fc.locate_dofs_topological(s, dim, entities)
                                     for s in subs] + [np.zeros(0, np.int64)]))
    im = W.dofmap.index_map
    bs = W.dofmap.index_map_bs                       # 1 for the mixed space
    dofs = dofs[dofs < im.size_local * bs]           # each owner sets its own rows
    return np.sort(im.local_range[0] * bs + dofs).astype(PETSc.IntType)


# ----------------------------------------------------------------------------- points
def closest_points_on_cells(msh, p: np.ndarray):
    """(distance [m], local cell, closest point) of the point p (3,) to this rank's owned
    triangles; (inf, -1, p) when the rank has none."""
    n_owned = fc.n_owned_cells(msh)
    if n_owned == 0:
        return np.inf, -1, p
    x = msh.geometry.x
    nodes = fc.geometry_dofmap(msh)[:n_owned, :3]
    q = _closest_on_triangles(p, x[nodes[:, 0]], x[nodes[:, 1]], x[nodes[:, 2]])
    d = np.linalg.norm(q - p, axis=1)
    i = int(np.argmin(d))
    return float(d[i]), i, q[i]


def _closest_on_triangles(p, a, b, c) -> np.ndarray:
    """The closest point to p on each triangle (a, b, c), (n, 3) arrays."""
    ab, ac = b - a, c - a
    n = np.cross(ab, ac)
    n /= np.linalg.norm(n, axis=1)[:, None]
    q = p - np.sum((p - a) * n, axis=1)[:, None] * n         # onto the plane
    # barycentric coordinates of q
    v0, v1, v2 = ab, ac, q - a
    d00, d01, d11 = (np.sum(v0 * v0, 1), np.sum(v0 * v1, 1), np.sum(v1 * v1, 1))
    d20, d21 = np.sum(v2 * v0, 1), np.sum(v2 * v1, 1)
    den = d00 * d11 - d01 * d01
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    inside = (v >= 0) & (w >= 0) & (v + w <= 1)
    out = q.copy()
    if np.all(inside):
        return out
    best = np.full(len(a), np.inf)
    cand = np.zeros_like(a)
    for s, e in ((a, b), (b, c), (c, a)):
        se = e - s
        t = np.clip(np.sum((p - s) * se, 1) / np.sum(se * se, 1), 0.0, 1.0)
        r = s + t[:, None] * se
        d = np.linalg.norm(r - p, axis=1)
        better = d < best
        best[better] = d[better]
        cand[better] = r[better]
    out[~inside] = cand[~inside]
    return out

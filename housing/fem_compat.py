"""Every dolfinx call whose spelling differs between Debian 12's dolfinx 0.5.2 and 0.9.

The rest of housing/ calls these functions, never the changed dolfinx API, so supporting a
newer dolfinx means changing this module alone (docs/fenicsx.md has the table of differences).
The functions here do nothing beyond translating; units are those of the caller.
"""
from __future__ import annotations

import contextlib
import logging

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx
import dolfinx.fem.petsc  # noqa: F401  (0.9 does not import it with dolfinx.fem)
from dolfinx import fem, geometry
from dolfinx import mesh as dmesh
from dolfinx.io import gmshio

log = logging.getLogger(__name__)

DOLFINX_VERSION = dolfinx.__version__
_NEW_API = tuple(int(x) for x in DOLFINX_VERSION.split(".")[:2]) >= (0, 8)

#: The scalar of the assembled matrices (real double here).
scalar_type = dolfinx.default_scalar_type if _NEW_API else PETSc.ScalarType


# ----------------------------------------------------------------------------- logging
class _BelowWarning(logging.Filter):
    def filter(self, record):
        return record.levelno >= logging.WARNING


@contextlib.contextmanager
def quiet_jit():
    """Keep the form compiler's INFO chatter out of the user's output.

    dolfinx compiles elements and forms on first use (ffcx + cffi). The compile goes through
    setuptools, which lowers the root logger to INFO and logs each compiler command to it,
    and ffcx/UFL log at INFO too. A filter on the root logger (only records logged to root
    itself meet it) and WARNING on the compiler's loggers silence both; the root level is put
    back afterwards because setuptools does not restore it.
    """
    root = logging.getLogger()
    root_level = root.level
    drop = _BelowWarning()
    root.addFilter(drop)
    names = ("ffcx", "FFCX", "UFL", "ufl", "dolfinx", "cffi", "distutils", "setuptools")
    levels = {n: logging.getLogger(n).level for n in names}
    for n in names:
        logging.getLogger(n).setLevel(logging.WARNING)
    try:
        yield
    finally:
        root.removeFilter(drop)
        root.setLevel(root_level)
        for n, lvl in levels.items():
            logging.getLogger(n).setLevel(lvl)


# ----------------------------------------------------------------------------- mesh
def model_to_mesh(model, comm, rank: int = 0):
    """dolfinx mesh, cell tags and facet tags from the gmsh model held on ``rank``."""
    return gmshio.model_to_mesh(model, comm, rank, gdim=3)


def meshtags(msh, dim: int, entities, values):
    """Mesh tags of ``entities`` (local indices) of dimension ``dim``, sorted as required."""
    entities = np.asarray(entities, np.int32)
    values = np.asarray(values, np.int32)
    order = np.argsort(entities, kind="stable")
    return dmesh.meshtags(msh, dim, entities[order], values[order])


def compute_midpoints(msh, dim: int, entities) -> np.ndarray:
    return dmesh.compute_midpoints(msh, dim, np.asarray(entities, np.int32))


def locate_entities_boundary(msh, dim: int, marker) -> np.ndarray:
    return dmesh.locate_entities_boundary(msh, dim, marker)


def entity_vertex_coordinates(msh, dim: int, entities) -> np.ndarray:
    """(n, k, 3) coordinates of the geometry nodes of each entity."""
    entities = np.asarray(entities, np.int32)
    if len(entities) == 0:
        return np.zeros((0, dim + 1, 3))
    msh.topology.create_connectivity(dim, msh.topology.dim)
    if _NEW_API:
        nodes = dmesh.entities_to_geometry(msh, dim, entities, False)
    else:
        nodes = dolfinx.cpp.mesh.entities_to_geometry(msh._mesh, dim, entities, False)
    return msh.geometry.x[np.asarray(nodes)]


def geometry_dofmap(msh) -> np.ndarray:
    """(n_local_cells, nodes_per_cell) geometry node indices of every local cell."""
    dm = msh.geometry.dofmap
    if _NEW_API:
        return np.asarray(dm)
    n = msh.topology.index_map(msh.topology.dim)
    return dm.array.reshape(n.size_local + n.num_ghosts, -1)


def input_node_indices(msh) -> np.ndarray:
    """For each local geometry node, its index in the mesh as it was given (gmsh's order)."""
    return np.asarray(msh.geometry.input_global_indices, np.int64)


def original_cell_indices(msh) -> np.ndarray:
    """For each local cell, its index in the cell list given to dolfinx."""
    idx = msh.topology.original_cell_index
    if isinstance(idx, (list, tuple)):      # newer dolfinx: one array per cell type
        idx = idx[0]
    return np.asarray(idx, np.int64)


def n_owned_cells(msh) -> int:
    return msh.topology.index_map(msh.topology.dim).size_local


# ----------------------------------------------------------------------------- spaces
def vector_space(msh, degree: int):
    """Continuous Lagrange space of 3-vectors."""
    if _NEW_API:
        return fem.functionspace(msh, ("Lagrange", degree, (msh.geometry.dim,)))
    return fem.VectorFunctionSpace(msh, ("CG", degree))


def dg0_space(msh):
    """Cellwise constant scalars."""
    if _NEW_API:
        return fem.functionspace(msh, ("DG", 0))
    return fem.FunctionSpace(msh, ("DG", 0))


def dg0_vector_space(msh):
    """Cellwise constant 3-vectors (a shell's local frame)."""
    if _NEW_API:
        return fem.functionspace(msh, ("DG", 0, (3,)))
    return fem.VectorFunctionSpace(msh, ("DG", 0), dim=3)


def shell_space(msh):
    """The shell's mixed space on a surface mesh: P2 displacements and Crouzeix-Raviart
    rotations, both as 3-vectors of global components (sub-spaces 0 and 1)."""
    if _NEW_API:
        import basix.ufl

        cell = msh.basix_cell()
        return fem.functionspace(msh, basix.ufl.mixed_element([
            basix.ufl.element("Lagrange", cell, 2, shape=(3,)),
            basix.ufl.element("CR", cell, 1, shape=(3,))]))
    import ufl

    cell = msh.ufl_cell()
    return fem.FunctionSpace(msh, ufl.MixedElement([ufl.VectorElement("CG", cell, 2, dim=3),
                                                    ufl.VectorElement("CR", cell, 1, dim=3)]))


def collapse(sub):
    """(space, parent) of a sub-space: its own space, and for each of that space's local
    dofs (unrolled, ghosts included) the parent space's local dof index."""
    space, parent = sub.collapse()
    return space, np.asarray(parent, np.int64)


def locate_entities(msh, dim: int, marker) -> np.ndarray:
    """Local entities of dimension ``dim`` whose vertices all satisfy ``marker``."""
    return dmesh.locate_entities(msh, dim, marker)


def locate_dofs_topological(V, dim: int, entities) -> np.ndarray:
    """Local dofs of V (a sub-space: the parent's local dof indices) on the entities."""
    return np.asarray(fem.locate_dofs_topological(V, dim, np.asarray(entities, np.int32)))


def function(V):
    """A zero function on V."""
    return fem.Function(V)


def constant(msh, value):
    """A form constant (scalar or array) whose value can be changed without recompiling."""
    return fem.Constant(msh, np.asarray(value, dtype=scalar_type))


def cell_dofs(V) -> np.ndarray:
    """(n_local_cells, dofs_per_cell) block (node) indices of every local cell."""
    dm = V.dofmap.list
    if _NEW_API:
        return np.asarray(dm)
    n = V.mesh.topology.index_map(V.mesh.topology.dim)
    return dm.array.reshape(n.size_local + n.num_ghosts, -1)


def petsc_vec(u) -> PETSc.Vec:
    """The PETSc vector that shares ``u``'s array. It does not keep ``u`` alive: keep a
    reference to ``u`` as long as the vector is used (else it reads freed memory)."""
    return u.x.petsc_vec if _NEW_API else u.vector


# ----------------------------------------------------------------------------- forms
def form(expr):
    return fem.form(expr)


def assemble_matrix(a) -> PETSc.Mat:
    """Assembled PETSc matrix of the bilinear form ``a`` (no boundary conditions)."""
    A = fem.petsc.assemble_matrix(a)
    A.assemble()
    return A


def assemble_vector(L) -> PETSc.Vec:
    """Assembled PETSc vector of ``L``, contributions on ghosts added to their owners."""
    b = fem.petsc.assemble_vector(L)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    return b


def assemble_scalar(M, comm) -> float:
    """Global value of the functional ``M``."""
    return comm.allreduce(fem.assemble_scalar(M), op=MPI.SUM)


def locate_node_dofs_topological(V, dim: int, entities) -> np.ndarray:
    """Local block (node) indices of V's dofs on the given entities."""
    return fem.locate_dofs_topological(V, dim, np.asarray(entities, np.int32))


# ----------------------------------------------------------------------------- points
def colliding_cells(msh, points: np.ndarray) -> np.ndarray:
    """For each point (n, 3), a local cell that contains it, or -1."""
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    if _NEW_API:
        tree = geometry.bb_tree(msh, msh.topology.dim)
        cand = geometry.compute_collisions_points(tree, points)
    else:
        tree = geometry.BoundingBoxTree(msh, msh.topology.dim)
        cand = geometry.compute_collisions(tree, points)
    hits = geometry.compute_colliding_cells(msh, cand, points)
    out = np.full(len(points), -1, np.int32)
    for i in range(len(points)):
        links = hits.links(i)
        if len(links):
            out[i] = links[0]
    return out

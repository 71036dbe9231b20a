"""CAD file -> conforming, named, meshed gmsh model, on one process.

The CAD file is read by housing.cad_import (units, healing, fragmenting, naming) and
meshed with a global size refined near the bearing seats. Every tetrahedron's Jacobian is
checked. Lengths are metres.

For the shell formulation (``formulation="shell"``) the CAD model is a mid-surface model:
faces only (a surface STEP/IGES/BREP, or a .geo of surfaces). Its faces are fragmented so
that faces meeting along a line share it (junctions of two, three or more faces become
conforming), given one physical surface per named part, and meshed with flat linear
triangles; the mesh must be one connected piece.

:func:`mesh_cad` leaves the mesh in the current gmsh model (for dolfinx's ``model_to_mesh``)
and returns a :class:`MeshedModel` with what the later stages need to know about it.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .cad_import import CadError, _physical_names, load_geometry, load_surfaces
from .cad_seats import (MIDSURFACE_SEAT_RADIUS_RANGE, _curve_segments, _point_coords,
                        find_seat_faces, find_seat_faces_midsurface, jacobian_ratios,
                        set_mesh_size)


log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MeshedModel:
    """What rank 0 learned from gmsh, as plain data (sent to the other MPI ranks).

    volumes : the cell regions, physical group name -> physical tag (dolfinx cell tags):
        physical volumes of a solid model, physical surfaces of a shell (mid-surface) model.
    surfaces : physical surface name -> tag, the facet tags of a solid model (empty for a
        shell model, whose physical surfaces are its cell regions).
    curves : physical curve name -> (n, 2, 3) end points of its mesh segments [m].
    points : physical point name -> (n, 3) coordinates [m].
    seat_faces : seat name -> CAD surface tags found on the seat's bore (shell: on the
        coaxial mid-surface cylinder nearest the bore, of radius ``seat_radii[name]``).
    bbox : (xmin, ymin, zmin, xmax, ymax, zmax) [m].
    cell_type : 'tetra' (solid) or 'triangle' (shell); n_tets or n_triangles counts them.
    seat_radii : seat name -> radius [m] of its mid-surface cylinder (shell models).
    """

    path: str
    volumes: dict
    surfaces: dict
    curves: dict
    points: dict
    seat_faces: dict
    bbox: tuple
    n_tets: int
    n_nodes: int
    min_jacobian_ratio: float
    info: dict = field(default_factory=dict)
    cell_type: str = "tetra"
    n_triangles: int = 0
    seat_radii: dict = field(default_factory=dict)

    @property
    def n_cells(self) -> int:
        """Number of mesh cells (tetrahedra or triangles)."""
        return self.n_triangles if self.cell_type == "triangle" else self.n_tets

    @property
    def extent(self) -> float:
        """Largest side of the bounding box [m]."""
        b = self.bbox
        return max(b[3] - b[0], b[4] - b[1], b[5] - b[2])


# ----------------------------------------------------------------------------- the stages
def mesh_cad(path, mesh_size: float, seat_mesh_size: float, seats=(),
             formulation: str = "solid") -> MeshedModel:
    """Load, heal, fragment, name, size and mesh ``path``; the mesh stays in gmsh.

    Call inside :func:`gmsh_session`. ``mesh_size`` and ``seat_mesh_size`` [m].
    ``formulation`` 'shell' meshes a mid-surface model with triangles (:func:`mesh_surfaces`).
    """
    import gmsh

    if formulation == "shell":
        return mesh_surfaces(path, mesh_size, seat_mesh_size, seats)
    t0 = time.perf_counter()
    path = Path(path)
    gmsh.model.add(path.stem or "housing")
    info = load_geometry(path)
    volumes, surfaces, curves_groups, point_groups = _physical_names()
    seat_faces = {}
    for s in seats:
        if s.group:        # a seat given as a physical surface: its faces, as they are
            if s.group not in surfaces:
                raise CadError(f"{path}: seat '{s.name}': no physical surface "
                               f"'{s.group}'; the model has: {sorted(surfaces) or 'none'}")
            seat_faces[s.name] = [int(t) for t in
                                  gmsh.model.getEntitiesForPhysicalGroup(2, surfaces[s.group])]
        else:
            seat_faces[s.name] = find_seat_faces(s, info["extent"])
    for s in seats:
        if not seat_faces[s.name]:
            raise CadError(f"{path}: seat '{s.name}': no surface of the model lies on a bore "
                           f"of radius {s.radius:g} m about axis {s.axis} through {s.center} "
                           f"within +-{s.width / 2:g} m: check the seat's centre, axis and "
                           "radius against the CAD (metres)")
    _generate(path, 3, mesh_size, seat_mesh_size, seat_faces)
    ratio = jacobian_ratios()
    if ratio.size == 0:
        raise CadError(f"{path}: meshing gave no tetrahedra (is the model a solid?)")
    if ratio.min() <= 0.0:
        raise CadError(f"{path}: {int(np.sum(ratio <= 0))} of {ratio.size} tetrahedra are "
                       f"inverted (min detJ ratio {ratio.min():.3g}); try another mesh size")
    n_nodes = len(gmsh.model.mesh.getNodes()[0])
    curves = {name: _curve_segments(tag) for name, tag in curves_groups.items()}
    points = {name: _point_coords(tag) for name, tag in point_groups.items()}
    info["seconds"] = time.perf_counter() - t0
    log.info("%s: %d tetrahedra, %d nodes, min detJ ratio %.3f, %.2f s", path.name, ratio.size,
             n_nodes, ratio.min(), info["seconds"])
    return MeshedModel(path=str(path), volumes=volumes, surfaces=surfaces, curves=curves,
                       points=points, seat_faces=seat_faces, bbox=tuple(info["bbox"]),
                       n_tets=int(ratio.size), n_nodes=int(n_nodes),
                       min_jacobian_ratio=float(ratio.min()), info=info)


def _generate(path: Path, dim: int, mesh_size: float, seat_mesh_size: float,
              seat_faces: dict) -> None:
    """Size the mesh (refined on the seat faces), generate it in ``dim`` dimensions and
    number it contiguously, as dolfinx's model_to_mesh needs."""
    import gmsh

    set_mesh_size(mesh_size, seat_mesh_size, [f for fs in seat_faces.values() for f in fs])
    what = "it" if dim == 3 else "its surfaces"
    try:
        gmsh.model.mesh.generate(dim)
    except Exception as exc:
        raise CadError(f"{path}: gmsh cannot mesh {what} at h = {mesh_size:g} m ({exc}); try "
                       "another mesh size or repair the CAD model") from None
    gmsh.model.mesh.renumberNodes()
    gmsh.model.mesh.renumberElements()


# ----------------------------------------------------------------------------- mid-surfaces
def mesh_surfaces(path, mesh_size: float, seat_mesh_size: float, seats=()) -> MeshedModel:
    """The shell formulation's :func:`mesh_cad`: load a mid-surface model, fragment its faces
    so that every junction is conforming, name one physical surface per part, and mesh it
    with flat linear triangles refined near the seats; the mesh stays in gmsh.

    Checks: no solids in the model, triangles only, no degenerate triangle, and one
    connected mesh (faces that touch but do not share their edge would leave the housing
    in pieces, each with its own rigid-body modes).
    """
    import gmsh

    for s in seats:
        if s.group:
            raise CadError(f"{path}: seat '{s.name}': a seat given by a physical group is for "
                           "solid housings; give a shell seat its centre, axis, radius and width")
    t0 = time.perf_counter()
    path = Path(path)
    gmsh.model.add(path.stem or "housing")
    info = load_surfaces(path)
    _, groups, curves_groups, point_groups = _physical_names()
    seat_faces, seat_radii = {}, {}
    for s in seats:
        seat_faces[s.name], seat_radii[s.name] = find_seat_faces_midsurface(s, info["extent"])
        if not seat_faces[s.name]:
            raise CadError(f"{path}: seat '{s.name}': no surface of the mid-surface model is a "
                           f"cylinder about axis {s.axis} through {s.center} of a radius within "
                           f"{MIDSURFACE_SEAT_RADIUS_RANGE:g} x {s.radius:g} m of the bore's, "
                           f"reaching into +-{s.width / 2:g} m of the centre: check the "
                           "seat's centre, axis and radius against the CAD (metres)")
    _generate(path, 2, mesh_size, seat_mesh_size, seat_faces)
    quality, n_pieces = triangle_checks(path, mesh_size)
    n_nodes = len(gmsh.model.mesh.getNodes()[0])
    curves = {name: _curve_segments(tag) for name, tag in curves_groups.items()}
    points = {name: _point_coords(tag) for name, tag in point_groups.items()}
    info["seconds"] = time.perf_counter() - t0
    info["min_triangle_quality"] = float(quality.min())
    log.info("%s: %d triangles, %d nodes, min quality %.3f, %.2f s", path.name, quality.size,
             n_nodes, quality.min(), info["seconds"])
    return MeshedModel(path=str(path), volumes=groups, surfaces={}, curves=curves,
                       points=points, seat_faces=seat_faces, bbox=tuple(info["bbox"]),
                       n_tets=0, n_nodes=int(n_nodes), min_jacobian_ratio=float(quality.min()),
                       info=info, cell_type="triangle", n_triangles=int(quality.size),
                       seat_radii=seat_radii)


def triangle_checks(path, mesh_size: float):
    """(quality per triangle, number of connected pieces) of the current 2D mesh; raise on
    anything but 3-node triangles, on degenerate triangles, and on a mesh in pieces.
    Quality is 4 sqrt(3) area / (sum of squared edges): 1 equilateral, 0 degenerate."""
    import gmsh
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    types = gmsh.model.mesh.getElementTypes(2)
    if any(t != 2 for t in types):
        raise CadError(f"{path}: the shell formulation needs 3-node triangles; the mesh has "
                       f"element types {list(types)} (drop Recombine / high order settings)")
    tags, coords, _ = gmsh.model.mesh.getNodes()
    xyz = np.zeros((int(tags.max()) + 1 if len(tags) else 1, 3))
    xyz[np.asarray(tags, np.int64)] = np.asarray(coords).reshape(-1, 3)
    conn = [np.zeros((0, 3), np.int64)]
    for ent in gmsh.model.getEntities(2):
        _, _, nodes = gmsh.model.mesh.getElements(2, ent[1])
        for n in nodes:
            conn.append(np.asarray(n, np.int64).reshape(-1, 3))
    tri = np.concatenate(conn)
    if len(tri) == 0:
        raise CadError(f"{path}: meshing gave no triangles")
    p0, p1, p2 = xyz[tri[:, 0]], xyz[tri[:, 1]], xyz[tri[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(p1 - p0, p2 - p0), axis=1)
    edges2 = (np.sum((p1 - p0) ** 2, axis=1) + np.sum((p2 - p1) ** 2, axis=1)
              + np.sum((p0 - p2) ** 2, axis=1))
    quality = 4 * np.sqrt(3) * area / edges2
    if quality.min() <= 1e-6:
        raise CadError(f"{path}: {int(np.sum(quality <= 1e-6))} of {len(tri)} triangles are "
                       f"degenerate (min quality {quality.min():.3g}); try another mesh size "
                       f"than {mesh_size:g} m or repair the CAD model")
    used = np.unique(tri)
    index = np.full(len(xyz), -1, np.int64)
    index[used] = np.arange(len(used))
    rows = index[np.repeat(tri, 3, axis=1).ravel()]
    cols = index[np.tile(tri, (1, 3)).ravel()]
    graph = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(used),) * 2)
    n_pieces, labels = connected_components(graph, directed=False)
    if n_pieces > 1:
        sizes = np.bincount(labels)
        raise CadError(f"{path}: the surface mesh is in {n_pieces} separate pieces "
                       f"({sizes.tolist()} nodes): faces that meet must share their edge (in a "
                       ".geo, use "
                       "BooleanFragments; a STEP's faces are fragmented on import, so check that "
                       "they really touch)")
    return quality, n_pieces

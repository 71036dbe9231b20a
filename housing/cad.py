"""CAD file -> conforming, named, meshed gmsh model, on one process.

STEP, IGES and BREP come in through gmsh's OpenCASCADE kernel, gmsh ``.geo`` scripts
through gmsh's own parser. The model is checked for its units, healed, fragmented so that
touching parts share their interface faces, given one physical volume per named part, and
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

import contextlib
import logging
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import HousingInputError
from .request import Seat

log = logging.getLogger(__name__)

OCC_SUFFIXES = (".step", ".stp", ".iges", ".igs", ".brep", ".brp")
GEO_SUFFIXES = (".geo",)
#: Plausible overall size of a housing model [m]; outside it the units are surely wrong.
PLAUSIBLE_EXTENT_M = (1e-4, 100.0)


class CadError(HousingInputError):
    """A CAD file that cannot be turned into a valid housing mesh."""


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


# ----------------------------------------------------------------------------- gmsh session
_depth = 0


@contextlib.contextmanager
def gmsh_session():
    """An initialized gmsh API for the block (re-entrant: nested blocks share it).

    gmsh sets SIGINT to its default action when imported (so that Ctrl-C stops a long mesh);
    the previous handler is put back when the outermost block ends.
    """
    global _depth
    old = signal.getsignal(signal.SIGINT)
    import gmsh

    if _depth == 0:
        gmsh.initialize([], readConfigFiles=False)
        gmsh.option.setNumber("General.Terminal", 1 if log.isEnabledFor(logging.DEBUG) else 0)
    _depth += 1
    try:
        yield gmsh
    finally:
        _depth -= 1
        if _depth == 0:
            gmsh.finalize()
            with contextlib.suppress(ValueError, TypeError):   # not the main thread
                signal.signal(signal.SIGINT, old)


@contextlib.contextmanager
def quiet_stdout():
    """OpenCASCADE's STEP/IGES translators write to file descriptor 1 whatever gmsh's
    General.Terminal says: point fd 1 at /dev/null meanwhile."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:             # no fd 1 (embedded interpreter): nothing to silence
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    try:
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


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


def _import_occ(path: Path):
    """Import a STEP, IGES or BREP file into the gmsh model through OpenCASCADE, in metres."""
    import gmsh

    # OCC converts STEP/IGES lengths from the file's declared unit to this one. (BREP has
    # no unit: its numbers are taken as metres.)
    gmsh.option.setString("Geometry.OCCTargetUnit", "M")
    try:
        with quiet_stdout():
            shapes = gmsh.model.occ.importShapes(str(path))
        gmsh.model.occ.synchronize()
    except Exception as exc:
        raise CadError(f"{path}: OpenCASCADE cannot read it ({exc})") from None
    return shapes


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


def _open_geo(path: Path) -> None:
    """Run a gmsh .geo script into the current model."""
    import gmsh

    try:
        with quiet_stdout():
            gmsh.open(str(path))
    except Exception as exc:
        raise CadError(f"{path}: gmsh cannot parse it ({exc})") from None


def load_geometry(path: Path) -> dict:
    """Bring ``path`` into the current gmsh model as conforming named volumes."""
    import gmsh

    suffix = path.suffix.lower()
    if not path.is_file():
        raise CadError(f"{path}: no such CAD file")
    if suffix in OCC_SUFFIXES:
        shapes = _import_occ(path)
        bbox, extent = _check_extent(path, "the file's declared unit (converted to metres)")
        info = _heal_and_fragment(path, shapes, extent)
        info["kind"] = "occ"
    elif suffix in GEO_SUFFIXES:
        _open_geo(path)
        bbox, extent = _check_extent(path, "metres (a .geo has no unit)")
        info = {"kind": "geo"}
        _name_geo_volumes(path)
    else:
        raise CadError(f"{path}: unknown CAD format '{suffix}'; expected one of "
                       + ", ".join(OCC_SUFFIXES + GEO_SUFFIXES))
    if not gmsh.model.getEntities(3):
        raise CadError(f"{path}: the model has no solid (volume) to mesh (a mid-surface "
                       "model needs formulation 'shell')")
    info.update(bbox=[float(x) for x in bbox], extent=float(extent))
    return info


def _check_extent(path: Path, unit_note: str):
    import gmsh

    bbox = gmsh.model.getBoundingBox(-1, -1)
    extent = max(bbox[3] - bbox[0], bbox[4] - bbox[1], bbox[5] - bbox[2])
    lo, hi = PLAUSIBLE_EXTENT_M
    if not (np.isfinite(extent) and lo <= extent <= hi):
        hint = ""
        if extent > hi and lo <= extent / 1000 <= hi:
            hint = f"; if its numbers are millimetres it is {extent / 1000:g} m"
        raise CadError(f"{path}: the model is {extent:g} m across in {unit_note}, not a "
                       f"plausible housing ({lo:g} to {hi:g} m){hint}. Fix the file's length "
                       "unit (STEP/IGES declare one; BREP and .geo are read as metres)")
    return bbox, extent


def _heal_and_fragment(path: Path, shapes, extent: float) -> dict:
    """Heal the imported shapes, drop leftovers, fragment the solids, one group per name."""
    import gmsh

    occ = gmsh.model.occ
    solids = [(d, t) for d, t in shapes if d == 3] or gmsh.model.getEntities(3)
    named = _volume_labels(solids)
    vol0 = sum(occ.getMass(3, t) for _, t in solids)
    # Pass the shapes explicitly: gmsh 4.8.4's healShapes() with the default dimTags=[]
    # returns only the faces, the solids are lost and the 3D mesh is silently empty. Given
    # several solids it mends them in place and returns faces only; given one, it returns a
    # new solid and keeps the old one beside it: keep only what it returned then.
    out = occ.healShapes(solids or shapes, tolerance=1e-8 * extent)
    healed = {t for d, t in out if d == 3}
    if healed:
        stale = [(3, t) for _, t in gmsh.model.occ.getEntities(3) if t not in healed]
        if stale:
            occ.remove(stale, recursive=False)
    occ.synchronize()
    solids = gmsh.model.getEntities(3)
    vol1 = sum(occ.getMass(3, t) for _, t in solids)
    if not solids:
        raise CadError(f"{path}: no solid survives healing (the file holds surfaces only? "
                       "A mid-surface model needs formulation 'shell')")
    if vol0 > 0 and abs(vol1 - vol0) > 1e-6 * vol0:
        raise CadError(f"{path}: healing changed the solids' volume from {vol0:.6g} to "
                       f"{vol1:.6g} m^3; repair the CAD model")
    # Healing replaces faces and can renumber solids: find each solid's name again by its
    # centre of mass.
    names = _match_by_centroid(named, solids)
    if len(solids) > 1:
        out, children = occ.fragment(solids[:1], solids[1:])
        occ.synchronize()
        names = _names_after_fragment(path, solids, children, names)
    # healShapes leaves the faces it replaced behind as free surfaces; they would be meshed
    # (extra, unconnected nodes) and found by the seat search. Keep only what bounds a solid.
    orphans = _remove_orphans()
    _add_volume_groups(names)
    return {"volume_m3": vol1, "healed_volume_change_m3": vol1 - vol0,
            "orphans_removed": orphans, "solids": len(gmsh.model.getEntities(3))}


def _volume_labels(solids, dim: int = 3, default: str = "volume"):
    """[(name, centre of mass, volume)] of the imported solids (or faces, dim 2: area), named
    by the STEP product label when the file has one, else '<default>-<i>' in file order."""
    import gmsh

    out = []
    for i, (_, tag) in enumerate(solids):
        label = gmsh.model.getEntityName(dim, tag).strip()
        name = label.rsplit("/", 1)[-1].strip() if label else ""
        # OCC's writer names unnamed products after itself: not a name a user gave
        if not name or name.startswith("Open CASCADE"):
            name = f"{default}-{i + 1}"
        out.append((name, np.array(gmsh.model.occ.getCenterOfMass(dim, tag)),
                    gmsh.model.occ.getMass(dim, tag)))
    return out


def _match_by_centroid(named, solids) -> dict:
    import gmsh

    names = {}
    for _, tag in solids:
        c = np.array(gmsh.model.occ.getCenterOfMass(3, tag))
        m = gmsh.model.occ.getMass(3, tag)
        best = min(named, key=lambda n: np.linalg.norm(n[1] - c) + abs(n[2] - m) ** (1 / 3))
        names[tag] = best[0]
    return names


def _names_after_fragment(path, solids, children, names, dim: int = 3) -> dict:
    new = {}
    for (_, tag), kids in zip(solids, children):
        for d, k in kids:
            if d != dim:
                continue
            if k in new and new[k] != names[tag]:
                log.warning("%s: parts '%s' and '%s' overlap; the overlap is given to '%s'",
                            path.name, new[k], names[tag], new[k])
                continue
            new[k] = names[tag]
    return new


def _remove_orphans(top_dim: int = 3) -> int:
    """Remove the entities below ``top_dim`` that bound nothing (healing's leftovers)."""
    import gmsh

    n = 0
    for dim in range(top_dim - 1, -1, -1):
        upper = gmsh.model.getEntities(dim + 1)
        used = ({t for _, t in gmsh.model.getBoundary(upper, combined=False, oriented=False)}
                if upper else set())
        orphans = [(dim, t) for _, t in gmsh.model.getEntities(dim) if t not in used]
        if orphans:
            gmsh.model.occ.remove(orphans, recursive=False)
            gmsh.model.occ.synchronize()
            n += len(orphans)
    return n


def _add_volume_groups(names: dict, dim: int = 3) -> None:
    import gmsh

    order = list(dict.fromkeys(names[t] for t in sorted(names)))
    for ptag, name in enumerate(order, start=1):
        tags = sorted(t for t, n in names.items() if n == name)
        gmsh.model.addPhysicalGroup(dim, tags, ptag)
        gmsh.model.setPhysicalName(dim, ptag, name)


def _name_geo_volumes(path: Path) -> None:
    """A .geo keeps its own physical groups; volumes not in any get 'volume-<tag>'."""
    _name_geo_regions(path, 3, "volume", "Physical Volume")


def _name_geo_regions(path: Path, dim: int, kind: str, keyword: str) -> None:
    """A .geo keeps its own physical groups of dimension ``dim``; if it has none, each
    entity gets its own, '<kind>-<tag>'; if it has some, every entity must be in one."""
    import gmsh

    grouped = {t for _, p in gmsh.model.getPhysicalGroups(dim)
               for t in gmsh.model.getEntitiesForPhysicalGroup(dim, p)}
    loose = [t for _, t in gmsh.model.getEntities(dim) if t not in grouped]
    if grouped and loose:
        raise CadError(f"{path}: {kind}s {loose} are in no {keyword}; dolfinx would "
                       f"drop them. Put every {kind} in one")
    if not grouped:
        for t in loose:
            gmsh.model.setPhysicalName(dim, gmsh.model.addPhysicalGroup(dim, [t]), f"{kind}-{t}")


def _physical_names():
    """name -> physical tag per dimension (3, 2, 1, 0); unnamed groups go by their number."""
    import gmsh

    out = []
    for dim in (3, 2, 1, 0):
        groups = {}
        for _, p in gmsh.model.getPhysicalGroups(dim):
            name = gmsh.model.getPhysicalName(dim, p) or str(p)
            if name in groups:
                raise CadError(f"two physical groups of dimension {dim} are named '{name}'")
            groups[name] = p
        out.append(groups)
    return tuple(out)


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


def load_surfaces(path: Path) -> dict:
    """Bring the mid-surface model ``path`` into the current gmsh model as conforming named
    physical surfaces (OCC files: one per part name; .geo: its own physical surfaces)."""
    import gmsh

    suffix = path.suffix.lower()
    if not path.is_file():
        raise CadError(f"{path}: no such CAD file")
    if suffix in OCC_SUFFIXES:
        shapes = _import_occ(path)
        _refuse_solids(path)
        bbox, extent = _check_extent(path, "the file's declared unit (converted to metres)")
        info = _fragment_faces(path, [(d, t) for d, t in shapes if d == 2])
        info["kind"] = "occ"
    elif suffix in GEO_SUFFIXES:
        _open_geo(path)
        _refuse_solids(path)
        bbox, extent = _check_extent(path, "metres (a .geo has no unit)")
        info = {"kind": "geo"}
        _name_geo_regions(path, 2, "surface", "Physical Surface")
    else:
        raise CadError(f"{path}: unknown CAD format '{suffix}'; expected one of "
                       + ", ".join(OCC_SUFFIXES + GEO_SUFFIXES))
    if not gmsh.model.getEntities(2):
        raise CadError(f"{path}: the mid-surface model has no surface to mesh")
    info.update(bbox=[float(x) for x in bbox], extent=float(extent))
    if info["kind"] == "occ":
        info["area_m2"] = float(sum(gmsh.model.occ.getMass(2, t)
                                    for _, t in gmsh.model.getEntities(2)))
    return info


def _refuse_solids(path: Path) -> None:
    import gmsh

    if gmsh.model.getEntities(3):
        raise CadError(f"{path}: the model holds {len(gmsh.model.getEntities(3))} solid(s); the "
                       "shell formulation needs a mid-surface model (faces only). Use "
                       "formulation 'solid' for a solid model")


def _fragment_faces(path: Path, faces) -> dict:
    """Fragment the imported faces (shared edges become one), drop free curves and points,
    and give one physical surface per part name (the faces' STEP product labels)."""
    import gmsh

    occ = gmsh.model.occ
    faces = faces or gmsh.model.getEntities(2)
    named = _volume_labels(faces, dim=2, default="surface")
    names = {t: n for (_, t), (n, _, _) in zip(faces, named)}
    if len(faces) > 1:
        _, children = occ.fragment(faces[:1], faces[1:])
        occ.synchronize()
        names = _names_after_fragment(path, faces, children, names, dim=2)
    orphans = _remove_orphans(top_dim=2)
    _add_volume_groups(names, dim=2)
    return {"faces": len(gmsh.model.getEntities(2)), "orphans_removed": orphans}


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


# ----------------------------------------------------------------------------- seats and sizes
def find_seat_faces(seat: Seat, extent: float) -> list:
    """CAD surfaces that lie on the seat's cylinder (sampled at 25 parameter points) and
    overlap its axial band."""
    import gmsh

    c = np.asarray(seat.center, float)
    a = np.asarray(seat.axis, float) / np.linalg.norm(seat.axis)
    tol = max(1e-6 * extent, 1e-3 * seat.radius)
    faces = []
    for _, s in gmsh.model.getEntities(2):
        lo, hi = gmsh.model.getParametrizationBounds(2, s)
        u = np.linspace(lo[0], hi[0], 5)
        v = np.linspace(lo[1], hi[1], 5)
        uv = np.array([[x, y] for x in u for y in v]).ravel()
        p = np.asarray(gmsh.model.getValue(2, s, uv)).reshape(-1, 3) - c
        ax = p @ a
        rad = np.linalg.norm(p - np.outer(ax, a), axis=1)
        if np.all(np.abs(rad - seat.radius) < tol) and ax.min() < seat.width / 2 \
                and ax.max() > -seat.width / 2:
            faces.append(s)
    return faces


#: A mid-surface seat's cylinder lies within this factor of the bore radius (about it: the
#: bore's wall has its mid-surface half a wall thickness outside the bore).
MIDSURFACE_SEAT_RADIUS_RANGE = 0.5


def _face_radius(s: int, c, a, extent: float):
    """(radius, axial min, axial max) of surface ``s`` if it lies on a cylinder about the
    axis a through c (25 parameter samples), else None."""
    import gmsh

    lo, hi = gmsh.model.getParametrizationBounds(2, s)
    u = np.linspace(lo[0], hi[0], 5)
    v = np.linspace(lo[1], hi[1], 5)
    uv = np.array([[x, y] for x in u for y in v]).ravel()
    p = np.asarray(gmsh.model.getValue(2, s, uv)).reshape(-1, 3) - c
    ax = p @ a
    rad = np.linalg.norm(p - np.outer(ax, a), axis=1)
    r = float(np.median(rad))
    if r <= 1e-9 * extent or np.abs(rad - r).max() > max(1e-6 * extent, 1e-3 * r):
        return None
    return r, float(ax.min()), float(ax.max())


def find_seat_faces_midsurface(seat: Seat, extent: float):
    """(faces, radius): the surfaces of a mid-surface model on the cylinder about the seat's
    axis whose radius is nearest the bore's (within MIDSURFACE_SEAT_RADIUS_RANGE x radius)
    among those that overlap the seat's axial band; ([], None) if there is none."""
    import gmsh

    c = np.asarray(seat.center, float)
    a = np.asarray(seat.axis, float) / np.linalg.norm(seat.axis)
    found = []
    for _, s in gmsh.model.getEntities(2):
        hit = _face_radius(s, c, a, extent)
        if hit is None:
            continue
        r, lo, hi = hit
        if abs(r - seat.radius) <= MIDSURFACE_SEAT_RADIUS_RANGE * seat.radius \
                and lo < seat.width / 2 and hi > -seat.width / 2:
            found.append((s, r))
    if not found:
        return [], None
    best = min(found, key=lambda f: abs(f[1] - seat.radius))[1]
    tol = max(1e-6 * extent, 1e-3 * best)
    return [s for s, r in found if abs(r - best) < tol], best


def set_mesh_size(h: float, h_seat: float, seat_faces) -> None:
    """Global size ``h`` [m]; ``h_seat`` [m] on the seat faces, growing back to ``h`` over
    2.5 h (a seat's load spreads over about that distance into the wall)."""
    import gmsh

    field = gmsh.model.mesh.field
    if seat_faces and h_seat < h:
        dist = field.add("Distance")
        # gmsh 4.8's name; later versions call it SurfacesList and still accept this one
        field.setNumbers(dist, "FacesList", sorted(set(seat_faces)))
        thr = field.add("Threshold")
        field.setNumber(thr, "InField", dist)
        field.setNumber(thr, "SizeMin", h_seat)
        field.setNumber(thr, "SizeMax", h)
        field.setNumber(thr, "DistMin", h_seat)
        field.setNumber(thr, "DistMax", 2.5 * h)
        field.setAsBackgroundMesh(thr)
    gmsh.option.setNumber("Mesh.MeshSizeMax", h)
    gmsh.option.setNumber("Mesh.MeshSizeMin", 0.0)
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 16)   # elements per 2 pi on bores
    gmsh.option.setNumber("Mesh.Algorithm3D", 1)              # Delaunay
    # Straight-sided tetrahedra: the P2 field lives on them. gmsh 4.8's curved P2 elements
    # came out inverted on thin walls with holes (fenicsx.md).
    gmsh.option.setNumber("Mesh.ElementOrder", 1)


def jacobian_ratios() -> np.ndarray:
    """Per tetrahedron, min(detJ) / max|detJ| over Gauss points and vertices (<= 0: the
    element is inverted). gmsh 4.8 has no getElementQualities."""
    import gmsh

    out = [np.zeros(0)]
    for et in gmsh.model.mesh.getElementTypes(3):
        loc, _ = gmsh.model.mesh.getIntegrationPoints(et, "Gauss4")
        loc = np.concatenate([loc, [0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1]])
        _, det, _ = gmsh.model.mesh.getJacobians(et, loc)
        det = np.asarray(det).reshape(-1, len(loc) // 3)
        out.append(det.min(axis=1) / np.abs(det).max(axis=1))
    return np.concatenate(out)


def _curve_segments(ptag: int) -> np.ndarray:
    import gmsh

    segs = []
    for ent in gmsh.model.getEntitiesForPhysicalGroup(1, ptag):
        _, _, nodes = gmsh.model.mesh.getElements(1, ent)
        for conn in nodes:
            conn = np.asarray(conn).reshape(-1, 2)    # linear mesh: 2-node lines
            xyz = np.array([gmsh.model.mesh.getNode(int(n))[0] for n in conn.ravel()])
            segs.append(xyz.reshape(-1, 2, 3))
    return np.concatenate(segs) if segs else np.zeros((0, 2, 3))


def _point_coords(ptag: int) -> np.ndarray:
    import gmsh

    nodes, xyz = gmsh.model.mesh.getNodesForPhysicalGroup(0, ptag)
    return np.asarray(xyz).reshape(-1, 3)

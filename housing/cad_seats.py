"""Where the bearing seats are on the CAD model (faces of a bore, or of a mid-surface
cylinder), the mesh size field refined there, and the mesh's element checks (Jacobians)
and physical-group readers.
"""
from __future__ import annotations

import numpy as np

from .request import Seat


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
        ax, rad = _axial_and_radial(s, c, a)
        if np.all(np.abs(rad - seat.radius) < tol) and ax.min() < seat.width / 2 \
                and ax.max() > -seat.width / 2:
            faces.append(s)
    return faces


def _axial_and_radial(s: int, c, a):
    """Axial and radial coordinates [m] about the axis a through c of 25 points of surface
    ``s`` (a 5 x 5 grid over its parameter range)."""
    import gmsh

    lo, hi = gmsh.model.getParametrizationBounds(2, s)
    u = np.linspace(lo[0], hi[0], 5)
    v = np.linspace(lo[1], hi[1], 5)
    uv = np.array([[x, y] for x in u for y in v]).ravel()
    p = np.asarray(gmsh.model.getValue(2, s, uv)).reshape(-1, 3) - c
    ax = p @ a
    return ax, np.linalg.norm(p - np.outer(ax, a), axis=1)


#: A mid-surface seat's cylinder lies within this factor of the bore radius (about it: the
#: bore's wall has its mid-surface half a wall thickness outside the bore).
MIDSURFACE_SEAT_RADIUS_RANGE = 0.5


def _face_radius(s: int, c, a, extent: float):
    """(radius, axial min, axial max) of surface ``s`` if it lies on a cylinder about the
    axis a through c (25 parameter samples), else None."""
    ax, rad = _axial_and_radial(s, c, a)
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
    # came out inverted on thin walls with holes (docs/fenicsx.md).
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

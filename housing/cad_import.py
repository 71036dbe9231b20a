"""A CAD file read into gmsh, conforming and named, on one process.

STEP, IGES and BREP come in through gmsh's OpenCASCADE kernel, gmsh ``.geo`` scripts
through gmsh's own parser. The model is checked for its units (from its extent), healed,
fragmented so that touching parts share their interface faces, and given one physical
volume per named part. A mid-surface model (faces only, for the shell formulation) is
fragmented so that faces meeting along a line share it, and given one physical surface per
named part. Lengths are metres.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from .errors import HousingInputError
from .gmsh_session import quiet_stdout

log = logging.getLogger(__name__)


OCC_SUFFIXES = (".step", ".stp", ".iges", ".igs", ".brep", ".brp")


GEO_SUFFIXES = (".geo",)


#: Plausible overall size of a housing model [m]; outside it the units are surely wrong.
PLAUSIBLE_EXTENT_M = (1e-4, 100.0)


class CadError(HousingInputError):
    """A CAD file that cannot be turned into a valid housing mesh."""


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

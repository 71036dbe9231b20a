"""Where a scene's housing modes come from: the request, the cache, and its freshness.

Deciding whether the cached modes file matches the scene needs no FEniCSx: the request and
its provenance are plain data (housing.request), and the modes file is read with h5py.
Only when the modes must be (re)computed is housing.pipeline, and with it FEniCSx, imported.
"""
from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Callable, Optional

from coupling.errors import GearsInputError, SceneError
from coupling.scene.spec import HousingSpec, Scene

log = logging.getLogger(__name__)

# Built-in CAD, per formulation: (file stem, geometry builder in meshes.grinder_housing,
# the dimension of its parts).
BUILTIN_CAD = {"builtin:grinder": {"solid": ("grinder_housing", "solid_parts", 3),
                                   "shell": ("grinder_housing_midsurface", "midsurface_parts",
                                             2)}}


def cad_path(scene: Scene, cache_dir: Path) -> Path:
    """The CAD file of a scene's housing; a built-in one is generated into ``cache_dir``.

    A built-in STEP file is named after a hash of its generator's source, so a changed
    generator makes a new file (and, through its content hash, stale modes), never a
    silently reused old one. Each process writes its own temporary file and moves it into
    place, so concurrent MPI ranks cannot trip over each other.
    """
    h = scene.housing
    if h.cad in BUILTIN_CAD:
        import hashlib
        import os

        import meshes.grinder_housing as generator

        digest = hashlib.sha256(Path(generator.__file__).read_bytes()).hexdigest()[:12]
        from housing.step_writer import write_named_step

        stem, builder, dim = BUILTIN_CAD[h.cad][h.formulation]
        path = Path(cache_dir) / f"{stem}-{digest}.step"
        if not path.exists():
            log.info("generating the built-in housing %s", path)
            partial = path.with_name(f"{path.stem}.{os.getpid()}.partial.step")
            write_named_step(partial, getattr(generator, builder), dim, "grinder-housing")
            os.replace(partial, path)
        return path
    path = Path(h.cad)
    if not path.is_absolute():
        path = Path(scene.source).parent / path
    if not path.is_file():
        raise SceneError(scene.source, "housing.cad",
                         "an existing CAD file (STEP, IGES, BREP, .geo) or 'builtin:grinder'",
                         h.cad)
    return path


def modes_request(scene: Scene, cache_dir: Path, n_modes: Optional[int] = None,
                  f_max_hz: Optional[float] = None, mesh_size: Optional[float] = None):
    """The housing.request.ModesRequest of a scene (command-line overrides win)."""
    import dataclasses

    from housing.request import from_housing_spec

    h: HousingSpec = scene.housing
    if not h.materials:
        raise SceneError(scene.source, "housing.materials",
                         "at least one [[housing.materials]] table")
    request = from_housing_spec(h, cad_path(scene, cache_dir))
    overrides = {k: v for k, v in (("n_modes", n_modes), ("f_max_hz", f_max_hz),
                                   ("mesh_size", mesh_size)) if v is not None}
    # A count or a frequency limit given on the command line replaces the scene's choice
    # rather than being capped by the other one.
    if f_max_hz is not None and n_modes is None:
        overrides["n_modes"] = None
    if n_modes is not None and f_max_hz is None:
        overrides["f_max_hz"] = None
    if request.n_modes is None and request.f_max_hz is None and "f_max_hz" not in overrides:
        overrides.setdefault("n_modes", 20)
    return dataclasses.replace(request, **overrides)


def stale_reason(modes_path: Path, request) -> Optional[str]:
    """Why the modes file does not match the request (None when it is current)."""
    from housing.modes_file import ModesFileError, read_provenance
    from housing.request import request_provenance

    if not Path(modes_path).exists():
        return "there is no modes file yet"
    try:
        have = read_provenance(modes_path)
    except ModesFileError as exc:
        return str(exc)
    want = json.loads(json.dumps(request_provenance(request), sort_keys=True))
    changed = sorted(k for k in want if have.get(k) != want[k])
    return f"it was made with other {', '.join(changed)}" if changed else None


def recompute_reason(modes_path: Path, request, force: bool = False) -> Optional[str]:
    """Why the modes are to be computed (None: the file is current and not forced): the
    file's own fault first, so that a forced run with no modes file says so rather than
    "asked to recompute"."""
    reason = stale_reason(modes_path, request)
    if reason is None and force:
        return "asked to recompute"
    return reason


def ensure_modes(request, modes_path: Path, say: Callable[[str], None] = log.info,
                 progress=None, force: bool = False):
    """Read the modes file if it is current; otherwise compute and write it, and say why.

    The new file is written beside the old one and then moved over it, so a failed
    computation leaves the previous modes file as it was.
    """
    from coupling.run.files import written
    from housing.modes_file import ModesFileError, read_modes, write_modes

    modes_path = Path(modes_path)
    reason = recompute_reason(modes_path, request, force)
    if reason is None:
        try:
            return read_modes(modes_path), None
        except ModesFileError as exc:
            # A cache whose provenance reads but whose arrays are damaged: computed again,
            # as a missing or stale one is (the user did not name this file).
            reason = f"it is damaged ({exc})"
    say(f"computing housing modes into {modes_path}: {reason}")
    try:
        from housing.pipeline import compute_modes
    except ImportError as exc:
        raise GearsInputError(f"the housing modes need FEniCSx (dolfinx, petsc4py, slepc4py, "
                              f"gmsh), which cannot be imported: {exc}") from None
    data, report = compute_modes(request, progress=progress)
    if data is not None:              # None on the other MPI ranks
        with written(modes_path) as partial:
            write_modes(partial, data)
    return data, report

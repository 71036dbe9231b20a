"""What a housing-modes computation is asked to do, as plain frozen data, and its provenance.

This module imports no FEniCSx or gmsh module: the rest of GEARS uses it to decide whether a
modes file still matches a scene (compare :func:`request_provenance` with the one stored in
the file) without loading FEniCSx. Everything is SI: metres, pascals, kilograms, hertz.
"""
from __future__ import annotations

import hashlib
import importlib.metadata
import logging
import math
import subprocess
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path
from typing import Optional

from .errors import HousingInputError, HousingNotImplementedError

log = logging.getLogger(__name__)

#: Bumped when the pipeline changes in a way that changes its results for the same request,
#: so that modes files made by an older pipeline are seen as stale.
PIPELINE_VERSION = 1
#: Modes computed when a request gives neither ``n_modes`` nor ``f_max_hz`` (rigid included).
DEFAULT_N_MODES = 20
FORMULATIONS = ("solid", "shell")


Vec3 = tuple  # (x, y, z) [m]


@dataclass(frozen=True)
class Material:
    """Linear elastic material of one physical volume ('*': every volume not named); for the
    shell formulation ``volume`` names a physical surface of the mid-surface model.

    E [Pa], nu [-], rho [kg/m^3]; thickness [m] is for the shell formulation only (and
    required by it).
    """

    volume: str
    E: float
    nu: float
    rho: float
    thickness: Optional[float] = None

    def __post_init__(self):
        _positive(f"material '{self.volume}': E [Pa]", self.E)
        _positive(f"material '{self.volume}': rho [kg/m^3]", self.rho)
        if not (0.0 <= self.nu < 0.5):
            raise HousingInputError(f"material '{self.volume}': expected 0 <= nu < 0.5, "
                                    f"got {self.nu!r}")
        if self.thickness is not None:
            _positive(f"material '{self.volume}': thickness [m]", self.thickness)


@dataclass(frozen=True)
class AddedMass:
    """Non-structural mass [kg] spread uniformly over the volume of the cells of physical
    volume ``volume`` ('*': any) whose centroids lie in the box ``box_min``..``box_max`` [m]."""

    name: str
    mass: float
    volume: str = "*"
    box_min: Vec3 = (-1e9, -1e9, -1e9)
    box_max: Vec3 = (1e9, 1e9, 1e9)

    def __post_init__(self):
        _positive(f"added mass '{self.name}': mass [kg]", self.mass)
        object.__setattr__(self, "box_min", _vec3(f"added mass '{self.name}': box_min",
                                                  self.box_min))
        object.__setattr__(self, "box_max", _vec3(f"added mass '{self.name}': box_max",
                                                  self.box_max))
        if any(a > b for a, b in zip(self.box_min, self.box_max)):
            raise HousingInputError(f"added mass '{self.name}': box_min must not exceed box_max")


@dataclass(frozen=True)
class Seat:
    """A bearing seat: the bore surface of radius ``radius`` [m] about ``axis`` through
    ``center`` [m], over the axial band of width ``width`` [m] centred on ``center``; or,
    with ``group``, the physical surface of that name (solid models), whatever its shape
    (``center`` and ``axis`` then only describe it; radius and width may be 0)."""

    name: str
    center: Vec3
    axis: Vec3
    radius: float
    width: float
    group: str = ""

    def __post_init__(self):
        object.__setattr__(self, "center", _vec3(f"seat '{self.name}': center", self.center))
        axis = _vec3(f"seat '{self.name}': axis", self.axis)
        if math.hypot(*axis) == 0.0:
            raise HousingInputError(f"seat '{self.name}': the axis must not be zero")
        object.__setattr__(self, "axis", axis)
        if not self.group:
            _positive(f"seat '{self.name}': radius [m]", self.radius)
            _positive(f"seat '{self.name}': width [m]", self.width)


@dataclass(frozen=True)
class Sensor:
    """An accelerometer point [m] on (or very near) the housing surface."""

    name: str
    position: Vec3

    def __post_init__(self):
        object.__setattr__(self, "position", _vec3(f"sensor '{self.name}'", self.position))


@dataclass(frozen=True)
class Support:
    """Displacement components ``directions`` (letters of 'xyz') held at zero on the physical
    group ``region`` (a surface, curve or point of the CAD model). Not a scene key: the
    benchmarks use it for simple supports (e.g. only z on a plate's edges)."""

    region: str
    directions: str = "xyz"

    def __post_init__(self):
        if not self.region:
            raise HousingInputError("support: the region name must not be empty")
        if not self.directions or set(self.directions) - set("xyz"):
            raise HousingInputError(f"support '{self.region}': directions must be letters of "
                                    f"'xyz', got {self.directions!r}")


@dataclass(frozen=True)
class ModesRequest:
    """Everything that determines a housing's modes.

    cad : CAD file (STEP, IGES, BREP or gmsh .geo).
    materials, seats, sensors, added_masses : tuples of the dataclasses above.
    mesh_size : global mesh size [m]; seat_mesh_size [m] near the seats (default a third).
    n_modes : number of modes kept, rigid-body modes included; f_max_hz [Hz]: keep every
        mode below it (with both, the modes below f_max_hz, at most n_modes).
    damping_ratio : modal damping ratio of every mode [-].
    clamped : physical group (surface, curve or point) held fixed; '' for free-free.
    supports : further :class:`Support` s holding only some components (not a scene key).
    formulation : 'solid' (P2 tetrahedra on a solid CAD model) or 'shell' (Reissner-Mindlin
        shell on a mid-surface CAD model; every material needs its thickness; the clamp holds
        displacements and rotations, a Support only the displacements it names).
    """

    cad: str
    materials: tuple
    mesh_size: float
    seat_mesh_size: Optional[float] = None
    seats: tuple = ()
    sensors: tuple = ()
    added_masses: tuple = ()
    n_modes: Optional[int] = None
    f_max_hz: Optional[float] = None
    damping_ratio: float = 0.02
    clamped: str = ""
    formulation: str = "solid"
    supports: tuple = ()

    def __post_init__(self):
        for name in ("materials", "seats", "sensors", "added_masses", "supports"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        object.__setattr__(self, "cad", str(self.cad))
        _positive("mesh_size [m]", self.mesh_size)
        if self.seat_mesh_size is not None:
            _positive("seat_mesh_size [m]", self.seat_mesh_size)
        if self.n_modes is not None and (int(self.n_modes) != self.n_modes or self.n_modes < 1):
            raise HousingInputError(f"n_modes: expected a positive integer, got {self.n_modes!r}")
        if self.f_max_hz is not None:
            _positive("f_max_hz [Hz]", self.f_max_hz)
        if not (0.0 <= self.damping_ratio < 1.0):
            raise HousingInputError(f"damping_ratio: expected 0 <= h < 1, got "
                                    f"{self.damping_ratio!r}")
        if self.formulation not in FORMULATIONS:
            raise HousingInputError(f"formulation: expected one of {FORMULATIONS}, got "
                                    f"{self.formulation!r}")
        if not self.materials:
            raise HousingInputError("materials: give at least one (volume '*' for all)")
        if self.formulation == "shell":
            for m in self.materials:
                if m.thickness is None:
                    raise HousingInputError(
                        f"material '{m.volume}': the shell formulation needs its thickness "
                        "[m] (thickness_m)")
        for kind in ("materials", "seats", "sensors", "added_masses"):
            key = "volume" if kind == "materials" else "name"
            names = [getattr(x, key) for x in getattr(self, kind)]
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise HousingInputError(f"{kind}: the names must be unique; repeated: "
                                        + ", ".join(dup))

    @property
    def effective_seat_mesh_size(self) -> float:
        """Mesh size at the seats [m]."""
        return self.seat_mesh_size if self.seat_mesh_size is not None else self.mesh_size / 3

    @property
    def free_free(self) -> bool:
        """No support at all: the six rigid-body modes belong in the mode set."""
        return self.clamped == "" and not self.supports

    @property
    def all_supports(self) -> tuple:
        """The clamp (all components) and the partial supports, as Supports."""
        return ((Support(self.clamped),) if self.clamped else ()) + self.supports

    @property
    def effective_n_modes(self) -> Optional[int]:
        """n_modes, or the default when neither n_modes nor f_max_hz is given."""
        if self.n_modes is None and self.f_max_hz is None:
            return DEFAULT_N_MODES
        return self.n_modes


#: What each formulation's modes are computed with (part of the provenance).
ELEMENTS = {"solid": "P2 on straight-sided tetrahedra",
            "shell": "Reissner-Mindlin shell: P2 displacements, CR rotations, flat triangles"}


def require_supported(req: ModesRequest) -> None:
    """Raise a clear error for what the pipeline cannot compute (nothing at present: both
    formulations are available)."""
    if req.formulation not in ELEMENTS:
        raise HousingNotImplementedError(f"{req.cad}: formulation '{req.formulation}' is not "
                                         f"available; expected one of {tuple(ELEMENTS)}")


def from_housing_spec(spec, cad_path) -> ModesRequest:
    """A request from a scene's housing table: a ``coupling.scene.spec.HousingSpec`` or a dict with
    the same keys (``mesh_size_m``, ``seats`` as tables with ``center_m`` ..., see
    ``meshes.grinder_housing`` for the built-in grinder's tables). ``cad_path`` is the CAD
    file to use (a built-in one already generated)."""
    get = _getter(spec)
    mats = tuple(Material(_getter(m)("volume"), _getter(m)("youngs_modulus_Pa"),
                          _getter(m)("poisson_ratio"), _getter(m)("density_kg_per_m3"),
                          _getter(m)("thickness_m", None)) for m in get("materials", ()))
    seats = tuple(Seat(g("name"), g("center_m"), g("axis", (1.0, 0.0, 0.0)),
                       g("radius_m", None) or 0.0, g("width_m", None) or 0.0, g("group", ""))
                  for g in map(_getter, get("seats", ())))
    sensors = tuple(Sensor(g("name"), g("position_m")) for g in map(_getter, get("sensors", ())))
    masses = tuple(AddedMass(g("name"), g("mass_kg"), g("volume", "*"),
                             g("box_min_m", (-1e9,) * 3), g("box_max_m", (1e9,) * 3))
                   for g in map(_getter, get("added_masses", ())))
    return ModesRequest(cad=str(cad_path), materials=mats, mesh_size=get("mesh_size_m", 0.006),
                        seat_mesh_size=get("seat_mesh_size_m", None), seats=seats,
                        sensors=sensors, added_masses=masses, n_modes=get("n_modes", None),
                        f_max_hz=get("f_max_Hz", None),
                        damping_ratio=get("modal_damping_ratio", 0.02),
                        clamped=get("clamped", ""), formulation=get("formulation", "solid"))


# ----------------------------------------------------------------------------- provenance
def request_provenance(req: ModesRequest) -> dict:
    """Everything that determines the modes of ``req``, as JSON-able data.

    Two requests with equal provenance give the same modes file; a modes file whose stored
    provenance differs from the scene's is stale. The CAD file enters by its content hash
    only (moving or renaming it changes nothing), and the dolfinx and gmsh versions by their
    package metadata (neither is imported here).
    """
    return {
        "pipeline_version": PIPELINE_VERSION,
        "cad_sha256": cad_sha256(req.cad),
        "formulation": req.formulation,
        "mesh_size_m": float(req.mesh_size),
        "seat_mesh_size_m": float(req.effective_seat_mesh_size),
        "element": ELEMENTS[req.formulation],
        "materials": [_plain(m) for m in req.materials],
        "added_masses": [_plain(a) for a in req.added_masses],
        "seats": [_plain(s) for s in req.seats],
        "sensors": [_plain(s) for s in req.sensors],
        "n_modes": req.effective_n_modes,
        "f_max_hz": None if req.f_max_hz is None else float(req.f_max_hz),
        "damping_ratio": float(req.damping_ratio),
        "clamped": req.clamped,
        "supports": [_plain(s) for s in req.supports],
        "dolfinx_version": package_version(("fenics-dolfinx",), ("python3-dolfinx",)),
        "gmsh_version": package_version(("gmsh",), ("python3-gmsh", "gmsh")),
    }


def cad_sha256(path) -> str:
    """sha256 of a CAD file's content. For STEP only the DATA section is hashed: the HEADER
    carries a time stamp and the file name, which change on every export of the same part."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise HousingInputError(f"{path}: cannot read the CAD file ({exc.strerror})") from None
    if path.suffix.lower() in (".step", ".stp"):
        start = data.find(b"\nDATA;")
        if start >= 0:
            data = data[start:]
    return hashlib.sha256(data).hexdigest()


@lru_cache(maxsize=None)
def package_version(dist_names: tuple, deb_names: tuple) -> str:
    """Version of an installed package from Python metadata, else from Debian's dpkg."""
    for name in dist_names:
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pass
    for name in deb_names:
        try:
            out = subprocess.run(["dpkg-query", "-W", "-f=${Version}", name],
                                 capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.SubprocessError):
            break
        if out.returncode == 0 and out.stdout.strip():
            return out.stdout.strip()
    return "unknown"


# ----------------------------------------------------------------------------- helpers
def _plain(obj) -> dict:
    """A dataclass as JSON-able data (tuples become lists, numbers floats)."""
    def conv(v):
        if isinstance(v, (tuple, list)):
            return [conv(x) for x in v]
        if isinstance(v, bool) or v is None or isinstance(v, str):
            return v
        return float(v)
    return {k: conv(v) for k, v in asdict(obj).items()}


def _positive(what: str, value) -> None:
    try:
        ok = math.isfinite(value) and value > 0
    except TypeError:
        ok = False
    if not ok:
        raise HousingInputError(f"{what}: expected a positive finite number, got {value!r}")


def _vec3(what: str, value) -> tuple:
    try:
        vec = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        vec = ()
    if len(vec) != 3 or not all(math.isfinite(x) for x in vec):
        raise HousingInputError(f"{what}: expected three finite numbers [m], got {value!r}")
    return vec


def _getter(obj):
    """Read keys of a dict or attributes of an object alike."""
    if isinstance(obj, dict):
        return lambda key, *default: obj.get(key, *default) if default else obj[key]
    return lambda key, *default: getattr(obj, key, *default)

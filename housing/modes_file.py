"""The modes file: a housing reduced to its modes, in HDF5 that numpy and h5py alone read.

Root datasets (other tools can rely on them):

- ``frequencies_hz`` (n_modes,): natural frequencies [Hz], rigid-body modes first;
- ``modal_masses_kg`` (n_modes,): phi^T M phi (1 for mass-normalised modes);
- ``damping_ratios`` (n_modes,): modal damping ratio h_i of paper Eq. 23;
- ``phi_seats`` (n_seats, 3, n_modes): seat translations x, y, z of each mass-normalised
  mode [m / sqrt(kg)], the RBE3-style weighted average over each seat's patch;
- ``residual_flexibility_m_per_N`` (n_seats * 3, n_seats * 3): static flexibility of the
  seats left out by the kept elastic modes (rigid-body motion removed);
- ``phi_sensors`` (n_sensors, 3, n_modes): accelerometer points;
- ``seat_names``, ``sensor_names``: names, in the order of the rows above;
- group ``mesh``: ``points`` (N, 3) [m], ``cells`` (C, k), attribute ``cell_type``;
- ``mode_shapes`` (n_modes, N, 3): each mode at the mesh points, for export.

Attributes of the root carry the provenance: ``provenance`` (JSON: CAD file hash, mesh
settings, materials, formulation, dolfinx version), ``n_rigid_modes``, ``total_mass_kg``.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import HousingInputError

FORMAT_VERSION = 1

#: The mesh cells a modes file holds (solid, shell) and their points per cell.
CELL_POINTS = {"tetra": 4, "triangle": 3}


@dataclass(frozen=True)
class ModesData:
    """A modal housing: plain arrays, SI units (see the module docstring for shapes)."""

    frequencies_hz: np.ndarray
    modal_masses_kg: np.ndarray
    damping_ratios: np.ndarray
    seat_names: tuple
    phi_seats: np.ndarray
    residual_flexibility_m_per_N: np.ndarray
    sensor_names: tuple
    phi_sensors: np.ndarray
    points: np.ndarray
    cells: np.ndarray
    cell_type: str
    mode_shapes: np.ndarray
    n_rigid_modes: int
    total_mass_kg: float
    provenance: dict = field(default_factory=dict)

    @property
    def n_modes(self) -> int:
        return len(self.frequencies_hz)

    @property
    def omega(self) -> np.ndarray:
        """Natural angular frequencies [rad/s]."""
        return 2 * np.pi * self.frequencies_hz


def write_modes(path, data: ModesData) -> None:
    import h5py

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w") as f:
        f.attrs["format"] = "gears-modes"
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["n_rigid_modes"] = int(data.n_rigid_modes)
        f.attrs["total_mass_kg"] = float(data.total_mass_kg)
        f.attrs["provenance"] = json.dumps(data.provenance, sort_keys=True)
        f["frequencies_hz"] = np.asarray(data.frequencies_hz, float)
        f["frequencies_hz"].attrs["unit"] = "Hz"
        f["modal_masses_kg"] = np.asarray(data.modal_masses_kg, float)
        f["damping_ratios"] = np.asarray(data.damping_ratios, float)
        f["phi_seats"] = np.asarray(data.phi_seats, float).reshape(len(data.seat_names), 3, data.n_modes)
        f["phi_seats"].attrs["axes"] = "seat, direction (x, y, z), mode"
        f["residual_flexibility_m_per_N"] = np.asarray(data.residual_flexibility_m_per_N, float)
        f["phi_sensors"] = np.asarray(data.phi_sensors, float).reshape(len(data.sensor_names), 3,
                                                                     data.n_modes)
        f["phi_sensors"].attrs["axes"] = "sensor, direction (x, y, z), mode"
        f["seat_names"] = np.array(data.seat_names, dtype=h5py.string_dtype())
        f["sensor_names"] = np.array(data.sensor_names, dtype=h5py.string_dtype())
        mesh = f.create_group("mesh")
        mesh["points"] = np.asarray(data.points, float)
        mesh["cells"] = np.asarray(data.cells, np.int64)
        mesh.attrs["cell_type"] = data.cell_type
        f.create_dataset("mode_shapes", data=np.asarray(data.mode_shapes, np.float32),
                         compression="gzip", compression_opts=4)
        f["mode_shapes"].attrs["axes"] = "mode, point, direction (x, y, z)"


class ModesFileError(HousingInputError):
    """A modes file that cannot be read as one."""


#: What h5py and the checks here raise for a damaged file: HDF5's errors (OSError,
#: KeyError, RuntimeError), data types it cannot map (TypeError, ValueError), an
#: allocation it cannot make (MemoryError).
_DAMAGE = (OSError, KeyError, RuntimeError, TypeError, ValueError, IndexError,
           OverflowError, MemoryError)

#: Deflate compresses at most about 1032:1: a dataset that would unpack to more than this
#: many times the file's size is a damaged shape, not data (and is not allocated).
_MAX_EXPANSION = 1100


def read_provenance(path) -> dict:
    """The provenance of a modes file, without reading its arrays."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            _check_format(f, path)
            return _provenance(f, path)
    except ModesFileError:
        raise
    except _DAMAGE as exc:
        raise ModesFileError(f"{path}: not a readable GEARS modes file ({exc})") from None


def _names(dataset) -> tuple:
    return tuple(s.decode() if isinstance(s, bytes) else str(s) for s in dataset[()])


def read_modes(path) -> ModesData:
    """Read a modes file with h5py alone (no FEniCSx). A ModesFileError naming the file
    for one that HDF5 cannot read, that lacks a dataset or attribute, or whose datasets'
    shapes, types or values disagree (see the module docstring)."""
    import h5py

    path = Path(path)
    try:
        size = path.stat().st_size
        with h5py.File(path, "r") as f:
            return _read(_Reader(f, path, size))
    except ModesFileError:            # a ValueError too: not to be wrapped again
        raise
    except _DAMAGE as exc:
        raise ModesFileError(f"{path}: not a readable GEARS modes file ({exc})") from None


#: The child's script for :func:`check_modes_file`: exit 3 with the message on a damaged
#: file, 0 when it reads.
_CHECK = """
import sys
sys.path.insert(0, sys.argv[1])
from housing.modes_file import ModesFileError, read_modes
try:
    read_modes(sys.argv[2])
except ModesFileError as exc:
    print(exc, file=sys.stderr)
    sys.exit(3)
"""


def check_modes_file(path, timeout_s: float = 120.0) -> None:
    """Read the modes file once in a child process (about 0.2 s): a ModesFileError naming
    the file when it is damaged, also where a damaged file crashes the HDF5 library
    itself. It does: a flipped byte in a variable-length string's heap segfaults
    libhdf5 1.10 inside h5py, a death no ``except`` sees. For a file a user gives
    directly; a crash there would leave no message at all."""
    import signal
    import subprocess
    import sys

    root = str(Path(__file__).resolve().parents[1])
    try:
        done = subprocess.run([sys.executable, "-c", _CHECK, root, str(path)],
                              capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        raise ModesFileError(f"{path}: not a readable GEARS modes file (HDF5 did not finish "
                             f"reading it in {timeout_s:g} s)") from None
    if done.returncode == 0:
        return
    if done.returncode == 3:
        raise ModesFileError(done.stderr.strip().splitlines()[-1])
    if done.returncode < 0:
        try:
            name = signal.Signals(-done.returncode).name
        except ValueError:
            name = f"signal {-done.returncode}"
        raise ModesFileError(f"{path}: not a readable GEARS modes file (the HDF5 library "
                             f"crashed reading it, {name}: the file is damaged)")
    tail = (done.stderr.strip().splitlines() or ["no message"])[-1]
    raise ModesFileError(f"{path}: not a readable GEARS modes file (reading it failed: "
                         f"{tail})")


def _read(r: "_Reader") -> ModesData:
    """The datasets of an open modes file, each checked against the others' sizes."""
    _check_format(r.f, r.path)
    freqs = r.numbers("frequencies_hz", (None,), "(n_modes,)")
    n = len(freqs)
    if n == 0:
        raise ModesFileError(f"{r.path}: dataset 'frequencies_hz' is empty: expected at "
                             "least one mode")
    seats, sensors = r.names("seat_names"), r.names("sensor_names")
    s, k = len(seats), len(sensors)
    points = r.numbers("mesh/points", (None, 3), "(n_points, 3)")
    cells = r.numbers("mesh/cells", (None, None), "(n_cells, points per cell)", kinds="iu")
    if cells.size and not (0 <= cells.min() and cells.max() < len(points)):
        raise ModesFileError(f"{r.path}: dataset 'mesh/cells': expected point numbers from 0 "
                             f"to {len(points) - 1}, found {cells.min()} to {cells.max()}")
    cell_type = r.text(r.f["mesh"].attrs, "mesh", "cell_type")
    if CELL_POINTS.get(cell_type) != cells.shape[1]:
        raise ModesFileError(f"{r.path}: attribute 'cell_type' of mesh = {_shown(cell_type)} "
                             f"with {cells.shape[1]} points per cell: expected "
                             + " or ".join(f"'{k}' ({n} points)" for k, n in
                                           CELL_POINTS.items()))
    return ModesData(
        frequencies_hz=freqs,
        modal_masses_kg=r.numbers("modal_masses_kg", (n,), "(n_modes,)"),
        damping_ratios=r.numbers("damping_ratios", (n,), "(n_modes,)"),
        seat_names=seats, phi_seats=r.numbers("phi_seats", (s, 3, n), "(n_seats, 3, n_modes)"),
        residual_flexibility_m_per_N=r.numbers("residual_flexibility_m_per_N", (3 * s, 3 * s),
                                               "(3 n_seats, 3 n_seats)"),
        sensor_names=sensors,
        phi_sensors=r.numbers("phi_sensors", (k, 3, n), "(n_sensors, 3, n_modes)"),
        points=points, cells=cells, cell_type=cell_type,
        mode_shapes=r.numbers("mode_shapes", (n, len(points), 3), "(n_modes, n_points, 3)"),
        n_rigid_modes=r.whole(r.f.attrs, "n_rigid_modes", 0, n),
        total_mass_kg=r.number(r.f.attrs, "total_mass_kg"),
        provenance=_provenance(r.f, r.path))


def _check_format(f, path) -> None:
    if not (isinstance(f.attrs.get("format"), str) and f.attrs["format"] == "gears-modes"):
        raise ModesFileError(f"{path}: not a GEARS modes file (attribute 'format': expected "
                             "'gears-modes')")
    version = f.attrs.get("format_version", FORMAT_VERSION)
    if not (np.ndim(version) == 0 and np.issubdtype(np.asarray(version).dtype, np.integer)
            and 1 <= int(version) <= FORMAT_VERSION):
        raise ModesFileError(f"{path}: attribute 'format_version' = {_shown(version)}: "
                             f"expected a whole number from 1 to {FORMAT_VERSION} (a newer "
                             "GEARS writes a larger one)")


def _provenance(f, path) -> dict:
    text = f.attrs["provenance"]
    try:
        value = json.loads(text)
    except (TypeError, ValueError, RecursionError):
        value = None
    if not isinstance(value, dict):
        raise ModesFileError(f"{path}: attribute 'provenance': expected a JSON object")
    return value


@dataclass(frozen=True)
class _Reader:
    """Checked reads from an open modes file ``f`` at ``path`` of ``size`` bytes."""

    f: object
    path: Path
    size: int

    def dataset(self, name: str):
        import h5py

        ds = self.f.get(name)
        if not isinstance(ds, h5py.Dataset):
            raise ModesFileError(f"{self.path}: dataset '{name}' missing: expected a whole "
                                 "GEARS modes file (as `gears modes` writes it)")
        if ds.size * ds.dtype.itemsize > _MAX_EXPANSION * self.size + 2 ** 20:
            raise ModesFileError(f"{self.path}: dataset '{name}' of shape {ds.shape}: more "
                                 f"than the {self.size}-byte file can hold (a damaged shape)")
        return ds

    def numbers(self, name: str, shape: tuple, words: str, kinds: str = "fiu") -> np.ndarray:
        """A numeric dataset of ``shape`` (None: any length), finite floats unless
        ``kinds`` is integers only."""
        ds = self.dataset(name)
        if ds.dtype.kind not in kinds:
            raise ModesFileError(f"{self.path}: dataset '{name}' of type {ds.dtype}: expected "
                                 + ("integers" if kinds == "iu" else "numbers"))
        if len(ds.shape) != len(shape) or any(w is not None and w != h
                                              for w, h in zip(shape, ds.shape)):
            want = ", ".join("any" if w is None else str(w) for w in shape)
            raise ModesFileError(f"{self.path}: dataset '{name}' of shape {ds.shape}: "
                                 f"expected {words} = ({want})")
        if kinds == "iu":
            return ds[()].astype(np.int64)
        data = ds[()].astype(float)
        if not np.all(np.isfinite(data)):
            raise ModesFileError(f"{self.path}: dataset '{name}': expected finite numbers, "
                                 "found NaN or infinity")
        return data

    def names(self, name: str) -> tuple:
        import h5py

        ds = self.dataset(name)
        if ds.ndim != 1 or not (h5py.check_string_dtype(ds.dtype) or ds.dtype.kind == "S"):
            raise ModesFileError(f"{self.path}: dataset '{name}' of type {ds.dtype} and shape "
                                 f"{ds.shape}: expected a list of names (strings)")
        return _names(ds)

    def text(self, attrs, owner: str, name: str) -> str:
        value = attrs[name]
        value = value.decode() if isinstance(value, bytes) else value
        if not isinstance(value, str):
            raise ModesFileError(f"{self.path}: attribute '{name}' of {owner}: expected a "
                                 f"string, got {_shown(value)}")
        return value

    def whole(self, attrs, name: str, low: int, high: int) -> int:
        value = attrs[name]
        if not (np.ndim(value) == 0 and np.issubdtype(np.asarray(value).dtype, np.integer)
                and low <= int(value) <= high):
            raise ModesFileError(f"{self.path}: attribute '{name}' = {_shown(value)}: "
                                 f"expected a whole number from {low} to {high}")
        return int(value)

    def number(self, attrs, name: str) -> float:
        value = attrs[name]
        if not (np.ndim(value) == 0 and np.asarray(value).dtype.kind in "fiu"
                and np.isfinite(value)):
            raise ModesFileError(f"{self.path}: attribute '{name}' = {_shown(value)}: "
                                 "expected a finite number")
        return float(value)


def _shown(value) -> str:
    """An attribute's value for a message: its repr, cut to 60 characters."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."

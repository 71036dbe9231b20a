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


def read_provenance(path) -> dict:
    """The provenance of a modes file, without reading its arrays."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != "gears-modes":
                raise ModesFileError(f"{path}: not a GEARS modes file")
            return json.loads(f.attrs["provenance"])
    except (OSError, KeyError, ValueError) as exc:
        if isinstance(exc, ModesFileError):
            raise
        raise ModesFileError(f"{path}: not a readable GEARS modes file ({exc})") from None


def _names(dataset) -> tuple:
    return tuple(s.decode() if isinstance(s, bytes) else str(s) for s in dataset[()])


def read_modes(path) -> ModesData:
    """Read a modes file with h5py alone (no FEniCSx)."""
    import h5py

    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != "gears-modes":
                raise ModesFileError(f"{path}: not a GEARS modes file")
            return ModesData(
                frequencies_hz=f["frequencies_hz"][()], modal_masses_kg=f["modal_masses_kg"][()],
                damping_ratios=f["damping_ratios"][()], seat_names=_names(f["seat_names"]),
                phi_seats=f["phi_seats"][()],
                residual_flexibility_m_per_N=f["residual_flexibility_m_per_N"][()],
                sensor_names=_names(f["sensor_names"]), phi_sensors=f["phi_sensors"][()],
                points=f["mesh/points"][()], cells=f["mesh/cells"][()],
                cell_type=str(f["mesh"].attrs["cell_type"]),
                mode_shapes=f["mode_shapes"][()].astype(float),
                n_rigid_modes=int(f.attrs["n_rigid_modes"]),
                total_mass_kg=float(f.attrs["total_mass_kg"]),
                provenance=json.loads(f.attrs["provenance"]))
    except (OSError, KeyError) as exc:
        raise ModesFileError(f"{path}: not a readable GEARS modes file ({exc})") from None

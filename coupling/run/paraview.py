"""Export of a transient run to ParaView: XDMF (with HDF5 data) through meshio.

Two files, each one temporal collection whose time values are the run's times [s]:

- ``run_housing.xdmf`` (+ ``run_housing.h5``): the housing mesh of the modes file with the
  point vector ``displacement_m`` = sum_i q_i(t) phi_i, the modal superposition over the
  run's modal coordinates ``housing.q<i>`` (other ``housing.*`` DOFs, e.g. residual
  flexibility, are not modes and are left out), stored as float32 like the modes' shapes;
  beside it ``elastic_displacement_m``, the same sum without the rigid-body modes (the
  first ``n_rigid_modes``: the swing on the suspension that hides the elastic deformation);
- ``run_housing_surface.xdmf`` (+ ``.h5``): the housing's radiating surface
  (coupling/run/erp.py: a shell's triangles, a solid's boundary faces) with the same two
  point fields and per cell ``normal_velocity_m_per_s`` (all modes),
  ``elastic_normal_velocity_m_per_s`` and ``erp_density_W_per_m2`` = rho c v_n^2 of the
  elastic part (air at 20 C, sigma = 1; docs/numerics.md, "Equivalent radiated power").
  A frame's modal velocities are central differences of the stored states over one state
  interval (exact for motion slow against it; at a quarter of the states' Nyquist limit
  they read 10 % low);
- ``run_shafts.xdmf`` (+ ``run_shafts.h5``): each shaft as a polyline through its beam
  nodes, with ``displacement_m`` from their translation DOFs (zero in a torsion-only model).

The frames are taken from the states stored during the run (``output.state_interval_s``,
``Result.states``) at t0, t0 + dt, ... up to the window's end. In ParaView: open the file
(XDMF3 reader), apply "Warp By Vector" on ``displacement_m`` with a scale factor that makes
the motion visible, and press play.
"""
from __future__ import annotations

import contextlib
import logging
import math
import os
import re
import shutil
import sys
import time
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from coupling.errors import GearsInputError

log = logging.getLogger(__name__)

HOUSING, SURFACE, SHAFTS = "run_housing", "run_housing_surface", "run_shafts"
MODAL_DOF = re.compile(r"^housing\.q(\d+)$")
PROGRESS_EVERY_S = 2.0


def _tell(message: str) -> None:
    print(f"gears: {message}", file=sys.stderr, flush=True)


def modal_dofs(dof_names) -> tuple[np.ndarray, np.ndarray]:
    """(indices in q, mode numbers) of the modal coordinates ``housing.q<i>``."""
    found = [(k, int(m.group(1))) for k, name in enumerate(dof_names)
             if (m := MODAL_DOF.match(name))]
    return (np.array([k for k, _ in found], dtype=np.int64),
            np.array([i for _, i in found], dtype=np.int64))


def frame_times(t_start: float, t_end: float, frame_interval_s: float) -> np.ndarray:
    """t_start, t_start + dt, ... up to t_end (included within round-off) [s]."""
    n = int(math.floor((t_end - t_start) / frame_interval_s + 1e-9)) + 1
    return t_start + frame_interval_s * np.arange(max(n, 1))


def window_within(window_s, t_states) -> tuple[Optional[tuple[float, float]], str]:
    """A requested [start, end] window cut to the stored states' span, and a note for the
    user when it had to be cut (or, when nothing of it lies in the run, dropped for the
    whole run). ``window_s`` None: the whole run, no note."""
    if window_s is None or len(t_states) == 0:
        return None, ""
    t0, t1 = float(window_s[0]), float(window_s[1])
    lo, hi = float(t_states[0]), float(t_states[-1])
    if t1 < lo or t0 > hi:
        return None, (f"the ParaView window [{t0:g}, {t1:g}] s lies outside the run's "
                      f"[{lo:g}, {hi:g}] s; its frames cover the whole run")
    cut = (max(t0, lo), min(t1, hi))
    note = "" if cut == (t0, t1) else (f"the ParaView window [{t0:g}, {t1:g}] s is cut to "
                                       f"the run's [{cut[0]:g}, {cut[1]:g}] s")
    return cut, note


class StateInterpolator:
    """q(t) by linear interpolation between the stored states (exact at the samples)."""

    def __init__(self, t: np.ndarray, q: np.ndarray):
        self.t, self.q = np.asarray(t, float), np.asarray(q, float)

    def __call__(self, t: float) -> np.ndarray:
        if len(self.t) == 1:
            return self.q[0]
        j = int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2))
        a = float(np.clip((t - self.t[j]) / (self.t[j + 1] - self.t[j]), 0.0, 1.0))
        if a == 0.0:
            return self.q[j]
        if a == 1.0:
            return self.q[j + 1]
        return (1.0 - a) * self.q[j] + a * self.q[j + 1]


def _check_window(window_s, t_states) -> tuple[float, float]:
    lo, hi = float(t_states[0]), float(t_states[-1])
    if window_s is None:
        return lo, hi
    if len(window_s) != 2:
        raise GearsInputError(f"ParaView window: expected [start, end] in s, got {window_s!r}")
    t0, t1 = float(window_s[0]), float(window_s[1])
    tol = 1e-9 * max(1.0, abs(hi))
    if not (t0 <= t1):
        raise GearsInputError(f"ParaView window [{t0:g}, {t1:g}] s: expected start <= end")
    if t0 < lo - tol or t1 > hi + tol:
        raise GearsInputError(f"ParaView window [{t0:g}, {t1:g}] s: expected a window "
                              f"inside the run's stored states, [{lo:g}, {hi:g}] s")
    return max(t0, lo), min(t1, hi)


def _shaft_lines(layout: dict):
    """Points (N, 3) [m], line cells (C, 2), translation DOFs (N, 3) and frames (N, 3, 3)
    of all shafts, one after the other."""
    points, cells, dofs, frames = [], [], [], []
    offset = 0
    for shaft in layout.get("shafts", {}).values():
        p = np.asarray(shaft["points_m"], float).reshape(-1, 3)
        n = len(p)
        points.append(p)
        cells.append(np.column_stack([np.arange(n - 1), np.arange(1, n)]) + offset)
        dofs.append(np.asarray(shaft["translation_dofs"], np.int64).reshape(n, 3))
        frames.append(np.broadcast_to(np.asarray(shaft["frame"], float), (n, 3, 3)))
        offset += n
    if not points:
        return (np.zeros((0, 3)), np.zeros((0, 2), np.int64), np.zeros((0, 3), np.int64),
                np.zeros((0, 3, 3)))
    return (np.concatenate(points), np.concatenate(cells).astype(np.int64),
            np.concatenate(dofs), np.concatenate(frames))


def shaft_displacements(q: np.ndarray, dofs: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Global displacement (N, 3) [m] of shaft nodes: sum_k u_k e_k over the node's frame
    axes e_k, with u_k = q[dofs[:, k]] (0 where the DOF is absent, -1)."""
    local = np.where(dofs >= 0, q[np.maximum(dofs, 0)], 0.0)          # (N, 3)
    return np.einsum("nk,nkj->nj", local, frames)


def export_run(result, modes, out_dir, frame_interval_s: float, window_s=None,
               say: Callable[[str], None] = _tell) -> list[Path]:
    """Write the ParaView files of a run into ``out_dir``; returns the paths written.

    Parameters
    ----------
    result : Result
        A run with stored states (``Result.states``) and its ``layout`` description.
    modes : ModesData or None
        The housing modes of the run (needed when the run has modal coordinates). A modes
        file without a mesh gives no housing file (said through ``say``).
    frame_interval_s : float
        Time between frames [s]. Frames between stored states are linearly interpolated
        from them, so a frame interval below the state interval shows no more than the
        stored states do; at the stored times the frames are exact.
    window_s : (start, end) or None
        Times [s] of the frames, inside the stored states; None for the whole run.
    say : progress messages (about one every 2 s of a long export).

    Without housing (or without a mesh in the modes file) only ``run_shafts.xdmf`` is
    written, and a ``run_housing`` pair left from an earlier export is removed.
    """
    t_states, q_states, dof_names = _stored_states(result, frame_interval_s)
    t0, t1 = _check_window(window_s, t_states)
    times = frame_times(t0, t1, frame_interval_s)
    q_at = StateInterpolator(t_states, q_states)

    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    rows, numbers = modal_dofs(dof_names)
    shapes = _housing_shapes(modes, rows, numbers, say)
    if shapes is None:
        for stem in (HOUSING, SURFACE):
            for suffix in (".xdmf", ".h5"):
                (out_dir / f"{stem}{suffix}").unlink(missing_ok=True)
    housing = None if shapes is None else HousingFields(modes, shapes, numbers, t_states)
    files = _write_frames(out_dir, times, q_at, result.layout, housing, rows, say)
    log.info("exported %d frames over [%g, %g] s to %s", len(times), t0, t1, out_dir)
    return files


def _stored_states(result, frame_interval_s: float):
    """(the stored states' times [s], their q (one row a state), the DOF names), checked
    together with the frame interval [s]."""
    states = getattr(result, "states", None) or {}
    if len(states.get("time_s", ())) == 0:
        raise GearsInputError("the run has no stored states to export (set "
                              "output.state_interval_s > 0 in the scene)")
    if not (frame_interval_s > 0.0 and math.isfinite(frame_interval_s)):
        raise GearsInputError(f"ParaView frame interval: expected a positive time in s, got "
                              f"{frame_interval_s!r}")
    t_states, q_states = np.asarray(states["time_s"], float), np.asarray(states["q"], float)
    dof_names = list(result.layout.get("dof_names", []))
    if len(dof_names) != q_states.shape[1]:
        raise GearsInputError(f"the stored states have {q_states.shape[1]} DOFs but the "
                              f"result names {len(dof_names)}")
    return t_states, q_states, dof_names


def _housing_shapes(modes, rows, numbers, say):
    """The mode shapes (modes, N, 3) of the run's modal coordinates (``rows`` in q, mode
    ``numbers``), or None when the run has none or the modes file has no mesh (said).
    A run with modal coordinates needs the modes file it ran with."""
    if not len(rows):
        return None
    if modes is None:
        raise GearsInputError(f"the run has a modal housing ({len(rows)} modal "
                              "coordinates): expected its modes file")
    if int(modes.n_modes) != len(rows) or numbers.max() >= int(modes.n_modes):
        raise GearsInputError(f"the modes file has {modes.n_modes} modes but the run "
                              f"{len(rows)}: expected the modes file of this run")
    if len(modes.points) == 0 or len(modes.cells) == 0:
        say("the housing's modes file has no mesh: only the shafts are exported")
        return None
    return modes.mode_shapes if np.array_equal(numbers, np.arange(len(numbers))) \
        else modes.mode_shapes[numbers]


class HousingFields:
    """What a housing frame is made of: the mesh, the run's mode shapes (``numbers`` the
    mode of each), the rigid-body ones apart, the radiating surface and the normal
    components of the shapes on it (coupling/run/erp.py), the state interval [s] for the
    velocities."""

    def __init__(self, modes, shapes, numbers, t_states):
        from coupling.run import erp

        self.modes, self.shapes = modes, shapes
        self.elastic = np.asarray(numbers) >= int(modes.n_rigid_modes)
        self.rad = erp.radiator(modes)
        self.phi_n = erp.normal_shapes(self.rad.surface, shapes)          # (cells, run modes)
        self.used, self.triangles = np.unique(self.rad.surface.cells, return_inverse=True)
        self.triangles = self.triangles.reshape(self.rad.surface.cells.shape)
        dt = np.diff(np.asarray(t_states, float))
        self.ds = float(np.median(dt)) if len(dt) else 0.0

    def velocities(self, q_at, t: float, rows) -> np.ndarray:
        """Modal velocities at t by a central difference over one state interval."""
        if self.ds <= 0.0:
            return np.zeros(len(rows))
        return (q_at(t + self.ds)[rows] - q_at(t - self.ds)[rows]) / (2.0 * self.ds)

    def point_data(self, qm) -> dict:
        total = np.tensordot(qm, self.shapes, axes=(0, 0))
        elastic = np.tensordot(qm[self.elastic], self.shapes[self.elastic], axes=(0, 0))
        return {"displacement_m": total.astype(np.float32),
                "elastic_displacement_m": elastic.astype(np.float32)}

    def cell_data(self, vm) -> dict:
        v_total = self.phi_n @ vm
        v_elastic = self.phi_n[:, self.elastic] @ vm[self.elastic]
        return {"normal_velocity_m_per_s": [v_total.astype(np.float32)],
                "elastic_normal_velocity_m_per_s": [v_elastic.astype(np.float32)],
                "erp_density_W_per_m2": [self.rad.density(v_elastic).astype(np.float32)]}


def _write_frames(out_dir: Path, times, q_at, layout: dict, housing, rows,
                  say) -> list[Path]:
    """Write the shafts' (and, when ``housing`` is not None, the housing's and its
    surface's) time series at the frame ``times`` [s], q from ``q_at``; returns the paths
    written."""
    # Written whole or not at all: into a hidden folder beside the final files, then
    # moved into place (the XDMF names its HDF5 file, so the pair keeps its own names).
    part = Path(out_dir) / ".paraview.part"
    shutil.rmtree(part, ignore_errors=True)
    part.mkdir()
    try:
        names = _write_frames_into(part, times, q_at, layout, housing, rows, say)
        for name in names:
            os.replace(part / name, Path(out_dir) / name)
    finally:
        shutil.rmtree(part, ignore_errors=True)
    return [Path(out_dir) / name for name in names]


def _write_frames_into(out_dir: Path, times, q_at, layout: dict, fields, rows,
                       say) -> list[str]:
    import meshio

    points, lines, dofs, frames = _shaft_lines(layout)
    files = []
    started = last = time.perf_counter()
    # meshio names the HDF5 file in the XDMF as given; writing from inside the folder keeps
    # that reference relative, so the pair can be moved together.
    with contextlib.chdir(out_dir), contextlib.ExitStack() as stack:
        shafts = stack.enter_context(meshio.xdmf.TimeSeriesWriter(f"{SHAFTS}.xdmf"))
        shafts.write_points_cells(points, [("line", lines)])
        files += [f"{SHAFTS}.xdmf", f"{SHAFTS}.h5"]
        housing = surface = None
        if fields is not None:
            modes = fields.modes
            housing = stack.enter_context(meshio.xdmf.TimeSeriesWriter(f"{HOUSING}.xdmf"))
            housing.write_points_cells(np.asarray(modes.points, float),
                                       [(modes.cell_type, np.asarray(modes.cells, np.int64))])
            surface = stack.enter_context(meshio.xdmf.TimeSeriesWriter(f"{SURFACE}.xdmf"))
            surface.write_points_cells(np.asarray(modes.points, float)[fields.used],
                                       [("triangle", fields.triangles)])
            files = [f"{HOUSING}.xdmf", f"{HOUSING}.h5"] + files + [f"{SURFACE}.xdmf",
                                                                 f"{SURFACE}.h5"]
        for k, t in enumerate(times):
            q = q_at(t)
            t = float(t)
            shafts.write_data(t, point_data={"displacement_m": shaft_displacements(q, dofs,
                                                                                  frames)})
            if housing is not None:
                # One frame at a time: (N, 3) in memory, never (frames, N, 3). Stored as
                # float32, like the modes file's shapes it is made of: half the size of
                # float64 and nothing lost that the shapes had.
                points = fields.point_data(q[rows])
                housing.write_data(t, point_data=points)
                surface.write_data(t, point_data={k: v[fields.used] for k, v in points.items()},
                                   cell_data=fields.cell_data(fields.velocities(q_at, t, rows)))
            now = time.perf_counter()
            if now - last > PROGRESS_EVERY_S:
                last = now
                say(f"ParaView export: frame {k + 1} of {len(times)} (t = {t:.6g} s), "
                    f"{now - started:.0f} s")
    return files

"""Limits checked before a run starts: its number of steps, the memory its recording takes
and the size of its ParaView files (docs/limits.md).

A run sets its recording aside as it goes (the Python engine) or all at once at the start
(the native engine preallocates every sample it may take, rotor/sampling.py
``max_samples``). A scene that asks for more than the machine has would otherwise fail
after hours, or at once with a NumPy MemoryError; here it is refused before any work, with
the figures and the scene keys that change them.

>>> size = check_run_limits(scene, model, engine="native")    # raises GearsInputError
>>> size.recording_bytes                                       # or warns SceneWarning
"""
from __future__ import annotations

import math
import os
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from coupling.errors import GearsInputError, SceneWarning
from rotor.sampling import max_samples, recorder_calls, step_grid

#: Most time steps a run may take. The fastest model in the native kernel takes about
#: 2 us a step (README, the linear 54-DOF rotor), the grinder 11 us, the Python engine
#: about 700 us: 1e9 steps are over half an hour at best, three hours for the grinder
#: and a week in Python. More is a wrong dt_s or t_end_s far more often than a wanted run.
MAX_STEPS = 10 ** 9

#: Share of the machine's available memory a run's recording may take. The recording is
#: not all a run holds: the model, the factorizations, the HDF5 writer, the summary's and
#: the plots' copies of the signals, and other processes need the rest. A run refused at
#: the start costs nothing; one the kernel's out-of-memory killer stops loses everything.
MEMORY_FRACTION = 0.5

#: Share of the free disk space the ParaView files may take: result.h5 and the plots are
#: written beside them, and a full disk hurts every other program too.
DISK_FRACTION = 0.5

#: Above this a run is allowed but warned of [bytes]: a gigabyte of recording or of
#: ParaView files is seldom what the scene's author meant.
WARN_BYTES = 2 ** 30

#: Available memory assumed when the machine does not say (no /proc/meminfo, no sysconf)
#: [bytes]: a modest machine's, so that a refusal there is one a smaller machine needs too.
FALLBACK_MEMORY_BYTES = 4 * 2 ** 30

#: What the Python engine's Recorder holds per recorded value [bytes]: a float object (24)
#: and its list slot (8) while it runs, then the array it becomes (8) at the end.
PYTHON_BYTES_PER_VALUE = 40
#: And per stored state beyond its 2 n float64 (the copy of q, then the array of all
#: states) [bytes]: the copy's array header (112), its list slot (8), the time as a float
#: in a list (32) and in the array of times (8).
PYTHON_BYTES_PER_STATE = 160

#: Bytes each ParaView frame adds to each file besides its data: meshio's XDMF grid text
#: (about 330) and the HDF5 dataset's header (about 390), measured on the demo's files.
FRAME_OVERHEAD_BYTES = 720

@dataclass(frozen=True)
class RunSize:
    """The size of a run, known before it starts (plain numbers).

    t_end_s, dt_s: the run's end time and step [s]. steps: time steps (whole steps of dt
    and a shorter last one). dofs: the model's DOFs (with the housing's modal and
    static-correction DOFs). signals: recorded signals (time, shaft speeds, the
    elements', probes, iterations). samples: samples of each signal; state_samples:
    stored states (q every output.state_interval_s), both the counts the native engine
    preallocates (rotor/sampling.py ``max_samples``). recording_bytes: the recording as
    float64 arrays [bytes], signals x samples x 8 + (dofs + 1) x state_samples x 8 (q and
    its time). engine: the engine it is sized for; memory_bytes: what that engine holds
    for the recording while running [bytes] (the native engines: the recording; the
    Python engine about 5 times that, lists of floats). paraview_frames, shaft_points,
    housing_points: the ParaView export's frames and mesh points (housing_points None:
    not known before the housing's modes are computed). paraview_bytes: the ParaView
    files' size [bytes], roughly frames x points x 3 components x 8 (4 for the housing's
    float32) plus the meshes and each frame's headers; the housing's part only when
    housing_points is known.
    """

    t_end_s: float
    dt_s: float
    steps: int
    dofs: int
    signals: int
    samples: int
    state_samples: int
    recording_bytes: int
    engine: str
    memory_bytes: int
    paraview_frames: int
    shaft_points: int
    housing_points: Optional[int]
    paraview_bytes: int


def run_size(scene, model, engine: str = "native", modes=None, t_end_s: Optional[float] = None,
             dt_s: Optional[float] = None, paraview: Optional[bool] = None) -> RunSize:
    """The :class:`RunSize` of ``scene`` run on ``model`` (built with or without its
    housing's modes: without, the housing's DOFs and sensor signals are counted from the
    scene) by ``engine`` ('python', 'native', 'native-exact'). ``modes``: the housing's
    ModesData, for its mesh. ``t_end_s``, ``dt_s`` [s]: the run's, when not the scene's.
    ``paraview``: whether the run writes ParaView files (default: output.paraview)."""
    sv, o = scene.solver, scene.output
    t_end = sv.t_end_s if t_end_s is None else t_end_s
    dt = sv.dt_s if dt_s is None else dt_s
    n_steps, last_h = step_grid(t_end, dt)
    calls = recorder_calls(t_end, dt)
    n, n_signals = model_counts(scene, model, modes)
    samples = max_samples(calls, t_end, o.sample_interval_s, t_end)
    states = max_samples(calls, t_end, o.state_interval_s, t_end) \
        if o.state_interval_s > 0 else 0
    recording = 8 * (n_signals * samples + (n + 1) * states)
    writes = o.paraview if paraview is None else paraview
    frames = paraview_frames(o, t_end) if writes else 0
    shaft_points, lines = shaft_mesh(model)
    housing = housing_mesh(scene, modes)
    return RunSize(t_end_s=t_end, dt_s=dt, steps=n_steps + (1 if last_h > 0 else 0), dofs=n,
                   signals=n_signals, samples=samples, state_samples=states,
                   recording_bytes=recording, engine=engine,
                   memory_bytes=engine_memory(engine, n, n_signals, samples, states),
                   paraview_frames=frames, shaft_points=shaft_points,
                   housing_points=None if housing is None else housing[0],
                   paraview_bytes=paraview_bytes(frames, shaft_points, lines, housing))


def model_counts(scene, model, modes=None) -> tuple[int, int]:
    """(DOFs, recorded signals) of the run: the Recorder's signals (coupling/run/results.py,
    the names rotor/native/plan.py checks) and, for a model built without its housing,
    the housing's modal and seat DOFs and its sensors' three accelerations each."""
    from coupling.run.simulate import probes_of

    zero = np.zeros(model.n)
    n_signals = (1 + len(model.layout.shafts) + len(model.signals(0.0, zero, zero, zero))
                 + len(probes_of(scene, model)) + 1)
    n, h = model.n, scene.housing
    if h is not None and getattr(model, "block", None) is None:
        n += housing_modes_count(h, modes) + (3 * len(h.seats) if h.residual_flexibility
                                              else 0)
        n_signals += 3 * len(h.sensors)
    return n, n_signals


def housing_modes_count(h, modes=None) -> int:
    """The housing's kept modes: housing.n_modes, else those of the modes file up to
    housing.f_max_Hz (0 when neither tells)."""
    if h.n_modes:
        return int(h.n_modes)
    if modes is None:
        return 0
    f = np.asarray(modes.frequencies_hz, float)
    return int(np.sum(f <= h.f_max_Hz)) if h.f_max_Hz else len(f)


def engine_memory(engine: str, n: int, n_signals: int, samples: int, states: int) -> int:
    """What ``engine`` holds for the recording while it runs [bytes]: the native engines
    its preallocated float64 arrays, the Python engine its lists (measured with
    tracemalloc, tests/test_run_limits.py)."""
    if engine == "python":
        return (PYTHON_BYTES_PER_VALUE * n_signals * samples
                + (16 * n + PYTHON_BYTES_PER_STATE) * states)
    return 8 * (n_signals * samples + (n + 1) * states)


def paraview_frames(o, t_end: float) -> int:
    """Frames of the run's ParaView export (coupling/run/paraview.py): every
    output.paraview_frame_interval_s [s] over output.paraview_window_s (or the zoom
    window) cut to the run [0, t_end] [s], over the whole run when it lies outside;
    none without stored states."""
    if o.state_interval_s <= 0:
        return 0
    window = o.paraview_window_s or o.zoom_window_s
    t0, t1 = 0.0, t_end
    if window is not None and len(window) == 2 and window[1] >= 0.0 and window[0] <= t_end:
        t0, t1 = max(float(window[0]), 0.0), min(float(window[1]), t_end)
    # frame_times' count, without its array (a wrong interval could ask for 1e12 frames)
    return max(int(math.floor((t1 - t0) / o.paraview_frame_interval_s + 1e-9)) + 1, 1)


def shaft_mesh(model) -> tuple[int, int]:
    """(points, line cells) of the shafts' polylines: their beam nodes."""
    counts = [len(d.beam_x) for d in model.layout.dofs.values()]
    return sum(counts), sum(max(c - 1, 0) for c in counts)


def housing_mesh(scene, modes=None) -> Optional[tuple[int, int, int, int]]:
    """(points, cell entries, surface points, surface triangles) of the housing meshes the
    export writes (run_housing, run_housing_surface), zeros when it writes none, None when
    the modes (and so the mesh) are not known yet."""
    if scene.housing is None:
        return (0, 0, 0, 0)
    if modes is None:
        return None
    points, cells = np.shape(modes.points)[0], int(np.size(modes.cells))
    if not (points and cells):
        return (0, 0, 0, 0)
    from coupling.run.erp import outer_surface

    surface = outer_surface(modes.points, modes.cells, modes.cell_type)
    return points, cells, len(np.unique(surface.cells)), len(surface.cells)


def paraview_bytes(frames: int, shaft_points: int, lines: int,
                   housing: Optional[tuple[int, int]]) -> int:
    """The ParaView files' size [bytes]: each frame's displacement_m (3 float64 a shaft
    point; the housing's total and elastic displacements, 3 float32 each a point, on its
    mesh and on its surface, and three float32 a surface triangle) and headers, and each
    mesh once (float64 points, int64 cells); the housing's part only when ``housing`` is
    known."""
    if frames == 0:
        return 0
    total = (frames * (24 * shaft_points + FRAME_OVERHEAD_BYTES) + 24 * shaft_points
             + 16 * lines)
    if housing is not None and housing[0]:
        points, cells, s_points, s_cells = housing
        total += frames * (24 * points + FRAME_OVERHEAD_BYTES) + 24 * points + 8 * cells
        total += (frames * (24 * s_points + 12 * s_cells + FRAME_OVERHEAD_BYTES)
                  + 24 * s_points + 24 * s_cells)
    return total


# ----------------------------------------------------------------------------- the machine
def available_memory(meminfo: Path = Path("/proc/meminfo"),
                     cgroup: Path = Path("/sys/fs/cgroup")) -> tuple[int, str]:
    """(the memory a new run can have [bytes], where the figure is from): MemAvailable,
    within the container's memory limit when there is one (cgroup v2); else the free
    pages; else :data:`FALLBACK_MEMORY_BYTES`."""
    found = _meminfo_available(meminfo)
    source = "MemAvailable"
    if found is None:
        found, source = _free_pages(), "free memory"
    if found is None:
        return FALLBACK_MEMORY_BYTES, "assumed, the machine does not say"
    room = _cgroup_room(cgroup)
    if room is not None and room < found:
        return room, "the container's memory limit"
    return found, source


def _meminfo_available(path: Path) -> Optional[int]:
    try:
        for line in path.read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024          # given in kB
    except (OSError, ValueError, IndexError):
        pass
    return None


def _free_pages() -> Optional[int]:
    # Free pages only (the page cache counts as used): an underestimate, on the safe side.
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _cgroup_room(folder: Path) -> Optional[int]:
    """memory.max - memory.current of a cgroup v2 (a container, a CI job), or None."""
    try:
        limit = (folder / "memory.max").read_text().strip()
        if limit == "max":
            return None
        return max(int(limit) - int((folder / "memory.current").read_text()), 0)
    except (OSError, ValueError):
        return None


def free_disk(folder) -> int:
    """Free disk space [bytes] where ``folder`` is (or would be created)."""
    path = Path(folder).resolve()
    while not path.exists() and path != path.parent:
        path = path.parent
    try:
        return shutil.disk_usage(path).free
    except OSError:
        return FALLBACK_MEMORY_BYTES


# ----------------------------------------------------------------------------- the check
def check_run_limits(scene, model, engine: str = "native", modes=None,
                     t_end_s: Optional[float] = None, dt_s: Optional[float] = None,
                     paraview: Optional[bool] = None, out_dir=None,
                     available_bytes: Optional[int] = None,
                     free_disk_bytes: Optional[int] = None) -> RunSize:
    """Check a run before it starts; returns its :class:`RunSize`.

    ``engine``: the one that runs ('python', 'native', 'native-exact'), or 'auto': the one
    `gears run` would take (:func:`likely_engine`).

    Raises GearsInputError (exit 2) naming the figures and the scene keys when the run
    takes more than :data:`MAX_STEPS` steps, when ``engine``'s recording needs more than
    :data:`MEMORY_FRACTION` of ``available_bytes`` (default: the machine's available
    memory), or when the ParaView files need more than :data:`DISK_FRACTION` of
    ``free_disk_bytes`` (default: the free disk space at ``out_dir``, default
    results/<scene>). Warns (SceneWarning) of a recording or ParaView files above
    :data:`WARN_BYTES` that fit. The other arguments as for :func:`run_size`.
    """
    if engine == "auto":
        engine = likely_engine(scene)
    size = run_size(scene, model, engine, modes, t_end_s, dt_s, paraview)
    where = "given as available"
    if available_bytes is None:
        available_bytes, source = available_memory()
        where = f"available on this machine ({source})"
    if free_disk_bytes is None and size.paraview_bytes > 0:
        free_disk_bytes = free_disk(out_dir or Path("results") / scene.name)
    refusals, notes = assess(scene, size, available_bytes, free_disk_bytes, where)
    if refusals:
        raise GearsInputError(f"{scene.source}: " + "; and ".join(refusals))
    for note in notes:
        warnings.warn(f"{scene.source}: {note}", SceneWarning, stacklevel=2)
    return size


def assess(scene, size: RunSize, available_bytes: int, free_disk_bytes: Optional[int],
           where: str = "available") -> tuple[list[str], list[str]]:
    """(refusals, warnings) of a run of ``size`` given ``available_bytes`` of memory and
    ``free_disk_bytes`` of disk, as sentences that name the keys to change."""
    refusals, notes = [], []
    if size.steps > MAX_STEPS:
        refusals.append(f"the run takes {size.steps} time steps (solver.t_end_s = "
                        f"{size.t_end_s:g} s at solver.dt_s = {size.dt_s:g} s), more than "
                        f"{MAX_STEPS:,}: shorten solver.t_end_s or lengthen solver.dt_s")
    memory_limit = int(MEMORY_FRACTION * available_bytes)
    if size.memory_bytes > memory_limit:
        refusals.append(f"{recording_text(size)}, more than {MEMORY_FRACTION:.0%} of the "
                        f"{nbytes(available_bytes)} of memory {where}: "
                        f"{sample_advice(scene)}")
    elif size.memory_bytes > WARN_BYTES:
        notes.append(f"{recording_text(size)} (the limit is {nbytes(memory_limit)}): "
                     f"{sample_advice(scene)}")
    if size.paraview_bytes and free_disk_bytes is not None:
        disk_limit = int(DISK_FRACTION * free_disk_bytes)
        if size.paraview_bytes > disk_limit:
            refusals.append(f"{paraview_text(size)}, more than {DISK_FRACTION:.0%} of the "
                            f"{nbytes(free_disk_bytes)} of free disk: "
                            f"{paraview_advice(scene)}")
        elif size.paraview_bytes > WARN_BYTES:
            notes.append(f"{paraview_text(size)} (the limit is {nbytes(disk_limit)}): "
                         f"{paraview_advice(scene)}")
    return refusals, notes


def sample_advice(scene) -> str:
    """Which keys record less, with their values now."""
    o, sv = scene.output, scene.solver
    return (f"record less with a longer output.sample_interval_s (now "
            f"{interval(o.sample_interval_s)}) or output.state_interval_s (now "
            f"{interval(o.state_interval_s, 'none stored')}), "
            f"or a shorter solver.t_end_s ({sv.t_end_s:g} s) or a longer solver.dt_s "
            f"({sv.dt_s:g} s)")


def paraview_advice(scene) -> str:
    """Which keys write fewer ParaView frames, with their values now."""
    o = scene.output
    window = o.paraview_window_s or o.zoom_window_s
    now = "the whole run" if window is None else f"[{window[0]:g}, {window[-1]:g}] s"
    return (f"write fewer frames with a longer output.paraview_frame_interval_s (now "
            f"{o.paraview_frame_interval_s:g} s) or a shorter output.paraview_window_s "
            f"(default output.zoom_window_s; now {now}), or set output.paraview = false")


def interval(value: float, zero: str = "every step") -> str:
    return f"{value:g} s" if value > 0 else f"0: {zero}"


def recording_text(size: RunSize) -> str:
    """The recording's figures, in words."""
    states = (f" and {size.state_samples} states of {size.dofs} DOF"
              if size.state_samples else "")
    text = (f"the run records {size.signals} signals x {size.samples} samples{states}: "
            f"{nbytes(size.recording_bytes)}")
    if size.memory_bytes != size.recording_bytes:
        text += f", {nbytes(size.memory_bytes)} in memory with the {size.engine} engine"
    return text


def paraview_text(size: RunSize) -> str:
    """The ParaView files' figures, in words."""
    housing = ("" if size.housing_points is None or not size.housing_points
               else f" and {size.housing_points} housing points")
    unknown = (" for the shafts (the housing's mesh is known once its modes are computed)"
               if size.housing_points is None else "")
    return (f"the ParaView files take {nbytes(size.paraview_bytes)}{unknown} "
            f"({size.paraview_frames} frames of {size.shaft_points} shaft points{housing})")


def nbytes(n: float) -> str:
    """A size in bytes, in words: 512 B, 1.5 KiB, 2.09 GiB, 10.2 TiB."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} PiB"


def likely_engine(scene) -> str:
    """The engine `gears run` takes by default for ``scene``: 'native' when the kernel is
    built and runs the scheme (rotor/native: every coupling), else 'python'. An element
    the kernel lacks also falls back to Python; the run itself knows for sure."""
    from rotor import native
    from rotor.native.library import SCHEME_CODES

    runs = scene.solver.scheme in SCHEME_CODES
    return "native" if runs and native.available()[0] else "python"

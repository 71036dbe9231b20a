"""Run a scene's transient: build, integrate, record, write.

A run that fails (no convergence, non-finite state) still writes what it computed up to
then, and its summary says when and why it stopped.
"""
from __future__ import annotations

import logging
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

from coupling.errors import GearsInputError, GearsRunError
from coupling.interrupts import GearsInterrupted, from_stop
from coupling.run.files import SUMMARY, claim_folder
from coupling.run.limits import check_run_limits
from coupling.run.results import Recorder, Result, layout_description, summarize, write_h5, write_summary
from coupling.run.steppers import scene_stepper
from coupling.scene.build import build_rotor
from coupling.scene.spec import Scene
from rotor import stop
from rotor.integrators import IntegrationError, integrate

log = logging.getLogger(__name__)


@dataclass
class RunOutput:
    result: Result
    summary: dict
    files: list[Path]


def probes_of(scene: Scene, model):
    """The rows both engines record besides the elements' signals: the scene's probes, and
    the member rotations that synthetic pickups need (coupling.experiment: angle, phase, synthesis)."""
    rows = [(p.name, model.layout.local_dof_row(p.shaft, p.position_m, p.dof), p.quantity)
            for p in scene.output.probes]
    if scene.output.pickups is not None:
        from coupling.experiment.synthesis import rotation_probes

        rows += rotation_probes(gear_impact(model, scene.output.pickups.gear))
    return rows


def gear_impact(model, name: str):
    """The model's gear impact element of that name (rotor.gear.GearImpact)."""
    return next(e for e in model.nonlinear if hasattr(e, "pair") and e.name == name)


def gear_meta(model) -> dict:
    """Each mesh's B0, teeth and pitch radii, for result.h5: what `gears compare` and
    `gears measure` need to read S without the scene."""
    out = {}
    for e in model.nonlinear:
        pair = getattr(e, "pair", None)
        if pair is None or not hasattr(pair, "pinion_teeth"):
            continue
        out.update({f"{e.name}_backlash_m": float(pair.B0),
                    f"{e.name}_pinion_teeth": int(pair.pinion_teeth),
                    f"{e.name}_gear_teeth": int(pair.gear_teeth),
                    f"{e.name}_pinion_radius_m": float(pair.r_p),
                    f"{e.name}_gear_radius_m": float(pair.r_g),
                    f"{e.name}_pinion_shaft": str(pair.pinion_shaft),
                    f"{e.name}_gear_shaft": str(pair.gear_shaft)})
    return out


def tell(message: str) -> None:
    """Tell the user (stderr) something the run does on its own, e.g. recompute modes."""
    print(f"gears: {message}", file=sys.stderr, flush=True)


MODES_FILE = "housing-modes.h5"


def modes_path(scene: Scene, cache_dir: Path) -> Path:
    """Where a scene's modes file is cached: ``housing.modes_file`` (relative to the
    scene), or ``housing-modes.h5`` next to the output."""
    name = scene.housing.modes_file
    if not name:
        return Path(cache_dir) / MODES_FILE
    path = Path(name)
    return path if path.is_absolute() else Path(scene.source).parent / path


def housing_modes(scene: Scene, cache_dir: Path, say: Callable[[str], None] = tell):
    """The scene's housing modes: the cached modes file when it is current, else computed
    (FEniCSx) and cached, saying why (coupling.housing_source.ensure_modes)."""
    from coupling.housing_source import ensure_modes, modes_request

    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    request = modes_request(scene, cache_dir)
    data, _ = ensure_modes(request, modes_path(scene, cache_dir), say=say)
    return data


def simulate(scene: Scene, progress: Optional[Callable] = None, t_end: Optional[float] = None,
             dt: Optional[float] = None, modes=None, cache_dir: Optional[Path] = None,
             say: Callable[[str], None] = tell, engine: str = "python",
             paraview: bool = False, before_run: Optional[Callable[[], None]] = None):
    """Integrate a scene. Returns (result, stats); a failure raises GearsRunError with the
    partial (result, stats) attached.

    ``engine``: 'python' (the reference), or 'native' / 'auto' (the compiled kernel when it
    is built and runs this scene, else Python, saying why), or 'native-exact' (the kernel
    with numpy's arithmetic: bit for bit the Python run, slower); ``result.meta["engine"]``
    says which ran. Its size is checked first (coupling.run.limits; ``paraview``: count the
    ParaView files the caller will write too): GearsInputError when it does not fit.
    ``before_run()`` is called once the run has passed its checks, before the first step.

    A scene with [housing] runs coupled to its modal housing: ``modes`` (ModesData) if
    given, else the modes file cached in ``cache_dir`` (default ``results/<scene>``),
    regenerated when missing or stale. The coupling is the scene's housing.coupling: the
    condensed (monolithic) one, where the modal coordinates are DOFs of the same Newmark
    system as the rotor, or an exchange (fixed-point, aitken; coupling/partitioned.py).
    """
    modes_file = None
    if scene.housing is not None:
        if modes is None:
            modes_file = modes_path(scene, cache_dir or Path("results") / scene.name)
            modes = housing_modes(scene, cache_dir or Path("results") / scene.name, say)
    else:
        modes = None
    model = build_rotor(scene, modes)
    sv = scene.solver
    plan = native_plan(scene, model, dt or sv.dt_s, say, exact=engine == "native-exact") \
        if engine != "python" else None
    # Before any step: a run the machine cannot hold is refused now, not after hours
    # (coupling/run/limits.py, docs/limits.md).
    check_run_limits(scene, model, engine=engine_name(plan), modes=modes,
                     t_end_s=t_end or sv.t_end_s, dt_s=dt or sv.dt_s, paraview=paraview,
                     out_dir=cache_dir)
    if before_run is not None:
        before_run()
    try:
        if plan is None:
            stepper = scene_stepper(scene, model)
            recorder = Recorder(model, scene.output.sample_interval_s, probes_of(scene, model),
                                state_interval=scene.output.state_interval_s)
            stats = integrate(model, stepper, t_end or sv.t_end_s, dt or sv.dt_s,
                              max_halvings=sv.max_halvings, on_step=recorder, progress=progress)
        else:
            recorder = NativeRecorder(model)
            stats = recorder.run(plan, t_end or sv.t_end_s, dt or sv.dt_s, sv.max_halvings,
                                 scene.output, progress)
    except (IntegrationError, stop.Interrupted) as exc:
        interrupted = isinstance(exc, stop.Interrupted)
        meta = {"scene": scene.name, "status": "interrupted" if interrupted else "failed",
                "engine": engine_name(plan), **gear_meta(model)}
        if modes_file is not None:
            meta["modes_file"] = str(Path(modes_file).resolve())
        result = recorder.result(meta)
        result.modes = modes
        if interrupted:
            raise from_stop(exc, scene.name, partial=(result, exc.stats)) from None
        raise GearsRunError(f"{scene.name}: the run stopped at t = {exc.t:.6g} s: {exc}",
                            partial=(result, exc.stats)) from None
    meta = {"scene": scene.name, "status": "ok", "engine": engine_name(plan),
            **gear_meta(model)}
    if modes is not None:
        meta.update(coupling=scene.housing.coupling, housing_modes=int(modes.n_modes),
                    housing_rigid_modes=int(modes.n_rigid_modes))
        if modes_file is not None:
            meta["modes_file"] = str(Path(modes_file).resolve())
    result = recorder.result(meta)
    result.modes = modes
    return result, stats


def native_plan(scene: Scene, model, dt: float, say: Callable[[str], None] = tell,
                exact: bool = False):
    """The native kernel's plan of this run (rotor.native), or None when the kernel is not
    built or does not run this scene: then the Python engine runs, and ``say`` tells why."""
    from rotor import native

    sv, h = scene.solver, scene.housing
    try:
        interface = {} if h is None else dict(
            interface_rtol=h.interface_rtol, max_interface_iterations=h.max_interface_iterations,
            aitken_initial=h.aitken_initial_relaxation)
        return native.prepare(model, scheme=sv.scheme, coupling=h.coupling if h else None,
                              probes=probes_of(scene, model), rtol=sv.rtol,
                              max_iterations=sv.max_iterations, dt=dt, exact=exact,
                              rho_inf=sv.rho_inf, **interface)
    except native.NativeUnsupported as exc:
        say(f"engine python: {exc}")
        return None


def engine_name(plan) -> str:
    """'python', 'native' or 'native-exact': what ran (summary.json's "engine")."""
    if plan is None:
        return "python"
    return "native-exact" if plan.solver == "exact" else "native"


class NativeRecorder:
    """The Recorder's part for the native engine: runs a plan, keeps what the kernel
    recorded, and gives the same Result as coupling.run.results.Recorder."""

    def __init__(self, model):
        self.model, self.recording = model, None

    def run(self, plan, t_end, dt, max_halvings, output, progress=None):
        try:
            self.recording, stats = plan.run(t_end, dt, max_halvings, output.sample_interval_s,
                                             output.state_interval_s, progress=progress)
        except (IntegrationError, stop.Interrupted) as exc:
            self.recording = exc.recording
            raise
        return stats

    def result(self, meta=None) -> Result:
        return Result(dict(self.recording.columns), meta or {}, states=dict(self.recording.states),
                      layout=layout_description(self.model.layout))


def run_orders(scene: Scene, result, out_dir: Path) -> list:
    """The order tracking's files (coupling/run/orders_files.py) of a run that sweeps its
    reference shaft's speed (a start-up, a run-up), else none."""
    from coupling.run.orders_files import default_request, sweeps, write_orders

    if not scene.gears or len(result.t) < 16:
        return []
    m = scene.motor
    mains = m.mains_frequency_Hz if m is not None and m.pulsating else None
    request = default_request(result, mains_Hz=mains)
    return write_orders(result, out_dir, request) if sweeps(result, request.shaft) else []


def run_erp(result, out_dir: Path, say: Callable[[str], None]) -> list:
    """The ERP's files (coupling/run/erp_files.py) of a housed run with stored states and a
    meshed modes file, else none."""
    from coupling.run.erp_files import has_erp, write_erp

    if not has_erp(result, getattr(result, "modes", None)):
        return []
    try:
        return write_erp(result, result.modes, out_dir)
    except GearsInputError as exc:              # the run's own files are written already
        say(f"the ERP files of the run were not written: {exc}")
        return []


def run_scene(scene: Scene, out_dir: Path, progress: Optional[Callable] = None,
              plots: Optional[bool] = None, say: Callable[[str], None] = tell,
              engine: str = "python") -> RunOutput:
    """Run a scene and write result.h5, summary.json and the plots into ``out_dir`` (and,
    for a housed scene, its cached modes file; ``say`` tells when it is regenerated).
    ``engine`` as for :func:`simulate`; the summary's "engine" says which ran."""
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / ".gears-write-test").touch()
        (out_dir / ".gears-write-test").unlink()
    except OSError as exc:
        raise GearsInputError(f"{out_dir}: expected a folder GEARS can write to ({exc})") from None
    def claim():
        # Only once the run has passed its checks: a refused run leaves the folder as it was.
        earlier = [n for n in claim_folder(out_dir, scene.name) if n != SUMMARY]
        if earlier:
            say(f"{out_dir}: an earlier run's {len(earlier)} result files removed; this "
                "run's replace them")
    failure = None
    try:
        result, stats = simulate(scene, progress, cache_dir=out_dir, say=say, engine=engine,
                                 paraview=scene.output.paraview, before_run=claim)
    except GearsRunError as exc:
        failure = exc
        result, stats = exc.partial
    summary = summarize(result, stats)
    summary = {"scene": scene.name, "engine": result.meta.get("engine", "python"),
               "scheme": scene.solver.scheme,
               "dt_s": scene.solver.dt_s, **summary, **stats.extra}
    if scene.housing is not None:
        summary.setdefault("coupling", scene.housing.coupling)
    files = [out_dir / "result.h5", out_dir / "summary.json"]
    if scene.output.pickups is not None and len(result.t) > 3:
        from coupling.experiment.run_pickups import add_seen_S

        add_seen_S(scene, result)
    if isinstance(failure, GearsInterrupted):
        summary["interrupted_by"] = stop.requested() or "a signal"
    write_h5(result, files[0])
    if (scene.output.plots if plots is None else plots) and len(result.t) > 1:
        from coupling.run.plots import write_plots

        gears = {g.name: g.backlash_m for g in scene.gears}
        files += write_plots(result, gears, out_dir, scene.output.zoom_window_s)
        files += run_orders(scene, result, out_dir)
        files += run_erp(result, out_dir, say)
    if scene.output.paraview and result.states:
        from coupling.run.paraview import export_run, window_within

        o = scene.output
        window, note = window_within(o.paraview_window_s or o.zoom_window_s,
                                     result.states["time_s"])
        if note:
            say(note)
        try:
            files += export_run(result, result.modes, out_dir, o.paraview_frame_interval_s,
                                window, say=say)
        except GearsInputError as exc:          # the run's own files are written already
            say(f"the ParaView files of the run were not written: {exc}")
    if scene.output.pickups is not None and len(result.t) > 3:
        from coupling.experiment.run_pickups import write_run_pickups

        files += write_run_pickups(scene, result, out_dir, say)
    # The summary last, listing the files beside it: the next run in this folder removes
    # exactly those (coupling/run/files.py).
    summary["files"] = sorted({Path(f).name for f in files})
    write_summary(summary, files[1])
    if failure is not None:
        failure.partial = RunOutput(result, summary, files)
        raise failure
    return RunOutput(result, summary, files)

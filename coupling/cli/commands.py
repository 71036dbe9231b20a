"""The `gears` command line.

Exit codes: 0 success, 2 bad input (scene, arguments), 1 failure (a run that stopped, a
failing test suite).
"""
from __future__ import annotations

import argparse
import logging
import subprocess
import sys
import time
import warnings
from pathlib import Path

from coupling.errors import GearsError, GearsInputError, GearsRunError, SceneWarning
from housing.errors import HousingError

log = logging.getLogger("gears")

PAPER = {"peak_impact_force_N": 240.0, "steady_impact_force_N": 30.0,
         "max_housing_accel_mps2": 72.1}


def _say(*args):
    print(*args, file=sys.stderr, flush=True)


def _progress(t_end):
    start = time.perf_counter()

    def report(t, stats):
        elapsed = time.perf_counter() - start
        frac = t / t_end if t_end else 1.0
        left = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        _say(f"  t = {t:8.4f} s of {t_end:g} s ({100 * frac:5.1f}%), {elapsed:6.1f} s elapsed, "
             f"~{left:5.0f} s left, {stats.iterations / max(stats.steps, 1):.2f} iterations/step")
    return report


# ----------------------------------------------------------------------------- check
def cmd_check(args) -> int:
    from coupling.scene.spec import load_scene

    if args.keys:
        from coupling.scene.schema import documented_keys
        from coupling.scene.spec import Scene

        for path, kind, doc in documented_keys(Scene):
            if not path.endswith("source"):
                print(f"{path:45s} {kind:40s} {doc}")
        return 0
    if not args.scene:
        raise GearsInputError("gears check: give a scene (a file or a built-in name), or --keys")
    scene = load_scene(args.scene)
    print(describe_scene(scene))
    return 0


def describe_scene(scene) -> str:
    """What the model of a scene contains and what it leaves out."""
    from coupling.scene.build import build_rotor

    model = build_rotor(scene)
    lay = model.layout
    lines = [f"scene {scene.name!r} ({scene.source})"]
    if scene.scene.description:
        lines.append(f"  {scene.scene.description}")
    kind = "torsion only" if lay.torsion_only else "axial, lateral, bending and torsion"
    lines.append(f"model: {kind}; {lay.n} DOF")
    for name, d in lay.dofs.items():
        beam = "" if lay.torsion_only else f"{len(d.beam_x) - 1} beam elements ({5 * len(d.beam_x)} DOF), "
        t_el = len(d.torsion_x) - 1
        tors = "rigid in torsion (1 DOF)" if t_el == 0 else f"{t_el} torsion elements ({len(d.torsion_x)} DOF)"
        lines.append(f"  shaft {name}: {beam}{tors}")
    lines.append("elements:")
    for d in scene.disks:
        lines.append(f"  disk {d.name} on {d.shaft} at {d.position_m} m: m = {d.mass_kg} kg, "
                     f"Ip = {d.Ip_kg_m2} kg m^2")
    for b in scene.bearings:
        axial = (f"axial k1 = {b.axial_k1_N_per_m:g} N/m" + (
            f", k2 = {b.k2:g} N/m beyond {b.axial_knee_m} m" if b.k2 != b.axial_k1_N_per_m else ""))
        lines.append(f"  bearing {b.name} on {b.shaft} at {b.position_m} m to {b.seat}: "
                     f"radial k = {b.radial_stiffness_N_per_m:g} N/m, {axial}")
    for g in scene.gears:
        lines.append(f"  gear mesh {g.name} ({g.type}): {g.pinion.teeth}/{g.gear.teeth} teeth, "
                     f"k = {g.contact_stiffness_N_per_m:g} N/m, B0 = {g.backlash_m:g} m, "
                     f"C_g = {g.contact_damping_N_s_per_m:g} N s/m, pitch errors: {g.pitch_error.kind}")
    for l in scene.losses:
        lines.append(f"  loss {l.name} ({l.kind}) on {l.shaft}: c = {l.coefficient:g}")
    if scene.motor:
        lines.append(f"  motor on {scene.motor.shaft} at {scene.motor.position_m} m")
    sv = scene.solver
    lines.append(f"solver: {sv.scheme}, dt = {sv.dt_s:g} s, t_end = {sv.t_end_s:g} s "
                 f"({int(round(sv.t_end_s / sv.dt_s))} steps), rtol = {sv.rtol:g}")
    left = []
    if scene.housing is None:
        left.append("no housing: bearings are grounded, nothing of FEniCSx is imported or built")
    else:
        h = scene.housing
        how = {"condensed": "condensed (modal coordinates solved with the rotor, no exchange)",
               "fixed-point": "fixed-point exchange of seat motion and bearing forces",
               "aitken": "Aitken-relaxed exchange of seat motion and bearing forces"}[h.coupling]
        lines.append(f"housing: {h.cad} ({h.formulation}), "
                     + (f"{h.n_modes} modes" if h.n_modes else "")
                     + (f" up to {h.f_max_Hz:g} Hz" if h.f_max_Hz else "")
                     + f", coupling {how}")
        if h.n_modes:
            lines.append(f"  adds {h.n_modes} modal DOF"
                         + (f" and up to {3 * len(h.seats)} static-correction DOF at the seats"
                            if h.residual_flexibility else "") + " to the rotor's")
        lines.append("  residual flexibility of the modes left out: "
                     + ("in series with each bearing" if h.residual_flexibility else "off"))
        lines.append("  motor reaction: " + (f"on the stator ({h.stator})" if h.motor_reaction
                                             else "off (the housing feels no motor torque)"))
        lines.append("  rigid-body modes: " + (
            f"on a {h.suspension_frequency_Hz:g} Hz suspension (damping ratio "
            f"{h.suspension_damping_ratio:g})" if h.suspension_frequency_Hz else "free"))
        left.append(f"the housing's FE model: only its modes file is used (computed with "
                    "FEniCSx only when missing or stale)")
    pk = scene.output.pickups
    if pk is not None:
        lines.append(f"pickups: {pk.kind}, facing {pk.gear}'s pinion and gear, "
                     f"{pk.sample_rate_Hz:g} Hz, noise {pk.noise_V:g} V on {pk.amplitude_V:g} V, "
                     f"into {pk.file}")
    if lay.torsion_only:
        left.append("torsion only: no axial, lateral or bending DOFs; bearings carry no torque "
                    "and are left out; Delta B = 0")
    if not scene.motor:
        left.append("no motor")
    if not scene.gears:
        left.append("no gear mesh")
    lines.append("left out:" if left else "left out: nothing")
    lines += [f"  {x}" for x in left]
    return "\n".join(lines)


# ------------------------------------------------------------------------------- run
def cmd_run(args) -> int:
    from coupling.run.simulate import run_scene
    from coupling.scene.spec import load_scene

    scene = load_scene(args.scene)
    out = Path(args.output or Path("results") / scene.name)
    _say(f"gears: running {scene.name!r} to t = {scene.solver.t_end_s:g} s "
         f"(dt = {scene.solver.dt_s:g} s, engine {args.engine or 'native if built'}), "
         f"output in {out}/")
    run = run_scene(scene, out, progress=_progress(scene.solver.t_end_s),
                    plots=False if args.no_plots else None, say=_say,
                    engine=args.engine or "auto")
    _say(f"gears: engine {run.summary['engine']}")
    _print_summary(run.summary)
    _say(f"gears: wrote {len(run.files)} files to {out}/")
    return 0


def _print_summary(summary, paper=False):
    keys = ["peak_impact_force_N", "steady_impact_force_N", "contact_time_fraction",
            "max_housing_accel_mps2", "steps", "mean_iterations_per_step", "energy_residual",
            "wall_time_s"]
    _say(f"{'figure':32s} {'GEARS':>14s}" + (f" {'paper':>10s}" if paper else ""))
    for k in keys:
        if k in summary:
            v = summary[k]
            text = f"{v:14.4g}" if isinstance(v, float) else f"{v:>14}"
            ref = f" {PAPER[k]:>10g}" if paper and k in PAPER else ""
            _say(f"{k:32s} {text}{ref}")


# `gears demo --quick`: the same job on a coarse housing mesh and a short start-up, with
# every output of the full demo (a check, in CI, that the whole chain runs).
QUICK_DEMO = {"mesh_size_m": 0.010, "n_modes": 20, "t_end_s": 0.2,
              "zoom_window_s": (0.16, 0.2), "paraview_frame_interval_s": 1e-3}


def quick_demo_scene(scene):
    """The grinder scene cut to the quick demo's settings (QUICK_DEMO): a 10 mm housing
    mesh with 20 modes (six rigid-body modes and 14 elastic, to about 2.3 kHz), 0.2 s of
    the start-up (the first impacts and the rattle's onset), the zoomed plots and the
    ParaView frames (every 1 ms) over its last 40 ms."""
    from dataclasses import replace

    q = QUICK_DEMO
    return replace(scene,
                   housing=replace(scene.housing, mesh_size_m=q["mesh_size_m"],
                                   n_modes=q["n_modes"], f_max_Hz=None),
                   solver=replace(scene.solver, t_end_s=q["t_end_s"]),
                   output=replace(scene.output, zoom_window_s=q["zoom_window_s"],
                                  paraview_window_s=None,
                                  paraview_frame_interval_s=q["paraview_frame_interval_s"]))


def cmd_demo(args) -> int:
    from coupling.run.simulate import run_scene
    from coupling.scene.spec import load_scene

    t0 = time.perf_counter()
    scene = load_scene("grinder")
    out = Path(args.output or ("results/demo-quick" if args.quick else "results/demo"))
    _say("gears demo: the grinder start-up of the paper: built-in housing CAD -> modes "
         "(cached) -> coupled rotor-housing start-up -> plots, summary, ParaView files")
    if args.quick:
        scene = quick_demo_scene(scene)
        q = QUICK_DEMO
        frames = int(round((q["zoom_window_s"][1] - q["zoom_window_s"][0])
                           / q["paraview_frame_interval_s"])) + 1
        _say(f"gears demo --quick: the quick form, a check that the whole chain runs, not "
             f"the paper's figures: housing mesh {1e3 * q['mesh_size_m']:g} mm, "
             f"{q['n_modes']} modes, {q['t_end_s']:g} s of the start-up, {frames} ParaView "
             f"frames; `gears demo` runs the 2 s start-up")
    _say(describe_scene(scene))
    from coupling.housing_source import modes_request, stale_reason
    from coupling.run.simulate import modes_path

    cached = modes_path(scene, out)
    if (out.is_dir() and cached.is_file()
            and stale_reason(cached, modes_request(scene, out)) is None):
        _say(f"gears demo: housing modes from the cache {cached} (current: not recomputed)")
    run = run_scene(scene, out, progress=_progress(scene.solver.t_end_s), say=_say,
                    engine=args.engine or "auto")
    _say(f"\ngears demo: engine {run.summary['engine']}")
    _print_summary(run.summary, paper=True)
    _say(f"\ngears demo{' --quick (the quick form)' if args.quick else ''}: "
         f"{time.perf_counter() - t0:.1f} s in all; files in {out}/:")
    groups = (("summary and signals", lambda f: f.suffix in (".json", ".h5")
               and not f.name.startswith("run_")),
              ("plots", lambda f: f.suffix == ".png"),
              ("ParaView (open the .xdmf files and press play)",
               lambda f: f.name.startswith("run_") and f.suffix == ".xdmf"))
    for title, pick in groups:
        names = [f.name for f in run.files if pick(Path(f))]
        if names:
            _say(f"  {title}: {', '.join(names)}")
    return 0


# ----------------------------------------------------------------- measure, compare
def _mesh_info(args):
    """Teeth and pitch radii for `gears measure`: a scene, else the pickups.json beside
    the signals; options given override either (and alone must give all four)."""
    from dataclasses import replace

    from coupling.experiment.measure import MeshInfo, mesh_info_from_json, mesh_info_from_scene

    given = {k: getattr(args, k) for k in ("pinion_teeth", "gear_teeth", "pinion_radius_m",
                                           "gear_radius_m", "backlash_m")
             if getattr(args, k) is not None}
    sidecar = Path(args.signals).parent / "pickups.json"
    if args.scene:
        from coupling.scene.spec import load_scene

        info = mesh_info_from_scene(load_scene(args.scene), args.gear)
    elif sidecar.is_file() and not all(k in given for k in ("pinion_teeth", "gear_teeth",
                                                             "pinion_radius_m",
                                                             "gear_radius_m")):
        info = mesh_info_from_json(sidecar)
        _say(f"gears: teeth and pitch radii from {sidecar}")
    else:
        need = ("pinion_teeth", "gear_teeth", "pinion_radius_m", "gear_radius_m")
        missing = [k for k in need if k not in given]
        if missing:
            raise GearsInputError(
                f"{args.signals}: the teeth counts and pitch radii are needed: give --scene "
                f"(and --gear), or " + ", ".join("--" + k.replace("_", "-") for k in missing))
        info = MeshInfo(**given)
        given = {}
    return replace(info, **given)


def _names(text: str) -> list[str]:
    """--columns: comma-separated names, none empty."""
    names = [n.strip() for n in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"expected comma-separated column names, got {text!r}")
    return names


def _channel_numbers(text: str) -> list[int]:
    """--channels: comma-separated channel numbers from 1."""
    try:
        numbers = [int(n) for n in text.split(",")]
    except ValueError:
        numbers = []
    if not numbers or min(numbers) < 1:
        raise argparse.ArgumentTypeError(f"expected comma-separated channel numbers from 1, "
                                         f"got {text!r}")
    return numbers


def cmd_measure(args) -> int:
    from coupling.experiment.measure import measure

    info = _mesh_info(args)
    out = Path(args.output)
    _say(f"gears: measuring {args.signals}: pinion {info.pinion_teeth} teeth, r = "
         f"{info.pinion_radius_m:g} m; gear {info.gear_teeth} teeth, r = "
         f"{info.gear_radius_m:g} m; output in {out}/")
    report = measure(args.signals, out, info, args.reference_m, plots=not args.no_plots,
                     accel_scale=args.accel_scale, waveform_phase=not args.passes_only,
                     columns=args.columns, channels=args.channels, say=_say)
    for member in ("pinion", "gear"):
        r = report[member]
        noise = r["noise_to_amplitude"]
        _say(f"  {member}: {r['tooth_passes']} tooth passes from {r['first_pass_s']:.6g} to "
             f"{r['last_pass_s']:.6g} s, noise/amplitude "
             f"{'not estimated' if noise is None else format(noise, '.3g')}, "
             f"{len(r['dropped_pulses_repaired_s'])} dropped and "
             f"{len(r['doubled_pulses_removed_s'])} doubled pulses repaired, "
             f"{len(r['doubtful_tooth_periods_s'])} doubtful tooth periods")
    if report["S_peak_to_peak_m"] is not None:
        _say(f"  S known from {report['S_known_from_s']:.6g} to {report['S_known_to_s']:.6g} s, "
             f"peak to peak {1e3 * report['S_peak_to_peak_m']:.4g} mm ({report['S_reference']})")
    _say(f"gears: wrote {', '.join(report['files'])} to {out}/")
    return 1 if report["warnings"] else 0


def cmd_compare(args) -> int:
    from coupling.experiment.compare import compare

    out = Path(args.output)
    m = compare(args.result, args.measured, out, gear=args.gear, backlash_m=args.backlash_m,
                accel_signal=args.accel_signal, S_signal=args.S_signal,
                window_s=tuple(args.window_s) if args.window_s else None, say=_say)
    _say(json_summary(m))
    _say(f"gears: wrote {', '.join(m.get('files', []))} to {out}/")
    return 0


def json_summary(metrics: dict) -> str:
    """The scalar metrics of `gears compare`, one per line."""
    lines = []

    def walk(prefix, d):
        for k, v in d.items():
            if isinstance(v, dict):
                walk(f"{prefix}{k}.", v)
            elif isinstance(v, (int, float)) and not isinstance(v, bool):
                text = f"{v:.6g}" if isinstance(v, float) else f"{v}"
                lines.append(f"  {prefix + k:60s} {text}")
    walk("", metrics)
    return "\n".join(lines)


# ----------------------------------------------------------------------------- modes
CAD_SUFFIXES = (".step", ".stp", ".iges", ".igs", ".brep", ".brp", ".geo")


def _mpi_rank() -> int:
    """This process's rank under mpirun (0 otherwise), without importing MPI."""
    import os

    for var in ("OMPI_COMM_WORLD_RANK", "PMIX_RANK", "PMI_RANK"):
        if var in os.environ:
            return int(os.environ[var])
    return 0


def cmd_modes(args) -> int:
    from coupling.housing_source import ensure_modes, modes_request

    say = _say if _mpi_rank() == 0 else (lambda *a: None)     # one voice under mpirun

    out = Path(args.output)
    source = args.source
    if Path(source).suffix.lower() in CAD_SUFFIXES:
        request = _cad_request(args)
    else:
        from coupling.scene.spec import load_scene

        scene = load_scene(source)
        if scene.housing is None:
            raise GearsInputError(f"{scene.source}: housing: expected a [housing] section "
                                  "to compute modes of")
        request = modes_request(scene, out.parent, args.n_modes, args.f_max, args.mesh_size)
    t0 = time.perf_counter()

    def stage(name, seconds):
        say(f"  {name:32s} {seconds:8.2f} s")
    say(f"gears modes: {request.cad} -> {out}")
    data, report = ensure_modes(request, out, say=say, progress=stage, force=not args.keep)
    if data is None:                  # another MPI rank: rank 0 writes and reports
        return 0
    if report is None:
        say(f"gears modes: {out} is current; nothing to do")
    say(f"\n{'mode':>5s} {'frequency (Hz)':>16s}")
    for i, f in enumerate(data.frequencies_hz):
        tag = "  rigid body" if i < data.n_rigid_modes else ""
        say(f"{i + 1:5d} {f:16.4f}{tag}")
    say(f"gears modes: {data.n_modes} modes, total mass {data.total_mass_kg:.5g} kg, "
        f"{time.perf_counter() - t0:.1f} s; written to {out}")
    return 0


def _cad_request(args):
    from housing.request import Material, ModesRequest

    if not Path(args.source).is_file():
        raise GearsInputError(f"{args.source}: expected an existing CAD file")
    if args.material is None:
        raise GearsInputError("gears modes CAD: give --material E,nu,rho [Pa, -, kg/m^3] "
                              "(or use a scene with [[housing.materials]])")
    if args.formulation == "shell" and args.thickness is None:
        raise GearsInputError("gears modes CAD --formulation shell: give --thickness [m]")
    try:
        E, nu, rho = (float(x) for x in args.material.split(","))
    except ValueError:
        raise GearsInputError(f"--material: expected E,nu,rho as three numbers, got "
                              f"{args.material!r}") from None
    n = args.n_modes if args.n_modes or args.f_max else 20
    return ModesRequest(cad=str(args.source),
                        materials=(Material("*", E, nu, rho, args.thickness),),
                        mesh_size=args.mesh_size or 0.006, seat_mesh_size=None, seats=(),
                        sensors=(), added_masses=(), n_modes=n, f_max_hz=args.f_max,
                        damping_ratio=0.02, clamped="", formulation=args.formulation)


def cmd_export(args) -> int:
    if args.what == "run":
        return _export_run(args)
    from housing.export import export_modes_xdmf
    from housing.modes_file import ModesFileError, read_modes

    if args.frame_interval_s is not None or args.window_s is not None:
        raise GearsInputError("gears export modes: --frame-interval-s and --window-s are "
                              "for `gears export run`")
    args.output = args.output or "paraview"
    try:
        data = read_modes(args.modes)
    except ModesFileError as exc:
        raise GearsInputError(str(exc)) from None
    if (Path(args.output) / "modes.h5").resolve() == Path(args.modes).resolve():
        raise GearsInputError(f"{args.output}: expected another folder than the modes "
                              "file's own: the export writes modes.xdmf with modes.h5 beside it")
    path = export_modes_xdmf(data, args.output)
    _say(f"gears export: {data.n_modes} modes to {path} (open it in ParaView; time = "
         "frequency in Hz; warp by 'mode_shape')")
    return 0


def _export_run(args) -> int:
    """`gears export run RESULT_DIR`: the run's ParaView files from its result.h5 and the
    modes file it names (attribute ``modes_file``)."""
    from coupling.run.results import read_h5
    from coupling.run.paraview import export_run, modal_dofs

    run_dir = Path(args.modes)
    h5 = run_dir / "result.h5"
    if not h5.is_file():
        raise GearsInputError(f"{run_dir}: expected a run's output folder with result.h5")
    try:
        result = read_h5(h5)
    except OSError as exc:
        raise GearsInputError(f"{h5}: not a readable result file ({exc})") from None
    modes = None
    if len(modal_dofs(result.layout.get("dof_names", []))[0]):
        modes = _run_modes(result, h5)
    out = Path(args.output) if args.output else run_dir
    frame = 2e-4 if args.frame_interval_s is None else args.frame_interval_s
    files = export_run(result, modes, out, frame, args.window_s, say=_say)
    n = len(files) // 2
    _say(f"gears export: {n} ParaView file{'s' * (n != 1)} in {out}/: "
         + ", ".join(f.name for f in files if f.suffix == ".xdmf")
         + " (time in s; warp by 'displacement_m')")
    return 0


def _run_modes(result, h5: Path):
    """The modes file a housed run names in its ``modes_file`` attribute (a relative path
    is taken from the result's folder, then from here)."""
    from housing.modes_file import ModesFileError, read_modes

    name = result.meta.get("modes_file")
    if not name:
        raise GearsInputError(f"{h5}: modes_file: expected the path of the run's housing "
                              "modes file (the run has a modal housing)")
    path = Path(str(name))
    candidates = [path] if path.is_absolute() else [h5.parent / path, path]
    found = next((c for c in candidates if c.is_file()), None)
    if found is None:
        raise GearsInputError(f"{h5}: modes_file: the run's modes file {name} is missing")
    try:
        return read_modes(found)
    except ModesFileError as exc:
        raise GearsInputError(str(exc)) from None


# ----------------------------------------------------------------------------- bench
def cmd_bench(args) -> int:
    import json

    if args.what == "engine":
        from coupling.bench.suite import run_bench

        out = Path(args.output)
        _say(f"gears bench: the native engine against Python and solve_ivp; output in {out}/")
        files = run_bench(out, repeats=args.repeats, quick=args.quick,
                          python_window_s=args.python_window_s, say=_say)
        _say(f"gears bench: wrote {', '.join(str(f) for f in files)}")
        return 0
    from coupling.housing_source import modes_request
    from coupling.scene.spec import load_scene

    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    scene = load_scene(args.scene)
    if scene.housing is None:
        raise GearsInputError(f"{scene.source}: housing: expected a [housing] section")
    request = modes_request(scene, out, n_modes=args.n_modes, mesh_size=args.mesh_size)
    from housing.benchmark import compare_eigensolvers
    from housing.pipeline import assemble_matrices

    _say(f"gears bench modes: assembling {request.cad} at h = {request.mesh_size} m")
    K, M, info = assemble_matrices(request)
    try:
        result = compare_eigensolvers(K, M, n_modes=request.n_modes or 20,
                                      n_rigid=0 if request.clamped else 6, repeats=args.repeats)
    except RuntimeError as exc:
        raise GearsRunError(f"gears bench modes: {exc}") from None
    result.update({"scene": scene.name, "mesh_size_m": request.mesh_size})
    (out / "bench_modes.json").write_text(json.dumps(result, indent=2) + "\n")
    _say(f"{'solver':10s} {'wall (s)':>10s}\n{'SLEPc':10s} {result['slepc_s']:10.2f}\n"
         f"{'eigsh':10s} {result['eigsh_s']:10.2f}")
    _say(f"{result['dofs']} DOF, {result['n_modes']} modes: eigsh/SLEPc time ratio "
         f"{result['eigsh_over_slepc']:.2f}, largest frequency difference "
         f"{result['max_rel_freq_diff']:.2e}; written to {out / 'bench_modes.json'}")
    return 0


# ----------------------------------------------------------------------------- study
def cmd_study(args) -> int:
    from coupling.scene.spec import load_scene

    if args.what in ("accuracy", "stability"):
        return _study_numerics(args)
    for option in ("schemes", "cases"):
        if getattr(args, option) is not None:
            raise GearsInputError(f"--{option}: for `gears study accuracy` and `stability`, "
                                  f"not `{args.what}`")
    if len(args.scene) > 1:
        raise GearsInputError(f"gears study {args.what}: one scene, got {' '.join(args.scene)}")
    scene = load_scene(args.scene[0] if args.scene else "grinder")
    out = Path(args.output or Path("results") / f"study-{args.what}-{scene.name}")
    if args.what == "contrast":
        return _study_contrast(scene, out, args)
    if scene.housing is None:
        raise GearsInputError(f"{scene.source}: housing: expected a [housing] section "
                              f"(gears study {args.what} varies the housing's modes)")
    if args.what == "modes":
        from coupling.studies.modes import markdown_table, study_modes, write_study

        counts = _int_list(args.counts, "--counts")
        _say(f"gears study modes: {scene.name!r}, {', '.join(map(str, counts))} modes, with and "
             f"without the residual flexibility, {args.t_end:g} s each; output in {out}/")
        study = study_modes(scene, counts, args.t_end, args.window, out, say=_say)
        files = write_study(study, out)
        _say("\n" + markdown_table(study))
    else:
        from coupling.studies.calibration import calibrate, write_calibration

        torques = _float_list(args.stall_torques, "--stall-torques")
        coefficients = _float_list(args.coefficients, "--coefficients")
        _say(f"gears study calibrate: {scene.name!r}, T_s in {torques} N m x losses[{args.loss}] "
             f"in {coefficients}, against the paper's 240 N and 30 N; output in {out}/")
        from coupling.run.simulate import housing_modes, modes_path

        housing_modes(scene, out, say=_say)
        study = calibrate(scene, torques, args.loss, coefficients,
                          modes_file=str(modes_path(scene, out)), workers=args.workers, say=_say)
        files = write_calibration(study, out)
        b = study["best"]
        _say(f"best: T_s = {b['stall_torque_Nm']:g} N m, {args.loss} = {b['coefficient']:g} "
             f"(peak {b['peak_impact_force_N']:.0f} N, steady {b['steady_impact_force_N']:.0f} N)")
    _say(f"gears study {args.what}: wrote {', '.join(str(f) for f in files)}")
    return 0


def _study_contrast(scene, out, args) -> int:
    from coupling.studies.contrast import PERTURBATION, contrast_study

    if not scene.gears:
        raise GearsInputError(f"{scene.source}: gears: expected a gear mesh (the pickups "
                              "face its pinion and gear)")
    if not args.noise_v >= 0:
        raise GearsInputError(f"--noise-v: expected a noise level >= 0 [V], got {args.noise_v}")
    _say(f"gears study contrast: {scene.name!r} against itself with "
         + ", ".join(f"{k} x {v:g}" for k, v in PERTURBATION.items())
         + f", pickups with {args.noise_v:g} V noise; output in {out}/")
    r = contrast_study(scene, out, noise_v=args.noise_v, t_end=args.t_end_contrast,
                       say=_say, progress=_progress)
    _say(f"gears study contrast: S differs by {100 * r['compare']['S_rms_difference_over_B0']:.1f} "
         f"% of B0 RMS (the measuring chain alone: "
         f"{100 * r['loop']['S_rms_difference_over_B0']:.2f} %); report in {out}/report.md")
    return 0


def _chosen(text, known, option: str):
    """--schemes / --cases: comma-separated names among ``known`` (None: all of them)."""
    if text is None:
        return None
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in known]
    if not names or unknown:
        raise GearsInputError(f"{option}: expected comma-separated names among "
                              f"{', '.join(known)}, got {text!r}")
    return names


def _study_numerics(args) -> int:
    from rotor.integrators import SCHEMES

    out = Path(args.output or Path("results") / f"study-{args.what}")
    schemes = _chosen(args.schemes, list(SCHEMES), "--schemes")
    if args.what == "accuracy":
        from coupling.studies.accuracy import problems, study, write_report

        if args.cases is not None:
            raise GearsInputError("--cases: for `gears study stability`; the accuracy study's "
                                  "problems are given as arguments")
        known = [p.name for p in problems(quick=False)]
        unknown = [s for s in args.scene if s not in known]
        if unknown:
            raise GearsInputError(f"gears study accuracy: no problem {', '.join(unknown)} "
                                  f"(the ladder has {', '.join(known)})")
        _say(f"gears study accuracy: {', '.join(args.scene or known)}; output in {out}/")
        result = study(schemes=schemes, quick=args.quick,
                       repeats=1 if args.quick else args.repeats,
                       only=args.scene or None, say=_say)
        files = write_report(result, out)
    else:
        from coupling.studies.stability import CASES, run_stability

        if args.scene:
            raise GearsInputError("gears study stability: takes no scene (it runs its own "
                                  "suite of cases; --cases picks some)")
        names = _chosen(args.cases, [c.name for c in CASES], "--cases")
        cases = None if names is None else [c for c in CASES if c.name in names]
        _say(f"gears study stability: output in {out}/")
        files = run_stability(out, schemes=schemes, quick=args.quick, say=_say, cases=cases)
    _say(f"gears study {args.what}: wrote {', '.join(str(f) for f in files)}")
    return 0


def _float_list(text: str, option: str) -> list[float]:
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        values = []
    if not values:
        raise GearsInputError(f"{option}: expected comma-separated numbers, got {text!r}")
    return values


def _int_list(text: str, option: str) -> list[int]:
    values = _float_list(text, option)
    if any(v != int(v) or v < 1 for v in values):
        raise GearsInputError(f"{option}: expected comma-separated positive integers, got {text!r}")
    return [int(v) for v in values]


# ------------------------------------------------------------------------------ test
def cmd_test(args) -> int:
    root = Path(__file__).resolve().parents[2]
    tests = root / "tests"
    if not tests.is_dir():
        raise GearsInputError(f"gears test: no test suite at {tests} (run it from a clone)")
    cmd = [sys.executable, "-m", "pytest", str(tests), *args.pytest_args]
    _say("gears test: " + " ".join(cmd))
    code = subprocess.call(cmd, cwd=root)
    if code == 5:
        _say("gears test: pytest collected no tests")
        return 1
    return 0 if code == 0 else 1


def cmd_scenes(args) -> int:
    from coupling.scene.spec import builtin_scenes, load_scene

    for name, path in sorted(builtin_scenes().items()):
        print(f"{name:20s} {load_scene(str(path)).scene.description}")
    return 0


# ------------------------------------------------------------------------------ main
def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="gears",
        description="GEARS: contact-impact dynamics of geared rotor systems (shafts, gears "
                    "with backlash, bearings, motor, modal housing).")
    p.add_argument("-v", "--verbose", action="store_true", help="show debug logging")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    c = sub.add_parser("check", help="validate a scene and print its model",
                       description="Validate a scene and print its model: DOF counts, "
                                   "elements, and what is left out.")
    c.add_argument("scene", nargs="?", help="scene file or built-in scene name")
    c.add_argument("--keys", action="store_true", help="list every scene key with its unit")
    c.set_defaults(func=cmd_check)

    r = sub.add_parser("run", help="run a scene's transient",
                       description="Run a scene's transient and write result.h5, "
                                   "summary.json and PNG plots.")
    r.add_argument("scene", help="scene file or built-in scene name")
    r.add_argument("-o", "--output", help="output folder (default results/SCENE)")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    r.add_argument("--engine", choices=["python", "native", "native-exact"],
                   help="time loop: the compiled kernel (default when it is built and runs "
                        "the scene), the Python reference, or the kernel with numpy's "
                        "arithmetic (native-exact: bit for bit the Python run, slower)")
    r.set_defaults(func=cmd_run)

    d = sub.add_parser("demo", help="run the main job: the grinder start-up",
                       description="The main job: the grinder start-up of the paper, from its "
                                   "housing CAD through its modes to the coupled run, with "
                                   "plots, summary and a comparison with the paper.")
    d.add_argument("-o", "--output",
                   help="output folder (default results/demo, with --quick results/demo-quick)")
    d.add_argument("--engine", choices=["python", "native", "native-exact"],
                   help="time loop: the compiled kernel (default when it is built) or Python")
    d.add_argument("--quick", action="store_true",
                   help="the quick form, a check that everything runs (CI): housing mesh "
                        "10 mm, 20 modes, 0.2 s of the start-up, zoomed plots and 41 ParaView "
                        "frames over its last 40 ms; every output of the full demo; the "
                        "modes are cached in the output folder and reused by the next call")
    d.set_defaults(func=cmd_demo)

    t = sub.add_parser("test", help="run the test suite",
                       description="Run the whole test suite (pytest); extra arguments go "
                                   "to pytest.")
    t.add_argument("pytest_args", nargs=argparse.REMAINDER, help="arguments for pytest")
    t.set_defaults(func=cmd_test)

    me = sub.add_parser("measure", help="S(t) from two magnetic pickups",
                        description="The paper's contrast experiment: turn two tooth-pass "
                                    "pickup signals (CSV: time_s, pinion_V, gear_V[, "
                                    "accel_m_per_s2]; or WAV: channels pinion, gear[, accel]) "
                                    "into the members' angles, their speeds and the relative "
                                    "displacement S(t) on the pinion's pitch circle "
                                    "(measured.h5, measure.json, PNG plots). Teeth and pitch "
                                    "radii from --scene, from options, or from the "
                                    "pickups.json `gears run` writes beside synthetic pickups. "
                                    "Exit 1 when the result carries warnings.")
    me.add_argument("signals", help="pickup signals: .csv or .wav")
    me.add_argument("-o", "--output", default="results/measure", help="output folder")
    me.add_argument("--scene", help="scene file or built-in name with the gear mesh")
    me.add_argument("--gear", help="the gear mesh of the scene (when it has several)")
    me.add_argument("--pinion-teeth", type=int)
    me.add_argument("--gear-teeth", type=int)
    me.add_argument("--pinion-radius-m", type=float, help="pinion pitch radius [m]")
    me.add_argument("--gear-radius-m", type=float, help="gear pitch radius [m]")
    me.add_argument("--backlash-m", type=float, help="B0 [m], for the plot's levels")
    me.add_argument("--reference-m", type=float,
                    help="the mean level of S [m] (default: its mean is removed)")
    me.add_argument("--accel-scale", type=float, default=1.0,
                    help="[m/s^2] per unit of the accelerometer channel (default 1: a CSV "
                         "column in m/s^2; a WAV file holds counts or volts)")
    me.add_argument("--passes-only", action="store_true",
                    help="interpolate the angle through the tooth passes instead of reading "
                         "it from the waveform between them (steadier on a noisy signal when "
                         "nothing moves faster than the tooth-pass rate; misses what does)")
    me.add_argument("--columns", type=_names,
                    help="a CSV's header names of time [s], pinion [V], gear [V][, "
                         "accelerometer], comma-separated (default: time_s,pinion_V,gear_V "
                         "and accel_m_per_s2 if present); the CSV may use , ; or tab")
    me.add_argument("--channels", type=_channel_numbers,
                    help="a WAV's channel numbers, from 1, of pinion, gear[, accelerometer] "
                         "(default 1,2[,3])")
    me.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    me.set_defaults(func=cmd_measure)

    co = sub.add_parser("compare", help="a measurement against a simulated run",
                        description="Overlay S(t) with the +-B0 levels and the housing "
                                    "acceleration with its spectrum, on a common time base, "
                                    "and the metrics: RMS difference of S, impacts per "
                                    "revolution, time in contact, peak-to-peak of S "
                                    "(compare.json, PNG plots). RESULT: a `gears run` folder "
                                    "or result.h5; MEASURED: a `gears measure` folder or "
                                    "measured.h5.")
    co.add_argument("result", help="run folder or result.h5")
    co.add_argument("measured", help="measure folder or measured.h5")
    co.add_argument("-o", "--output", default="results/compare", help="output folder")
    co.add_argument("--gear", help="the gear mesh (when the run has several)")
    co.add_argument("--backlash-m", type=float, help="B0 [m] (default from the run)")
    co.add_argument("--accel-signal", help="the run's signal compared with the "
                                           "accelerometer (default the first housing "
                                           "sensor's y acceleration)")
    co.add_argument("--window-s", type=float, nargs=2, metavar=("T0", "T1"),
                    help="[start, end] of the comparison [s] (default the overlap)")
    co.add_argument("--S-signal", dest="S_signal",
                    help="the run's S compared (default <gear>_S_m, the element's; "
                         "<gear>_S_at_pickups_m is the S its synthetic pickups saw)")
    co.set_defaults(func=cmd_compare)

    m = sub.add_parser("modes", help="compute housing modes from CAD (gmsh, dolfinx, SLEPc)",
                       description="Mesh the housing CAD, assemble it and extract its modes "
                                   "into an HDF5 modes file. SOURCE is a scene with a "
                                   "[housing] section or a CAD file (STEP, IGES, BREP, .geo). "
                                   "Works under mpirun.")
    m.add_argument("source", help="scene (file or built-in name) or CAD file")
    m.add_argument("-o", "--output", default="modes.h5", help="modes file to write")
    m.add_argument("--n-modes", type=int, help="number of modes (rigid-body modes included)")
    m.add_argument("--f-max", type=float, help="keep the modes up to this frequency [Hz]")
    m.add_argument("--mesh-size", type=float, help="global mesh size [m]")
    m.add_argument("--material", help="E,nu,rho [Pa, -, kg/m^3] of a bare CAD file")
    m.add_argument("--formulation", choices=["solid", "shell"], default="solid",
                   help="of a bare CAD file: solids, or mid-surfaces as shells")
    m.add_argument("--thickness", type=float, help="shell thickness of a bare CAD file [m]")
    m.add_argument("--keep", action="store_true",
                   help="keep the modes file if it is current instead of recomputing")
    m.set_defaults(func=cmd_modes)

    e = sub.add_parser("export", help="export results for ParaView",
                       description="Export results for ParaView. `gears export modes "
                                   "MODES.h5 -o DIR` writes DIR/modes.xdmf: each mode a time "
                                   "step whose time value is its frequency [Hz]. `gears "
                                   "export run RESULT_DIR` writes run_housing.xdmf (the "
                                   "housing's deformation rebuilt from its modes) and "
                                   "run_shafts.xdmf (the shafts as lines): time in s, "
                                   "frames from the run's stored states.")
    e.add_argument("what", choices=["modes", "run"], help="what to export")
    e.add_argument("modes", metavar="SOURCE",
                   help="modes file (HDF5) for `modes`; a run's output folder (with "
                        "result.h5) for `run`")
    e.add_argument("-o", "--output", help="output folder (default: paraview for `modes`, "
                                          "the run's folder for `run`)")
    e.add_argument("--frame-interval-s", type=float,
                   help="run: time between frames [s] (default 2e-4)")
    e.add_argument("--window-s", type=float, nargs=2, metavar=("T0", "T1"),
                   help="run: [start, end] of the frames [s] (default the whole run)")
    e.set_defaults(func=cmd_export)

    b = sub.add_parser("bench", help="benchmarks",
                       description="Benchmarks (medians of repeated runs). `gears bench -o "
                                   "DIR` (what = engine): the native kernel against the Python "
                                   "engine and scipy's solve_ivp, the coupled grinder start-up, "
                                   "a 54-DOF linear rotor and the cost's scaling "
                                   "(DIR/bench.json, DIR/bench.md). `gears bench modes "
                                   "SCENE`: the same housing K and M solved by SLEPc and by "
                                   "scipy's eigsh in shift-invert mode.")
    b.add_argument("what", nargs="?", default="engine", choices=["engine", "modes"],
                   help="what to benchmark (default engine)")
    b.add_argument("scene", nargs="?", default="grinder", help="scene with a [housing]")
    b.add_argument("-o", "--output", default="results/bench", help="output folder")
    b.add_argument("--n-modes", type=int, default=20, help="modes to compute")
    b.add_argument("--mesh-size", type=float, help="global mesh size [m]")
    b.add_argument("--repeats", type=int, default=3, help="repeats (the median is reported)")
    b.add_argument("--quick", action="store_true",
                   help="engine: short windows and small sizes (a check that it runs)")
    b.add_argument("--python-window-s", type=float, default=0.05,
                   help="engine: the window of the coupled grinder the Python engine runs "
                        "(its cost is scaled per step) [s]")
    b.set_defaults(func=cmd_bench)

    st = sub.add_parser("study", help="parameter studies of a housed scene",
                        description="`gears study modes SCENE`: how the bearing forces, the "
                                    "impact force and the housing acceleration converge with the "
                                    "number of housing modes, with and without the residual "
                                    "flexibility (mode_study.json, mode_study.md). `gears study "
                                    "calibrate SCENE`: a grid of the motor's stall torque and one "
                                    "loss coefficient scored against the paper's impact forces "
                                    "(calibration.json, calibration.md). `gears study "
                                    "accuracy [PROBLEM...]`: error against run time for every "
                                    "scheme (report.md, work_precision.png, convergence.png, "
                                    "results.csv). `gears study stability`: stiff and extreme "
                                    "cases (stability.md, stability.csv). `gears study "
                                    "contrast [SCENE]`: the paper's contrast experiment on "
                                    "synthetic data: a perturbed 'product' run writes pickups, "
                                    "`gears measure` reads them, `gears compare` sets them "
                                    "against the model (report.md).")
    st.add_argument("what", choices=["modes", "calibrate", "accuracy", "stability", "contrast"],
                    help="which study")
    st.add_argument("scene", nargs="*",
                    help="modes, calibrate: a scene with a [housing] (default grinder); "
                         "accuracy: the problems of the ladder to run (clearance, gear-pair, "
                         "grinder; default all)")
    st.add_argument("--quick", action="store_true",
                    help="accuracy, stability: the short versions the tests run")
    st.add_argument("--schemes",
                    help="accuracy, stability: the time-stepping schemes to run, "
                         "comma-separated (default all: newmark, newmark-events, "
                         "generalized-alpha, bathe)")
    st.add_argument("--cases",
                    help="stability: the cases to run, comma-separated (default all; their "
                         "names head the rows of stability.md)")
    st.add_argument("--repeats", type=int, default=3,
                    help="accuracy: timed runs after the warm-up (the median is reported)")
    st.add_argument("-o", "--output", help="output folder (default results/study-WHAT-SCENE)")
    st.add_argument("--counts", default="12,18,24,30,40,60",
                    help="modes: mode counts to keep, the largest computed once")
    st.add_argument("--t-end", type=float, default=0.5, help="modes: end time of each run [s]")
    st.add_argument("--window", type=float, default=0.2,
                    help="modes: the peaks are taken over the last WINDOW seconds [s]")
    st.add_argument("--stall-torques", default="0.6,0.7,0.8",
                    help="calibrate: motor stall torques T_s [N m]")
    st.add_argument("--loss", default="fan", help="calibrate: the loss whose coefficient varies")
    st.add_argument("--coefficients", default="7.5e-8,3e-8,1e-8",
                    help="calibrate: its coefficients [SI units of that loss]")
    st.add_argument("--noise-v", type=float, default=0.01,
                    help="contrast: noise on the 1 V pickup waveform [V] (default 0.01)")
    st.add_argument("--t-end-contrast", type=float, default=None, dest="t_end_contrast",
                    help="contrast: end time of both runs [s] (default the scene's)")
    st.add_argument("--workers", type=int, default=0,
                    help="calibrate: parallel runs (default one per core)")
    st.set_defaults(func=cmd_study)

    s = sub.add_parser("scenes", help="list the built-in scenes",
                       description="List the scenes shipped with GEARS.")
    s.set_defaults(func=cmd_scenes)
    return p


def main(argv=None) -> int:
    p = parser()
    try:
        args, unknown = p.parse_known_args(argv)
        if unknown and getattr(args, "command", None) == "test":
            args.pytest_args = unknown + args.pytest_args     # `gears test -q -k name`
        elif unknown:
            p.error(f"unrecognized arguments: {' '.join(unknown)}")
    except SystemExit as exc:        # argparse: 2 for bad arguments, 0 for --help
        return int(exc.code or 0)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    if args.command is None:
        p.print_help()
        return 2
    with warnings.catch_warnings():
        warnings.simplefilter("always", SceneWarning)
        warnings.showwarning = _show_warning
        try:
            return args.func(args)
        except (GearsError, HousingError) as exc:      # the housing stage has its own
            _say(f"gears: error: {exc}")
            return exc.exit_code


def _show_warning(message, category, filename, lineno, file=None, line=None):
    # Scene warnings are messages for the user, shown at once, without a source line.
    if issubclass(category, SceneWarning):
        _say(f"gears: warning: {message}")
    else:
        _say(warnings.formatwarning(message, category, filename, lineno, line).rstrip())


if __name__ == "__main__":
    sys.exit(main())

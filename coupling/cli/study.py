"""`gears study`: mode count, calibration, accuracy, stability and contrast studies."""
from __future__ import annotations

from pathlib import Path

from coupling.cli.common import progress, say
from coupling.errors import GearsInputError


def cmd_study(args) -> int:
    from coupling.scene.load import load_scene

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
    if args.what == "response":
        from coupling.cli.response import study_response
        return study_response(scene, args, out, modes=_modes_for(scene, out))
    if args.what == "contrast":
        return _study_contrast(scene, out, args)
    if scene.housing is None:
        raise GearsInputError(f"{scene.source}: housing: expected a [housing] section "
                              f"(gears study {args.what} varies the housing's modes)")
    if args.what == "erp-mesh":
        from coupling.studies.erp_mesh import study_erp_mesh, write_erp_mesh

        sizes = _float_list(args.mesh_sizes, "--mesh-sizes")
        if any(h <= 0 for h in sizes) or args.n_modes <= 7:
            raise GearsInputError("gears study erp-mesh: expected mesh sizes > 0 m and "
                                  "--n-modes > 7 (six rigid-body modes and two elastic)")
        files = write_erp_mesh(study_erp_mesh(scene, sizes, args.n_modes, out, say), out)
        say("\n" + (out / "erp_mesh.md").read_text())
    elif args.what == "modes":
        from coupling.studies.modes import markdown_table, study_modes, write_study

        counts = _int_list(args.counts, "--counts")
        say(f"gears study modes: {scene.name!r}, {', '.join(map(str, counts))} modes, with and "
             f"without the residual flexibility, {args.t_end:g} s each; output in {out}/")
        study = study_modes(scene, counts, args.t_end, args.window, out, say=say)
        files = write_study(study, out)
        say("\n" + markdown_table(study))
    else:
        from coupling.studies.calibration import calibrate, write_calibration

        torques = _float_list(args.stall_torques, "--stall-torques")
        coefficients = _float_list(args.coefficients, "--coefficients")
        say(f"gears study calibrate: {scene.name!r}, T_s in {torques} N m x losses[{args.loss}] "
             f"in {coefficients}, against the paper's 240 N and 30 N; output in {out}/")
        from coupling.run.simulate import housing_modes, modes_path

        housing_modes(scene, out, say=say)
        study = calibrate(scene, torques, args.loss, coefficients,
                          modes_file=str(modes_path(scene, out)), workers=args.workers, say=say)
        files = write_calibration(study, out)
        b = study["best"]
        say(f"best: T_s = {b['stall_torque_Nm']:g} N m, {args.loss} = {b['coefficient']:g} "
             f"(peak {b['peak_impact_force_N']:.0f} N, steady {b['steady_impact_force_N']:.0f} N)")
    say(f"gears study {args.what}: wrote {', '.join(str(f) for f in files)}")
    return 0


def _modes_for(scene, out):
    """The housing's modes for a housed scene (cached beside the output), else None."""
    if scene.housing is None:
        return None
    from coupling.run.simulate import housing_modes
    return housing_modes(scene, out, say=say)


def _study_contrast(scene, out, args) -> int:
    from coupling.studies.contrast import PERTURBATION, contrast_study

    if not scene.gears:
        raise GearsInputError(f"{scene.source}: gears: expected a gear mesh (the pickups "
                              "face its pinion and gear)")
    if not args.noise_v >= 0:
        raise GearsInputError(f"--noise-v: expected a noise level >= 0 [V], got {args.noise_v}")
    say(f"gears study contrast: {scene.name!r} against itself with "
         + ", ".join(f"{k} x {v:g}" for k, v in PERTURBATION.items())
         + f", pickups with {args.noise_v:g} V noise; output in {out}/")
    r = contrast_study(scene, out, noise_v=args.noise_v, t_end=args.t_end_contrast,
                       say=say, progress=progress)
    say(f"gears study contrast: S differs by {100 * r['compare']['S_rms_difference_over_B0']:.1f} "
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


def _accuracy_engine(option) -> str:
    """`gears study accuracy --engine`: 'native' (the default, and 'auto') when the kernel
    is built, else an error that names the cure; 'python' as asked. The study does not fall
    back: its wall times would then be another engine's."""
    if option == "python":
        return "python"
    from rotor import native

    try:
        native.load()
    except native.NativeUnavailable as exc:
        raise GearsInputError(f"gears study accuracy: the native engine is not available "
                              f"({exc}); build it (./gears builds it) or run the study with "
                              "--engine python") from None
    return "native"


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
        engine = _accuracy_engine(args.engine)
        say(f"gears study accuracy: {', '.join(args.scene or known)} on the {engine} engine; "
            f"output in {out}/")
        result = study(schemes=schemes, quick=args.quick,
                       repeats=1 if args.quick else args.repeats,
                       only=args.scene or None, say=say, engine=engine)
        files = write_report(result, out)
    else:
        from coupling.studies.stability import run_stability
        from coupling.studies.stability_cases import CASES

        if args.scene:
            raise GearsInputError("gears study stability: takes no scene (it runs its own "
                                  "suite of cases; --cases picks some)")
        names = _chosen(args.cases, [c.name for c in CASES], "--cases")
        cases = None if names is None else [c for c in CASES if c.name in names]
        say(f"gears study stability: output in {out}/")
        files = run_stability(out, schemes=schemes, quick=args.quick, say=say, cases=cases)
    say(f"gears study {args.what}: wrote {', '.join(str(f) for f in files)}")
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


def add_parser(sub) -> None:
    """The `gears study` sub-command."""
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
                                    "against the model (report.md). `gears study response "
                                    "SCENE`: periodic steady states, their stability and "
                                    "branches in one parameter, beside brute-force sweeps "
                                    "(branches.csv, branches.png, orbits.h5, report.md). `gears "
                                    "study erp-mesh SCENE`: the housing's modal ERP "
                                    "against its mesh size (erp_mesh.csv, erp_mesh.md).")
    st.add_argument("what", choices=["modes", "calibrate", "accuracy", "stability", "contrast",
                             "response", "erp-mesh"],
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
    st.add_argument("--mesh-sizes", default="0.006,0.005,0.004",
                    help="erp-mesh: housing mesh sizes [m] (default 0.006,0.005,0.004)")
    st.add_argument("--n-modes", type=int, default=12,
                    help="erp-mesh: modes computed at each size (default 12)")
    st.add_argument("--workers", type=int, default=0,
                    help="calibrate: parallel runs (default one per core)")
    from coupling.cli.response import add_arguments
    add_arguments(st)
    st.set_defaults(func=cmd_study)

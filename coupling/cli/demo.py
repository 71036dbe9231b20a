"""`gears demo`: the main job, the grinder start-up from its housing CAD to the coupled run."""
from __future__ import annotations

import time
from pathlib import Path

from coupling.cli.common import progress, say
from coupling.cli.run import _print_summary
from coupling.scene.describe import describe_scene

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
    from coupling.scene.load import load_scene

    t0 = time.perf_counter()
    scene = load_scene("grinder")
    out = Path(args.output or ("results/demo-quick" if args.quick else "results/demo"))
    say("gears demo: the grinder start-up of the paper: built-in housing CAD -> modes "
         "(cached) -> coupled rotor-housing start-up -> plots, summary, ParaView files")
    if args.quick:
        scene = quick_demo_scene(scene)
        q = QUICK_DEMO
        frames = int(round((q["zoom_window_s"][1] - q["zoom_window_s"][0])
                           / q["paraview_frame_interval_s"])) + 1
        say(f"gears demo --quick: the quick form, a check that the whole chain runs, not "
             f"the paper's figures: housing mesh {1e3 * q['mesh_size_m']:g} mm, "
             f"{q['n_modes']} modes, {q['t_end_s']:g} s of the start-up, {frames} ParaView "
             f"frames; `gears demo` runs the 2 s start-up")
    say(describe_scene(scene))
    from coupling.housing_source import modes_request, stale_reason
    from coupling.run.simulate import modes_path

    cached = modes_path(scene, out)
    if (out.is_dir() and cached.is_file()
            and stale_reason(cached, modes_request(scene, out)) is None):
        say(f"gears demo: housing modes from the cache {cached} (current: not recomputed)")
    run = run_scene(scene, out, progress=progress(scene.solver.t_end_s), say=say,
                    engine=args.engine or "auto")
    say(f"\ngears demo: engine {run.summary['engine']}")
    _print_summary(run.summary, paper=True)
    say(f"\ngears demo{' --quick (the quick form)' if args.quick else ''}: "
         f"{time.perf_counter() - t0:.1f} s in all; files in {out}/:")
    paraview = {Path(f).with_suffix(".h5").name for f in run.files if Path(f).suffix == ".xdmf"}
    groups = (("summary and signals", lambda f: f.suffix in (".json", ".h5", ".csv")
               and f.name not in paraview),
              ("plots", lambda f: f.suffix == ".png"),
              ("ParaView (open the .xdmf files and press play)",
               lambda f: f.suffix == ".xdmf"))
    for title, pick in groups:
        names = [f.name for f in run.files if pick(Path(f))]
        if names:
            say(f"  {title}: {', '.join(names)}")
    return 0


def add_parser(sub) -> None:
    """The `gears demo` sub-command."""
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

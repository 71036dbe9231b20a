"""`gears run`: a scene's transient, its results, plots and ParaView files."""
from __future__ import annotations

from pathlib import Path

from coupling.cli.common import PAPER, progress, say


def cmd_run(args) -> int:
    from coupling.run.simulate import run_scene
    from coupling.scene.load import load_scene

    scene = load_scene(args.scene)
    out = Path(args.output or Path("results") / scene.name)
    say(f"gears: running {scene.name!r} to t = {scene.solver.t_end_s:g} s "
         f"(dt = {scene.solver.dt_s:g} s, engine {args.engine or 'native if built'}), "
         f"output in {out}/")
    run = run_scene(scene, out, progress=progress(scene.solver.t_end_s),
                    plots=False if args.no_plots else None, say=say,
                    engine=args.engine or "auto")
    say(f"gears: engine {run.summary['engine']}")
    _print_summary(run.summary)
    say(f"gears: wrote {len(run.files)} files to {out}/")
    return 0


def _print_summary(summary, paper=False):
    keys = ["peak_impact_force_N", "steady_impact_force_N", "contact_time_fraction",
            "max_housing_accel_mps2", "steps", "mean_iterations_per_step", "energy_residual",
            "wall_time_s"]
    say(f"{'figure':32s} {'GEARS':>14s}" + (f" {'paper':>10s}" if paper else ""))
    for k in keys:
        if k in summary:
            v = summary[k]
            text = f"{v:14.4g}" if isinstance(v, float) else f"{v:>14}"
            ref = f" {PAPER[k]:>10g}" if paper and k in PAPER else ""
            say(f"{k:32s} {text}{ref}")


def add_parser(sub) -> None:
    """The `gears run` sub-command."""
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

"""`gears sweep SCENE -o DIR --vary KEY=VALUES ...`: a design study on dask.distributed
(coupling/studies/sweep/: design, runner, analysis)."""
from __future__ import annotations

from pathlib import Path

from coupling.cli.common import say
from coupling.errors import GearsInputError


def cmd_sweep(args) -> int:
    from coupling.scene.load import load_scene
    from coupling.studies.sweep.analysis import write_report
    from coupling.studies.sweep.design import describe, make_design, parse_vary
    from coupling.studies.sweep.runner import RESULTS, default_metrics, read_results, run_sweep
    from rotor import native, stop

    scene = load_scene(args.scene)
    if not args.vary:
        raise GearsInputError("gears sweep: expected at least one --vary KEY=VALUES, e.g. "
                              "--vary gears[0].backlash_m=0.2e-3:0.4e-3:5")
    parameters = [parse_vary(text, scene) for text in args.vary]
    variants = make_design(parameters, args.design, args.samples, args.seed)
    for option, value, low in (("--workers", args.workers, 0), ("--retries", args.retries, 0),
                               ("--max-variants", args.max_variants, 1)):
        if value is not None and value < low:
            raise GearsInputError(f"{option}: expected a whole number >= {low}, got {value}")
    ok, why = native.available()
    if not ok:
        raise GearsInputError(f"gears sweep: the native engine is not available ({why}); "
                              "build it (./gears builds it)")
    known = default_metrics(scene)
    metrics = known
    if args.metrics:
        metrics = [m.strip() for m in args.metrics.split(",") if m.strip()]
        unknown = [m for m in metrics if m not in known]
        if unknown or not metrics:
            raise GearsInputError(f"--metrics: expected summary keys of {scene.name} among "
                                  f"{', '.join(known)}, got {', '.join(unknown) or 'none'}")
    out = Path(args.output or Path("results") / f"sweep-{scene.name}")
    info = {"scene": scene.name, "scene_source": scene.source, "design": args.design,
            "samples": args.samples, "seed": args.seed, "parameters": describe(parameters),
            "metrics": metrics,
            "variants": [{"id": v.id, "values": v.values, "roles": list(v.roles)}
                         for v in variants]}
    say(f"gears sweep: {scene.name!r}, {args.design} design of {len(variants)} variants over "
        + ", ".join(p.name for p in parameters) + f"; output in {out}/")
    run = run_sweep(scene, variants, parameters, out, metrics=metrics,
                    scheduler=args.scheduler, workers=args.workers, retries=args.retries,
                    max_variants=args.max_variants, say=say,
                    should_stop=lambda: stop.requested() is not None, design_info=info)
    ids = {v.id for v in variants}
    rows = [r for r in read_results(out / RESULTS) if r["id"] in ids]
    files = write_report(out, rows, [p.name for p in parameters], metrics, info,
                         variants=variants, plots=not args.no_plots, wall_s=run.wall_s or None)
    left = len(ids) - len(rows)
    failed = sum(r["status"] != "ok" for r in rows)
    say(f"gears sweep: {len(rows)} of {len(ids)} variants in {out / RESULTS}"
        + (f" ({failed} did not run to the end: see report.md)" if failed else "")
        + (f"; ran {run.ran} now in {run.wall_s:.1f} s, {run.rate_per_min:.1f} variants/min "
           f"on {run.workers} workers" if run.ran else "")
        + f"; wrote {files[0]} and {len(files) - 1} plots")
    if left:
        say(f"gears sweep: {left} variants not run yet; the same command runs them")
        return 1
    return 0


def add_parser(sub) -> None:
    """The `gears sweep` sub-command."""
    p = sub.add_parser(
        "sweep", help="design study of a scene's parameters on a dask cluster",
        description="Run variants of a scene on dask.distributed and analyse them. Each "
                    "--vary KEY=VALUES names a scene key by its dotted path (gears[0]."
                    "backlash_m, motor.stall_torque_Nm, bearings[armature-front]."
                    "radial_stiffness_N_per_m; an entry by index or name; keys joined by "
                    "'+' take one value) and its values: a list a,b,c, a range "
                    "start:stop:count, or a distribution uniform(a,b), normal(mu,sigma), "
                    "lognormal(mu,sigma) (of ln x) for --design lhs or sobol. Each finished "
                    "variant is appended to DIR/results.csv (its id, status, message, "
                    "parameters, metrics); the same command again runs only the variants "
                    "not there yet. DIR/report.md: distributions, Spearman rank "
                    "correlations, Sobol indices (--design sobol), histograms and scatter "
                    "plots; DIR/design.json: the design.")
    p.add_argument("scene", help="a built-in scene name or a .toml file")
    p.add_argument("-o", "--output", help="output folder (default results/sweep-SCENE)")
    p.add_argument("--vary", action="append", metavar="KEY=VALUES",
                   help="a parameter and its values (repeat for each parameter)")
    p.add_argument("--design", default="grid", choices=("grid", "lhs", "sobol"),
                   help="grid: every combination of the lists and ranges (default); lhs: "
                        "a Latin hypercube of --samples points; sobol: Saltelli's scheme "
                        "on a Sobol sequence, (parameters + 2) x --samples runs, with "
                        "Sobol indices in the report (a power of 2 is best)")
    p.add_argument("--samples", type=int, help="lhs, sobol: the number of sample points")
    p.add_argument("--seed", type=int, default=0, help="lhs, sobol: the random seed (default 0)")
    p.add_argument("--metrics",
                   help="the summary keys to collect, comma-separated (default every "
                        "numeric one)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="a running dask scheduler (`dask scheduler`, with `dask worker "
                        "tcp://HOST:PORT` on each machine); default a local cluster")
    p.add_argument("--workers", type=int, default=0,
                   help="local cluster: worker processes (default one per core)")
    p.add_argument("--retries", type=int, default=2,
                   help="times a variant is run again elsewhere when its worker dies "
                        "(default 2)")
    p.add_argument("--max-variants", type=int,
                   help="run at most this many variants now (the rest on a re-run)")
    p.add_argument("--no-plots", action="store_true", help="report.md without its PNGs")
    p.set_defaults(func=cmd_sweep)

"""`gears bench`: the engines' benchmark, and SLEPc against scipy on the housing."""
from __future__ import annotations

from pathlib import Path

from coupling.cli.common import say
from coupling.errors import GearsInputError, GearsRunError


def cmd_bench(args) -> int:
    import json

    if args.what == "engine":
        from coupling.bench.suite import run_bench

        out = Path(args.output)
        say(f"gears bench: the native engine against Python and solve_ivp; output in {out}/")
        files = run_bench(out, repeats=args.repeats, quick=args.quick,
                          python_window_s=args.python_window_s, say=say)
        say(f"gears bench: wrote {', '.join(str(f) for f in files)}")
        return 0
    from coupling.housing_source import modes_request
    from coupling.scene.load import load_scene

    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    scene = load_scene(args.scene)
    if scene.housing is None:
        raise GearsInputError(f"{scene.source}: housing: expected a [housing] section")
    request = modes_request(scene, out, n_modes=args.n_modes, mesh_size=args.mesh_size)
    from housing.benchmark import compare_eigensolvers
    from housing.pipeline import assemble_matrices

    say(f"gears bench modes: assembling {request.cad} at h = {request.mesh_size} m")
    K, M, info = assemble_matrices(request)
    try:
        result = compare_eigensolvers(K, M, n_modes=request.n_modes or 20,
                                      n_rigid=0 if request.clamped else 6, repeats=args.repeats)
    except RuntimeError as exc:
        raise GearsRunError(f"gears bench modes: {exc}") from None
    result.update({"scene": scene.name, "mesh_size_m": request.mesh_size})
    (out / "bench_modes.json").write_text(json.dumps(result, indent=2) + "\n")
    say(f"{'solver':10s} {'wall (s)':>10s}\n{'SLEPc':10s} {result['slepc_s']:10.2f}\n"
         f"{'eigsh':10s} {result['eigsh_s']:10.2f}")
    say(f"{result['dofs']} DOF, {result['n_modes']} modes: eigsh/SLEPc time ratio "
         f"{result['eigsh_over_slepc']:.2f}, largest frequency difference "
         f"{result['max_rel_freq_diff']:.2e}; written to {out / 'bench_modes.json'}")
    return 0


def add_parser(sub) -> None:
    """The `gears bench` sub-command."""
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

"""`gears campbell`: natural frequencies against speed, excitation lines, critical speeds."""
from __future__ import annotations

import argparse
from pathlib import Path

from coupling.cli.common import say
from coupling.errors import GearsInputError


def cmd_campbell(args) -> int:
    from coupling.scene.load import load_scene
    from coupling.studies.campbell import (CampbellOptions, parse_orders, run_campbell,
                                           write_campbell)

    options = CampbellOptions(max_speed=args.max_speed, points=args.points,
                              n_modes=args.n_modes, mesh=args.mesh,
                              orders=parse_orders(args.orders), gyroscopic=args.gyroscopic,
                              damped=not args.undamped, reference=args.reference)
    options.check()                       # before the scene and any housing work
    scene = load_scene(args.scene)
    out = Path(args.output or Path("results") / f"{scene.name}-campbell")
    modes = None
    if args.modes is not None:
        if scene.housing is None:
            raise GearsInputError(f"--modes: {scene.source} has no [housing] to couple "
                                  "the modes file to")
        if not Path(args.modes).is_file():
            raise GearsInputError(f"--modes: expected an existing modes file, got "
                                  f"{args.modes!r}")
        from housing.modes_file import read_modes

        modes = read_modes(args.modes)
    elif scene.housing is not None:
        from coupling.run.simulate import housing_modes, modes_path

        say(f"gears campbell: housing modes from {modes_path(scene, out)} (computed if "
            "missing or stale)")
        modes = housing_modes(scene, out, say)
    study = run_campbell(scene, options, modes, say=say)
    files = write_campbell(study, out, plot=not args.no_plots)
    say(f"{'line':40s} {'mode':>4s} {'whirl':>9s} {'rad/s':>10s} {'rpm':>9s} {'Hz':>9s}")
    for c in study.crossings:
        say(f"{c.line:40s} {c.mode:4d} {c.whirl:>9s} {c.speed_rad_per_s:10.1f} {c.rpm:9.0f} "
            f"{c.frequency_hz:9.1f}")
    say(f"gears campbell: {len(study.crossings)} critical speeds; wrote {len(files)} files "
        f"to {out}/")
    return 0


def _positive_int(text):
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


def add_parser(sub) -> None:
    """The `gears campbell` sub-command."""
    c = sub.add_parser(
        "campbell", help="Campbell diagram: natural frequencies against speed",
        description="Natural frequencies of the linearised rotor (gyroscopic terms at each "
                    "shaft's speed, the gear mesh in contact or open, the modal housing "
                    "when the scene has one) against the reference shaft's speed; forward "
                    "and backward whirl, modes followed by MAC, excitation lines (1x each "
                    "shaft, 2 f_m, the mesh orders, --orders) and their crossings as "
                    "critical speeds. Writes campbell.csv, critical_speeds.csv, "
                    "campbell.json, modes.h5 and campbell.png.")
    c.add_argument("scene", help="scene file or built-in scene name")
    c.add_argument("-o", "--output", help="output folder (default results/SCENE-campbell)")
    c.add_argument("--max-speed", type=float,
                   help="highest reference speed [rad/s] (default 1.2 x the motor's no-load "
                        "speed, else 1.5 x the shaft's initial speed, else 2000)")
    c.add_argument("--points", type=_positive_int, default=61,
                   help="number of speeds from 0 to --max-speed (default 61)")
    c.add_argument("--n-modes", type=_positive_int, default=12,
                   help="modes followed, the lowest at zero speed (default 12)")
    c.add_argument("--mesh", choices=["contact", "open"], default="contact",
                   help="gear mesh stiffness of the forward flank in (default) or none")
    c.add_argument("--orders", help="more excitation orders of the reference shaft, e.g. 2,3")
    c.add_argument("--reference", help="shaft whose speed is the parameter (default the "
                                       "motor's, else the first)")
    c.add_argument("--gyroscopic", choices=["all", "scene"], default="all",
                   help="gyroscopic terms on every shaft (default) or as each shaft's "
                        "'gyroscopic' key says")
    c.add_argument("--undamped", action="store_true", help="leave out C (undamped modes)")
    c.add_argument("--modes", help="housing modes file to use instead of the scene's cache")
    c.add_argument("--no-plots", action="store_true", help="skip campbell.png")
    c.set_defaults(func=cmd_campbell)

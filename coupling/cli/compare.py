"""`gears compare`: a measurement against a simulated run."""
from __future__ import annotations

from pathlib import Path

from coupling.cli.common import json_summary, say


def cmd_compare(args) -> int:
    from coupling.experiment.compare import compare

    out = Path(args.output)
    m = compare(args.result, args.measured, out, gear=args.gear, backlash_m=args.backlash_m,
                accel_signal=args.accel_signal, S_signal=args.S_signal,
                window_s=tuple(args.window_s) if args.window_s else None, say=say)
    say(json_summary(m))
    say(f"gears: wrote {', '.join(m.get('files', []))} to {out}/")
    return 0


def add_parser(sub) -> None:
    """The `gears compare` sub-command."""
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

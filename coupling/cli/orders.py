"""`gears orders RESULT_DIR -o DIR`: order tracking of a run against a shaft's speed
(coupling/run/orders.py, coupling/run/orders_files.py)."""
from __future__ import annotations

from pathlib import Path

from coupling.cli.common import read_run, say
from coupling.errors import GearsInputError



def _numbers(text: str, option: str) -> list:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise GearsInputError(f"{option}: expected comma-separated numbers, got {text!r}") \
            from None


def cmd_orders(args) -> int:
    from coupling.run.orders_files import default_request, write_orders

    run_dir = Path(args.result)
    result, _ = read_run(run_dir)
    orders = _numbers(args.orders, "--orders") if args.orders else []
    if any(o <= 0 for o in orders):
        raise GearsInputError(f"--orders: expected positive orders, got {args.orders!r}")
    if args.revs_per_block < 1:
        raise GearsInputError(f"--revs-per-block: expected a whole number >= 1, got "
                              f"{args.revs_per_block}")
    if args.mains_hz is not None and args.mains_hz <= 0:
        raise GearsInputError(f"--mains-hz: expected a frequency > 0 Hz, got {args.mains_hz}")
    signals = [s for s in args.signals.split(",") if s.strip()] if args.signals else None
    request = default_request(result, orders, signals, args.shaft, args.mains_hz)
    request.revs_per_block = args.revs_per_block
    out = Path(args.output) if args.output else run_dir
    out.mkdir(parents=True, exist_ok=True)
    files = write_orders(result, out, request)
    say(f"gears orders: {len(request.signals)} signals against {request.shaft}'s speed, "
        f"orders {', '.join(f'{o:g}' for o in request.orders)}"
        + (f", lines {', '.join(f'{f:g} Hz' for f in request.lines_Hz)}"
           if request.lines_Hz else "") + f"; wrote {len(files)} files to {out}/")
    return 0


def add_parser(sub) -> None:
    """The `gears orders` sub-command."""
    o = sub.add_parser("orders", help="order tracking of a run against a shaft's speed",
                       description="Order tracking of a run (RESULT_DIR with result.h5): "
                                   "order maps and short-time spectra against speed "
                                   "(orders_<signal>.png), order cuts and overall levels in "
                                   "dB (order_cuts.png, order_cuts.csv), the maps "
                                   "(orders.h5). By default the first mesh's pinion shaft, "
                                   "its mesh order and the torque pulsation at 2 x 50 Hz.")
    o.add_argument("result", metavar="RESULT_DIR", help="a run's output folder")
    o.add_argument("-o", "--output", help="output folder (default: RESULT_DIR)")
    o.add_argument("--orders", help="orders to cut besides the mesh orders, e.g. 1,2,28")
    o.add_argument("--signals", help="signals to track (default: housing accelerations, "
                                     "mesh forces, S)")
    o.add_argument("--shaft", help="reference shaft (default: the first mesh's pinion's)")
    o.add_argument("--revs-per-block", type=int, default=8,
                   help="revolutions per order spectrum (order resolution 1 / this; "
                        "default 8)")
    o.add_argument("--mains-hz", type=float, default=50.0,
                   help="mains frequency f_m: the 2 f_m line is cut too [Hz] (default 50)")
    o.set_defaults(func=cmd_orders)

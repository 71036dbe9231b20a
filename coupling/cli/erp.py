"""`gears erp RESULT_DIR -o DIR`: the equivalent radiated power of a housed run's housing
(coupling/run/erp.py, coupling/run/erp_files.py)."""
from __future__ import annotations

from pathlib import Path

from coupling.cli.common import read_run, say
from coupling.errors import GearsInputError



def efficiency_option(text):
    """--radiation-efficiency: a number, or a CSV file of (frequency_Hz, sigma) rows (a
    header line allowed). Returns (efficiency, its text for the files)."""
    import numpy as np

    from coupling.run.erp import efficiency_table

    try:
        value = float(text)
    except ValueError:
        value = None
    if value is not None:
        if not value >= 0:
            raise GearsInputError(f"--radiation-efficiency: expected sigma >= 0, got {text}")
        return value, f"{value:g}"
    path = Path(text)
    if not path.is_file():
        raise GearsInputError(f"--radiation-efficiency: expected a number or a CSV file of "
                              f"frequency_Hz,sigma rows, got {text!r} (no such file)")
    try:
        rows = [line.split(",") for line in path.read_text().splitlines()
                if line.strip() and not line.lstrip().startswith("#")]
        if rows and not _is_number(rows[0][0]):
            rows = rows[1:]                                   # the header
        table = np.array([[float(a), float(b)] for a, b in rows], float)
        return efficiency_table(table[:, 0], table[:, 1]), f"table {path.name}"
    except (ValueError, IndexError) as exc:
        raise GearsInputError(f"{path}: expected rows 'frequency_Hz,sigma' with sigma >= 0 "
                              f"({exc})") from None


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def cmd_erp(args) -> int:
    from coupling.cli.export import _run_modes
    from coupling.run.erp_files import ErpRequest, has_erp, write_erp

    run_dir = Path(args.result)
    result, h5 = read_run(run_dir)
    if not (args.rho > 0 and args.c > 0):
        raise GearsInputError(f"--rho, --c: expected positive values, got {args.rho}, "
                              f"{args.c}")
    efficiency, text = efficiency_option(args.radiation_efficiency)
    modes = _run_modes(result, h5)
    if not has_erp(result, modes):
        raise GearsInputError(f"{run_dir}: expected a housed run with stored states "
                              "(output.state_interval_s > 0, at least 16) and a modes file "
                              "with its mesh cells")
    if args.window_s is not None and not args.window_s[0] < args.window_s[1]:
        raise GearsInputError(f"--window-s: expected start < end, got {args.window_s}")
    request = ErpRequest(args.rho, args.c, efficiency, text,
                         tuple(args.window_s) if args.window_s else None,
                         args.density_at_hz)
    out = Path(args.output) if args.output else run_dir
    files = write_erp(result, modes, out, request)
    say(f"gears erp: rho = {args.rho:g} kg/m^3, c = {args.c:g} m/s, sigma = {text}; wrote "
        f"{len(files)} files to {out}/")
    return 0


def add_parser(sub) -> None:
    """The `gears erp` sub-command."""
    e = sub.add_parser("erp", help="equivalent radiated power of a housed run's housing",
                       description="Equivalent radiated power of the housing of a run "
                                   "(RESULT_DIR with result.h5 and its modes file): "
                                   "ERP = rho c sigma sum A_i v_n,i^2 over the outer "
                                   "surface, from the stored modal coordinates. Writes "
                                   "erp.png, erp.csv (lines), erp_bands.csv (third "
                                   "octaves), erp_speed.csv (0.05 s blocks against the "
                                   "first mesh's pinion speed), erp.h5 and erp_density.xdmf "
                                   "(ERP density per surface cell per band; time = band "
                                   "centre in Hz). Levels in dB re 1e-12 W.")
    e.add_argument("result", metavar="RESULT_DIR", help="a run's output folder")
    e.add_argument("-o", "--output", help="output folder (default: RESULT_DIR)")
    e.add_argument("--rho", type=float, default=1.204,
                   help="air density [kg/m^3] (default 1.204, 20 C)")
    e.add_argument("--c", type=float, default=343.2,
                   help="speed of sound [m/s] (default 343.2, 20 C)")
    e.add_argument("--radiation-efficiency", default="1",
                   help="radiation efficiency sigma: a number (default 1) or a CSV file of "
                        "frequency_Hz,sigma rows (linear interpolation)")
    e.add_argument("--window-s", type=float, nargs=2, metavar=("T0", "T1"),
                   help="[start, end] of the spectrum [s] (default the last 0.5 s)")
    e.add_argument("--density-at-hz", type=lambda s: [float(x) for x in s.split(",")],
                   help="frequencies [Hz] whose third-octave bands erp_density.xdmf holds, "
                        "e.g. 730,2800 (default every band)")
    e.set_defaults(func=cmd_erp)

"""`gears export`: modes and runs as ParaView files."""
from __future__ import annotations

from pathlib import Path

from coupling.cli.common import read_run, say
from coupling.errors import GearsInputError



def cmd_export(args) -> int:
    if args.what == "run":
        return _export_run(args)
    from housing.export import export_modes_xdmf

    if args.frame_interval_s is not None or args.window_s is not None:
        raise GearsInputError("gears export modes: --frame-interval-s and --window-s are "
                              "for `gears export run`")
    args.output = args.output or "paraview"
    data = _user_modes(args.modes)
    if (Path(args.output) / "modes.h5").resolve() == Path(args.modes).resolve():
        raise GearsInputError(f"{args.output}: expected another folder than the modes "
                              "file's own: the export writes modes.xdmf with modes.h5 beside it")
    path = export_modes_xdmf(data, args.output)
    say(f"gears export: {data.n_modes} modes to {path} (open it in ParaView; time = "
         "frequency in Hz; warp by 'mode_shape')")
    return 0


def _export_run(args) -> int:
    """`gears export run RESULT_DIR`: the run's ParaView files from its result.h5 and the
    modes file it names (attribute ``modes_file``)."""
    from coupling.run.paraview import export_run, modal_dofs

    run_dir = Path(args.modes)
    result, h5 = read_run(run_dir)
    modes = None
    if len(modal_dofs(result.layout.get("dof_names", []))[0]):
        modes = _run_modes(result, h5)
    out = Path(args.output) if args.output else run_dir
    frame = 2e-4 if args.frame_interval_s is None else args.frame_interval_s
    files = export_run(result, modes, out, frame, args.window_s, say=say)
    n = len(files) // 2
    say(f"gears export: {n} ParaView file{'s' * (n != 1)} in {out}/: "
         + ", ".join(f.name for f in files if f.suffix == ".xdmf")
         + " (time in s; warp by 'displacement_m')")
    return 0


def _run_modes(result, h5: Path):
    """The modes file a housed run names in its ``modes_file`` attribute (a relative path
    is taken from the result's folder, then from here)."""
    name = result.meta.get("modes_file")
    if not name:
        raise GearsInputError(f"{h5}: modes_file: expected the path of the run's housing "
                              "modes file (the run has a modal housing)")
    path = Path(str(name))
    candidates = [path] if path.is_absolute() else [h5.parent / path, path]
    found = next((c for c in candidates if c.is_file()), None)
    if found is None:
        raise GearsInputError(f"{h5}: modes_file: the run's modes file {name} is missing")
    return _user_modes(found)


def _user_modes(path):
    """A modes file the user named: read once in a child process first, so that a damaged
    file is exit 2 with its name even where it crashes the HDF5 library
    (housing.modes_file.check_modes_file), then here."""
    from housing.modes_file import ModesFileError, check_modes_file, read_modes

    if not Path(path).is_file():
        raise GearsInputError(f"{path}: no such file; expected a GEARS modes file (HDF5, "
                              "as `gears modes` writes it)")
    try:
        check_modes_file(path)
        return read_modes(path)
    except ModesFileError as exc:
        raise GearsInputError(str(exc)) from None


def add_parser(sub) -> None:
    """The `gears export` sub-command."""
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

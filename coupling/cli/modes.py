"""`gears modes`: housing modes from CAD (gmsh, dolfinx, SLEPc) into a modes file."""
from __future__ import annotations

import time
from pathlib import Path

from coupling.cli.common import say
from coupling.errors import GearsInputError

CAD_SUFFIXES = (".step", ".stp", ".iges", ".igs", ".brep", ".brp", ".geo")


def _mpi_rank() -> int:
    """This process's rank under mpirun (0 otherwise), without importing MPI."""
    import os

    for var in ("OMPI_COMM_WORLD_RANK", "PMIX_RANK", "PMI_RANK"):
        if var in os.environ:
            return int(os.environ[var])
    return 0


def cmd_modes(args) -> int:
    from coupling.housing_source import ensure_modes, modes_request

    tell = say if _mpi_rank() == 0 else (lambda *a: None)     # one voice under mpirun

    out = Path(args.output)
    source = args.source
    if Path(source).suffix.lower() in CAD_SUFFIXES:
        request = _cad_request(args)
    else:
        from coupling.scene.load import load_scene

        scene = load_scene(source)
        if scene.housing is None:
            raise GearsInputError(f"{scene.source}: housing: expected a [housing] section "
                                  "to compute modes of")
        request = modes_request(scene, out.parent, args.n_modes, args.f_max, args.mesh_size)
    t0 = time.perf_counter()

    def stage(name, seconds):
        tell(f"  {name:32s} {seconds:8.2f} s")
    tell(f"gears modes: {request.cad} -> {out}")
    data, report = ensure_modes(request, out, say=tell, progress=stage, force=not args.keep)
    if data is None:                  # another MPI rank: rank 0 writes and reports
        return 0
    if report is None:
        tell(f"gears modes: {out} is current; nothing to do")
    tell(f"\n{'mode':>5s} {'frequency (Hz)':>16s}")
    for i, f in enumerate(data.frequencies_hz):
        tag = "  rigid body" if i < data.n_rigid_modes else ""
        tell(f"{i + 1:5d} {f:16.4f}{tag}")
    tell(f"gears modes: {data.n_modes} modes, total mass {data.total_mass_kg:.5g} kg, "
        f"{time.perf_counter() - t0:.1f} s; written to {out}")
    return 0


def _cad_request(args):
    from housing.request import Material, ModesRequest

    if not Path(args.source).is_file():
        raise GearsInputError(f"{args.source}: expected an existing CAD file")
    if args.material is None:
        raise GearsInputError("gears modes CAD: give --material E,nu,rho [Pa, -, kg/m^3] "
                              "(or use a scene with [[housing.materials]])")
    if args.formulation == "shell" and args.thickness is None:
        raise GearsInputError("gears modes CAD --formulation shell: give --thickness [m]")
    try:
        E, nu, rho = (float(x) for x in args.material.split(","))
    except ValueError:
        raise GearsInputError(f"--material: expected E,nu,rho as three numbers, got "
                              f"{args.material!r}") from None
    n = args.n_modes if args.n_modes or args.f_max else 20
    return ModesRequest(cad=str(args.source),
                        materials=(Material("*", E, nu, rho, args.thickness),),
                        mesh_size=args.mesh_size or 0.006, seat_mesh_size=None, seats=(),
                        sensors=(), added_masses=(), n_modes=n, f_max_hz=args.f_max,
                        damping_ratio=0.02, clamped="", formulation=args.formulation)


def add_parser(sub) -> None:
    """The `gears modes` sub-command."""
    m = sub.add_parser("modes", help="compute housing modes from CAD (gmsh, dolfinx, SLEPc)",
                       description="Mesh the housing CAD, assemble it and extract its modes "
                                   "into an HDF5 modes file. SOURCE is a scene with a "
                                   "[housing] section or a CAD file (STEP, IGES, BREP, .geo). "
                                   "Works under mpirun.")
    m.add_argument("source", help="scene (file or built-in name) or CAD file")
    m.add_argument("-o", "--output", default="modes.h5", help="modes file to write")
    m.add_argument("--n-modes", type=int, help="number of modes (rigid-body modes included)")
    m.add_argument("--f-max", type=float, help="keep the modes up to this frequency [Hz]")
    m.add_argument("--mesh-size", type=float, help="global mesh size [m]")
    m.add_argument("--material", help="E,nu,rho [Pa, -, kg/m^3] of a bare CAD file")
    m.add_argument("--formulation", choices=["solid", "shell"], default="solid",
                   help="of a bare CAD file: solids, or mid-surfaces as shells")
    m.add_argument("--thickness", type=float, help="shell thickness of a bare CAD file [m]")
    m.add_argument("--keep", action="store_true",
                   help="keep the modes file if it is current instead of recomputing")
    m.set_defaults(func=cmd_modes)

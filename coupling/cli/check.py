"""`gears check`: validate a scene and print its model and the size of its run (refused
when it would not fit, coupling/run/limits.py), or list every scene key."""
from __future__ import annotations

from pathlib import Path

from coupling.errors import GearsInputError
from coupling.scene.describe import describe_scene


def cmd_check(args) -> int:
    from coupling.scene.load import load_scene

    if args.keys:
        from coupling.scene.schema import documented_keys
        from coupling.scene.spec import Scene

        for path, kind, doc in documented_keys(Scene):
            if not path.endswith("source"):
                print(f"{path:45s} {kind:40s} {doc}")
        return 0
    if not args.scene:
        raise GearsInputError("gears check: give a scene (a file or a built-in name), or --keys")
    scene = load_scene(args.scene)
    print(describe_scene(scene))
    check_size(scene)
    return 0


def check_size(scene) -> None:
    """Print the run's steps, recording and ParaView files, then refuse (GearsInputError)
    or warn as the run would (coupling.run.limits.check_run_limits); with the engine
    `gears run` takes by default and, for a housing, the modes file it would cache."""
    from coupling.run import limits
    from coupling.scene.build import build_rotor

    model = build_rotor(scene)
    engine, modes = limits.likely_engine(scene), cached_modes(scene)
    available, source = limits.available_memory()
    print(size_text(limits.run_size(scene, model, engine, modes)))
    print(f"limits: {limits.MAX_STEPS:,} steps; "
          f"{limits.nbytes(limits.MEMORY_FRACTION * available)} of recording in memory "
          f"({limits.MEMORY_FRACTION:.0%} of the {limits.nbytes(available)} available, "
          f"{source}); ParaView files {limits.DISK_FRACTION:.0%} of the free disk")
    limits.check_run_limits(scene, model, engine, modes)


def size_text(size) -> str:
    """The run's figures, for `gears check`."""
    from coupling.run.limits import nbytes

    states = (f" and {size.state_samples} states of {size.dofs} DOF"
              if size.state_samples else "")
    memory = ("" if size.memory_bytes == size.recording_bytes
              else f", {nbytes(size.memory_bytes)} in memory")
    lines = [f"run: {size.steps} steps; recording {nbytes(size.recording_bytes)} "
             f"({size.signals} signals x {size.samples} samples{states}){memory}, "
             f"{size.engine} engine"]
    if size.paraview_frames == 0:
        lines.append("ParaView files: none")
    else:
        points = f"{size.paraview_frames} frames of {size.shaft_points} shaft points"
        if size.housing_points is None:
            lines.append(f"ParaView files: {nbytes(size.paraview_bytes)} for the shafts "
                         f"({points}), and the housing's 12 bytes a mesh point a frame (its "
                         "mesh is known once its modes are computed)")
        else:
            housing = f" and {size.housing_points} housing points" if size.housing_points \
                else ""
            lines.append(f"ParaView files: {nbytes(size.paraview_bytes)} ({points}{housing})")
    return "\n".join(lines)


def cached_modes(scene):
    """The housing's modes file where `gears run` caches it by default (results/<scene>,
    or housing.modes_file), for the size of its mesh; None without housing or file."""
    if scene.housing is None:
        return None
    from coupling.run.simulate import modes_path
    from housing.modes_file import ModesFileError, read_modes

    path = modes_path(scene, Path("results") / scene.name)
    try:
        return read_modes(path) if path.is_file() else None
    except ModesFileError:
        return None


def add_parser(sub) -> None:
    """The `gears check` sub-command."""
    c = sub.add_parser("check", help="validate a scene and print its model",
                       description="Validate a scene and print its model: DOF counts, "
                                   "elements, and what is left out; and its run's size: "
                                   "steps, recording, ParaView files, refused when they "
                                   "would not fit in memory or on disk (docs/limits.md).")
    c.add_argument("scene", nargs="?", help="scene file or built-in scene name")
    c.add_argument("--keys", action="store_true", help="list every scene key with its unit")
    c.set_defaults(func=cmd_check)

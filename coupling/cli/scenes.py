"""`gears scenes`: the built-in scenes."""
from __future__ import annotations


def cmd_scenes(args) -> int:
    from coupling.scene.load import builtin_scenes, load_scene

    for name, path in sorted(builtin_scenes().items()):
        print(f"{name:20s} {load_scene(str(path)).scene.description}")
    return 0


def add_parser(sub) -> None:
    """The `gears scenes` sub-command."""
    s = sub.add_parser("scenes", help="list the built-in scenes",
                       description="List the scenes shipped with GEARS.")
    s.set_defaults(func=cmd_scenes)

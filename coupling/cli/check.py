"""`gears check`: validate a scene and print its model, or list every scene key."""
from __future__ import annotations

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
    return 0


def add_parser(sub) -> None:
    """The `gears check` sub-command."""
    c = sub.add_parser("check", help="validate a scene and print its model",
                       description="Validate a scene and print its model: DOF counts, "
                                   "elements, and what is left out.")
    c.add_argument("scene", nargs="?", help="scene file or built-in scene name")
    c.add_argument("--keys", action="store_true", help="list every scene key with its unit")
    c.set_defaults(func=cmd_check)

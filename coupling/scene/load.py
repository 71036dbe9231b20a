"""Loading scenes: a built-in scene by name or a TOML file, parsed into the frozen
:class:`coupling.scene.spec.Scene` (the specs check themselves, the
cross-references between tables included, as they are built).

>>> scene = load_scene("gear-pair")          # a built-in scene, by name
>>> scene = load_scene("my_grinder.toml")    # or a file
"""
from __future__ import annotations

import dataclasses
import tomllib
from importlib import resources
from pathlib import Path

from coupling.errors import SceneError
from coupling.scene.schema import build, check_integers
from coupling.scene.spec import Scene


def builtin_scenes() -> dict[str, Path]:
    """The scenes shipped with GEARS, by name."""
    folder = resources.files("coupling.scene") / "builtin"
    return {p.name[:-5]: Path(str(p)) for p in folder.iterdir() if p.name.endswith(".toml")}


def resolve_scene_path(name_or_path: str) -> Path:
    """A scene file path from a path or a built-in scene's name."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise SceneError(str(path), "", "an existing scene file")
        return path
    scenes = builtin_scenes()
    if name_or_path in scenes:
        return scenes[name_or_path]
    raise SceneError(name_or_path, "", "a scene file or a built-in scene: " +
                     ", ".join(sorted(scenes)))


def load_scene(name_or_path: str) -> Scene:
    """Load and validate a scene from a file path or a built-in scene name."""
    path = resolve_scene_path(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(str(path), "", f"a readable UTF-8 TOML file ({exc})") from None
    return parse_scene(text, str(path))


def parse_scene(text: str, file: str = "<string>") -> Scene:
    """Parse and validate scene text; ``file`` is used in error messages."""
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(file, "", f"valid TOML ({exc})") from None
    except ValueError as exc:       # tomllib lets int()'s digit limit through
        reason = ("an integer of more digits than Python reads; TOML integers are 64-bit"
                  if "integer string conversion" in str(exc) else str(exc))
        raise SceneError(file, "", f"valid TOML ({reason})") from None
    except RecursionError:          # tomllib parses nested arrays and tables recursively
        raise SceneError(file, "", "valid TOML (arrays or inline tables nested too deeply)"
                         ) from None
    check_integers(table, file)
    if "source" in table:
        raise SceneError(file, "source", "no such key (it is set by the loader)")
    scene = build(Scene, table, "", file)
    return dataclasses.replace(scene, source=file)

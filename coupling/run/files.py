"""Result files written whole or not at all, and an output folder that holds one run.

A file is written under a temporary name beside its final one and renamed when complete
(os.replace is atomic on one file system), so that a crash or a signal never leaves a
half-written file under the final name. A run's folder is claimed before the run starts:
the files an earlier run listed in its summary.json are removed and summary.json says
"running", so that a summary.json never describes another run than the files beside it
(docs/architecture.md, "Stopping and output folders").
"""
from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

SUMMARY = "summary.json"

#: What a run writes that an earlier run's summary.json may not list (older GEARS wrote
#: no file list): removed too when a folder is claimed.
RUN_FILES = ("result.h5", SUMMARY)


@contextlib.contextmanager
def written(path: Path):
    """Yield a temporary path to write to; rename it to ``path`` when the block ends
    normally, remove it otherwise."""
    path = Path(path)
    partial = path.with_name(f".{path.name}.part")
    try:
        yield partial
        os.replace(partial, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            partial.unlink()


def claim_folder(out_dir: Path, scene_name: str) -> list[str]:
    """Remove an earlier run's result files from ``out_dir`` (those its summary.json
    lists, and RUN_FILES) and leave a summary.json saying this run is running. Returns the
    names removed. Other files (a cached modes file, the user's own) are kept."""
    out_dir = Path(out_dir)
    names = set(RUN_FILES)
    try:
        earlier = json.loads((out_dir / SUMMARY).read_text())
        names.update(str(f) for f in earlier.get("files", []) if isinstance(f, str))
    except (OSError, ValueError, AttributeError):
        pass
    removed = []
    for name in sorted(names):
        p = out_dir / Path(name).name          # only files of this folder, by name
        if p.is_file():
            p.unlink()
            removed.append(p.name)
    write_json({"scene": scene_name, "status": "running",
                "message": "the run has not finished (or was killed without a chance to "
                           "write its results)"}, out_dir / SUMMARY)
    return removed


def write_json(data: dict, path: Path, indent: int = 2) -> None:
    with written(path) as tmp:
        tmp.write_text(json.dumps(data, indent=indent, sort_keys=False) + "\n")

"""Write tests/data/grinder_modes_h6mm.h5: the demo's housing modes, cut to what a run reads.

    ./gears modes grinder -o modes.h5          # h = 6 mm, 30 modes: the grinder scene's own
    .venv/bin/python tests/data/pin_grinder_modes.py modes.h5 tests/data/grinder_modes_h6mm.h5

A coupled run reads the modes file's frequencies, modal masses, damping ratios, seat and
sensor rows, residual flexibility and, for the motor reaction, the mode shapes at the mesh
points inside the stator's box (coupling.modal_housing.stator_rotation_row). Everything is
copied as it is except the mesh: only the points in the stator's box are kept, in their
order, with their mode shapes (float32, as the pipeline stores them), and no cells. The
stator's rotation row, and so the run, is then the full file's bit for bit (checked when
the file was pinned: the 2 s native run's signals and states equal); the ParaView export
of such a file is not meaningful.
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def pin(source: Path, target: Path) -> None:
    sys.path.insert(0, str(ROOT))
    from coupling.scene.load import load_scene
    from housing.modes_file import read_modes, write_modes

    housing = load_scene("grinder").housing
    stator = next(m for m in housing.added_masses if m.name == housing.stator)
    full = read_modes(source)
    X = np.asarray(full.points, float)
    # the same test as stator_rotation_row's, so that it keeps exactly these points
    inside = np.all((X >= np.asarray(stator.box_min_m) - 1e-12)
                    & (X <= np.asarray(stator.box_max_m) + 1e-12), axis=1)
    cut = dataclasses.replace(full, points=X[inside], cells=np.zeros((0, 4), np.int64),
                              mode_shapes=np.asarray(full.mode_shapes)[:, inside, :])
    write_modes(target, cut)
    print(f"{target}: {int(inside.sum())} of {len(X)} mesh points kept, "
          f"{target.stat().st_size / 1e3:.0f} kB")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path, help="a modes file of `gears modes grinder`")
    parser.add_argument("target", type=Path, help="the pinned modes file to write")
    args = parser.parse_args()
    pin(args.source, args.target)

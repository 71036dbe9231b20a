"""What the `gears` commands share: messages to the user, run progress, JSON output."""
from __future__ import annotations

import sys
import time
from pathlib import Path

from coupling.errors import GearsInputError

#: What h5py raises for a damaged HDF5 file: HDF5's errors (OSError, KeyError,
#: RuntimeError) and data types it cannot map (TypeError, ValueError).
H5_DAMAGE = (OSError, KeyError, RuntimeError, TypeError, ValueError)

#: The paper's figures beside which `gears demo` prints its own (docs/grinder.md).
PAPER = {"peak_impact_force_N": 240.0, "steady_impact_force_N": 30.0,
         "max_housing_accel_mps2": 72.1}


def say(*args):
    print(*args, file=sys.stderr, flush=True)


def progress(t_end):
    start = time.perf_counter()

    def report(t, stats):
        elapsed = time.perf_counter() - start
        frac = t / t_end if t_end else 1.0
        left = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        say(f"  t = {t:8.4f} s of {t_end:g} s ({100 * frac:5.1f}%), {elapsed:6.1f} s elapsed, "
             f"~{left:5.0f} s left, {stats.iterations / max(stats.steps, 1):.2f} iterations/step")
    return report


def json_summary(metrics: dict) -> str:
    """The scalar metrics of `gears compare`, one per line."""
    lines = []

    def walk(prefix, d):
        for k, v in d.items():
            if isinstance(v, dict):
                walk(f"{prefix}{k}.", v)
            elif isinstance(v, (int, float)) and not isinstance(v, bool):
                text = f"{v:.6g}" if isinstance(v, float) else f"{v}"
                lines.append(f"  {prefix + k:60s} {text}")
    walk("", metrics)
    return "\n".join(lines)


def read_run(run_dir) -> tuple:
    """(the Result, its result.h5 path) of a run's output folder; GearsInputError naming
    the folder or the file when it is not a run's or cannot be read."""
    from coupling.run.results import read_h5

    run_dir = Path(run_dir)
    h5 = run_dir / "result.h5"
    if not h5.is_file():
        raise GearsInputError(f"{run_dir}: expected a run's output folder with result.h5")
    try:
        return read_h5(h5), h5
    except H5_DAMAGE as exc:
        raise GearsInputError(f"{h5}: not a readable result file ({exc})") from None

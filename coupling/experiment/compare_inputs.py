"""The inputs of `gears compare`: a run's result.h5 and a measure's measured.h5 (each given
as the file or its folder), the gear mesh, B0, the teeth checked against each other, and
the window both records cover.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from coupling.errors import GearsInputError
from coupling.run.results import read_h5


_MEASURED_WHAT = "a measured.h5 written by `gears measure`"

#: What h5py raises for a damaged HDF5 file: HDF5's errors (OSError, KeyError,
#: RuntimeError) and data types it cannot map (TypeError, ValueError).
_H5_DAMAGE = (OSError, KeyError, RuntimeError, TypeError, ValueError)


@dataclass(frozen=True)
class Measured:
    """The datasets and attributes of a measured.h5 that the comparison uses."""

    path: Path
    t: np.ndarray                       # [s]
    S: np.ndarray                       # [m], NaN where unknown
    pinion_angle: Optional[np.ndarray]  # [rad], NaN where unknown
    pinion_speed: Optional[np.ndarray]  # [rad/s], NaN where unknown
    accel: Optional[np.ndarray]         # [m/s^2]
    reference: str                      # "mean" or "level"
    attrs: dict


# ------------------------------------------------------------------ reading the inputs
def _locate(path, file_name: str, what: str) -> Path:
    """A folder holding ``file_name``, or the file itself."""
    p = Path(path)
    if p.is_dir():
        p = p / file_name
    if not p.is_file():
        raise GearsInputError(f"{p}: no such file; expected {what}")
    return p


def _read_result(path: Path):
    try:
        result = read_h5(path)
    except _H5_DAMAGE as exc:
        raise GearsInputError(f"{path}: expected an HDF5 result written by `gears run` "
                              f"({exc})") from None
    if "time_s" not in result.signals or len(result.signals["time_s"]) < 2:
        raise GearsInputError(f"{path}: time_s: expected a dataset of at least two times [s]")
    return result


def _gear_name(result, gear: Optional[str], path: Path) -> str:
    names = result.gear_names()
    if gear is not None:
        if gear not in names:
            raise GearsInputError(f"{path}: gear '{gear}': expected one of the result's gears: "
                                  + (", ".join(names) or "(none: no <gear>_S_m signal)"))
        return gear
    if len(names) == 1:
        return names[0]
    if not names:
        raise GearsInputError(f"{path}: expected a gear mesh's signal <gear>_S_m, found none")
    raise GearsInputError(f"{path}: the result has gears {', '.join(names)}: expected the "
                          "gear to compare to be named (--gear)")


def _text(value) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _read_measured(path: Path) -> Measured:
    try:
        return _read_measured_file(path)
    except _H5_DAMAGE as exc:        # our own GearsInputErrors are none of these
        raise GearsInputError(f"{path}: expected {_MEASURED_WHAT} ({exc})") from None


def _read_measured_file(path: Path) -> Measured:
    import h5py

    with h5py.File(path, "r") as f:
        def dataset(name, required=True, n=None):
            if name not in f or not isinstance(f[name], h5py.Dataset):
                if required:
                    raise GearsInputError(f"{path}: dataset '{name}' missing; expected "
                                          f"{_MEASURED_WHAT}")
                return None
            data = np.asarray(f[name][()], float).ravel()
            if n is not None and len(data) != n:
                raise GearsInputError(f"{path}: dataset '{name}': expected {n} values, one "
                                      f"per time_s, got {len(data)}")
            return data

        t = dataset("time_s")
        if len(t) < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise GearsInputError(f"{path}: dataset 'time_s': expected increasing finite "
                                  "times [s], at least two")
        n = len(t)
        S = dataset("S_m", n=n)
        angle = dataset("pinion_angle_rad", required=False, n=n)
        speed = dataset("pinion_speed_rad_per_s", required=False, n=n)
        accel = dataset("accel_m_per_s2", required=False, n=n)
        attrs = {k: f.attrs[k] for k in f.attrs}
    if "reference" not in attrs or _text(attrs["reference"]) not in ("mean", "level"):
        raise GearsInputError(f"{path}: attribute 'reference': expected 'mean' (S has its "
                              "mean removed) or 'level' (S at a fixed level), got "
                              f"{_text(attrs.get('reference', '(missing)'))!r}")
    return Measured(path, t, S, angle, speed, accel, _text(attrs["reference"]), attrs)


def _backlash(backlash_m, result, gear: str, measured: Measured, sim_path: Path) -> float:
    """B0 [m]: the argument, else the result's attribute, else the measurement's."""
    for value, where in ((backlash_m, "--backlash-m"),
                         (result.meta.get(f"{gear}_backlash_m"),
                          f"{sim_path}: attribute {gear}_backlash_m"),
                         (measured.attrs.get("backlash_m"),
                          f"{measured.path}: attribute backlash_m")):
        if value is not None:
            try:
                B0 = float(value)
            except (TypeError, ValueError):      # a damaged or hand-made attribute
                B0 = math.nan
            if not (math.isfinite(B0) and B0 > 0.0):
                raise GearsInputError(f"{where}: backlash B0 = {_text(value)[:40]}: "
                                      "expected a positive length [m]")
            return B0
    raise GearsInputError(f"{sim_path}: no attribute {gear}_backlash_m and {measured.path}: "
                          "no attribute backlash_m: expected the backlash B0 [m] (pass "
                          "--backlash-m)")


def _check_teeth(result, gear: str, measured: Measured, say) -> None:
    """Tell when the two records describe different gear sets (not an error: the
    user may compare on purpose)."""
    for member in ("pinion", "gear"):
        sim = result.meta.get(f"{gear}_{member}_teeth")
        meas = measured.attrs.get(f"{member}_teeth")
        if sim is not None and meas is not None and int(sim) != int(meas):
            say(f"note: the result's {member} has {int(sim)} teeth, the measurement's "
                f"{int(meas)}")


# ------------------------------------------------------------------ the window
def _window(window_s, t_sim, measured: Measured, sim_path: Path) -> tuple[float, float]:
    """(start, end) [s]: the given window, checked, or the overlap of both records where the
    measured S is known."""
    known = measured.t[np.isfinite(measured.S)]
    if len(known) < 2:
        raise GearsInputError(f"{measured.path}: dataset 'S_m': expected finite values, "
                              f"found {len(known)}")
    lo, hi = max(t_sim[0], known[0]), min(t_sim[-1], known[-1])
    spans = (f"{sim_path} covers [{t_sim[0]:g}, {t_sim[-1]:g}] s, {measured.path} (where S_m "
             f"is known) [{known[0]:g}, {known[-1]:g}] s")
    if hi <= lo:
        raise GearsInputError(f"no overlap in time: {spans}; expected records that overlap")
    if window_s is None:
        return float(lo), float(hi)
    try:
        w0, w1 = (float(w) for w in window_s)
    except (TypeError, ValueError):
        raise GearsInputError(f"window_s = {window_s!r}: expected (start, end) [s]") from None
    slack = float(np.median(np.diff(measured.t)))       # one measured sample
    if not (w1 > w0 and w0 >= lo - slack and w1 <= hi + slack):
        raise GearsInputError(f"window_s = ({w0:g}, {w1:g}) s: expected start < end inside "
                              f"the overlap [{lo:g}, {hi:g}] s of both records ({spans})")
    return max(w0, float(lo)), min(w1, float(hi))

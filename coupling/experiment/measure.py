"""`gears measure`: the relative displacement S(t) from two magnetic pickups (the paper's
contrast experiment), with the speed history and what the signals made doubtful.

Input: a CSV (time_s, pinion_V, gear_V[, accel_m_per_s2], or the columns named by the
user, separated by , ; or tab) or WAV file (channels pinion,
gear[, accelerometer]); the teeth counts and pitch radii from a scene, from options, or
from the ``pickups.json`` that `gears run` writes next to synthetic pickups. Output, in
the folder given: measured.h5 (S, both angles and speeds at the sample times, NaN where
unknown), measure.json (what was found, repaired and doubted), measured_S.png and
measured_speed.png.

Units: SI (s, m, rad, rad/s, V, m/s^2).
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from coupling.errors import GearsInputError
from coupling.experiment.angle import (PickupAngle, describe_intervals, pickup_angle,
                                       relative_displacement)
from coupling.experiment.phase import DISTORTION_LIMIT
from coupling.experiment.signals import read_signals


@dataclass(frozen=True)
class MeshInfo:
    """What turns two pickup angles into S: teeth counts and pitch radii [m]; B0 [m]
    only for the plot's levels."""

    pinion_teeth: int
    gear_teeth: int
    pinion_radius_m: float
    gear_radius_m: float
    backlash_m: Optional[float] = None
    gear: str = ""

    def check(self, where: str) -> None:
        for name in ("pinion_teeth", "gear_teeth"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < 1:
                raise GearsInputError(f"{where}: expected {name} a whole number >= 1, got {v!r}")
        for name in ("pinion_radius_m", "gear_radius_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise GearsInputError(f"{where}: expected {name} > 0 [m], got {v!r}")
        B0 = self.backlash_m
        if B0 is not None and not (isinstance(B0, (int, float)) and not isinstance(B0, bool)
                                   and np.isfinite(B0) and B0 >= 0):
            raise GearsInputError(f"{where}: expected backlash_m >= 0 [m] or none, got "
                                  f"{str(B0)[:40]!r}")
        if not isinstance(self.gear, str):
            raise GearsInputError(f"{where}: expected gear the name of a gear mesh, got "
                                  f"{str(self.gear)[:40]!r}")


def mesh_info_from_scene(scene, gear: str | None = None) -> MeshInfo:
    """The mesh's teeth, pitch radii (module x teeth / 2) and B0 from a loaded scene."""
    meshes = {g.name: g for g in scene.gears}
    if not meshes:
        raise GearsInputError(f"{scene.source}: expected a scene with a [[gears]] mesh")
    if gear is None:
        if len(meshes) > 1:
            raise GearsInputError(f"{scene.source}: several gear meshes; choose one with "
                                  f"--gear ({', '.join(meshes)})")
        gear = next(iter(meshes))
    if gear not in meshes:
        raise GearsInputError(f"{scene.source}: no gear mesh {gear!r} (it has "
                              f"{', '.join(meshes)})")
    g = meshes[gear]
    r_p, r_g = g.module_m * g.pinion.teeth / 2, g.module_m * g.gear.teeth / 2  # rotor.gear
    return MeshInfo(g.pinion.teeth, g.gear.teeth, r_p, r_g, g.backlash_m, gear)


def mesh_info_from_json(path: Path) -> MeshInfo:
    """From the ``pickups.json`` that `gears run` writes beside synthetic pickups."""
    try:
        d = json.loads(Path(path).read_text())
        info = MeshInfo(int(d["pinion_teeth"]), int(d["gear_teeth"]),
                        float(d["pinion_radius_m"]), float(d["gear_radius_m"]),
                        d.get("backlash_m"), d.get("gear", ""))
    except (OSError, ValueError, KeyError, TypeError, OverflowError, RecursionError) as exc:
        # OverflowError: a count of 1e999 (JSON's infinity); RecursionError: JSON nested
        # deeper than Python's parser goes.
        raise GearsInputError(f"{path}: expected the pickups description written by "
                              f"`gears run` (pinion_teeth, gear_teeth, pinion_radius_m, "
                              f"gear_radius_m): {exc}") from None
    info.check(str(path))
    return info


def _channel_report(p: PickupAngle, teeth: int) -> dict:
    dt = np.diff(p.pass_times)
    return {"teeth": teeth, "tooth_passes": int(len(p.pass_times)),
            "first_pass_s": float(p.pass_times[0]), "last_pass_s": float(p.pass_times[-1]),
            "dropped_pulses_repaired_s": p.dropped, "doubled_pulses_removed_s": p.doubled,
            "doubtful_tooth_periods_s": [list(x) for x in p.unknown],
            "faint_tooth_periods_s": [list(x) for x in p.faint],
            "amplitude_V": p.amplitude,
            # estimated from the waveform between passes: not with --passes-only
            "noise_to_amplitude": p.noise_ratio if np.isfinite(p.noise_ratio) else None,
            "offset_V": p.offset, "waveform_departure_from_sine": p.waveform_distortion,
            "angle_between_passes": "from the waveform's phase" if p.angle_samples is not None
            else "interpolated through the passes",
            "fastest_tooth_period_s": float(dt.min()), "slowest_tooth_period_s": float(dt.max())}


def _speed_at(t, p: PickupAngle) -> np.ndarray:
    """Speed [rad/s] at the sample times: the mean over each tooth period, interpolated
    between the periods' middles; NaN outside the passes."""
    tm, w = p.speed()
    out = np.interp(t, tm, w, left=np.nan, right=np.nan)
    for a, b in p.unknown:                  # a standstill or reversal: not this speed
        out[(t >= a) & (t <= b)] = np.nan
    return out


def _consistency(t, S, info: MeshInfo) -> list[str]:
    """What S itself says is wrong: a drift (radii and teeth counts that do not make one
    module), or a travel of about one tooth pitch (a pass lost or added in one channel)."""
    out = []
    ok = np.isfinite(S)
    if ok.sum() < 10:
        return ["S is known at fewer than 10 samples"]
    m_p = 2 * info.pinion_radius_m / info.pinion_teeth
    m_g = 2 * info.gear_radius_m / info.gear_teeth
    if abs(m_p - m_g) > 1e-3 * m_p:
        out.append(f"the pitch radii and teeth counts give the pinion a module of {m_p:.6g} m "
                   f"and the gear {m_g:.6g} m: S drifts by pi |m_p - m_g| per tooth pass; "
                   "check the teeth counts and radii")
    # Backlash and tooth deflection stay below a tooth pitch P (more, and the teeth would
    # jump over), while a tooth counted more or less in one channel (a reversal, which one
    # pickup cannot tell from forward motion, or a missed pulse) shifts S by P for good.
    pitch = np.pi * m_p
    Sk, tk = S[ok], t[ok]
    if np.ptp(Sk) > 0.9 * pitch:
        start = np.median(Sk[: max(len(Sk) // 20, 1)])
        off = np.flatnonzero(np.abs(Sk - start) > 0.5 * pitch)
        when = f" from about t = {tk[off[0]]:.6g} s" if len(off) else ""
        out.append(f"S spans {np.ptp(Sk):.4g} m, more than 0.9 of a tooth pitch "
                   f"({pitch:.4g} m): one channel counted a tooth more or less{when} (a "
                   "reversal, which one pickup cannot tell from forward motion, or a missed "
                   "pulse); S after it is off by whole teeth")
    return out


def measure(signals_path, out_dir, info: MeshInfo, reference_m: float | None = None,
            plots: bool = True, accel_scale: float = 1.0, waveform_phase: bool = True,
            columns=None, channels=None, say: Callable[[str], None] = print) -> dict:
    """Turn the pickup signals in ``signals_path`` into S(t), the angles and the speeds;
    write measured.h5, measure.json and the plots into ``out_dir``; return the report.

    ``reference_m``: the mean level S is shifted to [m]; default: its mean removed.
    ``accel_scale``: [m/s^2] per unit of the accelerometer channel (a WAV file carries
    counts or volts, not m/s^2). ``waveform_phase``: read the angle between passes from
    the waveform (resolves motion faster than the tooth-pass rate), else interpolate it
    through the passes (steadier when nothing fast happens and the signal is noisy).
    ``columns`` / ``channels``: which CSV columns or WAV channels hold what
    (pickups.read_signals)."""
    signals_path = Path(signals_path)
    info.check(str(signals_path))
    sig = read_signals(signals_path, columns, channels)
    t = np.asarray(sig["time_s"], float)
    where = str(signals_path)
    # Without pickup_angle's own messages: what it would say is in the warnings below and
    # the report's repairs, and said once.
    pinion = pickup_angle(t, sig["pinion_V"], info.pinion_teeth, f"{where}: pinion_V",
                          refine=waveform_phase)
    gear = pickup_angle(t, sig["gear_V"], info.gear_teeth, f"{where}: gear_V",
                        refine=waveform_phase)
    S = relative_displacement(t, pinion, gear, info.pinion_radius_m, info.gear_radius_m,
                              reference_m)
    warnings = _consistency(t, S, info)
    for name, p in (("pinion", pinion), ("gear", gear)):
        warnings += _channel_warnings(name, p, waveform_phase)
    for w in warnings:
        say(f"{where}: warning: {w}")
    report = _report(signals_path, t, S, info, reference_m, pinion, gear, warnings)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = [out_dir / "measured.h5", out_dir / "measure.json"]
    _write_measured(files[0], t, S, pinion, gear, sig.get("accel_m_per_s2"), accel_scale,
                    info, reference_m, signals_path.name, warnings)
    if plots:
        files += _plots(t, S, pinion, gear, info, out_dir)
    report["files"] = [p.name for p in files]
    files[1].write_text(json.dumps(report, indent=2) + "\n")
    return report


def _channel_warnings(name: str, p: PickupAngle, waveform_phase: bool) -> list[str]:
    """What one channel's angle doubts: a waveform that is no sine, faint and weak teeth."""
    out = []
    if p.waveform_distortion > DISTORTION_LIMIT:
        out.append(f"{name}: the waveform departs from a sine by "
                   f"{100 * p.waveform_distortion:.2g} % RMS: the angle between "
                   "tooth passes is interpolated through them (it resolves only "
                   "motion slower than the tooth-pass rate)")
    if p.faint:
        out.append(f"{name}: the amplitude is under half its median over "
                   f"{describe_intervals(p.faint)} (a variable-reluctance pickup "
                   "at low speed?): S is left unknown there; the teeth are still "
                   "counted" + ("; for such a pickup --passes-only is steadier (its "
                                "amplitude's ripple within a tooth reads as phase)"
                                if waveform_phase else ""))
    if p.unknown:
        out.append(f"{name}: {len(p.unknown)} tooth periods with a weak or one-sided "
                   f"waveform from t = {p.unknown[0][0]:.6g} s (a standstill, a "
                   "reversal or a bad tooth): S is left unknown there, and the count "
                   "after them may be off by whole teeth")
    return out


def _report(signals_path: Path, t, S, info: MeshInfo, reference_m, pinion: PickupAngle,
            gear: PickupAngle, warnings: list[str]) -> dict:
    """measure.json's content (without the files): the record, S's span and size [m],
    each channel's tooth passes and doubts, the warnings."""
    known = np.isfinite(S)
    fs = 1.0 / np.median(np.diff(t))
    return {
        "source": str(signals_path), "samples": int(len(t)), "sample_rate_Hz": float(fs),
        "duration_s": float(t[-1] - t[0]), "mesh": asdict(info),
        "S_reference": "mean removed" if reference_m is None else f"mean at {reference_m} m",
        "S_known_from_s": float(t[known][0]) if known.any() else None,
        "S_known_to_s": float(t[known][-1]) if known.any() else None,
        "S_peak_to_peak_m": float(np.ptp(S[known])) if known.any() else None,
        "S_rms_m": float(np.sqrt(np.mean(S[known] ** 2))) if known.any() else None,
        "pinion": _channel_report(pinion, info.pinion_teeth),
        "gear": _channel_report(gear, info.gear_teeth),
        "warnings": warnings,
        "method": "tooth passes (upward zero crossings with hysteresis, cubic root fit), "
                  "dropped/doubled pulses repaired when unambiguous, the angle between "
                  "passes from the waveform's phase (coupling.experiment.phase)",
    }


def _write_measured(path: Path, t, S, pinion: PickupAngle, gear: PickupAngle, accel,
                    accel_scale: float, info: MeshInfo, reference_m, source: str,
                    warnings: list[str]) -> None:
    """measured.h5: S [m], both angles [rad] and speeds [rad/s] at the sample times [s]
    (and the accelerometer channel ``accel`` times ``accel_scale`` [m/s^2] when there is
    one), each with its unit; the mesh, the reference, the source file's name and what
    made S doubtful as attributes."""
    import h5py

    with h5py.File(path, "w") as f:
        data = {"time_s": (t, "s"), "S_m": (S, "m"),
                "pinion_angle_rad": (pinion.angle(t), "rad"),
                "gear_angle_rad": (gear.angle(t), "rad"),
                "pinion_speed_rad_per_s": (_speed_at(t, pinion), "rad/s"),
                "gear_speed_rad_per_s": (_speed_at(t, gear), "rad/s")}
        if accel is not None:
            data["accel_m_per_s2"] = (accel_scale * np.asarray(accel, float), "m/s^2")
        for name, (values, unit) in data.items():
            f.create_dataset(name, data=values, compression="gzip",
                             compression_opts=4).attrs["unit"] = unit
        for k, v in asdict(info).items():
            if v is not None:
                f.attrs[k] = v
        f.attrs["reference"] = "mean" if reference_m is None else "level"
        f.attrs["source"] = source
        # What made S doubtful, for `gears compare` to say (JSON: HDF5 attributes hold no
        # lists of pairs).
        f.attrs["warnings"] = json.dumps(warnings)
        f.attrs["unknown_intervals_s"] = json.dumps(
            sorted([list(x) for p in (pinion, gear) for x in p.unknown + p.faint]))


def _plots(t, S, pinion, gear, info: MeshInfo, out_dir: Path) -> list[Path]:
    from coupling.run.plots import _axes, _pyplot

    plt = _pyplot()
    files = []
    fig, ax = _axes(None, "Relative displacement S, measured")
    ok = np.isfinite(S)
    ax.plot(t[ok], 1e3 * S[ok], lw=0.6, color="k", label="S from the pickups")
    if info.backlash_m and ok.any():
        # S is known up to its level: the band is drawn around the midrange of its travel.
        c = 0.5 * (S[ok].max() + S[ok].min())
        for level in (c + info.backlash_m, c - info.backlash_m):
            ax.axhline(1e3 * level, color="tab:red", ls="--", lw=0.9)
        ax.plot([], [], color="tab:red", ls="--", label="±B0 around the midrange")
    ax.set_xlabel("Time (s)")
    ax.set_ylabel("S (mm)")
    ax.legend(loc="upper right", fontsize=8)
    files.append(out_dir / "measured_S.png")
    fig.tight_layout()
    fig.savefig(files[-1])
    plt.close(fig)
    fig, ax = _axes(None, "Speeds from the tooth passes")
    for p, label in ((pinion, "pinion"), (gear, "gear")):
        tm, w = p.speed()
        ax.plot(tm, w, lw=0.8, label=label)
    ax.set_xlabel("Time (s)")
    ax.set_ylabel("Speed (rad/s)")
    ax.legend(fontsize=8)
    files.append(out_dir / "measured_speed.png")
    fig.tight_layout()
    fig.savefig(files[-1])
    plt.close(fig)
    return files

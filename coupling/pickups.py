"""Magnetic pickups facing the pinion and the gear (the paper's contrast experiment).

Synthesis: a pickup sees one period of its waveform per tooth passing, so its voltage is
u(t) = A sin(N phi(t)) + noise, with phi the member's rotation (in its meshing sense) plus
its pitch error expressed as an angle, E / r: the teeth themselves carry the error.

Measurement (:func:`pickup_angle`): upward zero crossings of the waveform mark tooth
passes, each an advance of 2 pi / N; a crossing's time is the root of a straight line fitted
to the samples within an eighth of a tooth period around it, which averages the noise. The
angle between crossings is interpolated linearly (a piecewise-linear phase: exact for
constant speed, second order in the tooth period for a varying one). Irregular tooth
intervals (a dropped pulse: about twice the local interval; a doubled pulse: a short one)
are repaired when unambiguous and reported; a sample rate that gives fewer than
``MIN_SAMPLES_PER_TOOTH`` samples per tooth period is an error.

Units: SI (s, rad, m, V).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import GearsInputError

MIN_SAMPLES_PER_TOOTH = 8          # below this, crossing times are not trustworthy


def synthesize(t, angle, teeth: int, amplitude: float = 1.0, noise: float = 0.0,
               seed: int = 0) -> np.ndarray:
    """Pickup voltage [V] at times ``t`` [s] for a member at ``angle`` [rad] (its rotation
    in the meshing sense, pitch error included as an angle); ``noise`` is the standard
    deviation of white Gaussian noise [V]."""
    rng = np.random.default_rng(seed)
    u = amplitude * np.sin(teeth * np.asarray(angle, float))
    return u + noise * rng.standard_normal(len(u)) if noise > 0 else u


@dataclass
class PickupAngle:
    """A member's angle from its pickup: tooth-pass times and the angle at them."""

    pass_times: np.ndarray             # [s]
    pass_angles: np.ndarray            # [rad], 2 pi / N apart
    dropped: list = field(default_factory=list)     # times [s] of repaired missing passes
    doubled: list = field(default_factory=list)     # times [s] of removed extra passes

    def angle(self, t) -> np.ndarray:
        """Angle [rad] at times ``t``, NaN outside the first and last tooth pass."""
        from scipy.interpolate import CubicSpline

        t = np.asarray(t, float)
        # A cubic through the tooth passes: the angle's error between passes falls from
        # theta'' T^2 / 8 (linear) to the fourth order in the tooth period T.
        out = CubicSpline(self.pass_times, self.pass_angles)(t)
        out[(t < self.pass_times[0]) | (t > self.pass_times[-1])] = np.nan
        return out

    def speed(self) -> tuple[np.ndarray, np.ndarray]:
        """(mid-interval times [s], speed [rad/s]) between tooth passes."""
        dt = np.diff(self.pass_times)
        return 0.5 * (self.pass_times[1:] + self.pass_times[:-1]), np.diff(self.pass_angles) / dt


def _crossings(t, u, hysteresis):
    """Upward zero crossings, each confirmed by the signal having been below -hysteresis
    since the previous one (noise cannot make a crossing twice)."""
    armed, idx = False, []
    for i in range(1, len(u)):
        if u[i - 1] < -hysteresis:
            armed = True
        if armed and u[i - 1] < 0.0 <= u[i]:
            idx.append(i)
            armed = False
    return np.array(idx, int)


def _refine(t, u, i, half_window):
    """Root of the straight line fitted to the samples within ``half_window`` [s] of the
    crossing between samples i-1 and i."""
    t0 = t[i - 1] - u[i - 1] * (t[i] - t[i - 1]) / (u[i] - u[i - 1])
    lo, hi = np.searchsorted(t, [t0 - half_window, t0 + half_window])
    if hi - lo < 5:
        return t0
    # A cubic, not a line: over a quarter of a tooth period the waveform is visibly
    # curved, and a line fitted to a window not centred on the root is biased.
    x = (t[lo:hi] - t0) / half_window
    c = np.polyfit(x, u[lo:hi], 3)
    dc = np.polyder(c)
    r = 0.0
    for _ in range(8):                       # Newton from the interpolated crossing
        slope = np.polyval(dc, r)
        if slope <= 0:
            return t0
        r -= np.polyval(c, r) / slope
    return t0 + r * half_window if abs(r) < 1.0 else t0


def pickup_angle(t, u, teeth: int, name: str = "pickup", say=None) -> PickupAngle:
    """The member's angle from its pickup signal ``u`` [V] sampled at ``t`` [s]."""
    t, u = np.asarray(t, float), np.asarray(u, float)
    if len(t) < 16 or np.any(np.diff(t) <= 0):
        raise GearsInputError(f"{name}: expected at least 16 samples at increasing times")
    amplitude = np.percentile(np.abs(u), 95)
    idx = _crossings(t, u, 0.3 * amplitude)
    if len(idx) < 4:
        raise GearsInputError(f"{name}: fewer than 4 tooth passes found (is the member "
                              "turning, and is this the pickup channel?)")
    rough = t[idx - 1] - u[idx - 1] * (t[idx] - t[idx - 1]) / (u[idx] - u[idx - 1])
    fs = 1.0 / np.median(np.diff(t))
    samples_per_tooth = fs * np.median(np.diff(rough))
    # The fastest tooth period in the record decides.
    fastest = fs * np.percentile(np.diff(rough), 2)
    if fastest < MIN_SAMPLES_PER_TOOTH:
        raise GearsInputError(
            f"{name}: the sample rate {fs:.4g} Hz gives {fastest:.2g} samples per tooth period "
            f"at the highest tooth-pass frequency ({fs / fastest:.4g} Hz); at least "
            f"{MIN_SAMPLES_PER_TOOTH} are needed: sample at {MIN_SAMPLES_PER_TOOTH * fs / fastest:.4g} Hz "
            "or more")
    # Local tooth interval: the median of the neighbouring intervals.
    times = np.array([_refine(t, u, i, 0.125 / fs * samples_per_tooth) for i in idx])
    times, dropped, doubled = _repair(times, name)
    if say and (dropped or doubled):
        say(f"{name}: repaired {len(dropped)} dropped and {len(doubled)} doubled tooth "
            "passes (times in the report)")
    angles = 2 * np.pi / teeth * np.arange(len(times))
    return PickupAngle(times, angles, dropped, doubled)


def _repair(times, name):
    """Fill single missing passes and drop extra ones; refuse what is not clear."""
    dropped, doubled = [], []
    out = [times[0]]
    k = 1
    while k < len(times):
        # The local interval from the nearest neighbours on both sides (a start-up's
        # intervals shrink fast: a wide median would lag behind).
        before = np.diff(out[-4:]) if len(out) > 1 else np.zeros(0)
        after = np.diff(times[k:k + 4])
        near = np.concatenate([before, after])
        local = np.median(near) if len(near) else times[k] - out[-1]
        gap = times[k] - out[-1]
        ratio = gap / local
        if 1.6 < ratio < 2.4:                      # one pass missing: put it halfway
            out.append(out[-1] + 0.5 * gap)
            dropped.append(float(out[-1]))
            continue                               # re-check times[k] against it
        if ratio < 0.6:                            # an extra pass: keep the regular one
            nxt = times[k + 1] - out[-1] if k + 1 < len(times) else local
            if 0.6 < nxt / local < 1.4:            # skipping times[k] restores the rhythm
                doubled.append(float(times[k]))
                k += 1
                continue
        if not 0.6 <= ratio <= 1.6:
            raise GearsInputError(
                f"{name}: irregular tooth passes near t = {times[k]:.6g} s (an interval "
                f"{ratio:.2f} times the local one) that are neither one dropped nor one "
                "doubled pulse; check the signal there")
        out.append(times[k])
        k += 1
    return np.array(out), dropped, doubled


def relative_displacement(t, pinion: PickupAngle, gear: PickupAngle, r_p: float, r_g: float,
                          reference_m: float | None = None) -> np.ndarray:
    """S(t) [m] on the pinion's pitch circle, r_p phi_p - r_g phi_g, with its mean removed
    (or shifted so that its mean is ``reference_m``); NaN where either angle is unknown."""
    S = r_p * pinion.angle(t) - r_g * gear.angle(t)
    mean = np.nanmean(S)
    return S - mean + (reference_m or 0.0)


# ------------------------------------------------------------------ the simulated side
class MeshAngles:
    """Reporter of a gear mesh's member angles as its pickups see them [rad]:
    phi_p = (c_p theta_p + E_p) / r_p and phi_g = (c_g theta_g + E_g) / r_g, with c the
    pitch-circle lever of each member's rotation along the mesh tangent, so that
    r_p phi_p - r_g phi_g is exactly the element's S. Recorded as
    ``<gear>_pinion_pickup_angle_rad`` and ``<gear>_gear_pickup_angle_rad``."""

    def __init__(self, gear):
        self.gear, self.name = gear, f"{gear.name}_pickups"
        lay_p, lay_g = gear.w_theta_p, gear.w_theta_g
        self.r_p, self.r_g = gear.pair.r_p, gear.pair.r_g
        # w_S = c_p w_theta_p - c_g w_theta_g (rotor.gear.GearImpact)
        self.c_p = float(gear.w_S @ lay_p / (lay_p @ lay_p)) if lay_p.any() else 0.0
        self.c_g = -float(gear.w_S @ lay_g / (lay_g @ lay_g)) if lay_g.any() else 0.0

    def signals(self, t, q, v, a):
        g = self.gear
        Ep, _ = g.pair.error_p(g.w_theta_p @ q)
        Eg, _ = g.pair.error_g(g.sigma_g * (g.w_theta_g @ q))
        n = g.name
        return {f"{n}_pinion_pickup_angle_rad": (self.c_p * (g.w_theta_p @ q) + Ep) / self.r_p,
                f"{n}_gear_pickup_angle_rad": (self.c_g * (g.w_theta_g @ q) + Eg) / self.r_g}


def pickup_signals(result, gear: str, teeth_p: int, teeth_g: int, sample_rate_hz: float,
                   noise_v: float = 0.0, seed: int = 0) -> dict:
    """The two pickups' voltages [V] (and the housing accelerometer's lateral acceleration,
    if recorded) at ``sample_rate_hz`` over the run, from the recorded mesh angles."""
    t = result.t
    ts = np.arange(t[0], t[-1], 1.0 / sample_rate_hz)
    sig = result.signals
    phi_p = np.interp(ts, t, sig[f"{gear}_pinion_pickup_angle_rad"])
    phi_g = np.interp(ts, t, sig[f"{gear}_gear_pickup_angle_rad"])
    out = {"time_s": ts, "pinion_V": synthesize(ts, phi_p, teeth_p, noise=noise_v, seed=seed),
           "gear_V": synthesize(ts, phi_g, teeth_g, noise=noise_v, seed=seed + 1)}
    acc = [k for k in sig if k.startswith("housing_") and k.endswith("_accel_y_m_per_s2")]
    if acc:
        out["accel_m_per_s2"] = np.interp(ts, t, sig[acc[0]])
    return out


def write_csv(signals: dict, path) -> None:
    cols = list(signals)
    data = np.column_stack([signals[c] for c in cols])
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")


def read_signals(path) -> dict:
    """A pickup file: CSV with a header (time_s, pinion_V, gear_V[, accel_m_per_s2]) or a
    WAV file (channels pinion, gear[, accelerometer]) at its sample rate."""
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        raise GearsInputError(f"{path}: expected a pickup signal file (CSV or WAV)")
    if path.suffix.lower() == ".wav":
        from scipy.io import wavfile

        rate, data = wavfile.read(path)
        data = np.asarray(data, float).reshape(len(data), -1)
        if data.shape[1] < 2:
            raise GearsInputError(f"{path}: expected at least 2 channels (pinion, gear)")
        out = {"time_s": np.arange(len(data)) / float(rate), "pinion_V": data[:, 0],
               "gear_V": data[:, 1]}
        if data.shape[1] > 2:
            out["accel_m_per_s2"] = data[:, 2]
        return out
    try:
        names = path.read_text().splitlines()[0].split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (ValueError, IndexError) as exc:
        raise GearsInputError(f"{path}: expected CSV with a header line and numbers ({exc})") \
            from None
    names = [n.strip() for n in names]
    for need in ("time_s", "pinion_V", "gear_V"):
        if need not in names:
            raise GearsInputError(f"{path}: expected a column {need!r} (it has {', '.join(names)})")
    return {n: data[:, i] for i, n in enumerate(names)}

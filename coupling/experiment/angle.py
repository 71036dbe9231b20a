"""A member's angle from its magnetic pickup's signal (the paper's contrast experiment).

Upward zero crossings of the waveform mark tooth passes, each an advance of 2 pi / N; a
crossing's time is the root of a cubic fitted to the samples within an eighth of a tooth
period around it (a Schmitt trigger whose level follows the half-cycles' peaks finds
them). Between passes the angle comes from the waveform's own phase at every sample
(coupling.experiment.phase), which resolves motion faster than the tooth-pass rate.
Irregular tooth intervals (a dropped pulse: about twice the local interval, not one
stretched period; a doubled pulse: a short one) are repaired when unambiguous and
reported; weak or one-sided tooth periods (a standstill, a reversal) are left unknown and
reported, and so is the angle between the passes of faint teeth (a variable-reluctance
pickup at low speed: its amplitude follows the speed); a sample rate that gives fewer than
``MIN_SAMPLES_PER_TOOTH`` samples per tooth period is an error.

Units: SI (s, rad, m, V).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from coupling.errors import GearsInputError
from coupling.experiment.phase import DISTORTION_LIMIT, _phase_refinement


MIN_SAMPLES_PER_TOOTH = 8          # below this, crossing times are not trustworthy


@dataclass
class PickupAngle:
    """A member's angle from its pickup: the tooth passes, and the angle at every sample.

    ``angle_samples`` [rad] at the signal's times ``sample_times`` [s] is the tooth-pass
    angle refined by the waveform's phase between passes; NaN before the first and after
    the last pass and over the ``unknown`` intervals."""

    pass_times: np.ndarray             # [s]
    pass_angles: np.ndarray            # [rad], 2 pi / N apart
    dropped: list = field(default_factory=list)     # times [s] of repaired missing passes
    doubled: list = field(default_factory=list)     # times [s] of removed extra passes
    unknown: list = field(default_factory=list)     # (start, end) [s]: angle not trusted
    faint: list = field(default_factory=list)       # (start, end) [s]: amplitude too low
    sample_times: np.ndarray | None = None
    angle_samples: np.ndarray | None = None
    noise_ratio: float = float("nan")  # noise std / waveform amplitude (from the waveform)
    amplitude: float = 0.0             # waveform amplitude [V], median over the teeth
    offset: float = 0.0                # the signal's offset [V], removed
    waveform_distortion: float = 0.0   # RMS departure of the waveform from a sine [-]

    def angle(self, t) -> np.ndarray:
        """Angle [rad] at times ``t`` [s], NaN where it is not known."""
        t = np.asarray(t, float)
        if self.angle_samples is not None:
            return np.interp(t, self.sample_times, self.angle_samples, left=np.nan,
                             right=np.nan)
        from scipy.interpolate import CubicSpline

        out = CubicSpline(self.pass_times, self.pass_angles)(t)
        out[(t < self.pass_times[0]) | (t > self.pass_times[-1])] = np.nan
        for a, b in self.unknown + self.faint:
            out[(t >= a) & (t <= b)] = np.nan
        return out

    def speed(self) -> tuple[np.ndarray, np.ndarray]:
        """(mid-interval times [s], speed [rad/s]) between tooth passes."""
        dt = np.diff(self.pass_times)
        return 0.5 * (self.pass_times[1:] + self.pass_times[:-1]), np.diff(self.pass_angles) / dt


def _schmitt(u, hysteresis, rising=True):
    """Indices i of zero crossings between samples i-1 and i (upward, or downward when
    ``rising`` is False), each confirmed by the signal having been beyond -hysteresis
    (+hysteresis) since the previous one: noise cannot make a crossing twice."""
    v = u if rising else -u
    arm_at = np.flatnonzero(v < -hysteresis)
    cand = np.flatnonzero((v[:-1] < 0.0) & (v[1:] >= 0.0)) + 1
    if len(arm_at) == 0:
        return np.zeros(0, int)
    recent = np.searchsorted(arm_at, cand, side="left") - 1      # last arming before each
    idx, prev = [], -1
    for i, r in zip(cand, recent):
        if r >= 0 and arm_at[r] > prev:
            idx.append(i)
            prev = i - 1
    return np.array(idx, int)


def _noise_floor(u) -> float:
    """A robust estimate of the white noise's standard deviation [V]: the median absolute
    second difference (sigma sqrt(6) for white noise, times 0.6745 for a median), over the
    blocks of 1,000 samples where the signal itself changes least (a slow stretch of a
    start-up, a standstill). Blocks that are partly constant (digital silence, a hold,
    clipping) are no measure of the noise and are skipped; with none left the estimate is
    0. Over-estimated when the waveform is fast everywhere, which only makes the
    threshold that uses it a safer one."""
    d2 = np.abs(np.diff(u, 2))
    n = len(d2) // 1000
    blocks = d2[:n * 1000].reshape(n, 1000) if n else d2[None, :]
    noisy = np.mean(blocks == 0.0, axis=1) < 0.05
    if not noisy.any():
        return 0.0
    level = np.median(blocks[noisy], axis=1)
    return float(np.percentile(level, 10) / (0.6745 * np.sqrt(6.0)))


def _local_hysteresis(u, floor: float) -> np.ndarray:
    """The Schmitt trigger's hysteresis at every sample [V]: 0.3 of the median peak of the
    five real half-cycles around the sample's (a variable-reluctance pickup's amplitude
    follows the speed, so one level for the whole record would miss a start-up's first
    teeth; the median keeps a glitch's short half-cycle from arming the trigger), never
    below ``floor``. Half-cycles whose peak stays under ``floor`` are noise about a
    crossing (or a standstill): they take the lower level of the real half-cycles on
    either side."""
    from numpy.lib.stride_tricks import sliding_window_view

    cuts = np.flatnonzero(np.signbit(u[1:]) != np.signbit(u[:-1])) + 1
    starts = np.r_[0, cuts]
    peaks = np.maximum.reduceat(np.abs(u), starts)
    real = peaks > floor
    if not real.any():
        return np.full(len(u), floor)
    around = np.median(sliding_window_view(np.pad(peaks[real], 2, mode="edge"), 5), axis=1)
    level_real = np.full(len(peaks), np.inf)
    level_real[real] = np.maximum(0.3 * around, floor)
    k = np.arange(len(peaks))
    before = np.maximum.accumulate(np.where(real, k, -1))
    after = np.minimum.accumulate(np.where(real, k, len(k))[::-1])[::-1]
    left = np.where(before >= 0, level_real[np.maximum(before, 0)], np.inf)
    right = np.where(after < len(k), level_real[np.minimum(after, len(k) - 1)], np.inf)
    level = np.where(real, level_real, np.minimum(left, right))
    return np.repeat(level, np.diff(np.r_[starts, len(u)]))


def _root(t, u, i):
    """The crossing time between samples i-1 and i, linearly interpolated [s]."""
    return t[i - 1] - u[i - 1] * (t[i] - t[i - 1]) / (u[i] - u[i - 1])


def _refine(t, u, idx, half_window):
    """Roots of the cubics fitted to the samples within ``half_window`` [s] of each upward
    crossing between samples i-1 and i (i in ``idx``): over a quarter of a tooth period the
    waveform is visibly curved, and a straight line fitted off-centre would be biased. All
    crossings at once (normal equations per crossing, Newton from the interpolated root);
    a crossing whose fit does not give a root in its window keeps the interpolated one."""
    idx = np.asarray(idx, int)
    t0 = _root(t, u, idx)
    dt = float(np.median(np.diff(t)))
    half = max(int(round(half_window / dt)), 2)
    if len(idx) == 0:
        return t0
    j = np.clip(idx[:, None] + np.arange(-half, half + 1)[None, :], 0, len(t) - 1)
    x = (t[j] - t0[:, None]) / half_window
    y = u[j]
    V = np.stack([x ** 3, x ** 2, x, np.ones_like(x)], axis=2)          # (n, m, 4)
    A = np.einsum("nmi,nmj->nij", V, V)
    rhs = np.einsum("nmi,nm->ni", V, y)
    ok = np.abs(np.linalg.det(A)) > 1e-12
    c = np.zeros((len(idx), 4))
    c[ok] = np.linalg.solve(A[ok], rhs[ok][..., None])[..., 0]
    r = np.zeros(len(idx))
    for _ in range(8):
        value = ((c[:, 0] * r + c[:, 1]) * r + c[:, 2]) * r + c[:, 3]
        slope = (3 * c[:, 0] * r + 2 * c[:, 1]) * r + c[:, 2]
        ok &= slope > 0
        r = np.where(ok, r - value / np.where(ok, slope, 1.0), 0.0)
    good = ok & (np.abs(r) < 1.0)
    return np.where(good, t0 + r * half_window, t0)


def pickup_angle(t, u, teeth: int, name: str = "pickup", say=None,
                 refine: bool = True) -> PickupAngle:
    """The member's angle from its pickup signal ``u`` [V] sampled at ``t`` [s].

    Tooth passes are the upward zero crossings (hysteresis 0.3 of each half-cycle's peak,
    above a noise floor: :func:`_local_hysteresis`); between
    them, unless ``refine`` is False, the waveform's phase refines the angle at every
    sample (:func:`_phase_refinement`). Repairs and doubtful stretches are reported through
    ``say`` and kept in the result; what cannot be told apart is an error."""
    t, u = _checked_signal(t, u, name)
    amplitude = np.percentile(np.abs(u - np.median(u)), 95)
    # The trigger's floor: clear of the white noise (6 sigma: no crossing of its own in a
    # record's length) and of what it does not see, a slow interference (mains hum) or a
    # bias, up to a tenth of the amplitude; never above the fixed 0.3 of the amplitude
    # that a constant-amplitude signal gets.
    floor = min(max(6.0 * _noise_floor(u), 0.1 * amplitude), 0.3 * amplitude)
    u, offset, hyst, up = _without_offset(u, amplitude, floor, name)
    half_window = _crossing_half_window(t, u, up, name)
    times = _refine(t, u, up, half_window)
    down = _refine(t, -u, _schmitt(u, hyst, rising=False), half_window)
    times, dropped, doubled = _repair(times, down, name)
    angles = 2 * np.pi / teeth * np.arange(len(times))
    out = PickupAngle(times, angles, dropped, doubled, offset=float(offset))
    out.unknown = _weak_teeth(t, u, times, dropped)
    # A faint period that is already unknown (a bad tooth, a standstill) is said once.
    out.faint = [f for f in _faint_teeth(t, u, times, dropped) if f not in out.unknown]
    out.amplitude = float(np.median(_tooth_sizes(t, u, times)))   # the waveform's refines it
    if refine:
        _phase_refinement(t, u, teeth, out, down)
    if say:
        _tell_doubts(out, name, say)
    return out


#: The largest |u| [V] and |t| [s] taken as measured: their squares stay finite.
MAGNITUDE_LIMIT = 1e150


def _checked_signal(t, u, name: str):
    """``t`` [s] and ``u`` [V] as float arrays, or a GearsInputError naming ``name``:
    at least 16 samples, finite, at increasing times."""
    t, u = np.asarray(t, float), np.asarray(u, float)
    if not np.all(np.isfinite(t)):
        raise GearsInputError(f"{name}: a time is not a number (sample "
                              f"{int(np.argmax(~np.isfinite(t)))})")
    if len(t) < 16 or len(u) != len(t) or not np.all(np.diff(t) > 0):
        raise GearsInputError(f"{name}: expected at least 16 samples at increasing times")
    bad = ~np.isfinite(u)
    if bad.any():
        raise GearsInputError(f"{name}: the signal is not a number at t = "
                              f"{t[np.argmax(bad)]:.6g} s ({int(bad.sum())} samples)")
    # The phase fit squares the signal and the times: beyond this, squares overflow (a
    # damaged value, not a voltage; a raw 32-bit WAV count is below 2.2e9).
    huge = (np.abs(u) > MAGNITUDE_LIMIT) | (np.abs(t) > MAGNITUDE_LIMIT)
    if huge.any():
        i = int(np.argmax(huge))
        raise GearsInputError(f"{name}: sample {i} (t = {t[i]:.6g} s, u = {u[i]:.6g}): "
                              f"expected times and values below {MAGNITUDE_LIMIT:.0e} in "
                              "magnitude (a damaged value?)")
    return t, u


def _without_offset(u, amplitude: float, floor: float, name: str):
    """(u with its offset removed [V] (u itself when the offset is under 1e-3 of the
    amplitude), the offset [V], the trigger's hysteresis at every sample [V], the indices
    of the upward crossings)."""
    offset = np.median(u)
    for _ in range(3):
        # A WAV file's unsigned samples sit at mid-range, a pickup's conditioning may add
        # a bias; the crossings of an offset waveform are not at its phase 0. The offset is
        # the mean of the signal over whole periods (a period's ends are crossings, where a
        # partial sample weighs nothing), over the periods found so far, and the average
        # of the periods between upward and between downward crossings: a
        # time mean is not a phase mean when the speed changes, but the error of the one
        # is minus that of the other to first order in the acceleration.
        hyst = _local_hysteresis(u - offset, floor)
        up = _schmitt(u - offset, hyst)
        if len(up) < 4 or amplitude == 0.0:
            raise GearsInputError(f"{name}: fewer than 4 tooth passes found (is the member "
                                  "turning, and is this the pickup channel?)")
        dn = _schmitt(u - offset, hyst, rising=False)
        if len(dn) < 4:
            break
        from scipy.stats import trim_mean

        # Trimmed: a few odd periods do not move it; a mean: the sampling's pattern over
        # the periods (few samples a period) averages out, which a median's would not.
        mean = 0.5 * sum(float(trim_mean(np.add.reduceat(u, c)[:-1] / np.diff(c), 0.1))
                         for c in (up, dn))
        if abs(mean - offset) < 1e-3 * amplitude:
            break
        offset = mean
    if abs(offset) > 1e-3 * amplitude:
        u = u - offset
        hyst = _local_hysteresis(u, floor)
        up = _schmitt(u, hyst)
    return u, offset, hyst, up


def _crossing_half_window(t, u, up, name: str) -> float:
    """Half the window [s] of the cubic fitted around each crossing: an eighth of the
    median tooth period. A GearsInputError when the fastest tooth periods (the 2nd
    percentile) hold fewer than MIN_SAMPLES_PER_TOOTH samples."""
    rough = _root(t, u, up)
    fs = 1.0 / np.median(np.diff(t))
    samples_per_tooth = fs * np.median(np.diff(rough))
    fastest = fs * np.percentile(np.diff(rough), 2)       # the fastest tooth period decides
    if fastest < MIN_SAMPLES_PER_TOOTH:
        raise GearsInputError(
            f"{name}: the sample rate {fs:.4g} Hz gives {fastest:.2g} samples per tooth "
            f"period at the highest tooth-pass frequency ({fs / fastest:.4g} Hz); at least "
            f"{MIN_SAMPLES_PER_TOOTH} are needed: sample at "
            f"{MIN_SAMPLES_PER_TOOTH * fs / fastest:.4g} Hz or more (or, if the member "
            "turns slower than that, noise or interference crosses zero: check the signal)")
    return 0.125 / fs * samples_per_tooth


def _tell_doubts(out: PickupAngle, name: str, say) -> None:
    """Say what was repaired and what is doubtful in ``out``."""
    if out.dropped or out.doubled:
        say(f"{name}: repaired {len(out.dropped)} dropped and {len(out.doubled)} doubled "
            "tooth passes (times in the report)")
    if out.waveform_distortion > DISTORTION_LIMIT:
        say(f"{name}: the waveform departs from a sine by "
            f"{100 * out.waveform_distortion:.2g} % RMS: the angle between tooth passes "
            "is interpolated through them, not read from the waveform (it resolves "
            "only motion slower than the tooth-pass rate)")
    if out.faint:
        say(f"{name}: the amplitude is under half its median over "
            f"{describe_intervals(out.faint)} (a variable-reluctance pickup at low "
            "speed?): the tooth passes are counted there, the angle between them is "
            "left unknown")
    if out.unknown:
        a, b = out.unknown[0]
        say(f"{name}: {len(out.unknown)} tooth periods with a weak or one-sided waveform "
            "(a standstill, a reversal or a bad tooth: a pickup cannot see the "
            f"direction), the first from {a:.6g} to {b:.6g} s; the angle is left unknown "
            "there, and the count after them may be off by whole teeth")


def _repair(times, down, name):
    """Fill single missing passes and drop extra ones; refuse what is not clear.

    An interval much longer than its neighbours is either a member that slowed down (the
    waveform is one whole period, stretched: its one downward crossing near the middle)
    or a missing pass (two downward crossings, or one far from the middle)."""
    dropped, doubled = [], []
    out = [times[0]]
    k = 1
    while k < len(times):
        # The local interval from the nearest neighbours on both sides (a start-up's
        # intervals shrink fast: a wide median would lag behind).
        before = np.diff(out[-4:]) if len(out) > 1 else np.zeros(0)
        after = np.diff(times[k:k + 4])
        near = np.concatenate([before, after])
        gap = times[k] - out[-1]
        local = np.median(near) if len(near) else gap
        ratio = gap / local
        if ratio > 1.6:
            inside = down[(down > out[-1]) & (down < times[k])]
            if len(inside) == 1 and 0.3 < (inside[0] - out[-1]) / gap < 0.7:
                out.append(times[k])               # a real slow-down: keep it
                k += 1
                continue
            if ratio < 2.4:                        # one pass missing: put it halfway
                out.append(out[-1] + 0.5 * gap)
                dropped.append(float(out[-1]))
                continue                           # re-check times[k] against it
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


def _tooth_sizes(t, u, times) -> np.ndarray:
    """The smaller of the crest and the depth of the trough in each tooth period [V]."""
    n = len(times) - 1
    k = np.searchsorted(times, t, side="right") - 1
    inside = (k >= 0) & (k < n)
    crest, trough = np.full(n, -np.inf), np.full(n, np.inf)
    np.maximum.at(crest, k[inside], u[inside])
    np.minimum.at(trough, k[inside], u[inside])
    return np.minimum(crest, -trough)


def describe_intervals(intervals) -> str:
    """'n tooth periods (T s in all) from t = t0 s', for a message about ``intervals``."""
    total = sum(b - a for a, b in intervals)
    return (f"{len(intervals)} tooth periods ({total:.3g} s in all) from "
            f"t = {intervals[0][0]:.6g} s")


def _faint_teeth(t, u, times, repaired=(), fraction: float = 0.5):
    """Tooth periods whose amplitude is under ``fraction`` of the record's median: a
    variable-reluctance pickup's amplitude follows the speed, and there the noise and the
    amplitude's change within a tooth (read as phase) make the angle between the passes
    doubtful, while the passes themselves still count the teeth. Periods next to a
    repaired pass are not counted (the repair is reported as such). (start, end) [s]."""
    size = _tooth_sizes(t, u, times)
    low = size < fraction * np.median(size)
    skip = _next_to(times, repaired)
    return [(float(times[i]), float(times[i + 1])) for i in np.flatnonzero(low)
            if i not in skip]


def _next_to(times, repaired) -> set:
    """The tooth periods either side of each repaired pass at the times ``repaired``."""
    skip = set()
    for a in repaired:
        j = int(np.searchsorted(times, a))
        skip |= {j - 1, j}
    return skip


def _weak_teeth(t, u, times, repaired=()):
    """Tooth periods whose crest or trough stays under 0.6 of the neighbours' amplitude
    (the smaller of the medians before and after): there the member stood still or
    turned back (or a tooth is bad), so the waveform's phase is not the angle. Periods
    next to a repaired pass are not counted (the repair is reported as such). Returns
    (start, end) intervals [s]."""
    n = len(times) - 1
    size = _tooth_sizes(t, u, times)
    # A dip against both sides, not a trend: a variable-reluctance pickup's amplitude
    # grows with a start-up's speed, so a tooth is compared with the smaller of the
    # medians of the 5 periods before it and the 5 after (one side at the ends).
    ref = np.array([min((np.median(side) for side in (size[max(0, i - 5):i], size[i + 1:i + 6])
                         if len(side)), default=size[i]) for i in range(n)])
    skip = _next_to(times, repaired)
    return [(float(times[i]), float(times[i + 1])) for i in np.flatnonzero(size < 0.6 * ref)
            if i not in skip]


def relative_displacement(t, pinion: PickupAngle, gear: PickupAngle, r_p: float, r_g: float,
                          reference_m: float | None = None) -> np.ndarray:
    """S(t) [m] on the pinion's pitch circle, r_p phi_p - r_g phi_g, with its mean removed
    (or shifted so that its mean is ``reference_m``); NaN where either angle is unknown."""
    S = r_p * pinion.angle(t) - r_g * gear.angle(t)
    known = np.isfinite(S)
    if not known.any():
        raise GearsInputError("S is known nowhere: the two pickups' tooth passes do not "
                              "overlap in time")
    return S - np.mean(S[known]) + (reference_m or 0.0)

"""Magnetic pickups facing the pinion and the gear (the paper's contrast experiment).

Synthesis: a pickup sees one period of its waveform per tooth passing, so its voltage is
u(t) = A sin(N phi(t)) + noise, with phi the member's rotation (in its meshing sense) plus
its pitch error expressed as an angle, E / r: the teeth themselves carry the error.

Measurement (:func:`pickup_angle`): upward zero crossings of the waveform mark tooth
passes, each an advance of 2 pi / N; a crossing's time is the root of a cubic fitted to
the samples within an eighth of a tooth period around it. Between passes the angle comes
from the waveform's own phase at every sample (:func:`_phase_refinement`), which resolves
motion faster than the tooth-pass rate. Irregular tooth intervals (a dropped pulse: about
twice the local interval, not one stretched period; a doubled pulse: a short one) are
repaired when unambiguous and reported; weak or one-sided tooth periods (a standstill, a
reversal) are left unknown and reported, and so is the angle between the passes of
faint teeth (a variable-reluctance pickup at low speed: its amplitude follows the speed,
and the trigger's level follows the amplitude); a sample rate that gives fewer than
``MIN_SAMPLES_PER_TOOTH`` samples per tooth period is an error.

The simulated side (:func:`pickup_signals`, :func:`write_run_pickups`) makes the signals
a run's motion would give.

Units: SI (s, rad, m, V).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from coupling.errors import GearsInputError

PASSES = 2                         # phase estimates: the 2nd follows speed changes in a tooth
MIN_SAMPLES_PER_TOOTH = 8          # below this, crossing times are not trustworthy


def synthesize(t, angle, teeth: int, amplitude: float = 1.0, noise: float = 0.0,
               seed: int = 0, kind: str = "active") -> np.ndarray:
    """Pickup voltage [V] at times ``t`` [s] for a member at ``angle`` [rad] (its rotation
    in the meshing sense, pitch error included as an angle); ``noise`` is the standard
    deviation of white Gaussian noise [V]. ``kind`` 'variable-reluctance': the voltage is
    the rate of change of the flux, so its amplitude follows the speed, ``amplitude`` at
    the largest speed (the quarter period it lags by is the same for every tooth: a
    constant angle, which S's mean removal takes away; it is left out)."""
    rng = np.random.default_rng(seed)
    angle = np.asarray(angle, float)
    u = amplitude * np.sin(teeth * angle)
    if kind == "variable-reluctance":
        speed = np.gradient(angle, np.asarray(t, float))
        u *= speed / max(np.abs(speed).max(), 1e-300)
    elif kind != "active":
        raise ValueError(f"pickup kind: expected 'active' or 'variable-reluctance', got {kind!r}")
    return u + noise * rng.standard_normal(len(u)) if noise > 0 else u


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
    amplitude = np.percentile(np.abs(u - np.median(u)), 95)
    # The trigger's floor: clear of the white noise (6 sigma: no crossing of its own in a
    # record's length) and of what it does not see, a slow interference (mains hum) or a
    # bias, up to a tenth of the amplitude; never above the fixed 0.3 of the amplitude
    # that a constant-amplitude signal gets.
    floor = min(max(6.0 * _noise_floor(u), 0.1 * amplitude), 0.3 * amplitude)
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
    half_window = 0.125 / fs * samples_per_tooth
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
        if dropped or doubled:
            say(f"{name}: repaired {len(dropped)} dropped and {len(doubled)} doubled tooth "
                "passes (times in the report)")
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
    return out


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


def _extremum(t, u, i0, i1, sign):
    """The crest (sign +1) or trough (-1) of u between samples i0 and i1: its time [s],
    the vertex of a parabola fitted to the samples above 0.8 of the extreme value (noise
    does not decide it the way the largest sample alone would), and the index of the
    first sample after it."""
    seg = sign * u[i0:i1]
    j = int(np.argmax(seg))
    near = np.flatnonzero(seg > 0.8 * seg[j])
    tc = None
    if len(near) >= 3:
        x = (t[i0 + near] - t[i0 + j]) / (t[i0 + 1] - t[i0])          # in samples
        y = seg[near]
        # Least squares y ~ c2 x^2 + c1 x + c0 by its normal equations (small and many:
        # cheaper than polyfit).
        p = [float(np.sum(x ** k)) for k in range(5)]
        q = [float(np.sum(y * x ** k)) for k in range(3)]
        A = np.array([[p[4], p[3], p[2]], [p[3], p[2], p[1]], [p[2], p[1], p[0]]])
        c2, c1, _ = np.linalg.solve(A, [q[2], q[1], q[0]]) if abs(np.linalg.det(A)) > 1e-9 \
            else (0.0, 0.0, 0.0)
        c1 /= t[i0 + 1] - t[i0]
        c2 /= (t[i0 + 1] - t[i0]) ** 2
        if c2 < 0:
            tc = t[i0 + j] - c1 / (2 * c2)
            if not t[i0 + near[0]] <= tc <= t[i0 + near[-1]]:
                tc = None
    if tc is None:                      # the side of the larger neighbour
        before = seg[j - 1] if j > 0 else -np.inf
        after = seg[j + 1] if j + 1 < len(seg) else -np.inf
        return t[i0 + j], i0 + j + (1 if after > before else 0)
    return tc, i0 + int(np.searchsorted(t[i0:i1], tc, side="right"))


DISTORTION_LIMIT = 0.005   # RMS departure from a sine above which the phase is not read


def _distortion(phase, x, steady, samples_per_tooth: float) -> float:
    """RMS departure [-] from sin(phase) of the waveform x = u / A, from the samples of
    steady teeth (where ``phase`` through the passes is exact): a Fourier series of up to
    7 harmonics (fewer than half the samples per tooth: no aliasing) and an offset, fitted
    by least squares; 0 when the steady teeth are too few to tell."""
    sel = np.flatnonzero(steady)
    harmonics = min(7, int(samples_per_tooth / 2) - 1)
    if len(sel) < 2000 or harmonics < 2:
        return 0.0
    sel = sel[:: max(len(sel) // 200_000, 1)]
    th = np.mod(phase[sel], 2 * np.pi)
    h = np.arange(1, harmonics + 1)
    X = np.concatenate([np.sin(np.outer(th, h)), np.cos(np.outer(th, h)),
                        np.ones((len(th), 1))], axis=1)
    c, *_ = np.linalg.lstsq(X, x[sel], rcond=None)
    c[0] -= 1.0                                     # the departure from sin(theta)
    # Parseval: the mean square of a Fourier series is half the sum of its squares.
    return float(np.sqrt(0.5 * np.sum(c[:-1] ** 2) + c[-1] ** 2))


def _phase_refinement(t, u, teeth, p: PickupAngle, down) -> None:
    """The angle at every sample, from the waveform's own phase, u = A sin(N phi).

    Each tooth period whose waveform is one clean period (one downward crossing between
    its two passes) has four monotonic quarters: pass, crest, downward crossing, trough,
    next pass (N phi = 0, pi/2, pi, 3 pi/2, 2 pi mod 2 pi). On each quarter, arcsin(u / A)
    gives the phase of every sample, whatever the member does within the tooth; its error
    is noise / (A cos N phi), so the departures from a smooth phase (a monotone cubic,
    PCHIP, through the crossings) are averaged with weights cos^2 over a window of a
    fraction of a tooth period, wider the noisier the signal (noise estimated from the
    residual). A second pass takes as the smooth phase a PCHIP through the first estimate
    at eighths of a tooth, which follows speed changes within a tooth (a start-up's
    impacts), and each sample's arcsin branch nearest that estimate. A is a least-squares
    fit over each tooth period (unbiased by noise; a pickup whose amplitude follows the
    speed is handled too). Repaired and weak teeth keep the curve through their crossings
    alone."""
    from scipy.interpolate import PchipInterpolator

    times, n = p.pass_times, len(p.pass_times) - 1
    first, last = np.searchsorted(t, [times[0], times[-1]], side="left")
    tt, uu = t[first:last], u[first:last]
    k = np.minimum(np.searchsorted(times, tt, side="right") - 1, n - 1)
    # The downward crossing of each tooth period, where there is exactly one.
    j = np.searchsorted(times, down, side="right") - 1
    ok = (j >= 0) & (j < n)
    count = np.bincount(j[ok], minlength=n)
    single = ok.copy()
    single[ok] = count[j[ok]] == 1
    mid = np.full(n, np.nan)
    mid[j[single]] = down[single]
    clean = np.isfinite(mid)
    for a in p.dropped + p.doubled:
        i = int(np.searchsorted(times, a))
        clean[max(i - 1, 0):i + 1] = False
    for a, b in p.unknown:
        clean[(times[:-1] >= a) & (times[:-1] < b)] = False
    # The quarter points of the clean teeth.
    starts = np.searchsorted(tt, times)
    quarters = []                           # (tooth, i0, crest, mid, trough, i1) indices
    anchor_t, anchor_ph = list(times), list(2 * np.pi * np.arange(len(times)))
    for i in np.flatnonzero(clean):
        i0, i1 = starts[i], starts[i + 1]
        im = int(np.searchsorted(tt, mid[i]))
        if not i0 < im < i1:
            clean[i] = False
            continue
        tc, ic = _extremum(tt, uu, i0, im, +1)
        tr, it = _extremum(tt, uu, im, i1, -1)
        quarters.append((i, i0, ic, im, it, i1))
        anchor_t.append(mid[i])
        anchor_ph.append(2 * np.pi * i + np.pi)
    anchor_t, anchor_ph = np.array(anchor_t), np.array(anchor_ph)
    order = np.argsort(anchor_ph)
    anchor_t, anchor_ph = anchor_t[order], anchor_ph[order]
    keep = np.concatenate([[True], np.diff(anchor_t) > 0])     # a monotone time axis
    phase_s = PchipInterpolator(anchor_t[keep], anchor_ph[keep])(tt)
    # Amplitude per tooth period, by least squares on the smooth phase.
    sn, cs = np.sin(phase_s), np.cos(phase_s)
    ss, cc, sc = (np.bincount(k, x, n) for x in (sn * sn, cs * cs, sn * cs))
    us, uc = np.bincount(k, uu * sn, n), np.bincount(k, uu * cs, n)
    det = ss * cc - sc * sc
    with np.errstate(invalid="ignore", divide="ignore"):
        amp = np.hypot((us * cc - uc * sc) / det, (uc * ss - us * sc) / det)
    amp = np.where(np.isfinite(amp), amp, np.nanmedian(amp))
    amp = np.array([np.median(amp[max(0, i - 2):i + 3]) for i in range(n)])
    A = amp[k]
    # The waveform must be the sine the phase is read from: on teeth of steady speed
    # (intervals within 0.5 % of both neighbours') the phase through the passes alone is
    # exact, and a Fourier series fitted there shows the shape. A pickup whose pulse is no
    # sine keeps the angle through its passes.
    period_k = np.diff(times)
    steady = clean.copy()
    steady[1:-1] &= (np.abs(period_k[1:-1] / period_k[:-2] - 1) < 0.005) & \
        (np.abs(period_k[1:-1] / period_k[2:] - 1) < 0.005)
    steady[[0, -1]] = False
    phase_up = PchipInterpolator(times, 2 * np.pi * np.arange(len(times)))(tt)
    p.waveform_distortion = _distortion(phase_up, uu / A, steady[k],
                                        float(np.median(period_k)) / float(np.median(np.diff(t))))
    if p.waveform_distortion > DISTORTION_LIMIT:
        return
    # The raw phase on each clean tooth's quarters, and its weight.
    asin = np.arcsin(np.clip(uu / A, -1.0, 1.0))
    raw = phase_s.copy()
    usable = np.zeros(len(tt), bool)
    for i, i0, ic, im, it, i1 in quarters:
        base = 2 * np.pi * i
        raw[i0:ic] = base + asin[i0:ic]
        raw[ic:it] = base + np.pi - asin[ic:it]
        raw[it:i1] = base + 2 * np.pi + asin[it:i1]
        usable[i0:i1] = True
    w = np.where(usable, np.cos(raw) ** 2, 0.0)

    def nearest_branch(reference):
        """The raw phase on the branch of arcsin nearest ``reference``: once the estimate
        is close, this is surer than the quarters, whose crest a noisy, lopsided lobe
        (a member slowing down within the tooth) can misplace."""
        b1 = asin + 2 * np.pi * np.round((reference - asin) / (2 * np.pi))
        b2 = np.pi - asin + 2 * np.pi * np.round((reference - np.pi + asin) / (2 * np.pi))
        r = np.where(np.abs(b1 - reference) <= np.abs(b2 - reference), b1, b2)
        return np.where(usable, r, reference)

    period = np.diff(times)[k]

    def smooth(reference, fraction):
        """reference + the weighted mean of the departures (raw - reference) over a box of
        +- sqrt(3) fraction tooth periods in phase (the spread of a Gaussian of std
        ``fraction``), by cumulative sums: the box follows the speed through a start-up."""
        from scipy.ndimage import median_filter

        dev = raw - reference
        # A glitch is a sample off its neighbours' phase (not off the reference: where the
        # member crawls through a tooth, the reference may be far off, the samples not).
        wk = np.where(np.abs(dev - median_filter(dev, size=11, mode="nearest")) > 0.3, 0.0, w)
        cw = np.concatenate([[0.0], np.cumsum(wk)])
        cp = np.concatenate([[0.0], np.cumsum(wk * dev)])
        # Bounded in time as well, by the same fraction of the tooth's own period: where the
        # member crawls, a window in phase alone would span a long time.
        # The box in the reference's own phase (monotone): where the curve through the
        # crossings is far off, the second pass's reference is not.
        half = np.sqrt(3.0) * fraction
        ph = np.maximum.accumulate(reference)
        lo = np.maximum(np.searchsorted(ph, ph - half * 2 * np.pi, side="left"),
                        np.searchsorted(tt, tt - half * period, side="left"))
        hi = np.minimum(np.searchsorted(ph, ph + half * 2 * np.pi, side="right"),
                        np.searchsorted(tt, tt + half * period, side="right"))
        # At least two samples on either side: at a few samples per tooth a box of one
        # sample is that sample, and a sample at a crest is on either branch.
        index = np.arange(len(tt))
        lo = np.maximum(np.minimum(lo, index - 2), 0)
        hi = np.minimum(np.maximum(hi, index + 3), len(tt))
        den = cw[hi] - cw[lo]
        with np.errstate(invalid="ignore", divide="ignore"):
            return reference + np.where(den > 1e-6 * (hi - lo), (cp[hi] - cp[lo]) / den, 0.0)

    # The noise from the residual of a narrow pass; the median over the teeth, so that a
    # few irregular ones do not pass for noise.
    resid2 = (uu - A * np.sin(smooth(phase_s, 0.03))) ** 2
    per_tooth = np.sqrt(np.bincount(k, resid2, n) / np.maximum(np.bincount(k, None, n), 1))
    p.amplitude = float(np.median(amp))
    p.noise_ratio = float(np.median(per_tooth[clean]) / p.amplitude) if clean.any() else 0.0
    # Wider when noisier: on the grinder's start-up the window that keeps S closest grows
    # from 0.03 tooth periods without noise to about 0.15 at 3 % noise.
    # Per tooth: the noise is the electronics' (one level), the amplitude a variable-
    # reluctance pickup's own (it follows the speed), so slow teeth are the noisy ones.
    sigma = float(np.median(per_tooth[clean])) if clean.any() else 0.0
    fraction = np.clip(0.03 + 4.0 * sigma / A, 0.03, 0.2)
    phase = np.maximum.accumulate(smooth(phase_s, fraction))
    # Twice: where the speed changes within a tooth (the first teeth of a start-up) the
    # curve through the crossings is far off, and a box mean of the departures from it is
    # biased. A monotone cubic through the first estimate at eighths of a tooth follows
    # that change and is smooth; the departures from it are small.
    for _ in range(PASSES - 1):
        marks = np.arange(np.ceil(phase[0] / (np.pi / 4)), np.floor(phase[-1] / (np.pi / 4)) + 1)
        marks = marks * np.pi / 4
        tm = np.interp(marks, phase, tt)
        keep = np.concatenate([[True], np.diff(tm) > 0])
        if keep.sum() > 4:
            raw = nearest_branch(phase)
            w = np.where(usable, np.cos(raw) ** 2, 0.0)
            phase = np.maximum.accumulate(
                smooth(PchipInterpolator(tm[keep], marks[keep])(tt), fraction))
    angle = np.full(len(t), np.nan)
    angle[first:last] = phase / teeth
    for a, b in p.unknown + p.faint:
        angle[(t >= a) & (t <= b)] = np.nan
    p.sample_times, p.angle_samples = t, angle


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


# ------------------------------------------------------------------ the simulated side
def rotation_names(gear: str) -> tuple[str, str]:
    """The recorded rotations [rad] of a mesh's members in their meshing sense."""
    return f"{gear}_pinion_rotation_rad", f"{gear}_gear_rotation_rad"


def rotation_probes(impact) -> list:
    """Probes (name, row, 'displacement') of a GearImpact's member rotations in their
    meshing sense, theta_p and sigma_g theta_g (rotor.gear): linear rows, so that both
    engines record them like any probe."""
    p, g = rotation_names(impact.name)
    return [(p, np.asarray(impact.w_theta_p, float), "displacement"),
            (g, impact.sigma_g * np.asarray(impact.w_theta_g, float), "displacement")]


def tooth_errors(error, teeth: int, rotation) -> np.ndarray:
    """Pitch error [m] of the teeth as a pickup sees them at ``rotation`` [rad]: the
    member's error E sampled at its N tooth positions and interpolated linearly between
    them. The element's E(theta) is the error of the tooth in mesh, which may jump
    within a tooth pitch (the paper's sawtooth); a pickup sees tooth flanks only, so its
    phase between two teeth is the interpolation."""
    pitch = 2 * np.pi / teeth
    table = np.array([error(k * pitch)[0] for k in range(teeth + 1)])
    x = np.mod(np.asarray(rotation, float), 2 * np.pi) / pitch
    k = np.minimum(x.astype(int), teeth - 1)
    return table[k] + (x - k) * (table[k + 1] - table[k])


def pickup_angles(result, pair) -> tuple[np.ndarray, np.ndarray]:
    """Each member's angle [rad] as its pickup sees it, rotation + tooth error / r, from
    the rotations a run recorded (:func:`rotation_probes`) and the GearPair ``pair``."""
    name_p, name_g = rotation_names(pair.name)
    th_p, th_g = result.signals[name_p], result.signals[name_g]
    return (th_p + tooth_errors(pair.error_p, pair.pinion_teeth, th_p) / pair.r_p,
            th_g + tooth_errors(pair.error_g, pair.gear_teeth, th_g) / pair.r_g)


def pickup_signals(result, pair, sample_rate_hz: float, amplitude_v: float = 1.0,
                   noise_v: float = 0.0, seed: int = 0, accel_signal: str | None = None,
                   kind: str = "active") -> dict:
    """The two pickups' voltages [V] at ``sample_rate_hz`` over the run (and the named
    recorded acceleration as the accelerometer channel [m/s^2]): the members' angles are
    interpolated from the recording by cubic splines (they are smooth: their second
    derivative is the angular acceleration)."""
    from scipy.interpolate import CubicSpline

    t = result.t
    ts = np.arange(t[0], t[-1], 1.0 / sample_rate_hz)
    phi_p, phi_g = pickup_angles(result, pair)
    out = {"time_s": ts,
           "pinion_V": synthesize(ts, CubicSpline(t, phi_p)(ts), pair.pinion_teeth,
                                  amplitude_v, noise_v, seed, kind),
           "gear_V": synthesize(ts, CubicSpline(t, phi_g)(ts), pair.gear_teeth,
                                amplitude_v, noise_v, seed + 1, kind)}
    if accel_signal:
        out["accel_m_per_s2"] = np.interp(ts, t, result.signals[accel_signal])
    return out


def write_signals(signals: dict, path) -> None:
    """CSV with a header line, or WAV (32-bit float, one channel per signal after time)."""
    from pathlib import Path

    if Path(path).suffix.lower() == ".wav":
        from scipy.io import wavfile

        t = signals["time_s"]
        # A WAV file holds an integer rate and starts at 0: runs start at 0, and the
        # scene's sample rate should be a whole number of Hz.
        rate = int(round(1.0 / np.median(np.diff(t))))
        data = np.column_stack([signals[c] for c in signals if c != "time_s"])
        wavfile.write(path, rate, data.astype(np.float32))
        return
    write_csv(signals, path)


def write_csv(signals: dict, path) -> None:
    cols = list(signals)
    data = np.column_stack([signals[c] for c in cols])
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")


ROLES = ("time_s", "pinion_V", "gear_V", "accel_m_per_s2")   # what measure reads, in order


def _delimiter(line: str) -> str | None:
    """The CSV's delimiter, from its first row of numbers (a name in the header may hold
    a comma; numbers do not): comma, semicolon or tab, whichever it uses most (a DAQ's
    export uses any of them); None splits on white space."""
    counts = {d: line.count(d) for d in ("\t", ";", ",")}
    best = max(counts, key=counts.get)       # the most used; a tie goes to tab, then ;
    return best if counts[best] else None


def read_signals(path, columns=None, channels=None) -> dict:
    """A pickup file: CSV with a header or a WAV file at its sample rate; returns the
    channels under the names of ``ROLES`` (time [s], the two pickups [V], the
    accelerometer when there is one).

    ``columns``: the CSV header's names for time, pinion, gear [, accelerometer], in that
    order (default: the ROLES names themselves). ``channels``: the WAV channel numbers,
    from 1, of pinion, gear [, accelerometer] (default 1, 2 [, 3])."""
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        raise GearsInputError(f"{path}: expected a pickup signal file (CSV or WAV)")
    for given, what in ((columns, "columns"), (channels, "channels")):
        if given and len(set(given)) != len(given):
            raise GearsInputError(f"{path}: {what} {list(given)}: expected each one once (a "
                                  "channel read twice makes S meaningless)")
    wav = path.suffix.lower() == ".wav"
    if (columns and wav) or (channels and not wav):
        raise GearsInputError(f"{path}: " + ("columns name a CSV's columns: for a WAV file "
                                             "give channels" if wav else "channels number a "
                                             "WAV file's channels: for a CSV give columns"))
    if wav:
        from scipy.io import wavfile

        try:
            rate, data = wavfile.read(path)
        except (ValueError, OSError) as exc:
            raise GearsInputError(f"{path}: expected a WAV file ({exc})") from None
        data = np.asarray(data, float).reshape(len(data), -1)
        if data.shape[1] < 2 or len(data) < 16:
            raise GearsInputError(f"{path}: expected at least 2 channels (pinion, gear) and "
                                  f"16 samples, found {data.shape[1]} and {len(data)}")
        numbers = list(channels) if channels else list(range(1, min(data.shape[1], 3) + 1))
        if len(numbers) not in (2, 3) or not all(1 <= c <= data.shape[1] for c in numbers):
            raise GearsInputError(f"{path}: channels {numbers}: expected 2 or 3 channel "
                                  f"numbers (pinion, gear[, accelerometer]) from 1 to "
                                  f"{data.shape[1]}")
        out = {"time_s": np.arange(len(data)) / float(rate)}
        out.update((role, data[:, c - 1]) for role, c in zip(ROLES[1:], numbers))
        return out
    wanted = list(columns) if columns else list(ROLES[:3])
    if len(wanted) not in (3, 4):
        raise GearsInputError(f"{path}: columns {wanted}: expected 3 or 4 names (time, "
                              "pinion, gear[, accelerometer])")
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()    # a BOM is no name
        delimiter = _delimiter(lines[1] if len(lines) > 1 else lines[0]) if lines else ","
        names = [n.strip() for n in lines[0].split(delimiter)] if lines else []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)      # no rows: said below
            data = np.loadtxt(path, delimiter=delimiter, skiprows=1, ndmin=2,
                              encoding="utf-8-sig")
    except (ValueError, UnicodeDecodeError) as exc:
        raise GearsInputError(f"{path}: expected CSV with a header line and numbers ({exc})") \
            from None
    for need in wanted:
        if need not in names:
            raise GearsInputError(f"{path}: expected a column {need!r} in the header line "
                                  f"(it has {', '.join(names) or 'none'})")
    if data.shape[0] < 16 or data.shape[1] != len(names):
        raise GearsInputError(f"{path}: expected at least 16 rows of {len(names)} numbers "
                              f"(the header's columns), found {data.shape[0]} rows of "
                              f"{data.shape[1]}")
    if not columns:          # the file names its roles: the accelerometer if it has one
        wanted += [ROLES[3]] if ROLES[3] in names else []
    return {role: data[:, names.index(name)] for role, name in zip(ROLES, wanted)}


def _pair(scene, gear: str):
    from coupling.scene.build import build_elements

    return next(e for e in build_elements(scene) if getattr(e, "name", None) == gear
                and hasattr(e, "pinion_teeth"))


def add_seen_S(scene, result) -> str:
    """Add to a run's signals the S its pickups see, ``<gear>_S_at_pickups_m`` [m]:
    r_p phi_p - r_g phi_g with the pitch errors sampled at the teeth (the element's own S
    may jump within a tooth pitch, which no pickup resolves). Returns the name."""
    pair = _pair(scene, scene.output.pickups.gear)
    phi_p, phi_g = pickup_angles(result, pair)
    name = f"{pair.name}_S_at_pickups_m"
    result.signals[name] = pair.r_p * phi_p - pair.r_g * phi_g
    return name


def write_run_pickups(scene, result, out_dir, say=None) -> list:
    """Write the synthetic pickup signals of a run (scene key output.pickups) and their
    description ``pickups.json`` (teeth, pitch radii, B0, sample rate, noise: what
    `gears measure` needs to read them back) into ``out_dir``. Returns the files."""
    import json
    from pathlib import Path

    spec = scene.output.pickups
    pair = _pair(scene, spec.gear)
    accel = None
    if scene.housing is not None and scene.housing.sensors:
        sensor = spec.accelerometer or scene.housing.sensors[0].name
        accel = f"housing_{sensor}_accel_{spec.accelerometer_axis}_m_per_s2"
        if accel not in result.signals:
            if say:
                say(f"pickup signals: no accelerometer channel ({accel} was not recorded)")
            accel = None
    signals = pickup_signals(result, pair, spec.sample_rate_Hz, spec.amplitude_V,
                             spec.noise_V, spec.seed, accel, spec.kind)
    path = Path(out_dir) / spec.file
    write_signals(signals, path)
    info = {"scene": scene.name, "gear": spec.gear, "file": spec.file,
            "pinion_teeth": pair.pinion_teeth, "gear_teeth": pair.gear_teeth,
            "pinion_radius_m": pair.r_p, "gear_radius_m": pair.r_g, "backlash_m": pair.B0,
            "sample_rate_Hz": spec.sample_rate_Hz, "amplitude_V": spec.amplitude_V,
            "noise_V": spec.noise_V, "seed": spec.seed, "kind": spec.kind,
            "accelerometer": accel or "",
            "waveform": ("u = A sin(N phi) + noise" if spec.kind == "active" else
                         "u = A (phi' / max |phi'|) sin(N phi) + noise") +
                        ", phi = rotation + tooth pitch error / r (errors sampled at the "
                        "teeth, interpolated between them)"}
    info_path = Path(out_dir) / "pickups.json"
    info_path.write_text(json.dumps(info, indent=2) + "\n")
    if say:
        say(f"pickup signals: {path} ({len(signals['time_s'])} samples at "
            f"{spec.sample_rate_Hz:.4g} Hz, noise {spec.noise_V:g} V)")
    return [path, info_path]

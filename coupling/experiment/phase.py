"""The angle between tooth passes from the pickup waveform's own phase.

Each tooth period splits at its crest, downward crossing and trough into four monotonic
quarters on which arcsin(u/A) gives the phase of every sample; the departures from a
smooth phase are averaged with weights cos^2 over a window that widens with the noise, and
a second pass follows speed changes within a tooth. Where the waveform is not a sine (a
Fourier fit over the teeth of steady speed departs from it by more than DISTORTION_LIMIT)
the phase is not read and the angle is interpolated through the passes.

Units: SI (s, rad, V).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from coupling.experiment.angle import PickupAngle


PASSES = 2                         # phase estimates: the 2nd follows speed changes in a tooth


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
    alone.

    Fills ``p.waveform_distortion``, and unless the waveform is too far from a sine,
    ``p.amplitude`` [V], ``p.noise_ratio`` [-], ``p.sample_times`` [s] and
    ``p.angle_samples`` [rad]."""
    times, n = p.pass_times, len(p.pass_times) - 1
    first, last = np.searchsorted(t, [times[0], times[-1]], side="left")
    tt, uu = t[first:last], u[first:last]
    k = np.minimum(np.searchsorted(times, tt, side="right") - 1, n - 1)   # tooth of a sample
    mid, clean = _clean_teeth(times, down, p)
    quarters, phase_s = _quarters_and_crossing_phase(tt, uu, times, mid, clean)
    amp = _tooth_amplitudes(uu, phase_s, k, n)
    A = amp[k]
    p.waveform_distortion = _waveform_distortion(t, tt, uu / A, times, clean, k)
    if p.waveform_distortion > DISTORTION_LIMIT:
        return
    asin, raw, usable = _raw_phase(uu / A, phase_s, quarters)
    w = np.where(usable, np.cos(raw) ** 2, 0.0)
    period = np.diff(times)[k]
    # The noise from the residual of a narrow pass; the median over the teeth, so that a
    # few irregular ones do not pass for noise.
    resid2 = (uu - A * np.sin(_smooth(tt, period, raw, w, phase_s, 0.03))) ** 2
    per_tooth = np.sqrt(np.bincount(k, resid2, n) / np.maximum(np.bincount(k, None, n), 1))
    p.amplitude = float(np.median(amp))
    p.noise_ratio = float(np.median(per_tooth[clean]) / p.amplitude) if clean.any() else 0.0
    # Wider when noisier: on the grinder's start-up the window that keeps S closest grows
    # from 0.03 tooth periods without noise to about 0.15 at 3 % noise.
    # Per tooth: the noise is the electronics' (one level), the amplitude a variable-
    # reluctance pickup's own (it follows the speed), so slow teeth are the noisy ones.
    sigma = float(np.median(per_tooth[clean])) if clean.any() else 0.0
    fraction = np.clip(0.03 + 4.0 * sigma / A, 0.03, 0.2)
    phase = np.maximum.accumulate(_smooth(tt, period, raw, w, phase_s, fraction))
    phase = _follow_speed_changes(tt, period, asin, usable, phase, fraction)
    angle = np.full(len(t), np.nan)
    angle[first:last] = phase / teeth
    for a, b in p.unknown + p.faint:
        angle[(t >= a) & (t <= b)] = np.nan
    p.sample_times, p.angle_samples = t, angle


def _clean_teeth(times, down, p: PickupAngle):
    """(the downward crossing time [s] of each tooth period, NaN where it has none or
    several; which periods are clean): one downward crossing between the two passes, not
    next to a repaired pass, not in an unknown interval."""
    n = len(times) - 1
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
    return mid, clean


def _quarters_and_crossing_phase(tt, uu, times, mid, clean):
    """(the quarters of the clean teeth, as (tooth, i0, crest, mid, trough, i1) sample
    indices into ``tt``; the smooth phase [rad] at ``tt``: a PCHIP through the passes, 2 pi
    apart, and the clean teeth's downward crossings, half-way in phase). A tooth whose
    crossing falls on none of its samples is marked not clean (``clean`` is updated)."""
    from scipy.interpolate import PchipInterpolator

    starts = np.searchsorted(tt, times)
    quarters = []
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
    return quarters, PchipInterpolator(anchor_t[keep], anchor_ph[keep])(tt)


def _tooth_amplitudes(uu, phase_s, k, n) -> np.ndarray:
    """The waveform's amplitude [V] in each of the ``n`` tooth periods: a least-squares
    fit of a sin + b cos of the smooth phase ``phase_s`` over the period's samples (``k``:
    each sample's period), then a running median over 5 periods."""
    sn, cs = np.sin(phase_s), np.cos(phase_s)
    ss, cc, sc = (np.bincount(k, x, n) for x in (sn * sn, cs * cs, sn * cs))
    us, uc = np.bincount(k, uu * sn, n), np.bincount(k, uu * cs, n)
    det = ss * cc - sc * sc
    with np.errstate(invalid="ignore", divide="ignore"):
        amp = np.hypot((us * cc - uc * sc) / det, (uc * ss - us * sc) / det)
    amp = np.where(np.isfinite(amp), amp, np.nanmedian(amp))
    return np.array([np.median(amp[max(0, i - 2):i + 3]) for i in range(n)])


def _waveform_distortion(t, tt, x, times, clean, k) -> float:
    """The RMS departure [-] of x = u / A from a sine (:func:`_distortion`), judged on the
    clean teeth of steady speed (intervals within 0.5 % of both neighbours'), where the
    phase through the passes alone is exact. The waveform must be the sine the phase is
    read from: a pickup whose pulse is no sine keeps the angle through its passes."""
    from scipy.interpolate import PchipInterpolator

    period_k = np.diff(times)
    steady = clean.copy()
    steady[1:-1] &= (np.abs(period_k[1:-1] / period_k[:-2] - 1) < 0.005) & \
        (np.abs(period_k[1:-1] / period_k[2:] - 1) < 0.005)
    steady[[0, -1]] = False
    phase_up = PchipInterpolator(times, 2 * np.pi * np.arange(len(times)))(tt)
    return _distortion(phase_up, x, steady[k],
                       float(np.median(period_k)) / float(np.median(np.diff(t))))


def _raw_phase(x, phase_s, quarters):
    """(arcsin(x) [rad], the raw phase [rad] of every sample, which samples have one):
    on each clean tooth's quarters the branch of arcsin of x = u / A that the quarter
    gives; elsewhere the smooth phase ``phase_s``."""
    asin = np.arcsin(np.clip(x, -1.0, 1.0))
    raw = phase_s.copy()
    usable = np.zeros(len(phase_s), bool)
    for i, i0, ic, im, it, i1 in quarters:
        base = 2 * np.pi * i
        raw[i0:ic] = base + asin[i0:ic]
        raw[ic:it] = base + np.pi - asin[ic:it]
        raw[it:i1] = base + 2 * np.pi + asin[it:i1]
        usable[i0:i1] = True
    return asin, raw, usable


def _nearest_branch(asin, usable, reference):
    """The raw phase [rad] on the branch of arcsin nearest ``reference``: once the
    estimate is close, this is surer than the quarters, whose crest a noisy, lopsided
    lobe (a member slowing down within the tooth) can misplace."""
    b1 = asin + 2 * np.pi * np.round((reference - asin) / (2 * np.pi))
    b2 = np.pi - asin + 2 * np.pi * np.round((reference - np.pi + asin) / (2 * np.pi))
    r = np.where(np.abs(b1 - reference) <= np.abs(b2 - reference), b1, b2)
    return np.where(usable, r, reference)


def _smooth(tt, period, raw, w, reference, fraction):
    """reference + the weighted mean (weights ``w``) of the departures (raw - reference)
    [rad] over a box of +- sqrt(3) fraction tooth periods in phase (the spread of a
    Gaussian of std ``fraction``), by cumulative sums: the box follows the speed through
    a start-up. ``period``: each sample's tooth period [s]."""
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


def _follow_speed_changes(tt, period, asin, usable, phase, fraction):
    """The phase [rad] after the further passes (PASSES - 1 of them): where the speed
    changes within a tooth (the first teeth of a start-up) the curve through the
    crossings is far off, and a box mean of the departures from it is biased. A monotone
    cubic through the estimate at eighths of a tooth follows that change and is smooth;
    the departures from it, on each sample's nearest arcsin branch, are small."""
    from scipy.interpolate import PchipInterpolator

    for _ in range(PASSES - 1):
        marks = np.arange(np.ceil(phase[0] / (np.pi / 4)), np.floor(phase[-1] / (np.pi / 4)) + 1)
        marks = marks * np.pi / 4
        tm = np.interp(marks, phase, tt)
        keep = np.concatenate([[True], np.diff(tm) > 0])
        if keep.sum() > 4:
            raw = _nearest_branch(asin, usable, phase)
            w = np.where(usable, np.cos(raw) ** 2, 0.0)
            phase = np.maximum.accumulate(
                _smooth(tt, period, raw, w, PchipInterpolator(tm[keep], marks[keep])(tt),
                        fraction))
    return phase

"""Measurement against simulation: a run's ``result.h5`` beside a measure's ``measured.h5``
(the paper's contrast experiment).

The common time base is the measured grid inside the window, where the measured S is
known; the simulated signals are interpolated linearly onto it (the measurement is sampled
faster). Measured S comes from two pickups' angles and is known only up to a constant
unless the user fixed its level (``reference`` = "level"); with "mean" each S has its mean
over the window removed before the two are subtracted.

Contact from S, one rule for both records: forward contact when S - c >= B0, reverse when
S - c <= -B0. c = 0 where the level is absolute (the simulation; a measurement with
reference "level"). Otherwise c is the midrange of S over the window, 0.5 (max + min): a
rattling gear travels across the whole backlash band, so the band's centre is the middle of
its travel, whereas the mean is pulled toward the flank the gear rests on longest. A
contact lasts until S - c falls back past +-(B0 - h), h = 1 % of B0, so that noise on a
measured S does not count one impact many times (a Schmitt trigger).

Units: SI (s, m, rad, m/s^2, Hz).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from coupling.errors import GearsInputError
from coupling.experiment.compare_inputs import (Measured, _MEASURED_WHAT, _backlash,
                                                _check_teeth, _gear_name, _locate,
                                                _read_measured, _read_result, _text,
                                                _window)
from coupling.experiment.compare_plots import _write_plots


HYSTERESIS_OVER_B0 = 0.01     # h / B0: above a measured S's noise, far below a contact's travel


PAIRING_TOLERANCE = 0.05      # relative mismatch of a shaft pair's pitch-line speeds still trusted


# ------------------------------------------------------------------ contact and revolutions
def _latch(on: np.ndarray, off: np.ndarray) -> np.ndarray:
    """True from a sample where ``on`` holds until one where ``off`` holds (never both at
    once); False before the first of either."""
    idx = np.where(on | off, np.arange(len(on)), -1)
    last = np.maximum.accumulate(idx)
    return np.where(last >= 0, on[np.maximum(last, 0)], False)


def contact_from_S(S: np.ndarray, B0: float, centre: float, hysteresis: float) -> np.ndarray:
    """Contact state from S [m]: +1 forward (S - c >= B0), -1 reverse (S - c <= -B0), 0 free,
    each held until S - c falls back past +-(B0 - hysteresis)."""
    u = np.asarray(S, float) - centre
    forward = _latch(u >= B0, u < B0 - hysteresis)
    reverse = _latch(u <= -B0, u > -B0 + hysteresis)
    return forward.astype(int) - reverse.astype(int)


def contact_pattern(state: np.ndarray, revolutions: Optional[float]) -> dict:
    """Fraction of the samples in contact, impact counts (onsets) and per pinion revolution.
    A contact already under way at the first sample is not an onset seen in the window."""
    state = np.sign(np.asarray(state, float))
    forward = int(np.sum((state[1:] > 0) & (state[:-1] <= 0)))
    reverse = int(np.sum((state[1:] < 0) & (state[:-1] >= 0)))

    def per_rev(n):
        return n / revolutions if revolutions else None

    return {"contact_time_fraction": float(np.mean(state != 0)),
            "forward_impacts": forward, "reverse_impacts": reverse,
            "impacts_per_revolution": per_rev(forward + reverse),
            "forward_impacts_per_revolution": per_rev(forward),
            "reverse_impacts_per_revolution": per_rev(reverse)}


def _integral(t, y, t0: float, t1: float) -> float:
    """Trapezoidal integral of y(t) over [t0, t1], the ends interpolated."""
    inside = (t > t0) & (t < t1)
    tt = np.concatenate([[t0], t[inside], [t1]])
    yy = np.interp(tt, t, y)
    return float(np.sum(0.5 * (yy[1:] + yy[:-1]) * np.diff(tt)))


def _pinion_speed_signal(result, gear: str, t0: float, t1: float):
    """(name of the pinion shaft's speed signal, why it was chosen, the relative mismatch
    of the pair's pitch-line speeds or None), or (None, None, None).

    The speed signals do not say which shaft carries the pinion, so: the result's
    ``<gear>_pinion_shaft`` attribute when it exists; else the only speed signal; else the
    pair of shafts whose mean speeds over the window best satisfy N_p w_p = N_g w_g (the
    members' tooth-pass rates are equal; r_p w_p = r_g w_g with the radii when the teeth
    are not known), taking that pair's pinion side. A 1:1 mesh leaves the two sides
    ambiguous, but then both give the same revolutions. Last, with neither teeth nor
    radii, the fastest shaft at the end: in a reduction that is the pinion."""
    t = result.t
    speeds = [k for k in result.signals if k.startswith("speed_") and k.endswith("_rad_per_s")]
    shaft = result.meta.get(f"{gear}_pinion_shaft")
    if shaft is not None and f"speed_{_text(shaft)}_rad_per_s" in speeds:
        return f"speed_{_text(shaft)}_rad_per_s", f"the attribute {gear}_pinion_shaft", None
    if not speeds:
        return None, None, None
    if len(speeds) == 1:
        return speeds[0], "the only speed signal", None
    for kind in ("teeth", "radius_m"):
        n_p, n_g = (result.meta.get(f"{gear}_{m}_{kind}") for m in ("pinion", "gear"))
        if n_p is None or n_g is None:
            continue
        mean = {k: abs(_integral(t, result.signals[k], t0, t1)) / (t1 - t0) for k in speeds}
        mismatch = {(a, b): abs(n_p * mean[a] - n_g * mean[b])
                    / max(n_p * mean[a] + n_g * mean[b], 1e-300)
                    for a in speeds for b in speeds if a != b}
        pinion, gear_side = min(mismatch, key=mismatch.get)
        why = (f"the shaft pair ({pinion}, {gear_side}) whose mean speeds best match the "
               f"mesh's {kind} ratio (mismatch {mismatch[(pinion, gear_side)]:.2g})")
        return pinion, why, mismatch[(pinion, gear_side)]
    fastest = max(speeds, key=lambda k: abs(result.signals[k][-1]))
    return fastest, "the fastest shaft at the end (no teeth or radius attributes)", None


def _sim_revolutions(result, gear: str, t0: float, t1: float, say):
    """Pinion revolutions over [t0, t1] and their source."""
    t = result.t
    name = f"{gear}_pinion_rotation_rad"
    if name in result.signals:
        a = np.interp([t0, t1], t, result.signals[name])
        return abs(a[1] - a[0]) / (2 * np.pi), name
    speed, why, mismatch = _pinion_speed_signal(result, gear, t0, t1)
    if speed is None:
        say(f"note: the result has neither {name} nor a speed signal: impacts per "
            "revolution of the simulation are not given")
        return None, None
    if mismatch is not None and mismatch > PAIRING_TOLERANCE:
        say(f"note: the pinion shaft is uncertain: {why}")
    return abs(_integral(t, result.signals[speed], t0, t1)) / (2 * np.pi), \
        f"integral of {speed} ({why})"


def _measured_revolutions(m: Measured, t0: float, t1: float, say):
    inside = (m.t >= t0) & (m.t <= t1)
    if m.pinion_angle is not None:
        ok = inside & np.isfinite(m.pinion_angle)
        if ok.sum() >= 2:
            a = m.pinion_angle[ok]
            return abs(a[-1] - a[0]) / (2 * np.pi), "pinion_angle_rad"
    if m.pinion_speed is not None:
        ok = inside & np.isfinite(m.pinion_speed)
        if ok.sum() >= 2:
            return abs(_integral(m.t[ok], m.pinion_speed[ok], t0, t1)) / (2 * np.pi), \
                "integral of pinion_speed_rad_per_s"
    say(f"note: {m.path} has no known pinion angle or speed in the window: impacts per "
        "revolution of the measurement are not given")
    return None, None


# ------------------------------------------------------------------ S and acceleration
def _S_metrics(S_sim: np.ndarray, S_meas: np.ndarray, B0: float, reference: str) -> dict:
    if reference == "mean":
        diff = (S_sim - S_sim.mean()) - (S_meas - S_meas.mean())
        offset = {"S_offset": "means removed",
                  "S_offset_removed_m": float(S_sim.mean() - S_meas.mean())}
    else:
        diff = S_sim - S_meas
        offset = {"S_offset": "none: both at their absolute level"}
    rms = float(np.sqrt(np.mean(diff ** 2)))
    return {"S_rms_difference_m": rms, "S_rms_difference_over_B0": rms / B0, **offset,
            "S_peak_to_peak_m": {"simulated": float(np.ptp(S_sim)),
                                 "measured": float(np.ptp(S_meas))}}


def amplitude_spectrum(a: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(frequencies [Hz], amplitudes of the sinusoids [m/s^2]) of a uniformly sampled
    signal, its mean removed, through a Hann window."""
    w = np.hanning(len(a))
    amp = 2 * np.abs(np.fft.rfft((a - a.mean()) * w)) / w.sum()
    return np.fft.rfftfreq(len(a), dt), amp


def _accel_signal(result, accel_signal: Optional[str], sim_path: Path) -> Optional[str]:
    """The simulated acceleration to compare: the one named (checked), else the first
    lateral housing acceleration, else None."""
    names = [k for k in result.signals if k.startswith("housing_") and "_accel_" in k
             and k.endswith("_m_per_s2")]
    if accel_signal is not None:
        if accel_signal not in result.signals:
            raise GearsInputError(f"{sim_path}: signal '{accel_signal}': expected one of the "
                                  "housing accelerations: " + (", ".join(names) or "(none)"))
        return accel_signal
    lateral = [k for k in names if k.endswith("_accel_y_m_per_s2")]
    return lateral[0] if lateral else None


def _accel_part(result, name: str, m: Measured, t0: float, t1: float, dt_sim: float, say):
    """(metrics, plot data) of the accelerations over the window, or (None, None) when
    the window holds too few samples.

    Each record's RMS, peak and spectrum are taken on its own samples: linear
    interpolation would attenuate the simulated signal (by sqrt((2 + cos w dt) / 3) in
    RMS for a sine; 1 % at 3 kHz sampled at 50 kHz). Only the difference needs one grid,
    the measured one, with the simulation interpolated onto it."""
    ok = (m.t >= t0) & (m.t <= t1) & np.isfinite(m.accel)
    own = (result.t >= t0) & (result.t <= t1)
    if ok.sum() < 8 or own.sum() < 8:
        say(f"fewer than 8 acceleration samples of {m.path} or of the result in the "
            "window: acceleration not compared")
        return None, None
    t = m.t[ok]
    a_sim = result.signals[name]
    a = {"simulated": a_sim[own], "measured": m.accel[ok]}
    dt = {"simulated": dt_sim, "measured": float(np.median(np.diff(t)))}
    # Above the simulation's Nyquist frequency there is nothing to compare, so the peaks
    # are sought below it (and below the measurement's).
    f_max = 0.5 / max(dt.values())
    spectra, peak = {}, {}
    for k, x in a.items():
        f, amp = amplitude_spectrum(x, dt[k])
        spectra[k] = (f, amp)
        band = (f > 0) & (f <= f_max)
        peak[k] = float(f[band][np.argmax(amp[band])]) if band.any() else None
    difference = np.interp(t, result.t, a_sim) - a["measured"]
    metrics = {"accel_signal": name,
               "accel_rms_m_per_s2": {k: float(np.sqrt(np.mean(x ** 2))) for k, x in a.items()},
               "accel_peak_m_per_s2": {k: float(np.max(np.abs(x))) for k, x in a.items()},
               "accel_rms_difference_m_per_s2": float(np.sqrt(np.mean(difference ** 2))),
               "accel_spectral_peak_Hz": peak,
               "accel_frequency_resolution_Hz": {k: 1.0 / (len(a[k]) * dt[k]) for k in a},
               "accel_spectrum_max_Hz": f_max}
    plot = {"t": {"simulated": result.t[own], "measured": t}, "a": a, "spectra": spectra,
            "f_max": f_max}
    return metrics, plot


# ------------------------------------------------------------------ the comparison
def _out_dir(out_dir) -> Path:
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GearsInputError(f"{out}: expected a folder GEARS can write to ({exc})") from None
    return out


def _clean(value):
    """JSON-ready: numpy scalars to Python, NaN and inf to None."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def compare(result_path, measured_path, out_dir, *, gear=None, backlash_m=None,
            accel_signal=None, window_s=None, S_signal=None,
            say: Callable[[str], None] = print) -> dict:
    """Put a simulated run and a measurement side by side.

    Parameters
    ----------
    result_path : a run folder holding ``result.h5``, or the file
    measured_path : a measure folder holding ``measured.h5``, or the file
    out_dir : folder for ``compare.json`` and the PNG plots
    gear : the gear mesh to compare; default the result's only one
    backlash_m : B0 [m]; default the result's ``<gear>_backlash_m``, else the measurement's
    accel_signal : the simulated signal set against the measured accelerometer [m/s^2];
        default the result's first ``housing_*_accel_y_m_per_s2``
    window_s : (start, end) [s]; default the overlap of both records where S is measured
    S_signal : the simulated S [m] to compare; default ``<gear>_S_m`` (the element's);
        ``<gear>_S_at_pickups_m`` is the S the run's synthetic pickups saw

    Returns the metrics (also written as ``compare.json``); ``metrics["files"]`` names the
    files written. Bad input raises GearsInputError.
    """
    sim_path, meas_path, result, gear, accel_name, m, measure_warnings = _inputs(
        result_path, measured_path, gear, accel_signal, say)
    B0 = _backlash(backlash_m, result, gear, m, sim_path)
    _check_teeth(result, gear, m, say)
    out = _out_dir(out_dir)
    t_sim = result.t
    t0, t1 = _window(window_s, t_sim, m, sim_path)
    tc, S_meas, S_name, S_sim = _common_S(result, gear, m, t0, t1, S_signal, sim_path,
                                          meas_path)
    dt_sim = float(np.median(np.diff(t_sim)))
    rev_sim, rev_sim_source = _sim_revolutions(result, gear, t0, t1, say)
    rev_meas, rev_meas_source = _measured_revolutions(m, t0, t1, say)
    contact, c_meas = _contact_part(result, gear, m.reference, S_sim, S_meas, B0, t0, t1,
                                    rev_sim, rev_meas)
    metrics = {"gear": gear, "inputs": {"result": str(sim_path), "measured": str(meas_path)},
               "S_signal": S_name, "measurement_warnings": measure_warnings,
               "window_s": [t0, t1], "B0_m": B0, "reference": m.reference,
               "samples": int(len(tc)),
               "sample_rate_Hz": {"simulated": 1.0 / dt_sim,
                                  "measured": 1.0 / float(np.median(np.diff(m.t)))},
               **_S_metrics(S_sim, S_meas, B0, m.reference),
               "pinion_revolutions": {"simulated": rev_sim, "measured": rev_meas},
               "pinion_revolutions_source": {"simulated": rev_sim_source,
                                             "measured": rev_meas_source},
               "contact": contact}

    accel, accel_plot = _accel_if_both(result, accel_name, m, t0, t1, dt_sim, sim_path,
                                       meas_path, say)
    if accel is not None:
        metrics.update(accel)

    files = _write_plots(out, gear, tc, S_sim, S_meas, B0, m.reference, c_meas, accel_plot,
                         metrics["accel_signal"] if accel else None)
    files.append("compare.json")
    metrics["files"] = files
    metrics = _clean(metrics)
    (out / "compare.json").write_text(json.dumps(metrics, indent=2) + "\n")
    say(f"compare: {gear} over [{t0:g}, {t1:g}] s, S RMS difference "
        f"{metrics['S_rms_difference_over_B0']:.3g} B0; {len(files)} files in {out}")
    return metrics


def _accel_if_both(result, accel_name, m: Measured, t0: float, t1: float, dt_sim: float,
                   sim_path, meas_path, say):
    """:func:`_accel_part` when both records have an acceleration, else (None, None) and
    a note saying which one has none."""
    if m.accel is None:
        say(f"{meas_path} has no accel_m_per_s2: acceleration not compared")
    elif accel_name is None:
        say(f"{sim_path} has no housing acceleration: acceleration not compared")
    else:
        return _accel_part(result, accel_name, m, t0, t1, dt_sim, say)
    return None, None


def _inputs(result_path, measured_path, gear, accel_signal, say):
    """(result.h5's path, measured.h5's path, the Result, the gear mesh's name, the
    simulated acceleration's name or None, the Measured, the measurement's warnings, each
    said again), each input checked."""
    sim_path = _locate(result_path, "result.h5", "a run folder with result.h5 or a "
                       "result.h5 written by `gears run`")
    meas_path = _locate(measured_path, "measured.h5", "a measure folder with measured.h5 "
                        f"or {_MEASURED_WHAT}")
    result = _read_result(sim_path)
    gear = _gear_name(result, gear, sim_path)
    if f"{gear}_contact_state" not in result.signals:
        raise GearsInputError(f"{sim_path}: signal '{gear}_contact_state' missing; expected "
                              "the gear element's contact state (+1, -1, 0)")
    accel_name = _accel_signal(result, accel_signal, sim_path)
    m = _read_measured(meas_path)
    # What `gears measure` doubted goes into the comparison's own record, said again.
    measure_warnings = json.loads(_text(m.attrs.get("warnings", "[]")) or "[]")
    for w in measure_warnings:
        say(f"{meas_path}: the measurement carries a warning: {w}")
    return sim_path, meas_path, result, gear, accel_name, m, measure_warnings


def _common_S(result, gear: str, m: Measured, t0: float, t1: float, S_signal, sim_path,
              meas_path):
    """(the common times [s]: the measured ones inside [t0, t1] where S is known, the
    measured S there [m], the simulated S's signal name, the simulated S interpolated
    onto them [m])."""
    common = (m.t >= t0) & (m.t <= t1) & np.isfinite(m.S)
    if common.sum() < 2:
        raise GearsInputError(f"window_s = ({t0:g}, {t1:g}) s: expected at least two "
                              f"samples of {meas_path} with a known S_m inside it")
    tc, S_meas = m.t[common], m.S[common]
    S_name = S_signal or f"{gear}_S_m"
    if S_name not in result.signals:
        raise GearsInputError(f"{sim_path}: no signal {S_name!r}; expected a simulated S [m]")
    return tc, S_meas, S_name, np.interp(tc, result.t, result.signals[S_name])


def _contact_part(result, gear: str, reference: str, S_sim, S_meas, B0: float, t0: float,
                  t1: float, rev_sim, rev_meas):
    """(the contact patterns of the measured S, the simulated S and the element's own
    contact state over [t0, t1], the measured S's centre c [m]).

    The measurement's centring, and the same for the simulation's S (apples to apples);
    the element's own state on the simulation's samples shows the estimator's error."""
    h = HYSTERESIS_OVER_B0 * B0
    centred = reference == "mean"
    c_meas = 0.5 * (S_meas.max() + S_meas.min()) if centred else 0.0
    c_sim = 0.5 * (S_sim.max() + S_sim.min()) if centred else 0.0
    in_window = (result.t >= t0) & (result.t <= t1)
    centring = "midrange of S over the window" if centred else "none (absolute level)"
    contact = {
        "rule": "forward when S - c >= B0, reverse when S - c <= -B0, held until S - c "
                "falls back past +-(B0 - h); c = 0 at an absolute level, else the midrange "
                "0.5 (max + min) of S over the window (a rattling gear's travel is centred "
                "in the backlash band; the mean leans toward the flank it rests on); "
                "fractions are of the samples",
        "hysteresis_m": h, "hysteresis_over_B0": HYSTERESIS_OVER_B0,
        "measured": {"centring": centring, "centre_m": c_meas,
                     **contact_pattern(contact_from_S(S_meas, B0, c_meas, h), rev_meas)},
        "simulated": {
            "from_S": {"centring": centring, "centre_m": c_sim,
                       **contact_pattern(contact_from_S(S_sim, B0, c_sim, h), rev_sim)},
            "from_contact_state": {
                "samples": int(in_window.sum()),
                **contact_pattern(result.signals[f"{gear}_contact_state"][in_window],
                                  rev_sim)}}}
    return contact, c_meas

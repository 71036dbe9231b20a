"""Pickup signals: synthesis, tooth-pass angles and their repairs (coupling.experiment: angle, phase, synthesis)."""
from __future__ import annotations

import numpy as np
import pytest

from coupling.errors import GearsInputError
from coupling.experiment.angle import pickup_angle, relative_displacement
from coupling.experiment.synthesis import synthesize

TEETH, OMEGA, FS = 14, 1200.0, 200e3          # teeth, rad/s, Hz (about 70 samples a tooth)


def constant_speed(t_end=0.05, noise=0.0, accel=0.0):
    t = np.arange(0.0, t_end, 1.0 / FS)
    angle = 0.1 + OMEGA * t + 0.5 * accel * t * t
    return t, angle, synthesize(t, angle, TEETH, noise=noise, seed=4)


def test_angle_at_constant_and_rising_speed():
    """Closed form: the angle from the pickup against the true angle (after the first
    pass's offset), at every sample. Without noise, within 5e-6 rad at constant speed and
    with a start-up's acceleration of 1e4 rad/s^2 (tooth passes from a cubic root fit, the
    phase between them from the waveform). The need: 2 % of the grinder's B0 = 0.29 mm on
    a 7 mm pitch radius is 8e-4 rad."""
    for accel in (0.0, 1e4):
        t, angle, u = constant_speed(accel=accel)
        p = pickup_angle(t, u, TEETH)
        assert not p.dropped and not p.doubled
        inside = (t > p.pass_times[0]) & (t < p.pass_times[-1])
        measured = p.angle(t[inside])
        err = measured - angle[inside]
        err -= err.mean()                         # the first pass sets the origin
        assert np.abs(err).max() < 5e-6, (accel, np.abs(err).max())


def test_relative_displacement_of_two_members_in_mesh():
    """Two members in mesh at the tooth ratio with a relative wobble of 0.1 mm on the
    pinion's pitch circle at 100 Hz: S recovered within 1 um (closed form)."""
    t = np.arange(0.0, 0.05, 1.0 / FS)
    r_p, r_g = 0.007, 0.0175
    wobble = 1e-4 * np.sin(2 * np.pi * 100 * t)
    phi_p = OMEGA * t + wobble / r_p
    phi_g = OMEGA * t * r_p / r_g
    p = pickup_angle(t, synthesize(t, phi_p, 14), 14)
    g = pickup_angle(t, synthesize(t, phi_g, 35), 35)
    S = relative_displacement(t, p, g, r_p, r_g)
    ok = np.isfinite(S)
    err = S[ok] - (wobble[ok] - wobble[ok].mean())
    assert np.abs(err - err.mean()).max() < 1e-6


def test_dropped_and_doubled_pulses_are_repaired_and_reported():
    """A tooth whose pulse is missing (signal held low for one period) is filled in and
    reported with its time; a glitch that makes an extra crossing is removed and reported;
    either way the angle stays within 2e-5 rad of the truth (measured 2.6e-6 and 2.9e-6:
    the repaired periods keep the curve through their passes)."""
    t, angle, u = constant_speed()
    period = 2 * np.pi / TEETH / OMEGA
    gap = (t > 0.02) & (t < 0.02 + period)
    dropped = u.copy()
    dropped[gap] = -1.0
    p = pickup_angle(t, dropped, TEETH)
    assert len(p.dropped) == 1 and abs(p.dropped[0] - 0.02) < 2 * period
    doubled = u.copy()
    k = np.where((t > 0.03) & (u > 0.9))[0][0]
    doubled[k:k + 3] = -1.0                     # a dip below the hysteresis and back
    q = pickup_angle(t, doubled, TEETH)
    assert len(q.doubled) == 1
    for m in (p, q):
        inside = (t > m.pass_times[0]) & (t < m.pass_times[-1])
        err = m.angle(t[inside]) - angle[inside]
        assert np.abs(err - err.mean()).max() < 2e-5


def test_sample_rate_near_the_tooth_pass_limit_is_an_error():
    """5 samples per tooth period (fewer than the 8 needed): a clear error naming the rate
    to sample at, never an angle."""
    fs = 5 * TEETH * OMEGA / (2 * np.pi)
    t = np.arange(0.0, 0.05, 1.0 / fs)
    u = synthesize(t, OMEGA * t, TEETH)
    with pytest.raises(GearsInputError, match="samples per tooth period"):
        pickup_angle(t, u, TEETH, "pinion")


def test_irregular_passes_that_are_no_single_pulse_are_refused():
    """Three teeth missing in a row is no single dropped pulse: refused, with the time."""
    t, angle, u = constant_speed()
    period = 2 * np.pi / TEETH / OMEGA
    bad = u.copy()
    bad[(t > 0.02) & (t < 0.02 + 3 * period)] = -1.0
    with pytest.raises(GearsInputError, match="irregular tooth passes near t = "):
        pickup_angle(t, bad, TEETH, "pinion")


def test_accuracy_from_the_sample_rate_limit_up():
    """From just above the limit (8.5 samples per tooth period) to 70, a member with a
    300 Hz torsional wobble of 2 mrad: without noise the angle is within 1e-4 rad at every
    sample (measured 7.5e-5 at 8.5 samples, 2.6e-6 or less from 10 up); with noise of 1 %
    of the amplitude its RMS error is within 1e-3 rad (measured 3.6e-4 to 6.9e-4) and the
    noise estimate within 20 % of the truth."""
    for spt in (8.5, 10, 16, 40, 70):
        fs = spt * TEETH * OMEGA / (2 * np.pi)
        t = np.arange(0.0, 0.1, 1.0 / fs)
        angle = 0.1 + OMEGA * t + 0.002 * np.sin(2 * np.pi * 300 * t)
        for noise, tol in ((0.0, 1e-4), (0.01, 1e-3)):
            p = pickup_angle(t, synthesize(t, angle, TEETH, noise=noise, seed=1), TEETH)
            a = p.angle(t)
            ok = np.isfinite(a)
            err = a[ok] - angle[ok]
            err -= err.mean()
            measure = np.abs(err).max() if noise == 0 else err.std()
            assert measure < tol, (spt, noise, measure)
            if noise:
                assert p.noise_ratio == pytest.approx(noise, rel=0.2)


def test_a_real_slow_down_is_not_taken_for_a_dropped_pulse():
    """A member that slows to a tenth of its speed and back within 0.6 ms (a hard impact
    at start-up: 5.7e6 rad/s^2, the speed a raised cosine) makes a tooth interval 1.66
    times its neighbours, as a dropped pulse would; but its waveform is one whole
    stretched period (one downward crossing near its middle), so it is kept, no repair is
    reported, and the angle stays within 3e-3 rad of the truth (measured 2.3e-3; the
    smoothing's share at that deceleration)."""
    t = np.arange(0.0, 0.05, 1.0 / FS)
    bump = np.where(np.abs(t - 0.02) < 3e-4, np.cos(np.pi * (t - 0.02) / 6e-4) ** 2, 0.0)
    speed = OMEGA * (1 - 0.9 * bump)
    angle = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) / FS)])
    p = pickup_angle(t, synthesize(t, angle, TEETH), TEETH)
    intervals = np.diff(p.pass_times)
    assert intervals.max() > 1.6 * np.median(intervals)       # a dropped pulse's ratio
    assert not p.dropped and not p.doubled
    a = p.angle(t)
    ok = np.isfinite(a)
    err = a[ok] - angle[ok]
    assert np.abs(err - np.median(err)).max() < 3e-3


def test_a_reversal_is_reported_never_a_silently_wrong_S(tmp_path):
    """The pinion turns back by 1.3 teeth and on again (a single pickup cannot see the
    direction: its crossings count on as if it went forward). `gears measure` must not
    hand out that S as good: it warns (exit code 1) that S travels over 0.9 of a tooth
    pitch (a tooth counted more or less), or that tooth periods are one-sided, at a time
    within 5 ms of the reversal (40 to 45 ms)."""
    from coupling.cli.main import main

    t = np.arange(0.0, 0.1, 1.0 / FS)
    back = 1.3 * 2 * np.pi / TEETH
    t1, t2 = 0.04, 0.045                          # back between t1 and t2, then on
    ramp = np.clip((t - t1) / (t2 - t1), 0, 1)
    phi_p = OMEGA * t - back * np.sin(np.pi * ramp) ** 2     # back and forth again
    phi_g = OMEGA * t * 14 / 35
    path = tmp_path / "reversal.csv"
    np.savetxt(path, np.c_[t, synthesize(t, phi_p, 14), synthesize(t, phi_g, 35)],
               delimiter=",", header="time_s,pinion_V,gear_V", comments="")
    code = main(["measure", str(path), "-o", str(tmp_path / "m"), "--pinion-teeth", "14",
                 "--gear-teeth", "35", "--pinion-radius-m", "0.007", "--gear-radius-m",
                 "0.0175", "--no-plots"])
    import json

    report = json.loads((tmp_path / "m" / "measure.json").read_text())
    doubtful = report["pinion"]["doubtful_tooth_periods_s"]
    assert code == 1 and report["warnings"], report
    times = [float(w.split("t = ")[1].split(" s")[0]) for w in report["warnings"]
             if "t = " in w] + [a for a, b in doubtful]
    assert any(0.035 < x < 0.05 for x in times), (report["warnings"], doubtful)


def test_a_variable_reluctance_start_up_is_counted_from_its_first_teeth():
    """A passive (variable-reluctance) pickup's amplitude follows the speed: a start-up
    from rest at 4,000 rad/s^2 (closed form theta = alpha t^2 / 2, 14 teeth), the
    amplitude 1 V at 1,200 rad/s, 1 % noise. The trigger's level follows the half-cycles'
    peaks down to a tenth of the amplitude, so the passes are counted from about 21 ms
    (the amplitude 7 % of full; the constant-amplitude pickup's first pass: 15 ms) instead
    of the 72 ms (24 % of full speed) that one level for the whole record gives. Where the
    amplitude is under half its median the angle between the passes is left unknown and
    reported (faint), the teeth still counted: after 0.15 s (the faint stretch ends at
    about 0.1 s) both pickups' angles are the closed form's less a whole number of teeth
    (to 1e-3 rad; a tooth is 0.45 rad; measured 2e-5 from one tooth), RMS error < 1e-3 rad
    (measured 3.7e-4)."""
    t = np.arange(0.0, 0.3, 1.0 / FS)
    alpha = 4000.0
    angle = 0.5 * alpha * t * t
    first, offset = {}, {}
    late = (t > 0.15) & (t < 0.29)           # past the faint stretch, inside the passes
    for kind in ("active", "variable-reluctance"):
        u = synthesize(t, angle, TEETH, noise=0.01, seed=1, kind=kind)
        p = pickup_angle(t, u, TEETH, kind)
        assert not (p.dropped or p.doubled or p.unknown), kind
        first[kind] = p.pass_times[0]
        lag = angle[late] - p.angle(t)[late]
        offset[kind] = np.median(lag)
        assert np.sqrt(np.mean((lag - offset[kind]) ** 2)) < 1e-3, kind
        if kind == "variable-reluctance":
            assert p.faint and p.faint[0][0] == p.pass_times[0] and p.faint[-1][1] < 0.15
            assert np.all(np.isnan(p.angle(t)[(t > p.faint[0][0]) & (t < p.faint[-1][1])]))
        else:
            assert not p.faint
    assert first["active"] < first["variable-reluctance"] < 0.03
    tooth = 2 * np.pi / TEETH
    teeth_apart = (offset["variable-reluctance"] - offset["active"]) / tooth
    assert abs(teeth_apart - round(teeth_apart)) * tooth < 1e-3


def _upward_crossings(angle) -> int:
    """Closed form: how many times sin(N angle) crosses zero upwards over ``angle``."""
    return int(np.floor(TEETH * angle[-1] / (2 * np.pi))
               - np.ceil(TEETH * angle[0] / (2 * np.pi)) + 1)


def _cases_the_trigger_must_not_fall_for():
    t = np.arange(0.0, 0.1, 1.0 / FS)
    for omega in (1200.0, 200.0):               # 75 and 450 samples a tooth
        angle = 0.1 + omega * t
        live = t >= 0.02
        u = synthesize(t, angle, TEETH, noise=0.03, seed=1)
        yield f"{omega:g} rad/s, digital silence first", np.where(live, u, 0.0), angle[live]
        yield f"{omega:g} rad/s, an ADC hold first", np.where(live, u, 0.5), angle[live]
        yield (f"{omega:g} rad/s, clipped", np.clip(synthesize(
            t, angle, TEETH, amplitude=3.0, noise=0.03, seed=3), -1, 1), angle)
        yield (f"{omega:g} rad/s, 3 % mains hum", synthesize(t, angle, TEETH, noise=0.005,
                                                          seed=2)
               + 0.03 * np.sin(2 * np.pi * 50 * t), angle)
        still = np.where(t < 0.05, 0.1, 0.1 + omega * (t - 0.05))
        yield (f"{omega:g} rad/s, variable reluctance, standstill in 5 % hum",
               synthesize(t, still, TEETH, noise=0.005, seed=2, kind="variable-reluctance")
               + 0.05 * np.sin(2 * np.pi * 50 * t), still[t >= 0.05])
        glitched = synthesize(t, angle, TEETH, noise=0.01, seed=3)
        for i in np.flatnonzero((glitched[:-1] < 0) & (glitched[1:] >= 0))[::10]:
            glitched[i + 3:i + 5] -= 0.25          # a short dip just after a crossing
        yield f"{omega:g} rad/s, glitches of 0.25 V", glitched, angle


@pytest.mark.parametrize("name, u, live_angle", list(_cases_the_trigger_must_not_fall_for()))
def test_what_the_trigger_must_not_count(name, u, live_angle):
    """Signals from a bench, each with the closed-form count of tooth passes (the upward
    zero crossings of sin(N theta) while the member turns): digital silence or an ADC
    hold before the record starts, clipping, mains hum (alone at a standstill, for a
    variable-reluctance pickup), short glitches after crossings. Exactly that count,
    nothing repaired (the trigger's level follows the neighbouring half-cycles' median
    peak, and its floor a tenth of the amplitude, which hum and silence do not reach)."""
    t = np.arange(0.0, 0.1, 1.0 / FS)
    p = pickup_angle(t, u, TEETH, name)
    assert len(p.pass_times) == _upward_crossings(live_angle), name
    assert not (p.dropped or p.doubled), name


def test_a_signal_that_is_not_a_number_is_an_error():
    t, angle, u = constant_speed()
    u = u.copy()
    u[1234] = np.nan
    with pytest.raises(GearsInputError, match=r"pinion: the signal is not a number at t = "):
        pickup_angle(t, u, TEETH, "pinion")


def test_an_offset_signal_is_read_as_well_as_a_centred_one():
    """A DC offset (a pickup's bias; 128 counts in an unsigned 8-bit WAV) shifts the
    crossings of the waveform off its phase 0 if left in. Removed (the mean over whole
    periods, found from the passes): offsets of 0.05, 0.2 and 128 times the amplitude give
    the angle within 3e-4 rad at every sample (measured 1.4e-4: the offset's estimate
    is off by 7e-4 of the amplitude under a 100 Hz torsional wobble), the offset within
    2e-3 of the amplitude."""
    t = np.arange(0.0, 0.1, 1.0 / FS)
    angle = 0.1 + OMEGA * t + 0.002 * np.sin(2 * np.pi * 100 * t)
    for dc in (0.05, 0.2, 128.0):
        p = pickup_angle(t, np.sin(TEETH * angle) + dc, TEETH)
        assert p.offset == pytest.approx(dc, abs=2e-3)
        a = p.angle(t)
        ok = np.isfinite(a)
        err = a[ok] - angle[ok]
        assert np.abs(err - err.mean()).max() < 3e-4


def test_a_waveform_that_is_no_sine_is_not_read_as_one():
    """The phase between passes is read from the waveform as from a sine; a pickup pulse
    with 10 % third harmonic (RMS departure 0.1 / sqrt 2 = 7.1 %, closed form) read so
    would be off by 20 % of B0. Detected (within 5 % of 7.1 %), reported, and the angle
    taken through the passes alone: within 1e-4 rad at constant speed with a 100 Hz
    wobble (measured 2.9e-5). A 1 % harmonic is caught too (0.71 %, above the 0.5 %
    limit)."""
    t = np.arange(0.0, 0.1, 1.0 / FS)
    angle = 0.1 + OMEGA * t + 0.002 * np.sin(2 * np.pi * 100 * t)
    for h3, expected in ((0.1, 0.1 / np.sqrt(2)), (0.01, 0.01 / np.sqrt(2))):
        said = []
        p = pickup_angle(t, np.sin(TEETH * angle) + h3 * np.sin(3 * TEETH * angle), TEETH,
                         "pinion", say=said.append)
        assert p.waveform_distortion == pytest.approx(expected, rel=0.05)
        assert p.angle_samples is None
        assert any("departs from a sine" in m for m in said)
        a = p.angle(t)
        ok = np.isfinite(a)
        err = a[ok] - angle[ok]
        assert np.abs(err - err.mean()).max() < 1e-4


@pytest.mark.parametrize("content, match", [
    ("time_s,pinion_V,gear_V,extra\n" + "0,0,0\n" * 20, "rows of 4 numbers"),
    ("time_s,pinion_V,gear_V\n", "at least 16 rows"),
    ("time,pinion,gear\n" + "0,0,0\n" * 20, "a column 'time_s'"),
    ("time_s,pinion_V,gear_V\n" + "0,a,0\n" * 20, "CSV with a header line and numbers"),
])
def test_pickup_files_that_are_not_what_they_should_be(tmp_path, content, match):
    """Bad pickup files: an error that names the file and what was expected, never a
    traceback."""
    from coupling.experiment.signals import read_signals

    path = tmp_path / "signals.csv"
    path.write_text(content)
    with pytest.raises(GearsInputError, match=match) as err:
        read_signals(path)
    assert "signals.csv" in str(err.value)


def test_a_data_loggers_layouts_and_the_mistakes_made_with_them(tmp_path):
    """A header with a byte-order mark and a tab file whose names hold commas read as
    they should; a channel or column named twice (S would be meaningless), and columns
    for a WAV or channels for a CSV, are errors naming the file."""
    from scipy.io import wavfile

    from coupling.experiment.signals import read_signals

    rows = "".join(f"{k * 1e-5}\t{k}\t{-k}\n" for k in range(20))
    (tmp_path / "bom.csv").write_text("\ufefftime_s,pinion_V,gear_V\n"
                                      + rows.replace("\t", ","), encoding="utf-8")
    (tmp_path / "tab.csv").write_text("time, s\tpinion, V\tgear, V\n" + rows)
    for name, columns in (("bom.csv", None), ("tab.csv", ["time, s", "pinion, V", "gear, V"])):
        sig = read_signals(tmp_path / name, columns)
        assert sig["gear_V"][3] == -3.0 and sig["time_s"][2] == 2e-5, name
    wavfile.write(tmp_path / "x.wav", 1000, np.zeros((20, 3), np.float32))
    for path, kw, match in ((tmp_path / "x.wav", {"channels": [1, 1]}, "each one once"),
                            (tmp_path / "bom.csv", {"columns": ["time_s", "gear_V", "gear_V"]},
                             "each one once"),
                            (tmp_path / "x.wav", {"columns": ["a", "b", "c"]}, "give channels"),
                            (tmp_path / "bom.csv", {"channels": [1, 2]}, "give columns")):
        with pytest.raises(GearsInputError, match=match) as err:
            read_signals(path, **kw)
        assert path.name in str(err.value)


def test_a_wav_that_is_no_wav_and_a_time_that_is_nan(tmp_path):
    from coupling.experiment.signals import read_signals

    (tmp_path / "x.wav").write_bytes(b"not a riff file at all")
    with pytest.raises(GearsInputError, match="x.wav: expected a WAV file"):
        read_signals(tmp_path / "x.wav")
    t, angle, u = constant_speed()
    t = t.copy()
    t[100] = np.nan
    with pytest.raises(GearsInputError, match="a time is not a number"):
        pickup_angle(t, u, TEETH, "pinion")

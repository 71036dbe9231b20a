"""Measurement against simulation (coupling.experiment.compare): S, contact, impacts per revolution and
acceleration metrics on synthetic records whose answers are known in closed form."""
from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from coupling.experiment.compare import HYSTERESIS_OVER_B0, compare, contact_from_S, contact_pattern
from coupling.errors import GearsInputError
from coupling.run.results import Result, write_h5

B0 = 1e-4                       # backlash [m]
A = 1.2e-4                      # rattle amplitude [m]: plateaus d = 0.2 B0 beyond the flanks
PERIOD = 4e-3                   # rattle period [s]
# One period from mid rising flight: ramp to +A (0.4 ms), forward plateau (1.4 ms), ramp to
# -A (0.8 ms), reverse plateau (1.0 ms), ramp back to 0 (0.4 ms). Knots on both sample grids,
# so that linear interpolation between the grids is exact.
KNOTS = np.array([0.0, 0.4, 1.8, 2.6, 3.6, 4.0]) * 1e-3
T_FORWARD, T_REVERSE, T_RAMP = 1.4e-3, 1.0e-3, 0.8e-3
T_END, FS_SIM, FS_MEAS = 0.1, 50e3, 200e3      # [s], [Hz], [Hz]
PINION_REV_PER_S = 100.0
N_P, N_G = 10, 40               # teeth


def rattle(t, amplitude=A):
    """A trapezoidal rattle between +-amplitude [m], starting and ending in free flight."""
    a = amplitude
    return np.interp(np.mod(t, PERIOD), KNOTS, [0.0, a, a, -a, -a, 0.0])


def grid(fs):
    return np.arange(int(round(T_END * fs)) + 1) / fs


def write_result(path, S_fn=rattle, rotation=True, speeds=None, accel=None, backlash=True,
                 gears=("mesh",)):
    """A result.h5 as `gears run` writes it: the element's contact state is its truth,
    |S| >= B0 (no hysteresis)."""
    t = grid(FS_SIM)
    signals = {"time_s": t}
    meta = {"scene": "synthetic"}
    for g in gears:
        S = S_fn(t)
        state = np.where(S >= B0, 1.0, np.where(S <= -B0, -1.0, 0.0))
        signals.update({f"{g}_S_m": S, f"{g}_contact_state": state,
                        f"{g}_impact_force_N": 100.0 * state})
        if rotation:
            signals[f"{g}_pinion_rotation_rad"] = 2 * np.pi * PINION_REV_PER_S * t
            signals[f"{g}_gear_rotation_rad"] = 2 * np.pi * PINION_REV_PER_S * t * N_P / N_G
        meta.update({f"{g}_pinion_teeth": N_P, f"{g}_gear_teeth": N_G,
                     f"{g}_pinion_radius_m": 0.005, f"{g}_gear_radius_m": 0.02})
        if backlash:
            meta[f"{g}_backlash_m"] = B0
    for name, w in (speeds or {"motor": 2 * np.pi * PINION_REV_PER_S}).items():
        signals[f"speed_{name}_rad_per_s"] = np.full_like(t, w)
    if accel is not None:
        for d in "xyz":
            signals[f"housing_s1_accel_{d}_m_per_s2"] = accel(t) if d == "y" else 0 * t
    path.mkdir(parents=True, exist_ok=True)
    write_h5(Result(signals, meta), path / "result.h5")
    return path


def write_measured(path, S_fn=rattle, reference="mean", accel=None, backlash=None,
                   shift_s=0.0, drop=()):
    """A measured.h5 in the layout `gears measure` writes."""
    t = grid(FS_MEAS)
    angle = 2 * np.pi * PINION_REV_PER_S * t
    data = {"time_s": t + shift_s, "S_m": S_fn(t), "pinion_angle_rad": angle,
            "gear_angle_rad": angle * N_P / N_G,
            "pinion_speed_rad_per_s": np.full_like(t, 2 * np.pi * PINION_REV_PER_S),
            "gear_speed_rad_per_s": np.full_like(t, 2 * np.pi * PINION_REV_PER_S * N_P / N_G)}
    if accel is not None:
        data["accel_m_per_s2"] = accel(t)
    path.mkdir(parents=True, exist_ok=True)
    with h5py.File(path / "measured.h5", "w") as f:
        for k, v in data.items():
            if k not in drop:
                f.create_dataset(k, data=v)
        f.attrs.update({"pinion_teeth": N_P, "gear_teeth": N_G, "pinion_radius_m": 0.005,
                        "gear_radius_m": 0.02, "reference": reference, "source": "synthetic"})
        if backlash is not None:
            f.attrs["backlash_m"] = backlash
    return path


def run(tmp_path, sim=None, meas=None, **kw):
    sim = sim or write_result(tmp_path / "run")
    meas = meas or write_measured(tmp_path / "measure")
    said = []
    metrics = compare(sim, meas, tmp_path / "cmp", say=said.append, **kw)
    return metrics, said


def closed_form_fraction(hysteresis):
    """Fraction of the rattle's time in contact: both plateaus, and on each ramp (slope
    2A / T_RAMP) the stretch beyond +-B0 at its ends, longer by the hysteresis h where a
    contact is left: T_RAMP (2 d + h) / (2 A) per ramp, two ramps a period."""
    d = A - B0
    return (T_FORWARD + T_REVERSE + T_RAMP * (2 * d + hysteresis) / A) / PERIOD


def test_rattle_contact_fraction_and_impacts_per_revolution_match_closed_form(tmp_path):
    """Closed form: 25 periods in 0.1 s, one forward and one reverse impact each; 10 pinion
    revolutions -> 5 impacts (2.5 each flank) per revolution, exactly. Contact time
    fraction against closed_form_fraction (with h = 1 % B0 for the S-based estimates, h = 0
    for the element's own state), within one sample per contact interval (50 intervals).
    The measured S is the simulated one plus a constant 30 um with reference "mean": the
    midrange centring finds the offset (to 1e-12 m) and the RMS difference is 0 (< 1e-9 B0)."""
    offset = 3e-5
    meas = write_measured(tmp_path / "measure", S_fn=lambda t: rattle(t) + offset)
    m, _ = run(tmp_path, meas=meas)
    assert m["gear"] == "mesh" and m["B0_m"] == B0 and m["window_s"] == [0.0, T_END]
    assert m["S_offset"] == "means removed"
    assert m["S_rms_difference_m"] < 1e-9 * B0
    assert m["S_offset_removed_m"] == pytest.approx(-offset, abs=1e-12)
    assert m["S_peak_to_peak_m"]["measured"] == pytest.approx(2 * A, rel=1e-9)
    assert m["pinion_revolutions"]["simulated"] == pytest.approx(10.0, rel=1e-9)
    assert m["pinion_revolutions"]["measured"] == pytest.approx(10.0, rel=1e-9)
    c = m["contact"]
    assert c["measured"]["centre_m"] == pytest.approx(offset, abs=1e-12)
    h = HYSTERESIS_OVER_B0 * B0
    blocks = {"measured": (c["measured"], h, m["samples"]),
              "from_S": (c["simulated"]["from_S"], h, m["samples"]),
              "from_contact_state": (c["simulated"]["from_contact_state"], 0.0,
                                     c["simulated"]["from_contact_state"]["samples"])}
    for name, (b, hyst, n) in blocks.items():
        assert b["forward_impacts"] == 25 and b["reverse_impacts"] == 25, name
        assert b["impacts_per_revolution"] == pytest.approx(5.0, rel=1e-9), name
        assert b["forward_impacts_per_revolution"] == pytest.approx(2.5, rel=1e-9), name
        assert b["contact_time_fraction"] == pytest.approx(closed_form_fraction(hyst),
                                                           abs=51 / n), name


def test_window_and_unknown_stretch_of_measured_S(tmp_path):
    """Closed form: with the measured S unknown (NaN) before 12 ms the default window is
    [12 ms, 100 ms]: 22 periods, 22 impacts a flank, 8.8 revolutions; an explicit window
    (20 ms, 60 ms) holds 10 periods and 4 revolutions."""
    meas = write_measured(tmp_path / "measure",
                          S_fn=lambda t: np.where(t < 0.012 - 1e-9, np.nan, rattle(t)))
    m, _ = run(tmp_path, meas=meas)
    assert m["window_s"] == pytest.approx([0.012, T_END], abs=1e-12)
    assert m["contact"]["measured"]["forward_impacts"] == 22
    assert m["pinion_revolutions"]["measured"] == pytest.approx(8.8, rel=1e-9)
    m, _ = run(tmp_path, meas=meas, window_s=(0.02, 0.06))
    assert m["contact"]["measured"]["reverse_impacts"] == 10
    assert m["contact"]["simulated"]["from_contact_state"]["forward_impacts"] == 10
    assert m["pinion_revolutions"]["simulated"] == pytest.approx(4.0, rel=1e-9)


def test_absolute_level_keeps_the_offset_as_the_rms_difference(tmp_path):
    """Closed form: reference "level" compares as is, so a constant offset o = 30 um is the
    RMS difference, to 1e-9 relative."""
    offset = 3e-5
    meas = write_measured(tmp_path / "measure", S_fn=lambda t: rattle(t) + offset,
                          reference="level")
    m, _ = run(tmp_path, meas=meas)
    assert m["S_offset"].startswith("none")
    assert m["S_rms_difference_m"] == pytest.approx(offset, rel=1e-9)
    assert m["S_rms_difference_over_B0"] == pytest.approx(offset / B0, rel=1e-9)
    assert m["contact"]["measured"]["centre_m"] == 0.0


def test_sinusoidal_difference_gives_amplitude_over_sqrt2(tmp_path):
    """Closed form: a difference a sin(2 pi 500 t), a = 10 um, 50 whole periods: RMS
    a / sqrt(2) within 1 %, with the means removed or at the absolute level."""
    a = 1e-5
    for reference in ("mean", "level"):
        meas = write_measured(tmp_path / reference, reference=reference,
                              S_fn=lambda t: rattle(t) + a * np.sin(2 * np.pi * 500 * t))
        m, _ = run(tmp_path, meas=meas)
        assert m["S_rms_difference_m"] == pytest.approx(a / np.sqrt(2), rel=0.01)


def test_noise_on_measured_S_does_not_multiply_the_impacts(tmp_path):
    """Plateaus only 0.3 % of B0 beyond the flanks and uniform noise of 1 % of B0 peak to
    peak: a plain threshold counts the plateaus' flicker as impacts (checked: more than
    twice the 25 a flank), the Schmitt trigger with h = 1 % B0 cannot (noise bounded by
    h / 2 on a monotone ramp or a plateau): exactly 25 a flank, as without noise."""
    amplitude = 1.003 * B0
    rng = np.random.default_rng(1)

    def noisy(t):
        return rattle(t, amplitude) + 0.005 * B0 * rng.uniform(-1.0, 1.0, len(t))

    sim = write_result(tmp_path / "run", S_fn=lambda t: rattle(t, amplitude))
    meas = write_measured(tmp_path / "measure", S_fn=noisy, reference="level")
    m, _ = run(tmp_path, sim=sim, meas=meas)
    c = m["contact"]["measured"]
    assert c["forward_impacts"] == 25 and c["reverse_impacts"] == 25
    with h5py.File(meas / "measured.h5") as f:
        S = f["S_m"][()]
    plain = contact_pattern(contact_from_S(S, B0, 0.0, 0.0), None)
    assert plain["forward_impacts"] > 50 and plain["reverse_impacts"] > 50


def test_pinion_revolutions_from_the_speed_of_the_shaft_that_matches_the_mesh(tmp_path):
    """Without a rotation signal, the pinion's shaft is the one whose speed pairs with
    another at the tooth ratio (N_p w_p = N_g w_g), not the fastest: motor 100 rev/s,
    spindle 25 rev/s (10:40 teeth), a fan at 300 rev/s. Closed form: 10 revolutions in
    0.1 s, 5 impacts per revolution, to 1e-9 relative."""
    w = 2 * np.pi * PINION_REV_PER_S
    sim = write_result(tmp_path / "run", rotation=False,
                       speeds={"fan": 3 * w, "spindle": w * N_P / N_G, "motor": w})
    m, _ = run(tmp_path, sim=sim)
    assert "speed_motor_rad_per_s" in m["pinion_revolutions_source"]["simulated"]
    assert m["pinion_revolutions"]["simulated"] == pytest.approx(10.0, rel=1e-9)
    ipr = m["contact"]["simulated"]["from_contact_state"]["impacts_per_revolution"]
    assert ipr == pytest.approx(5.0, rel=1e-9)


def test_acceleration_rms_peaks_and_spectral_peaks(tmp_path):
    """Closed form: simulated 3 sin(2 pi 3 kHz t) at 50 kHz, measured 2 sin(2 pi 5 kHz t)
    at 200 kHz: spectral peaks within one frequency bin (1 / 0.1 s = 10 Hz), RMS
    amplitude / sqrt(2) and peaks the amplitudes within 1 %. The RMS difference, on the
    measured grid: sines of different frequencies over whole periods are orthogonal, and
    linear interpolation scales the simulated sine's mean square by (2 + cos w dt) / 3
    (the mean of ((1-s) a + s b)^2 over s and the phase), so sqrt(9/2 (2 + cos w dt) / 3
    + 4/2) within 0.5 %. The four PNG files and compare.json exist and are not empty, and
    compare.json holds the returned metrics."""
    sim = write_result(tmp_path / "run", accel=lambda t: 3.0 * np.sin(2 * np.pi * 3000 * t))
    meas = write_measured(tmp_path / "measure",
                          accel=lambda t: 2.0 * np.sin(2 * np.pi * 5000 * t))
    m, said = run(tmp_path, sim=sim, meas=meas)
    assert m["accel_signal"] == "housing_s1_accel_y_m_per_s2"
    for k, f in (("simulated", 3000.0), ("measured", 5000.0)):
        df = m["accel_frequency_resolution_Hz"][k]
        assert df == pytest.approx(10.0, rel=0.01)
        assert abs(m["accel_spectral_peak_Hz"][k] - f) <= df
    assert m["accel_rms_m_per_s2"]["simulated"] == pytest.approx(3 / np.sqrt(2), rel=0.01)
    assert m["accel_rms_m_per_s2"]["measured"] == pytest.approx(2 / np.sqrt(2), rel=0.01)
    assert m["accel_peak_m_per_s2"]["simulated"] == pytest.approx(3.0, rel=0.01)
    assert m["accel_peak_m_per_s2"]["measured"] == pytest.approx(2.0, rel=0.01)
    attenuation = (2 + np.cos(2 * np.pi * 3000 / FS_SIM)) / 3
    assert m["accel_rms_difference_m_per_s2"] == pytest.approx(
        np.sqrt(4.5 * attenuation + 2.0), rel=0.005)
    expected = ["compare_S.png", "compare_S_zoom.png", "compare_accel.png",
                "compare_accel_spectrum.png", "compare.json"]
    assert m["files"] == expected
    for name in expected:
        assert (tmp_path / "cmp" / name).stat().st_size > 0
    assert json.loads((tmp_path / "cmp" / "compare.json").read_text()) == m
    assert not any("not compared" in s for s in said)


def test_missing_acceleration_is_skipped_and_said(tmp_path):
    """No accelerometer channel, or no housing acceleration in the result: the acceleration
    parts are left out, and say() tells which is missing."""
    m, said = run(tmp_path, sim=write_result(tmp_path / "run", accel=np.sin))
    assert "accel_rms_m_per_s2" not in m
    assert any("accel_m_per_s2" in s and "not compared" in s for s in said)
    assert m["files"] == ["compare_S.png", "compare_S_zoom.png", "compare.json"]
    meas = write_measured(tmp_path / "measure2", accel=np.sin)
    m, said = run(tmp_path, meas=meas)
    assert "accel_rms_m_per_s2" not in m
    assert any("housing acceleration" in s for s in said)


def test_bad_input_names_the_file_and_the_item(tmp_path):
    """Every bad input is a GearsInputError whose message names the file and the item."""
    sim, meas = write_result(tmp_path / "run"), write_measured(tmp_path / "measure")
    cases = [
        (dict(result_path=tmp_path / "nowhere"), ["nowhere", "result.h5"]),
        (dict(measured_path=write_measured(tmp_path / "m1", drop=("S_m",))),
         ["measured.h5", "S_m"]),
        (dict(measured_path=write_measured(tmp_path / "m2", shift_s=1.0)), ["no overlap"]),
        (dict(window_s=(0.05, 0.3)), ["window_s", "0.3"]),
        (dict(window_s=(0.06, 0.05)), ["window_s"]),
        (dict(result_path=write_result(tmp_path / "r1", backlash=False)),
         ["mesh_backlash_m", "--backlash-m"]),
        (dict(result_path=write_result(tmp_path / "r2", gears=("left", "right"))),
         ["left", "right"]),
        (dict(result_path=sim, gear="middle"), ["middle", "mesh"]),
        (dict(measured_path=write_measured(tmp_path / "m3", reference="zero")),
         ["reference"]),
        (dict(accel_signal="housing_nope_accel_y_m_per_s2"), ["housing_nope"]),
    ]
    for kw, words in cases:
        args = {"result_path": sim, "measured_path": meas, **kw}
        with pytest.raises(GearsInputError) as info:
            compare(args.pop("result_path"), args.pop("measured_path"), tmp_path / "cmp",
                    say=lambda s: None, **args)
        for w in words:
            assert w in str(info.value), (kw, str(info.value))


def test_backlash_falls_back_to_the_measurement_and_the_argument(tmp_path):
    """B0 from the argument, else the result, else the measured file's attribute."""
    sim = write_result(tmp_path / "run", backlash=False)
    meas = write_measured(tmp_path / "measure", backlash=2 * B0)
    m, _ = run(tmp_path, sim=sim, meas=meas)
    assert m["B0_m"] == 2 * B0
    m, _ = run(tmp_path, sim=sim, meas=meas, backlash_m=B0)
    assert m["B0_m"] == B0

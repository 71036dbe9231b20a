"""The contrast experiment's loop: a simulated start-up writes its pickup signals,
`gears measure` turns them back into S(t), and S matches the simulated S.

The run: grinder-rigid (the paper's grinder on grounded bearings), 0.3 s from rest, so
that the window holds the start-up (the first tooth passes at about 10 ms, the speed
rising from 0 to 600 rad/s by 0.1 s) and running (0.1 to 0.29 s, 600 to 1130 rad/s,
a rattle through the whole backlash at about 100 Hz).
"""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from coupling.cli.main import main
from coupling.experiment.angle import pickup_angle, relative_displacement
from coupling.experiment.measure import MeshInfo, measure
from coupling.experiment.synthesis import pickup_angles, pickup_signals
from coupling.run.simulate import run_scene
from coupling.scene.build import build_elements
from coupling.scene.load import load_scene
from coupling.scene.spec import PickupSpec

B0 = 0.29e-3                     # grinder-rigid's backlash [m]
REALISTIC_NOISE_V = 0.01         # 1 % of the 1 V amplitude: a signal-to-noise ratio of 40 dB
WINDOWS = {"start-up": (0.0, 0.1), "running": (0.1, 0.29)}


def grinder_run(tmp_path, pitch_error_kind):
    scene = load_scene("grinder-rigid")
    g = scene.gears[0]
    g = dataclasses.replace(g, pitch_error=dataclasses.replace(g.pitch_error,
                                                               kind=pitch_error_kind))
    scene = dataclasses.replace(
        scene, gears=(g,), solver=dataclasses.replace(scene.solver, t_end_s=0.3),
        output=dataclasses.replace(scene.output, paraview=False, state_interval_s=0.0,
                                   pickups=PickupSpec(gear="bevel", noise_V=REALISTIC_NOISE_V)))
    out = tmp_path / pitch_error_kind
    run = run_scene(scene, out, plots=False, say=lambda m: None, engine="auto")
    pair = next(e for e in build_elements(scene) if getattr(e, "name", "") == "bevel")
    return run.result, pair, out


@pytest.fixture(scope="module")
def sinusoid_run(tmp_path_factory):
    return grinder_run(tmp_path_factory.mktemp("measure"), "sinusoid")


@pytest.fixture(scope="module")
def sawtooth_run(tmp_path_factory):
    return grinder_run(tmp_path_factory.mktemp("measure"), "paper")


def rms_over_B0(t, S_measured, S_reference, window):
    """RMS of the difference over the window where S is known, both means removed (the
    pickups give S up to a constant), in units of B0."""
    sel = (t >= window[0]) & (t <= window[1]) & np.isfinite(S_measured)
    d = S_measured[sel] - S_reference[sel]
    return float(np.sqrt(np.mean((d - d.mean()) ** 2)) / B0)


def measured_S(result, pair, noise):
    sig = pickup_signals(result, pair, 200e3, noise_v=noise, seed=7)
    t = sig["time_s"]
    p = pickup_angle(t, sig["pinion_V"], pair.pinion_teeth, "pinion")
    g = pickup_angle(t, sig["gear_V"], pair.gear_teeth, "gear")
    assert not (p.dropped or p.doubled or g.dropped or g.doubled or p.unknown or g.unknown)
    return t, relative_displacement(t, p, g, pair.r_p, pair.r_g)


@pytest.mark.parametrize("noise", [0.0, REALISTIC_NOISE_V])
def test_round_trip_matches_the_simulated_S_within_2_percent_of_B0(sinusoid_run, noise):
    """The issue's must-show: S from the synthetic pickups against the element's S,
    within 2 % of B0 RMS over the start-up and the running window, without noise and at
    1 % noise (40 dB). A once-per-revolution pitch error (smooth within a tooth: what a
    pickup sees between teeth is what the element uses). Measured: 0.49 % and 0.34 %
    without noise, 1.2 % and 1.2 % at 1 %."""
    result, pair, _ = sinusoid_run
    t, S = measured_S(result, pair, noise)
    S_sim = np.interp(t, result.t, result.signals["bevel_S_m"])
    for name, window in WINDOWS.items():
        err = rms_over_B0(t, S, S_sim, window)
        print(name, noise, err)
        assert err < 0.02, (name, noise, err)
    # S is known from the first tooth pass of both members on (about 11 ms).
    first = t[np.isfinite(S)][0]
    assert 0.005 < first < 0.02


def test_variable_reluctance_pickups_in_steady_running(sinusoid_run):
    """Passive pickups, whose amplitude follows the speed (kind "variable-reluctance"),
    at 1 % noise: in running (0.1 to 0.29 s) S through the tooth passes (--passes-only)
    matches the element's S within 2 % of B0 RMS (measured 1.7 %): a zero crossing does
    not move with the amplitude. (The waveform's phase reads the amplitude's ripple within
    a tooth as phase: 2.3 % there, so --passes-only is the mode for such pickups.) In the
    start-up, where the amplitude is under half its median, S is left unknown and the
    stretch reported as faint."""
    result, pair, _ = sinusoid_run
    sig = pickup_signals(result, pair, 200e3, noise_v=REALISTIC_NOISE_V, seed=7,
                         kind="variable-reluctance")
    t = sig["time_s"]
    p = pickup_angle(t, sig["pinion_V"], pair.pinion_teeth, "pinion", refine=False)
    g = pickup_angle(t, sig["gear_V"], pair.gear_teeth, "gear", refine=False)
    S = relative_displacement(t, p, g, pair.r_p, pair.r_g)
    S_sim = np.interp(t, result.t, result.signals["bevel_S_m"])
    assert rms_over_B0(t, S, S_sim, WINDOWS["running"]) < 0.02
    assert p.faint and g.faint
    for a, b in p.faint + g.faint:
        assert np.all(np.isnan(S[(t > a) & (t < b)]))


def test_the_paper_sawtooth_jump_is_below_what_a_pickup_resolves(sawtooth_run):
    """With the paper's sawtooth pitch error E = e theta / 2 pi, the element's error jumps
    from e back to 0 where a revolution ends, in the middle of a tooth pair's contact; a
    pickup sees tooth flanks only, so between two teeth it sees the error interpolated.
    The difference of the two S is, per member, a ramp from 0 to e over the last tooth
    period of each revolution (std e sqrt(1/3N - 1/4N^2): 7.5 um for the pinion, 4.8 um
    for the gear); both members start at their tooth 0, so every fifth pinion revolution
    their ramps coincide. The std of the difference of the two closed-form ramps under
    rigid kinematics (theta_g = theta_p 14/35) is 7.6 um = 2.6 % of B0; the run's within
    10 % of it (the members' relative motion, S / r, shifts the ramps against each other;
    measured 8.0 um). Against the S the pickups see, the round trip at 1 % noise holds 2 %
    of B0 (measured 1.6 % and 1.2 %)."""
    result, pair, _ = sawtooth_run
    t, S = measured_S(result, pair, REALISTIC_NOISE_V)
    phi_p, phi_g = pickup_angles(result, pair)
    visible = pair.r_p * phi_p - pair.r_g * phi_g
    element = result.signals["bevel_S_m"]
    running = (result.t > 0.1) & (result.t < 0.29)
    d = (element - visible)[running]
    theta_p = np.linspace(0.0, 10 * np.pi, 200001)[:-1]        # five pinion revolutions

    def ramp(theta, teeth, e=50e-6):
        x = np.mod(theta, 2 * np.pi) / (2 * np.pi) * teeth
        return np.where(x >= teeth - 1, e * (x - (teeth - 1)), 0.0)
    expected = np.std(ramp(theta_p, 14) - ramp(theta_p * 14 / 35, 35))
    assert np.std(d) == pytest.approx(expected, rel=0.1)
    S_visible = np.interp(t, result.t, visible)
    for name, window in WINDOWS.items():
        err = rms_over_B0(t, S, S_visible, window)
        print(name, err)
        assert err < 0.02, (name, err)


def test_gears_run_writes_pickups_that_gears_measure_reads_back(sinusoid_run, tmp_path):
    """The loop through the files: `gears run` wrote pickups.csv and pickups.json (the
    scene key output.pickups); `gears measure` finds the teeth and radii in pickups.json,
    writes measured.h5, measure.json and plots, and its S matches the run's within 2 % of
    B0 in the running window; its noise estimate is the scene's 1 % within 10 %; the speed
    from the tooth passes matches the run's armature speed within 1 % at 0.2 s."""
    import h5py

    result, pair, run_dir = sinusoid_run
    assert (run_dir / "pickups.csv").is_file()
    info = json.loads((run_dir / "pickups.json").read_text())
    assert info["pinion_teeth"] == 14 and info["gear_radius_m"] == pytest.approx(0.0175)
    out = tmp_path / "measured"
    assert main(["measure", str(run_dir / "pickups.csv"), "-o", str(out)]) == 0
    for name in ("measured.h5", "measure.json", "measured_S.png", "measured_speed.png"):
        assert (out / name).stat().st_size > 0
    report = json.loads((out / "measure.json").read_text())
    assert report["pinion"]["noise_to_amplitude"] == pytest.approx(REALISTIC_NOISE_V, rel=0.1)
    assert report["warnings"] == []
    with h5py.File(out / "measured.h5") as f:
        t, S = f["time_s"][()], f["S_m"][()]
        speed = f["pinion_speed_rad_per_s"][()]
        assert f.attrs["reference"] == "mean"
    S_sim = np.interp(t, result.t, result.signals["bevel_S_m"])
    assert rms_over_B0(t, S, S_sim, WINDOWS["running"]) < 0.02
    k = np.searchsorted(t, 0.2)
    w_sim = np.interp(0.2, result.t, result.signals["speed_armature_rad_per_s"])
    assert speed[k] == pytest.approx(w_sim, rel=0.01)


def test_measure_needs_the_teeth_and_radii(tmp_path, capsys):
    """Without a scene, options or pickups.json: exit 2 and an error that names the file
    and the options to give."""
    t = np.arange(0, 0.01, 1e-5)
    path = tmp_path / "signals.csv"
    np.savetxt(path, np.c_[t, np.sin(2e4 * t), np.sin(2e4 * t)], delimiter=",",
               header="time_s,pinion_V,gear_V", comments="")
    assert main(["measure", str(path), "-o", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err
    assert "signals.csv" in err and "--pinion-teeth" in err and "--scene" in err


def test_measure_with_options_and_wav(tmp_path):
    """A WAV file (float channels at its sample rate) with the teeth and radii as options:
    two members in mesh at constant speed with a 50 um, 200 Hz relative wobble give that
    S within 1 um (closed form); the accelerometer channel comes out times --accel-scale
    (to float32's precision)."""
    from scipy.io import wavfile

    fs, w = 100_000, 600.0
    t = np.arange(0, 0.1, 1 / fs)
    wobble = 50e-6 * np.sin(2 * np.pi * 200 * t)
    phi_p = w * t + wobble / 0.007
    phi_g = w * t * 14 / 35
    volts = 0.5 * np.sin(2 * np.pi * 3000 * t)
    wavfile.write(tmp_path / "pickups.wav", fs,
                  np.c_[np.sin(14 * phi_p), np.sin(35 * phi_g), volts].astype(np.float32))
    out = tmp_path / "m"
    assert main(["measure", str(tmp_path / "pickups.wav"), "-o", str(out), "--pinion-teeth",
                 "14", "--gear-teeth", "35", "--pinion-radius-m", "0.007",
                 "--gear-radius-m", "0.0175", "--no-plots", "--accel-scale", "20"]) == 0
    import h5py

    with h5py.File(out / "measured.h5") as f:
        S, tt = f["S_m"][()], f["time_s"][()]
        accel = f["accel_m_per_s2"][()]
    assert np.abs(accel - 20 * volts).max() < 1e-5
    ok = np.isfinite(S)
    err = S[ok] - (wobble[ok] - wobble[ok].mean())
    assert np.abs(err - err.mean()).max() < 1e-6


def test_S_from_closed_form_rotations_keeps_sign_radius_and_mean_removal(tmp_path):
    """A round trip that shares no code with the measurement: both rotations are closed
    forms written here, phi_p(t) = Phi(t) + a_p(t) / r_p and
    phi_g(t) = (r_p / r_g) Phi(t) - a_g(t) / r_g + 0.3 rad [rad], with a start-up
    Phi(t) = 0.1 + 300 t + 1500 t^2 (300 to 600 rad/s over 0.1 s), a_p = 40 um sin(2 pi
    150 t) + 20 um and a_g = 30 um sin(2 pi 230 t + 0.4) [m]; the pickups are
    u = sin(N phi) at 200 kHz (N = 14 and 35, r_p = 7 mm, r_g = 17.5 mm). By the
    definition of S on the pinion's pitch circle, S = r_p phi_p - r_g phi_g = a_p + a_g
    + const, positive when the pinion leads (rotor/gear.py: S_p - S_g).

    `measure` (coupling/experiment/measure.py, pickups.py) must give, where S is known, exactly
    S - mean(S over the known samples) (the default), or that plus --reference-m: no
    error mean is removed before comparing, so the convention is pinned. Tolerances: the
    largest error under 0.5 um, half of what a 1 % scale error of S would make (its
    departure from the mean reaches 70 um), measured 0.26 um; the least-squares
    coefficients of a_p and a_g in the measured S are +1 within 1 % (a flipped sign gives
    -1; a radius wrong by 1 % leaves r_p Phi / 100, about 3 mm, of the start-up in S)."""
    import h5py

    fs, teeth, radii = 200e3, (14, 35), (0.007, 0.0175)
    t = np.arange(0.0, 0.1, 1 / fs)
    Phi = 0.1 + 300.0 * t + 0.5 * 3000.0 * t ** 2
    a_p = 40e-6 * np.sin(2 * np.pi * 150 * t) + 20e-6
    a_g = 30e-6 * np.sin(2 * np.pi * 230 * t + 0.4)
    phi_p = Phi + a_p / radii[0]
    phi_g = radii[0] / radii[1] * Phi - a_g / radii[1] + 0.3
    S_true = a_p + a_g                               # r_p phi_p - r_g phi_g - 0.3 r_g
    path = tmp_path / "closed_form.csv"
    np.savetxt(path, np.c_[t, np.sin(teeth[0] * phi_p), np.sin(teeth[1] * phi_g)],
               delimiter=",", header="time_s,pinion_V,gear_V", comments="", fmt="%.12g")
    info = MeshInfo(teeth[0], teeth[1], radii[0], radii[1])
    for reference in (None, 1e-4):
        out = tmp_path / f"ref_{reference}"
        report = measure(path, out, info, reference_m=reference, plots=False,
                         say=lambda m: None)
        assert report["warnings"] == []
        with h5py.File(out / "measured.h5") as f:
            S = f["S_m"][()]
        known = np.isfinite(S)
        assert known.mean() > 0.98                   # from the first passes (~1 ms) on
        expected = S_true - S_true[known].mean() + (reference or 0.0)
        err = np.abs(S[known] - expected[known]).max()
        assert err < 0.5e-6, (reference, err)
        X = np.c_[a_p[known], a_g[known], np.ones(known.sum())]
        c_p, c_g, _ = np.linalg.lstsq(X, S[known], rcond=None)[0]
        print(f"reference {reference}: largest error {err * 1e6:.3f} um, coefficients "
              f"{c_p:.6f} {c_g:.6f}")
        assert c_p == pytest.approx(1.0, rel=0.01) and c_g == pytest.approx(1.0, rel=0.01)


def test_a_daq_file_with_its_own_column_names_and_channel_order(tmp_path, capsys):
    """What a data logger writes: a semicolon CSV with its own names, the channels in
    another order (--columns time,pinion,gear,accel names them), and a WAV with the
    channels reversed (--channels 3,2,1). Both give the 50 um, 200 Hz wobble of the
    closed form within 1 um, as the default layout does (test above), and the
    accelerometer channel exactly. A name or channel that is not there: exit 2, naming
    the file and what it has."""
    from scipy.io import wavfile
    import h5py

    fs, w = 100_000, 600.0
    t = np.arange(0, 0.05, 1 / fs)
    wobble = 50e-6 * np.sin(2 * np.pi * 200 * t)
    pinion, gear = np.sin(14 * (w * t + wobble / 0.007)), np.sin(35 * (w * t * 14 / 35))
    accel = 0.5 * np.sin(2 * np.pi * 3000 * t)
    np.savetxt(tmp_path / "daq.csv", np.c_[t, accel, gear, pinion], delimiter=";",
               header="Zeit;Kanal 1;Kanal 2;Kanal 3", comments="", fmt="%.10g")
    wavfile.write(tmp_path / "daq.wav", fs, np.c_[accel, gear, pinion].astype(np.float32))
    mesh = ["--pinion-teeth", "14", "--gear-teeth", "35", "--pinion-radius-m", "0.007",
            "--gear-radius-m", "0.0175", "--no-plots"]
    for name, how in (("daq.csv", ["--columns", "Zeit,Kanal 3,Kanal 2,Kanal 1"]),
                      ("daq.wav", ["--channels", "3,2,1"])):
        out = tmp_path / name.replace(".", "_")
        assert main(["measure", str(tmp_path / name), "-o", str(out), *mesh, *how]) == 0, name
        with h5py.File(out / "measured.h5") as f:
            S, got_accel = f["S_m"][()], f["accel_m_per_s2"][()]
        assert np.abs(got_accel - accel).max() < 1e-6, name
        ok = np.isfinite(S)
        err = S[ok] - (wobble[ok] - wobble[ok].mean())
        assert np.abs(err - err.mean()).max() < 1e-6, name
    capsys.readouterr()
    assert main(["measure", str(tmp_path / "daq.csv"), "-o", str(tmp_path / "x"), *mesh,
                 "--columns", "Zeit,Kanal 3,Kanal 4"]) == 2
    err = capsys.readouterr().err
    assert "daq.csv" in err and "'Kanal 4'" in err and "Zeit, Kanal 1" in err
    assert main(["measure", str(tmp_path / "daq.wav"), "-o", str(tmp_path / "x"), *mesh,
                 "--channels", "1,4"]) == 2
    err = capsys.readouterr().err
    assert "daq.wav" in err and "from 1 to 3" in err


def test_radii_that_make_two_modules_are_a_warning(tmp_path, capsys):
    """Pitch radii and teeth counts of two different modules make S drift by a tooth
    pitch's share per pass: reported (exit 1, a warning naming both modules), not a
    silent S."""
    t = np.arange(0, 0.05, 1e-5)
    path = tmp_path / "signals.csv"
    np.savetxt(path, np.c_[t, np.sin(14 * 600 * t), np.sin(35 * 240 * t)], delimiter=",",
               header="time_s,pinion_V,gear_V", comments="")
    code = main(["measure", str(path), "-o", str(tmp_path / "m"), "--pinion-teeth", "14",
                 "--gear-teeth", "35", "--pinion-radius-m", "0.007", "--gear-radius-m",
                 "0.02", "--no-plots"])
    assert code == 1
    err = capsys.readouterr().err
    assert "module" in err and "warning" in err


def test_mesh_info_checks_its_values(tmp_path):
    from coupling.errors import GearsInputError

    with pytest.raises(GearsInputError, match="pinion_radius_m > 0"):
        measure(tmp_path / "x.csv", tmp_path, MeshInfo(14, 35, -1.0, 0.0175))


def test_contrast_study_end_to_end(tmp_path):
    """`gears study contrast` on grinder-rigid for 0.15 s: both runs, the measurement
    and the two comparisons are written, and report.md holds the metrics. The loop (the
    product's measurement against the S its own pickups saw) is the measuring chain's
    own error: within 2 % of B0 at the 1 % default noise (as in the round trip above);
    the model's own contact state and the S-based estimate of its time in contact agree
    within 0.03 (the estimator's error: it takes B0 about the midrange of S, the element
    its dynamic backlash B0 + Delta B about zero)."""
    out = tmp_path / "contrast"
    assert main(["study", "contrast", "grinder-rigid", "-o", str(out),
                 "--t-end-contrast", "0.15"]) == 0
    for name in ("model/result.h5", "product/pickups.csv", "measured/measured.h5",
                 "compare/compare.json", "compare/compare_S.png", "loop/compare.json",
                 "report.md"):
        assert (out / name).stat().st_size > 0, name
    loop = json.loads((out / "loop" / "compare.json").read_text())
    assert loop["S_signal"] == "bevel_S_at_pickups_m"
    assert loop["S_rms_difference_over_B0"] < 0.02
    m = json.loads((out / "compare" / "compare.json").read_text())
    c = m["contact"]["simulated"]
    assert abs(c["from_S"]["contact_time_fraction"]
               - c["from_contact_state"]["contact_time_fraction"]) < 0.03
    report = (out / "report.md").read_text()
    assert "impacts per pinion revolution" in report and "what the chain adds" in report


def test_gears_compare_from_the_command_line(sinusoid_run, tmp_path, capsys):
    """`gears compare RUN MEASURED` with the S the run's pickups saw: exit 0, compare.json
    and the S plots, the RMS difference within 2 % of B0 (the round trip), the metrics
    printed one per line."""
    result, pair, run_dir = sinusoid_run
    meas = tmp_path / "meas"
    assert main(["measure", str(run_dir / "pickups.csv"), "-o", str(meas), "--no-plots"]) == 0
    out = tmp_path / "cmp"
    assert main(["compare", str(run_dir), str(meas), "-o", str(out),
                 "--S-signal", "bevel_S_at_pickups_m"]) == 0
    m = json.loads((out / "compare.json").read_text())
    assert m["S_rms_difference_over_B0"] < 0.02 and m["measurement_warnings"] == []
    assert (out / "compare_S.png").stat().st_size > 0
    assert "S_rms_difference_over_B0" in capsys.readouterr().err


@pytest.mark.parametrize("table, key", [
    ('gear = "spur"', "output.pickups.gear"),
    ('gear = "bevel"\nfile = "out/pickups.txt"', "output.pickups.file"),
    ('gear = "bevel"\nnoise_V = -0.1', "output.pickups.noise_V"),
    ('gear = "bevel"\naccelerometer = "fan"', "output.pickups.accelerometer"),
    ('gear = "bevel"\nkind = "hall"', "output.pickups.kind"),
])
def test_pickup_keys_are_checked(table, key):
    """[output.pickups] with a mesh, a file, a noise or a sensor that is not there: a
    scene error naming the key."""
    from coupling.errors import SceneError
    from coupling.scene.load import builtin_scenes, parse_scene

    text = builtin_scenes()["grinder-rigid"].read_text() + "\n[output.pickups]\n" + table + "\n"
    with pytest.raises(SceneError, match=key.replace(".", r"\.")):
        parse_scene(text, "grinder-rigid-pickups.toml")


def test_passes_only_between_teeth(tmp_path):
    """`gears measure --passes-only`: the angle interpolated through the tooth passes. With
    nothing faster than the tooth-pass rate (a 50 um, 200 Hz wobble of S at constant
    speed) and 1 % noise it is steadier than the waveform's phase (RMS error of S 1.4 um
    against 2.6 um: the phase reads noise the passes average), which is why the choice is
    the user's; both within 5 um of the closed-form S, and the report says which was
    used (and, with --passes-only, that the noise was not estimated)."""
    fs, w = 200_000, 600.0
    t = np.arange(0, 0.1, 1 / fs)
    wobble = 50e-6 * np.sin(2 * np.pi * 200 * t)
    phi_p, phi_g = w * t + wobble / 0.007, w * t * 14 / 35
    rng = np.random.default_rng(3)
    path = tmp_path / "signals.csv"
    np.savetxt(path, np.c_[t, np.sin(14 * phi_p) + 0.01 * rng.standard_normal(len(t)),
                           np.sin(35 * phi_g) + 0.01 * rng.standard_normal(len(t))],
               delimiter=",", header="time_s,pinion_V,gear_V", comments="")
    import h5py

    errs = {}
    for extra in ([], ["--passes-only"]):
        out = tmp_path / ("m" + "".join(extra))
        assert main(["measure", str(path), "-o", str(out), "--pinion-teeth", "14",
                     "--gear-teeth", "35", "--pinion-radius-m", "0.007", "--gear-radius-m",
                     "0.0175", "--no-plots"] + extra) == 0
        with h5py.File(out / "measured.h5") as f:
            S = f["S_m"][()]
        ok = np.isfinite(S)
        d = S[ok] - (wobble[ok] - wobble[ok].mean())
        errs[bool(extra)] = float(np.std(d - d.mean()))
        report = json.loads((out / "measure.json").read_text())
        assert report["pinion"]["angle_between_passes"] == (
            "interpolated through the passes" if extra else "from the waveform's phase")
        # The amplitude either way (1 V; through the passes from the crests, which the
        # noise lifts by up to 3 of its deviations: measured 1.007 V); the noise is
        # estimated from the waveform between passes, so not with --passes-only.
        assert 0.99 < report["pinion"]["amplitude_V"] < 1.03
        noise = report["pinion"]["noise_to_amplitude"]
        assert noise is None if extra else noise == pytest.approx(0.01, rel=0.2)
    assert errs[True] < errs[False] < 5e-6

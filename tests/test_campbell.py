"""The Campbell diagram (rotor/campbell.py, coupling/studies/campbell.py, `gears campbell`):
zero-speed modes against scipy's symmetric eigensolver, gyroscopic whirl of a rigid disk
on elastic supports against its closed-form characteristic equation, crossings against
their closed-form speeds, and the command's files and input errors."""
from __future__ import annotations

import csv
import json
import math
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.linalg

from coupling.cli.main import main
from coupling.scene.load import load_scene
from coupling.studies.campbell import CampbellOptions, campbell_model
from rotor import campbell as cb
from rotor.elements import Bearing, Disk
from rotor.model import assemble
from rotor.shaft import Shaft


def undamped_reference(system, drop_below_hz=cb.RIGID_HZ):
    """eigh(K, M) of the same linearised system: undamped frequencies [Hz], rigid dropped."""
    w2 = scipy.linalg.eigh(system.K, system.M, eigvals_only=True)
    f = np.sqrt(np.clip(w2, 0.0, None)) / (2 * np.pi)
    return f[f > drop_below_hz]


@pytest.mark.parametrize("mesh", ["contact", "open"])
def test_zero_speed_frequencies_equal_the_undamped_modes_of_the_assembled_grinder(mesh):
    """Reference: scipy.linalg.eigh(K + K_mesh, M) of the same grinder-rigid model (the
    forward flank's k u w^T in K for 'contact', none for 'open'), rigid-body rotations
    dropped; tolerance 1e-9 relative on the lowest 20 modes. The state-space solver, the
    mesh linearisation and the dropping of the free rotation(s) are what is checked."""
    scene = load_scene("grinder-rigid")
    model = campbell_model(scene, CampbellOptions())
    system = cb.linearise(model, "armature", mesh=mesh, damped=False)
    modes = cb.modes_at(system, 0.0)
    ref = undamped_reference(system)
    assert np.max(np.abs(modes.frequency_hz[:20] - ref[:20]) / ref[:20]) < 1e-9
    assert system.ratios == pytest.approx({"armature": 1.0, "spindle": 14 / 35}, rel=1e-15)
    # each shaft's G at its own speed: C + Omega (G_armature + 14/35 G_spindle)
    G = {e.name: e.G for e in model.nonlinear if e.name.startswith("gyroscopic_")}
    want = 300.0 * (G["gyroscopic_armature"] + 14 / 35 * G["gyroscopic_spindle"])
    assert np.allclose(system.damping(300.0), want, rtol=0, atol=1e-14 * np.abs(want).max())
    assert np.any(G["gyroscopic_spindle"])
    w2 = scipy.linalg.eigh(system.K, system.M, eigvals_only=True)
    rigid = int(np.sum(np.sqrt(np.abs(w2)) / (2 * np.pi) < cb.RIGID_HZ))
    assert rigid == (1 if mesh == "contact" else 2)     # the mesh ties the two rotations


def disk_rotor(a, b, k_a, k_b, m, Id, Ip, gyroscopic=True):
    """A rigid disk on a stiff, nearly massless shaft (E 1000 x steel, density 0.01 kg/m^3)
    with radial bearings k_a at a [m] before it and k_b at b [m] after it."""
    L = a + b
    shaft = Shaft("s", L, 0.05, E=2e14, G=2e14 / 2.6, rho=0.01, beam_elements=4,
                  gyroscopic=gyroscopic)
    elements = [Disk("disk", "s", a, m, Ip, Id), Bearing("A", "s", 0.0, k_a),
                Bearing("B", "s", L, k_b)]
    return assemble([shaft], elements)


def closed_form_whirl(omega, a, b, k_a, k_b, m, Id, Ip):
    """Forward and backward whirl frequencies [rad/s] of a rigid disk (m, Id, Ip) on two
    isotropic elastic supports at -a and +b: with r = y + i z, gamma = theta_z - i theta_y
    and r, gamma ~ exp(i w t) (w > 0 forward, w < 0 backward),
    (k_T - m w^2)(k_R - Id w^2 + Ip Omega w) - k_C^2 = 0, k_T = k_a + k_b,
    k_C = k_b b - k_a a, k_R = k_a a^2 + k_b b^2 (the 4-DOF rigid rotor on flexible
    supports, Friswell, Penny, Garvey and Lees, "Dynamics of Rotating Machines", Cambridge
    2010, Sec. 3.5): a quartic in w."""
    kT, kC, kR = k_a + k_b, k_b * b - k_a * a, k_a * a * a + k_b * b * b
    roots = np.roots([m * Id, -m * Ip * omega, -(m * kR + Id * kT), kT * Ip * omega,
                      kT * kR - kC * kC]).real
    return np.sort(roots[roots > 0]), np.sort(-roots[roots < 0])


def test_disk_whirl_forward_and_backward_match_the_closed_form_characteristic_equation():
    """Reference: closed_form_whirl (Friswell et al., Sec. 3.5: det(K - w^2 M + i w Omega G)
    = 0 of the rigid rotor on flexible supports, coupled translation and tilt); tolerance
    0.5 % on all four branches at 31 speeds to 3000 rad/s (measured 1.2e-4, from the
    shaft.s small mass and flexibility; 5.7e-4 with the shaft 100 times heavier). The modes tagged forward must be the roots w > 0,
    those tagged backward the roots w < 0."""
    p = dict(a=0.15, b=0.25, k_a=1e6, k_b=2e6, m=2.0, Id=0.02, Ip=0.04)
    system = cb.linearise(disk_rotor(**p), "s", damped=False)
    speeds = np.linspace(0.0, 3000.0, 31)
    result = cb.campbell(system, speeds, n_modes=4)
    worst = 0.0
    for i, omega in enumerate(speeds):
        fwd, bwd = closed_form_whirl(omega, **p)
        f = 2 * np.pi * result.frequency_hz[i]
        tags = result.whirl[i]
        if omega > 0:
            got_f = np.sort(f[tags == "forward"])
            got_b = np.sort(f[tags == "backward"])
            assert len(got_f) == 2 and len(got_b) == 2, tags
            worst = max(worst, np.max(np.abs(got_f - fwd) / fwd),
                        np.max(np.abs(got_b - bwd) / bwd))
        else:
            worst = max(worst, np.max(np.abs(np.sort(f) - np.sort(np.r_[fwd, bwd]))
                                      / np.sort(np.r_[fwd, bwd])))
    assert worst < 5e-3
    # the forward tilt branch rises and the backward one falls
    assert result.frequency_hz[-1].max() > 1.5 * result.frequency_hz[0].max()


def test_mac_tracking_follows_each_branch_through_a_crossing_of_curves():
    """Reference: the closed form above for a disk at mid-span (k_C = 0: translation
    sqrt(2 k / m) constant, tilt Id w^2 -+ Ip Omega w - k_R = 0). The forward tilt
    branch starts below the translation pair and crosses it near 133 rad/s; each tracked
    curve must stay on one closed-form branch over all speeds (0.5 %), which ordering by
    frequency would not do."""
    p = dict(a=0.2, b=0.2, k_a=1e6, k_b=1e6, m=2.0, Id=0.1, Ip=0.15)
    system = cb.linearise(disk_rotor(**p), "s", damped=False)
    speeds = np.linspace(0.0, 600.0, 41)
    result = cb.campbell(system, speeds, n_modes=4)
    kR = 2 * 1e6 * 0.2 ** 2                 # k_a a^2 + k_b b^2
    root = np.sqrt((0.15 * speeds) ** 2 + 4 * 0.1 * kR)
    w_t = math.sqrt(2e6 / 2.0)
    branches = np.stack([np.full_like(speeds, w_t), (0.15 * speeds + root) / 0.2,
                         (-0.15 * speeds + root) / 0.2], axis=1)   # translation, F, B
    # the same branches as the roots of the quartic, unordered
    for o, row in zip(speeds, branches):
        fwd, bwd = closed_form_whirl(o, **p)
        assert np.sort(np.r_[fwd, bwd]) == pytest.approx(np.sort(np.r_[row, row[0]]), rel=1e-12)
    w = 2 * np.pi * result.frequency_hz
    for j in range(4):
        k = int(np.argmin(np.abs(branches[-1] - w[-1, j])))
        assert np.max(np.abs(w[:, j] - branches[:, k]) / branches[:, k]) < 5e-3, j
    # a curve that rises above the translation frequency after starting below it, and is
    # tagged forward there
    up = [j for j in range(4) if w[0, j] < w_t < w[-1, j]]
    assert len(up) == 1 and result.whirl[-1, up[0]] == "forward"


def test_crossings_of_constant_frequencies_with_order_lines_are_at_2_pi_f_over_n():
    """Reference: with no gyroscopic terms the natural frequencies f_j do not depend on
    speed, so an order line f = n Omega / 2 pi meets them at Omega = 2 pi f_j / n and a
    fixed line never moves; tolerance 1e-9 relative (both curves straight between the
    speeds, so the interpolation is exact)."""
    p = dict(a=0.15, b=0.25, k_a=1e6, k_b=2e6, m=2.0, Id=0.02, Ip=0.04)
    system = cb.linearise(disk_rotor(**p, gyroscopic=False), "s", damped=False)
    speeds = np.linspace(0.0, 4000.0, 17)
    result = cb.campbell(system, speeds, n_modes=4)
    f0 = result.frequency_hz[0]
    lines = [cb.order_line("1x", 1.0), cb.order_line("3x", 3.0), cb.order_line("0.5x", 0.5),
             cb.Line("fixed", 0.0, 300.0)]
    found = cb.crossings(result, lines)
    for line, n in (("1x", 1.0), ("3x", 3.0), ("0.5x", 0.5)):
        got = sorted(c.speed_rad_per_s for c in found if c.line == line)
        want = sorted(2 * np.pi * f / n for f in f0 if 2 * np.pi * f / n <= speeds[-1])
        assert len(got) == len(want) and len(want) >= 2
        assert np.max(np.abs(np.array(got) - want) / np.array(want)) < 1e-9
    assert not [c for c in found if c.line == "fixed"]


def test_campbell_command_writes_its_files_with_units(tmp_path, capsys):
    """`gears campbell grinder-rigid`: campbell.csv, critical_speeds.csv, campbell.json,
    modes.h5 (units as attributes) and campbell.png; the mesh order's crossings are at
    Omega = 2 pi f / 14 of the curves they cross (to the interpolation's accuracy, 1e-3)."""
    out = tmp_path / "c"
    assert main(["campbell", "grinder-rigid", "-o", str(out), "--points", "11",
                 "--n-modes", "6", "--orders", "2"]) == 0
    err = capsys.readouterr().err
    assert "100%" in err and "critical speeds" in err
    for name in ("campbell.csv", "critical_speeds.csv", "campbell.json", "modes.h5",
                 "campbell.png"):
        assert (out / name).is_file(), name
    rows = list(csv.DictReader((out / "campbell.csv").open()))
    assert len(rows) == 66 and set(rows[0]) == {"speed_rad_per_s", "speed_rpm", "mode",
                                                "frequency_Hz", "damping_ratio", "whirl"}
    summary = json.loads((out / "campbell.json").read_text())
    assert summary["reference_shaft"] == "armature" and summary["max_speed_rad_per_s"] == 1800
    names = [ln["name"] for ln in summary["lines"]]
    assert names == ["1x armature", "1x spindle", "2 f_m = 100 Hz",
                     "bevel mesh (14x armature)", "2x armature"]
    mesh = [c for c in summary["critical_speeds"] if c["line"].startswith("bevel")]
    assert mesh
    for c in mesh:
        assert c["speed_rad_per_s"] == pytest.approx(2 * np.pi * c["frequency_Hz"] / 14,
                                                     rel=1e-9)
    with h5py.File(out / "modes.h5", "r") as f:
        assert f["frequency_Hz"].shape == (11, 6)
        assert f["frequency_Hz"].attrs["unit"] == "Hz"
        assert f["speed_rad_per_s"].attrs["unit"] == "rad/s"
        assert f["mode_shapes"].shape == (11, len(f["dof_names"]), 6)
        assert set(np.unique(f["whirl_code"][()])) <= set(range(len(cb.WHIRL)))


@pytest.mark.parametrize("argv, words", [
    (["nonesuch"], "nonesuch"),
    (["grinder-rigid", "--points", "1"], "--points"),
    (["grinder-rigid", "--max-speed", "-5"], "--max-speed"),
    (["grinder-rigid", "--orders", "2,x"], "--orders"),
    (["grinder-rigid", "--orders", "0"], "--orders"),
    (["grinder-rigid", "--n-modes", "0"], "--n-modes"),
    (["grinder-rigid", "--reference", "axle"], "--reference"),
    (["grinder-rigid", "--modes", "x.h5"], "--modes"),
    (["grinder-rigid", "--mesh", "half"], "--mesh"),
])
def test_campbell_bad_input_exits_2_naming_the_option(argv, words, tmp_path, capsys):
    assert main(["campbell", *argv, "-o", str(tmp_path / "c")]) == 2
    assert words in capsys.readouterr().err
    assert not (tmp_path / "c").exists()


def test_campbell_of_the_coupled_grinder_with_a_modes_file(tmp_path, capsys):
    """`gears campbell grinder --modes tests/data/grinder_modes_h6mm.h5`: the housing's DOFs
    are in the system (116 DOF; the residual flexibility's massless DOFs give infinite
    roots, dropped) and its first elastic mode appears at its own frequency, 724.8 Hz in
    the modes file (README, "Housing modes from CAD"), within 0.1 % (the seats carry the
    rotor; measured 724.7 Hz)."""
    data = Path(__file__).parent / "data" / "grinder_modes_h6mm.h5"
    out = tmp_path / "g"
    assert main(["campbell", "grinder", "--modes", str(data), "-o", str(out), "--points", "3",
                 "--n-modes", "14", "--no-plots"]) == 0
    summary = json.loads((out / "campbell.json").read_text())
    f0 = np.array(summary["frequencies_at_zero_speed_Hz"])
    assert np.min(np.abs(f0 - 724.8)) / 724.8 < 1e-3
    with h5py.File(out / "modes.h5", "r") as f:
        assert len(f["dof_names"]) == 116
        assert cb.WHIRL_CODE["housing"] in f["whirl_code"][()]
    assert not (out / "campbell.png").exists()


def test_the_readme_campbell_command_runs_as_users_run_it(tmp_path):
    """README, "Campbell diagram: `gears campbell`": `./gears campbell jeffcott --orders 2,3
    --points 121` as a subprocess; 1x of the shaft meets the forward whirl at 182.8 rad/s
    (README), to 1e-3, near the scene's sqrt(48 E I / (L^3 m)) ~ 190 rad/s."""
    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "camp"
    run = subprocess.run([str(root / "gears"), "campbell", "jeffcott", "--orders", "2,3",
                          "--points", "121", "-o", str(out)], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    summary = json.loads((out / "campbell.json").read_text())
    first = [c for c in summary["critical_speeds"] if c["line"] == "1x shaft"
             and c["whirl"] == "forward"][0]
    assert first["speed_rad_per_s"] == pytest.approx(182.8, rel=1e-3)


def test_a_torsion_scene_with_the_mesh_open_exits_2_saying_why(tmp_path, capsys):
    assert main(["campbell", "gear-pair", "--mesh", "open", "-o", str(tmp_path / "c")]) == 2
    assert "no oscillating mode with --mesh open" in capsys.readouterr().err


def test_ctrl_c_stops_campbell_at_once_without_half_written_files(tmp_path):
    """SIGINT during the speeds (no time loop to stop between steps): exit 130 at once
    (README, exit codes), and no result file under its final name."""
    import signal
    import sys
    import time

    out = tmp_path / "c"
    proc = subprocess.Popen([sys.executable, "-m", "coupling.cli.main", "campbell",
                             "grinder-rigid", "--points", "100000", "-o", str(out)],
                            cwd=Path(__file__).resolve().parents[1], stderr=subprocess.PIPE,
                            text=True)
    try:
        line = proc.stderr.readline()        # the first line: the work has started
        assert "gears campbell: grinder-rigid" in line
        time.sleep(0.3)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "stopped by SIGINT" in proc.stderr.read()
    assert not (out / "campbell.csv").exists() and not (out / "modes.h5").exists()

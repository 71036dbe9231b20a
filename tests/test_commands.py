"""Every command of the README, run as its users run it: a subprocess of the repository's
`./gears` script on small inputs, its output files opened and their key numbers checked
against something outside the code under test (a closed form, a published value, a
figure the README measured with its mesh named, or an independent model or solver).

One `gears demo --quick` (housing modes at h = 10 mm, computed once into a folder of this
module) feeds the demo's tests, and its modes file is the cache the studies reuse.

Where each README command is run to success (here unless another file is named):

- "The two commands": `gears demo` -> the `demo` fixture and test_demo_quick_*;
  `gears test` -> test_gears_test_passes_pytest_arguments_and_fails_when_nothing_ran.
- "Other commands": `gears scenes`, `gears check grinder-rigid`, `gears check --keys`,
  `gears COMMAND --help` -> tests/test_cli.py; `gears run gear-pair -o out/` and
  `gears run ... --engine python` -> tests/test_native.py::test_cli_run_native_says_which_
  engine_ran (the coupled grinder's run -> the demo here); `gears export run` ->
  tests/test_run_export.py::test_cli_exports_a_run_from_its_folder_and_its_modes_file;
  `gears study modes|calibrate|accuracy|stability` -> test_study_* (`gears study accuracy
  --engine python` -> test_study_accuracy_engine_python_*); `gears study contrast`
  -> tests/test_measure.py::test_contrast_study_end_to_end; `gears measure pickups.csv`
  -> tests/test_measure.py::test_gears_run_writes_pickups_that_gears_measure_reads_back,
  with `--scene` and `--reference-m` -> test_measure_with_a_scene_and_a_reference_level_*;
  `gears compare` -> tests/test_measure.py::test_gears_compare_from_the_command_line;
  `gears bench -o bench/` -> tests/test_native.py::test_gears_bench_quick_writes_the_figures.
- "Housing modes from CAD": `gears modes grinder -o modes.h5`, `mpirun -n 2 ... gears
  modes` and `gears export modes` -> tests/test_modes_export.py::test_grinder_modes_from_
  cad_through_the_cli_to_paraview (and the demo here); `gears modes my_housing.step
  --material ... --n-modes` -> test_modes_of_a_step_bar_*; `--formulation shell
  --thickness` -> test_shell_modes_of_the_nafems_fv12_plate_*; `gears bench modes grinder`
  -> test_bench_modes_*.
"""
from __future__ import annotations

import csv
import json
import math
import re
import shutil
import subprocess
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

from .isolation import run_pvbatch

REPO = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
GRINDER = (REPO / "coupling" / "scene" / "builtin" / "grinder.toml").read_text(encoding="utf-8")
GRINDER_RIGID = (REPO / "coupling" / "scene" / "builtin" / "grinder-rigid.toml").read_text(encoding="utf-8")

# The grinder (docs/grinder.md): bevel pair, motor, losses, inertias [SI].
R_P, R_G, B0, K_MESH, E_PITCH = 0.007, 0.0175, 0.29e-3, 680000.0, 50e-6
T_S, OMEGA_0, F_MAINS = 0.8, 1500.0, 50.0
BRUSH, FAN = 1.0e-5, 7.5e-8
SHAFT_IP_PER_M = 7850.0 * math.pi * 0.010 ** 4 / 32          # rho J of a 10 mm shaft [kg m]
J_ARMATURE = 2.0e-6 + 6.0e-5 + 6.0e-6 + 2.5e-7 + SHAFT_IP_PER_M * 0.155   # [kg m^2]
# The quick demo's settings (coupling/cli/demo.py QUICK_DEMO, documented in its --help).
QUICK_T_END, QUICK_DT, QUICK_SAMPLE, QUICK_STATE = 0.2, 1e-5, 2e-5, 1e-4
QUICK_ZOOM, QUICK_FRAME = (0.16, 0.2), 1e-3
# README, "Housing modes from CAD": the grinder housing at h = 10 mm, modes 7-14 [Hz], and
# its total mass [kg] (0.751: polyamide motor housing, aluminium gear head, 0.35 kg stator).
README_MODES_10MM = np.array([732.9, 740.7, 981.0, 982.4, 1593.6, 1651.2, 1691.8, 1697.6])
README_MODES_4MM = np.array([723.4, 732.4, 923.3, 923.5])     # modes 7-10, the finest mesh
README_TOTAL_MASS = 0.751
# Everything a run of the coupled grinder writes (README, "Outputs of a run").
DEMO_PLOTS = {"speeds.png", "bevel_S.png", "bevel_S_zoom.png", "bevel_impact_force.png",
              "bevel_impact_force_zoom.png", "bevel_pinion_acceleration_zoom.png",
              "housing_accelerometer_accel.png", "housing_accelerometer_accel_zoom.png",
              "housing_accelerometer_spectrum.png"} | {
    f"bearing_{b}_axial_e.png" for b in ("armature-rear", "armature-front", "spindle-upper",
                                         "spindle-lower")}
# The start-up sweeps the armature's speed: its order tracking (README, "Order tracking").
ORDER_PLOTS = {"order_cuts.png", "orders_bevel_impact_force_N.png", "orders_bevel_S_m.png"} | {
    f"orders_housing_accelerometer_accel_{d}_m_per_s2.png" for d in "xyz"}
# The housed run's ERP and its surface in ParaView (README, "Equivalent radiated power").
ERP_FILES = {"erp.png", "erp.csv", "erp_bands.csv", "erp_speed.csv", "erp.h5",
             "erp_density.xdmf", "erp_density.h5", "run_housing_surface.xdmf",
             "run_housing_surface.h5"}
DEMO_FILES = DEMO_PLOTS | ORDER_PLOTS | ERP_FILES | {
    "summary.json", "result.h5", "run_housing.xdmf", "run_housing.h5", "run_shafts.xdmf",
    "run_shafts.h5", "housing-modes.h5", "order_cuts.csv", "orders.h5"}


def gears(*args, cwd=None, timeout=900) -> subprocess.CompletedProcess:
    """`./gears ARGS` as a user types it (the bootstrap script, then the CLI)."""
    return subprocess.run([str(REPO / "gears"), *map(str, args)], cwd=cwd or REPO,
                          capture_output=True, text=True, timeout=timeout)


def ok(done: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-5000:]
    return done


def replaced(text: str, *pairs) -> str:
    """``text`` with each (regex, replacement) applied exactly once."""
    for pattern, new in pairs:
        text, n = re.subn(pattern, new, text, flags=re.M)
        assert n == 1, pattern
    return text


def quick_grinder_scene(path: Path, modes_file: Path, t_end: float) -> Path:
    """The grinder scene with the quick demo's housing (h = 10 mm, 20 modes), its modes
    cached in ``modes_file``, cut to ``t_end`` [s]."""
    text = replaced(GRINDER,
                    (r"^mesh_size_m = 0\.006$", "mesh_size_m = 0.010"),
                    (r"^n_modes = 30 .*$", "n_modes = 20"),
                    (r'^cad = "builtin:grinder".*$',
                     f'cad = "builtin:grinder"\nmodes_file = "{modes_file}"'),
                    (r"^t_end_s = 2\.0$", f"t_end_s = {t_end!r}"))
    path.write_text(text, encoding="utf-8")
    return path


def signals(path: Path) -> dict:
    with h5py.File(path) as f:
        out = {k: f[k][()] for k in f if isinstance(f[k], h5py.Dataset)}
        out["attrs"] = dict(f.attrs)
        if "state" in f:
            out["state"] = {k: f["state"][k][()] for k in f["state"]}
    return out


def window(sig: dict, t_end: float, name: str) -> np.ndarray:
    return sig[name][sig["time_s"] <= t_end + 1e-12]


def need_paraview():
    for tool in ("pvbatch", "xvfb-run"):
        if shutil.which(tool) is None:
            pytest.fail(f"{tool} is missing: ./gears test installs ParaView and xvfb")


# ------------------------------------------------------------------------------ demo
@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """`gears demo --quick -o DIR` twice: the first call computes the housing modes into
    DIR, the second finds them current and reuses them."""
    out = tmp_path_factory.mktemp("demo") / "demo"
    first = ok(gears("demo", "--quick", "-o", out))
    modes = out / "housing-modes.h5"
    written = modes.stat().st_mtime_ns
    second = ok(gears("demo", "--quick", "-o", out))
    return {"out": out, "first": first.stderr, "second": second.stderr,
            "modes": modes, "modes_rewritten": modes.stat().st_mtime_ns != written,
            "summary": json.loads((out / "summary.json").read_text()),
            "signals": signals(out / "result.h5")}


def test_demo_quick_says_it_is_the_quick_form_and_reuses_its_cached_modes(demo):
    """Both calls exit 0 and say they are the quick form; the first computes the housing
    modes ("there is no modes file yet"), the second reuses them without rewriting the
    file."""
    for err in (demo["first"], demo["second"]):
        assert "gears demo --quick: the quick form" in err
        assert "gears demo --quick (the quick form):" in err
    assert f"computing housing modes into {demo['modes']}: there is no modes file yet" \
        in demo["first"]
    assert "computing housing modes" not in demo["second"]
    assert f"housing modes from the cache {demo['modes']} (current: not recomputed)" \
        in demo["second"]
    assert not demo["modes_rewritten"]


def test_demo_quick_writes_every_output_of_the_demo(demo):
    """All of the demo's outputs (README, "Outputs of a run"): summary.json, result.h5, the
    paper's plots (S with the +-B0 levels, full and zoomed; impact force, full and zoomed;
    the pinion's acceleration; each bearing's axial displacement; the shaft speeds; the
    housing's acceleration, zoomed, and its spectrum) and the two ParaView files, all
    named in the printout. Each plot is a real picture: 880 x 396 pixels (8 x 3.6 in at
    110 dpi) whose pixels are not all alike."""
    import matplotlib.image as mpimg

    out = demo["out"]
    names = {p.name for p in out.iterdir()}
    assert DEMO_FILES <= names, DEMO_FILES - names
    assert {n for n in names if n.endswith(".png")} == DEMO_PLOTS | ORDER_PLOTS | {"erp.png"}
    listing = demo["second"].split("files in", 1)[1]
    for name in DEMO_FILES - {"housing-modes.h5", "run_housing.h5", "run_shafts.h5",
                              "order_cuts.csv", "erp_density.h5", "run_housing_surface.h5"}:
        assert name in listing, name
    for name in sorted(DEMO_PLOTS):
        image = mpimg.imread(out / name)
        assert image.shape[:2] == (396, 880), name
        assert image[..., :3].std() > 0.02, name
    for name in sorted(ORDER_PLOTS):
        assert mpimg.imread(out / name)[..., :3].std() > 0.02, name


def test_demo_quick_housing_modes_are_the_readme_figures_at_10mm(demo):
    """The housing modes the quick demo computes from the built-in CAD at h = 10 mm, pinned
    to the README's measured figures at that mesh ("Housing modes from CAD"): modes 7-14
    within 1e-3 (the README gives 0.1 Hz; measured within 1e-4), six rigid-body modes
    first, the total mass 0.751 kg within 1e-3 kg, the four seats and the accelerometer
    of the scene (docs/grinder.md)."""
    from housing.modes_file import read_modes

    data = read_modes(demo["modes"])
    assert data.provenance["mesh_size_m"] == 0.010
    assert data.n_modes == 20 and data.n_rigid_modes == 6
    np.testing.assert_array_equal(data.frequencies_hz[:6], 0.0)
    np.testing.assert_allclose(data.frequencies_hz[6:14], README_MODES_10MM, rtol=1e-3)
    assert data.total_mass_kg == pytest.approx(README_TOTAL_MASS, abs=1e-3)
    assert data.seat_names == ("armature-rear", "armature-front", "spindle-upper",
                               "spindle-lower")
    assert data.sensor_names == ("accelerometer",)


def test_demo_quick_steps_samples_and_energy_follow_its_settings(demo):
    """summary.json and result.h5 of the quick demo: t_end / dt = 0.2 s / 10 us = 20000
    steps, none halved; samples every 2e-5 s from 0 to 0.2 s (10001), states every 1e-4 s
    (2001); the native engine; and the energy balance closed within 1e-3 of the energy
    scale (docs/numerics.md, "Energy audit": bounded for undamped contact under average
    acceleration; the README's 2 s demo: 3.6e-4; measured here 3.5e-4)."""
    s, sig = demo["summary"], demo["signals"]
    assert s["status"] == "ok" and s["engine"] == "native" and s["coupling"] == "condensed"
    assert s["t_end_s"] == QUICK_T_END and s["dt_s"] == QUICK_DT
    assert s["steps"] == round(QUICK_T_END / QUICK_DT) and s["halvings"] == 0
    n = round(QUICK_T_END / QUICK_SAMPLE) + 1
    np.testing.assert_allclose(sig["time_s"], np.arange(n) * QUICK_SAMPLE, rtol=0, atol=1e-12)
    m = round(QUICK_T_END / QUICK_STATE) + 1
    np.testing.assert_allclose(sig["state"]["time_s"], np.arange(m) * QUICK_STATE, atol=1e-12)
    assert 0 < s["energy_residual"] < 1e-3


def test_demo_quick_summary_figures_are_those_of_its_result_file(demo):
    """The summary's figures recomputed from result.h5 by their README definitions
    ("Outputs of a run"; the steady window, the last 0.5 s, is the whole 0.2 s run here):
    peak and steady |impact force|, max |S|, the largest lateral |(a_y, a_z)| at the
    accelerometer, the final speeds (to 1e-12), and the impact counts as the onsets of
    forward and reverse contact in the contact-state signal."""
    s, sig = demo["summary"], demo["signals"]
    force = np.abs(sig["bevel_impact_force_N"])
    assert s["peak_impact_force_N"] == pytest.approx(force.max(), rel=1e-12)
    assert s["steady_impact_force_N"] == pytest.approx(force.max(), rel=1e-12)
    assert s["max_abs_S_m"] == pytest.approx(np.abs(sig["bevel_S_m"]).max(), rel=1e-12)
    lateral = np.hypot(sig["housing_accelerometer_accel_y_m_per_s2"],
                       sig["housing_accelerometer_accel_z_m_per_s2"])
    assert s["max_housing_accel_mps2"] == pytest.approx(lateral.max(), rel=1e-12)
    for shaft in ("armature", "spindle"):
        assert s[f"final_speed_{shaft}_rad_per_s"] == pytest.approx(
            sig[f"speed_{shaft}_rad_per_s"][-1], rel=1e-12)
    state = sig["bevel_contact_state"]
    assert s["forward_impacts"] == np.sum((state[1:] == 1) & (state[:-1] != 1)) > 0
    assert s["reverse_impacts"] == np.sum((state[1:] == -1) & (state[:-1] != -1)) > 0


def test_demo_quick_free_flight_follows_the_rigid_armature_start_up(demo):
    """Before the teeth first touch, the armature turns alone: J theta'' = T_m - brush w -
    fan w^2 with the motor law T_m = T_s (1 - w / w_0) (1 - cos(4 pi f_m t)) (paper Eq. 1,
    docs/grinder.md "Motor and losses"), J the sum of the armature's disks and its shaft
    (docs/grinder.md), from rest. Reference: that one-DOF ODE by solve_ivp (rtol 1e-12).
    - The recorded armature speed follows it within 1e-3 of the speed at first contact
      (measured 5e-5: the shaft's torsional flexibility);
    - the spindle stands still (|w| < 1e-9 rad/s);
    - the first contact is forward, when r_p theta + E_p(theta) (E_p = e theta / 2 pi, the
      paper's pitch error) reaches the recorded forward backlash B_f, within 1e-3 of that
      time (measured 1e-4)."""
    from scipy.integrate import solve_ivp

    sig = demo["signals"]
    t, w_a = sig["time_s"], sig["speed_armature_rad_per_s"]
    state = sig["bevel_contact_state"]
    first = int(np.flatnonzero(state != 0)[0])
    assert state[first] == 1

    def rhs(time, y):
        w = y[1]
        torque = T_S * (1 - w / OMEGA_0) * (1 - math.cos(4 * math.pi * F_MAINS * time))
        return [w, (torque - BRUSH * w - FAN * w * w) / J_ARMATURE]

    free = solve_ivp(rhs, (0.0, t[first - 1]), [0.0, 0.0], t_eval=t[:first], method="DOP853",
                     rtol=1e-12, atol=1e-15)
    w_ref = free.y[1]
    assert np.max(np.abs(w_a[:first] - w_ref)) < 1e-3 * w_ref[-1]
    assert np.max(np.abs(sig["speed_spindle_rad_per_s"][:first])) < 1e-9
    gap = sig["bevel_S_m"] - sig["bevel_backlash_forward_m"]        # < 0 before contact
    j = first - 1
    t_touch = t[j] - gap[j] * (t[j + 1] - t[j]) / (gap[j + 1] - gap[j])
    B_f = sig["bevel_backlash_forward_m"][j]

    def touch(time, y):
        return R_P * y[0] + E_PITCH * y[0] / (2 * math.pi) - B_f
    touch.terminal = True
    ref = solve_ivp(rhs, (0.0, 0.02), [0.0, 0.0], events=touch, rtol=1e-12, atol=1e-15)
    assert t_touch == pytest.approx(ref.t_events[0][0], rel=1e-3)


def test_demo_quick_contact_force_is_the_papers_linear_spring(demo):
    """Paper Eq. 9 with C_g = 0 (docs/grinder.md): the recorded impact force is
    k (S - B_f) in forward contact, -k (-S - B_r) in reverse contact and 0 in free flight,
    k = 680,000 N/m, within 1e-9 of the peak force; the damping force is zero."""
    sig = demo["signals"]
    S, F, state = sig["bevel_S_m"], sig["bevel_impact_force_N"], sig["bevel_contact_state"]
    expected = np.where(state == 1, K_MESH * (S - sig["bevel_backlash_forward_m"]),
                        np.where(state == -1, -K_MESH * (-S - sig["bevel_backlash_reverse_m"]),
                                 0.0))
    assert np.max(np.abs(F - expected)) < 1e-9 * np.max(np.abs(F))
    assert np.all(sig["bevel_damping_force_N"] == 0.0)
    assert np.all(F[state == 1] > 0) and np.all(F[state == -1] < 0)


def test_demo_quick_speeds_integrate_to_the_relative_displacement(demo):
    """Kinematics of the mesh over the whole run: S = r_p theta_p - r_g theta_g + E_p -
    E_g (paper Eq. 4), the angles the integrals of the recorded speeds (trapezoids) and the
    radii those of result.h5 (7 and 17.5 mm, docs/grinder.md). With the pitch errors left
    out (each within e = 50 um) and the shafts' torsional twist between the speed's node
    and the mesh (the 2 N m mesh torque twists 90 mm of the 10 mm armature by 2.4 mrad,
    17 um at r_p), |S - (r_p theta_p - r_g theta_g)| <= 2 e + 0.1 B0 = 129 um (measured
    52 um), where 1 % of either speed would be 1 mm."""
    from scipy.integrate import cumulative_trapezoid

    sig = demo["signals"]
    t, a = sig["time_s"], sig["attrs"]
    assert a["bevel_pinion_radius_m"] == R_P and a["bevel_gear_radius_m"] == R_G
    theta_p = cumulative_trapezoid(sig["speed_armature_rad_per_s"], t, initial=0.0)
    theta_g = cumulative_trapezoid(sig["speed_spindle_rad_per_s"], t, initial=0.0)
    assert R_P * theta_p[-1] > 0.5                       # the pinion rolled half a metre
    kinematic = R_P * theta_p - R_G * theta_g
    assert np.max(np.abs(sig["bevel_S_m"] - kinematic)) < 2 * E_PITCH + 0.1 * B0


def test_demo_quick_paraview_frames_are_the_modal_superposition(demo, tmp_path):
    """The ParaView files of the run: run_housing.xdmf holds the housing mesh of the modes
    file, 41 frames at 0.16 + k 1 ms (the zoom window every 1 ms); ParaView (pvbatch
    under xvfb-run) opens it with those time values, and at t = 0.2 s its largest
    |displacement_m| is that of sum_i phi_i q_i(0.2 s) from the stored state (1e-6, float32
    shapes); run_shafts.xdmf has one line per beam element, 7 + 5 as `gears check` counts
    (docs/grinder.md's stations)."""
    import meshio

    from housing.modes_file import read_modes

    need_paraview()
    out, sig = demo["out"], demo["signals"]
    modes = read_modes(demo["modes"])
    frames = QUICK_ZOOM[0] + QUICK_FRAME * np.arange(41)
    with meshio.xdmf.TimeSeriesReader(str(out / "run_housing.xdmf")) as reader:
        points, cells = reader.read_points_cells()
        assert reader.num_steps == 41
    np.testing.assert_allclose(points, modes.points, rtol=1e-6)
    assert len(cells[0].data) == len(modes.cells)
    with meshio.xdmf.TimeSeriesReader(str(out / "run_shafts.xdmf")) as reader:
        points, cells = reader.read_points_cells()
    assert len(points) == 8 + 6 and cells[0].type == "line" and len(cells[0].data) == 7 + 5

    png = tmp_path / "last.png"
    done = run_pvbatch(str(HERE / "paraview_shot.py"),
                           str(out / "run_housing.xdmf"), repr(QUICK_T_END), str(png),
                           "displacement_m")
    shown = dict(line.split(" ", 1) for line in done.stdout.splitlines() if " " in line)
    assert "magnitude_range" in shown, done.stdout + done.stderr[-2000:]
    np.testing.assert_allclose([float(x) for x in shown["times"].split()], frames, atol=1e-12)
    names = [n.decode() if isinstance(n, bytes) else str(n) for n in sig["state"]["dof_names"]]
    q = sig["state"]["q"][-1]
    u = np.tensordot(q[[names.index(f"housing.q{i}") for i in range(modes.n_modes)]],
                     modes.mode_shapes, axes=(0, 0))
    assert float(shown["magnitude_range"].split()[1]) == pytest.approx(
        np.linalg.norm(u, axis=1).max(), rel=1e-6)


# ----------------------------------------------------------------------------- studies
def test_study_modes_reuses_the_cached_modes_and_its_reference_case_is_the_demo(demo,
                                                                                tmp_path):
    """`gears study modes SCENE --counts 12,20 --t-end 0.02 --window 0.02` on the grinder
    with the quick demo's housing. Its modes file (housing-modes-20.h5 in the output
    folder, as a previous study leaves it; here the demo's own) is current and reused.
    - Four cases (12 and 20 modes, residual flexibility on and off); the 12-mode case keeps
      modes up to mode 12, 1651.2 Hz at h = 10 mm (README, "Housing modes from CAD"; 1e-4).
    - The reference (20 modes with the residual flexibility) is the demo's own model, run
      by the study's engine (the default, native, as the demo's) in another process: its
      peak impact force, lateral housing acceleration and front bearing force over the
      first 20 ms are the demo's within 1e-9 (1e-9 also holds across engines: README,
      "The compiled engine"); its deviations are 0 and every other case's are
      (case - reference) / reference."""
    out = tmp_path / "study"
    out.mkdir()
    shutil.copy(demo["modes"], out / "housing-modes-20.h5")
    scene = quick_grinder_scene(tmp_path / "grinder-10mm.toml", demo["modes"], 2.0)
    done = ok(gears("study", "modes", scene, "--counts", "12,20", "--t-end", "0.02",
                    "--window", "0.02", "-o", out))
    assert "computing housing modes" not in done.stderr
    study = json.loads((out / "mode_study.json").read_text())
    cases = {(c["n_modes"], c["residual_flexibility"]): c for c in study["cases"]}
    assert set(cases) == {(12, True), (20, True), (12, False), (20, False)}
    assert all(c["status"] == "ok" for c in cases.values())
    assert cases[(12, True)]["f_max_Hz"] == pytest.approx(README_MODES_10MM[5], rel=1e-4)
    ref = cases[(20, True)]
    sig, t_end = demo["signals"], 0.02
    front = np.hypot(window(sig, t_end, "bearing_armature-front_radial2_N"),
                     window(sig, t_end, "bearing_armature-front_radial3_N")).max()
    lateral = np.hypot(window(sig, t_end, "housing_accelerometer_accel_y_m_per_s2"),
                       window(sig, t_end, "housing_accelerometer_accel_z_m_per_s2")).max()
    assert ref["bevel_impact_force_max_N"] == pytest.approx(
        window(sig, t_end, "bevel_impact_force_N").max(), rel=1e-9)
    assert ref["housing_lateral_accel_max_mps2"] == pytest.approx(lateral, rel=1e-9)
    assert ref["bearing_armature-front_radial_max_N"] == pytest.approx(front, rel=1e-9)
    for c in cases.values():
        for k, dev in c["relative_to_reference"].items():
            assert dev == pytest.approx((c[k] - ref[k]) / ref[k], rel=1e-12, abs=1e-15)
    assert all(v == 0.0 for v in ref["relative_to_reference"].values())
    table = (out / "mode_study.md").read_text().splitlines()
    assert sum(line.startswith(("| 12 |", "| 20 |")) for line in table) == 4


def test_study_calibrate_scores_against_the_paper_and_reruns_the_scene(demo, tmp_path):
    """`gears study calibrate SCENE --stall-torques 0.6,0.8 --loss fan --coefficients 7.5e-8`
    on the grinder with the quick demo's housing (its cached modes reused), 30 ms.
    - Each case's score is ln(peak / 240 N)^2 + ln(steady / 30 N)^2 (the paper's figures,
      docs/grinder.md; 1e-12) and the cases are ranked by it, the best first, one row each
      in calibration.md.
    - The case T_s = 0.8 N m, fan 7.5e-8 N m s^2 is the scene itself: its peak and steady
      impact force, housing acceleration and final speeds are the demo's over the same
      30 ms (the study's default engine, native, in a worker process, as the demo; 1e-9,
      which holds across engines too: README "The compiled engine").
    - The weaker motor (T_s = 0.6 N m) drives the teeth together less hard: a lower peak
      (measured 282 against 301 N)."""
    t_end = 0.03
    scene = quick_grinder_scene(tmp_path / "grinder-10mm.toml", demo["modes"], t_end)
    out = tmp_path / "calibrate"
    done = ok(gears("study", "calibrate", scene, "--stall-torques", "0.6,0.8", "--loss", "fan",
                    "--coefficients", "7.5e-8", "--workers", "1", "-o", out))
    assert "computing housing modes" not in done.stderr
    study = json.loads((out / "calibration.json").read_text())
    cases = study["cases"]
    assert study["parameters"] == ["motor.stall_torque_Nm", "losses[fan].coefficient"]
    assert sorted(c["stall_torque_Nm"] for c in cases) == [0.6, 0.8]
    for c in cases:
        score = (math.log(c["peak_impact_force_N"] / 240.0) ** 2
                 + math.log(c["steady_impact_force_N"] / 30.0) ** 2)
        assert c["score"] == pytest.approx(score, rel=1e-12)
    assert [c["score"] for c in cases] == sorted(c["score"] for c in cases)
    assert study["best"] == cases[0]
    rows = [r for r in (out / "calibration.md").read_text().splitlines() if r.startswith("| 0.")]
    assert len(rows) == 2
    scene_case = next(c for c in cases if c["stall_torque_Nm"] == T_S)
    sig = demo["signals"]
    force = window(sig, t_end, "bevel_impact_force_N")
    assert scene_case["peak_impact_force_N"] == pytest.approx(np.abs(force).max(), rel=1e-9)
    assert scene_case["steady_impact_force_N"] == pytest.approx(np.abs(force).max(), rel=1e-9)
    lateral = np.hypot(window(sig, t_end, "housing_accelerometer_accel_y_m_per_s2"),
                       window(sig, t_end, "housing_accelerometer_accel_z_m_per_s2")).max()
    assert scene_case["max_housing_accel_mps2"] == pytest.approx(lateral, rel=1e-9)
    for shaft in ("armature", "spindle"):
        assert scene_case["final_speeds_rad_per_s"][f"speed_{shaft}_rad_per_s"] == \
            pytest.approx(window(sig, t_end, f"speed_{shaft}_rad_per_s")[-1], rel=1e-9)
    weak = next(c for c in cases if c["stall_torque_Nm"] == 0.6)
    assert weak["peak_impact_force_N"] < 0.97 * scene_case["peak_impact_force_N"]


def test_study_accuracy_of_the_clearance_oscillator_by_the_command(tmp_path):
    """`gears study accuracy clearance --quick --schemes newmark,newmark-events`: the
    clearance oscillator against its exact piecewise solution (docs/validation.md,
    "Clearance (backlash) oscillator"). report.md, results.csv and both plots are written;
    the CSV has the two schemes and solve_ivp; every run covers the same t_end (whole steps
    and a shorter last one: (steps - 1) dt < t_end <= steps dt); the observed order
    (least-squares slope of log S error against log dt, from the CSV) is 2 within 0.1 with
    the switches located (docs/numerics.md, "Contact events": second order restored;
    measured 1.97) and below 1.75 for plain Newmark (the force jump at contact onset drops
    a fixed step below second order; measured 1.50), as report.md prints them; solve_ivp at
    rtol 1e-8 is within 1e-6 B0 of the exact S (measured 1.2e-7)."""
    out = tmp_path / "accuracy"
    ok(gears("study", "accuracy", "clearance", "--quick", "--schemes", "newmark,newmark-events",
             "-o", out))
    for name in ("report.md", "results.csv", "work_precision.png", "convergence.png"):
        assert (out / name).stat().st_size > 0, name
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert {r["scene"] for r in rows} == {"clearance"}
    assert {r["scheme"] for r in rows} == {"newmark", "newmark-events", "solve_ivp-DOP853"}
    stepped = [r for r in rows if r["scheme"] != "solve_ivp-DOP853"]
    assert all(r["status"] == "ok" for r in stepped)
    # Whole steps of dt and one shorter last step: (steps - 1) dt < t_end <= steps dt, the
    # same t_end for every run.
    assert max((int(r["steps"]) - 1) * float(r["dt"]) for r in stepped) \
        < min(int(r["steps"]) * float(r["dt"]) for r in stepped)

    def order(scheme):
        pts = [(float(r["dt"]), float(r["err_S_over_B0"])) for r in stepped
               if r["scheme"] == scheme]
        return float(np.polyfit(*np.log(np.array(pts)).T, 1)[0])
    assert order("newmark-events") == pytest.approx(2.0, abs=0.1)
    assert order("newmark") < 1.75
    report = (out / "report.md").read_text()
    assert (f"newmark {order('newmark'):.2f}, newmark-events {order('newmark-events'):.2f}"
            in report)
    ivp = next(r for r in rows if r["scheme"] == "solve_ivp-DOP853" and float(r["dt"]) == 1e-8)
    assert float(ivp["err_S_over_B0"]) < 1e-6


def test_study_accuracy_engine_python_against_the_default_native_by_the_command(tmp_path):
    """`gears study accuracy clearance --quick --schemes newmark-events` on the default
    engine (native) and with `--engine python` (README, "Time-stepping schemes: accuracy
    and stability"): the CSV says which engine ran each scheme, the same runs (dt, steps)
    and the same errors against the exact clearance solution within 1e-9 B0 (the engines
    agree to round-off: README, "The compiled engine"); report.md says what its wall
    times measure."""
    runs = {}
    for engine, extra in (("native", ()), ("python", ("--engine", "python"))):
        out = tmp_path / engine
        ok(gears("study", "accuracy", "clearance", "--quick", "--schemes", "newmark-events",
                 *extra, "-o", out))
        with open(out / "results.csv") as f:
            runs[engine] = [r for r in csv.DictReader(f) if r["scheme"] == "newmark-events"]
        assert {r["engine"] for r in runs[engine]} == {engine}
        assert f"{engine} engine" in (out / "report.md").read_text().lower()
    native, python = runs["native"], runs["python"]
    assert [(r["dt"], r["steps"]) for r in native] == [(r["dt"], r["steps"]) for r in python]
    for a, b in zip(native, python):
        assert abs(float(a["err_S_over_B0"]) - float(b["err_S_over_B0"])) < 1e-9


def test_study_stability_of_chosen_cases_and_schemes_by_the_command(tmp_path):
    """`gears study stability --quick --schemes newmark,newmark-events --cases gear-pair,
    backlash-never-touches,housing-kb-1e9`: 8 runs (each case with each scheme, the housed
    case also with the fixed-point and Aitken exchanges under Newmark).
    - A backlash the teeth never close (B0 = 1 m, undriven, undamped): free rotation, no
      contact force, energy kept to 1e-12, t_end / dt steps.
    - k_b = 1e9 N/m on a 1 g, 1e7 N/m seat with a 1 kg disk at dt = 10 us: the plain
      exchange fails clearly, its seat-motion error growing per exchange by the closed
      form of Newmark's two flexibilities (docs/numerics.md, "Rotor-housing coupling"):
      k_b [m_r / (beta dt^2)] / [k_b + m_r / (beta dt^2)] / [k_h + m_h / (beta dt^2)] =
      19.51 (as printed, 3 digits); Aitken and the condensed coupling are ok.
    - stability.md says "8 runs: 7 ok, 1 failed clearly, 0 defects".
    A case name that does not exist is refused (exit 2) naming the valid ones."""
    out = tmp_path / "stability"
    ok(gears("study", "stability", "--quick", "--schemes", "newmark,newmark-events", "--cases",
             "gear-pair,backlash-never-touches,housing-kb-1e9", "-o", out))
    with open(out / "stability.csv") as f:
        rows = list(csv.DictReader(f))
    runs = {(r["case"], r["scheme"], r["coupling"]): r for r in rows}
    assert len(rows) == len(runs) == 8
    assert set(runs) == {("gear-pair", "newmark", "-"), ("gear-pair", "newmark-events", "-"),
                         ("backlash-never-touches", "newmark", "-"),
                         ("backlash-never-touches", "newmark-events", "-"),
                         ("housing-kb-1e9", "newmark", "condensed"),
                         ("housing-kb-1e9", "newmark-events", "condensed"),
                         ("housing-kb-1e9", "newmark", "fixed-point"),
                         ("housing-kb-1e9", "newmark", "aitken")}
    for scheme in ("newmark", "newmark-events"):
        r = runs[("backlash-never-touches", scheme, "-")]
        assert r["outcome"] == "ok" and float(r["max_contact_force_N"]) == 0.0
        assert int(r["state_changes"]) == 0 and abs(float(r["energy_residual"])) < 1e-12
        assert int(r["steps"]) == round(float(r["t_end_s"]) / float(r["dt_s"]))
    failed = runs[("housing-kb-1e9", "newmark", "fixed-point")]
    assert failed["outcome"] == "failed-clearly"
    beta, dt, k_b, m_r, m_h, k_h = 0.25, 1e-5, 1e9, 1.0, 1e-3, 1e7
    rotor = m_r / (beta * dt * dt)
    growth = k_b * rotor / (k_b + rotor) / (k_h + m_h / (beta * dt * dt))
    printed = float(re.search(r"growing x([0-9.]+) per exchange", failed["message"]).group(1))
    assert printed == pytest.approx(growth, rel=3e-3)
    for coupling in ("condensed", "aitken"):
        assert runs[("housing-kb-1e9", "newmark", coupling)]["outcome"] == "ok"
    assert "8 runs: 7 ok, 1 failed clearly, 0 defects" in (out / "stability.md").read_text()

    bad = gears("study", "stability", "--quick", "--cases", "no-such-case", "-o", tmp_path / "x")
    assert bad.returncode == 2
    assert "--cases: expected comma-separated names among gear-pair," in bad.stderr
    assert not (tmp_path / "x").exists()


# ------------------------------------------------------------------------ housing modes
def test_bench_modes_slepc_and_scipy_agree_on_the_grinder_housing(tmp_path):
    """`gears bench modes grinder --mesh-size 0.02 --n-modes 10 --repeats 1`: the same K
    and M by SLEPc and by scipy's eigsh (an eigensolver outside GEARS). bench_modes.json
    has both frequency lists: the six rigid-body modes within 0.01 Hz of 0, the elastic
    ones agreeing to 1e-8 (measured 5e-12; the README's at 6 mm: 2.9e-11), as reported,
    and above the converged values of the finest mesh (h = 4 mm, README "Housing modes from
    CAD"): P2 elements are upper bounds (Rayleigh-Ritz)."""
    out = tmp_path / "bench"
    done = ok(gears("bench", "modes", "grinder", "--mesh-size", "0.02", "--n-modes", "10",
                    "--repeats", "1", "-o", out))
    assert "eigsh/SLEPc time ratio" in done.stderr
    r = json.loads((out / "bench_modes.json").read_text())
    assert r["scene"] == "grinder" and r["mesh_size_m"] == 0.02 and r["n_modes"] == 10
    slepc, eigsh = np.array(r["frequencies_hz_slepc"]), np.array(r["frequencies_hz_eigsh"])
    assert len(slepc) == len(eigsh) == 10
    assert np.all(np.abs(slepc[:6]) < 0.01) and np.all(np.abs(eigsh[:6]) < 0.01)
    diff = np.max(np.abs(slepc[6:] - eigsh[6:]) / eigsh[6:])
    assert diff == pytest.approx(r["max_rel_freq_diff"], rel=1e-9, abs=1e-15)
    assert diff < 1e-8
    assert np.all(slepc[6:10] > README_MODES_4MM)
    assert r["slepc_s"] > 0 and r["eigsh_s"] > 0 and r["dofs"] > 10000


def write_bar_step(path: Path, L: float, b: float, t: float) -> Path:
    """An L x b x t box [m] written by gmsh's OpenCASCADE kernel as STEP in millimetres."""
    import gmsh

    from housing.gmsh_session import gmsh_session

    with gmsh_session():
        gmsh.model.add("bar")
        gmsh.option.setString("Geometry.OCCTargetUnit", "MM")
        gmsh.model.occ.addBox(0, 0, 0, 1e3 * L, 1e3 * b, 1e3 * t)
        gmsh.model.occ.synchronize()
        gmsh.write(str(path))
    return path


def test_modes_of_a_step_bar_with_material_match_euler_bernoulli(tmp_path):
    """`gears modes bar.step --material 71e9,0.33,2700 --n-modes 9 --mesh-size 0.005` on an
    aluminium bar 0.5 m x 10 mm (y) x 5 mm (z), a STEP file in mm as CAD tools write it:
    free-free, six rigid-body modes, the mass rho L b t = 0.0675 kg (1e-9), and the first
    bending modes against Euler-Bernoulli free-free (docs/validation.md, "Beams and
    shafts": beta L = 4.7300, 7.8532): first in z (105.40 Hz), first in y (210.80 Hz),
    second in z (290.6 Hz), each within 0.3 % (measured -0.03, -0.14, -0.09 %; shear and
    rotary inertia lower them by at most 0.15 % at L/b = 50), told apart by the direction
    of their motion (> 90 % of it in z or y). The printed table is the file's."""
    from housing.modes_file import read_modes

    L, b, t, E, nu, rho = 0.5, 0.010, 0.005, 71e9, 0.33, 2700.0
    cad = write_bar_step(tmp_path / "bar.step", L, b, t)
    out = tmp_path / "bar-modes.h5"
    done = ok(gears("modes", cad, "--material", f"{E:g},{nu:g},{rho:g}", "--n-modes", "9",
                    "--mesh-size", "0.005", "-o", out))
    data = read_modes(out)
    assert data.n_modes == 9 and data.n_rigid_modes == 6
    assert data.total_mass_kg == pytest.approx(rho * L * b * t, rel=1e-9)
    s = data.mode_shapes[6:]
    share = (s ** 2).sum(axis=1) / (s ** 2).sum(axis=(1, 2))[:, None]      # (mode, x/y/z)

    def euler_bernoulli(beta_L, I):
        return beta_L ** 2 * math.sqrt(E * I / (rho * b * t * L ** 4)) / (2 * math.pi)
    I_z, I_y = b * t ** 3 / 12, t * b ** 3 / 12
    expected = [(euler_bernoulli(4.7300, I_z), 2), (euler_bernoulli(4.7300, I_y), 1),
                (euler_bernoulli(7.8532, I_z), 2)]
    for k, (f_ref, axis) in enumerate(expected):
        assert share[k, axis] > 0.9, (k, share[k])
        assert data.frequencies_hz[6 + k] == pytest.approx(f_ref, rel=3e-3)
    for i, f in enumerate(data.frequencies_hz):
        assert re.search(rf"^\s+{i + 1}\s+{f:.4f}", done.stderr, re.M), (i, f)


def test_shell_modes_of_the_nafems_fv12_plate_with_thickness(tmp_path):
    """`gears modes plate.geo --formulation shell --thickness 0.05 --material
    200e9,0.3,8000 --n-modes 13 --mesh-size 0.5`: NAFEMS FV12, the free thin square plate
    (docs/validation.md, "Plates"), as mid-surface CAD with the thickness given on the
    command line: six rigid-body modes, the mass rho a^2 t = 40,000 kg (1e-9), modes 1-3
    within 0.3 % of 1.622, 2.360, 2.922 Hz (measured +0.04, +0.07, +0.15 %; a plate's
    bending frequencies are proportional to t, so a thickness off by 1 % shows), modes 6-7
    within 1 % of 7.416 Hz (measured -0.41 %), and modes 4-5 a pair equal to 1e-6 (the
    square's symmetry; the published 4.233 Hz is no converged value, docs/validation.md)."""
    from housing.modes_file import read_modes

    geo = tmp_path / "plate.geo"
    geo.write_text(textwrap.dedent("""\
        SetFactory("OpenCASCADE");
        Rectangle(1) = {0, 0, 0, 10, 10};
        Transfinite Curve{:} = 21;
        Transfinite Surface{1} = {} Alternate;
        Physical Surface("plate") = {1};
        """))
    out = tmp_path / "plate-modes.h5"
    ok(gears("modes", geo, "--formulation", "shell", "--thickness", "0.05", "--material",
             "200e9,0.3,8000", "--n-modes", "13", "--mesh-size", "0.5", "-o", out))
    data = read_modes(out)
    assert data.n_modes == 13 and data.n_rigid_modes == 6
    assert data.total_mass_kg == pytest.approx(8000.0 * 10.0 * 10.0 * 0.05, rel=1e-9)
    f = data.frequencies_hz[6:]
    np.testing.assert_allclose(f[:3], [1.622, 2.360, 2.922], rtol=3e-3)
    np.testing.assert_allclose(f[5:7], [7.416, 7.416], rtol=1e-2)
    assert f[3] == pytest.approx(f[4], rel=1e-6)


# ----------------------------------------------------------------------------- measure
def test_measure_with_a_scene_and_a_reference_level_gives_the_run_s(tmp_path):
    """`gears run` of grinder-rigid for 0.2 s with synthetic pickups (200 kHz, 1 % noise),
    then `gears measure pickups.csv --scene SCENE` on the signals alone (no pickups.json
    beside them): the teeth and pitch radii are the scene's (14/35, 7 and 17.5 mm,
    docs/grinder.md). With `--reference-m R`, R the mean of the S the pickups saw over the
    samples where the measurement knows S, the measured S is the run's S itself, level
    included: the RMS of the difference (no mean removed) within 2 % of B0 in running
    (0.1-0.2 s; measured 1.1 %; the README's round trip at 1 % noise: 1.2 %), and exactly
    the first measurement shifted by R (1e-12 m)."""
    scene = tmp_path / "grinder-rigid-pickups.toml"
    scene.write_text(replaced(
        GRINDER_RIGID, (r"^t_end_s = 2\.0$", "t_end_s = 0.2"),
        (r"^zoom_window_s = .*$", "plots = false\nparaview = false\nstate_interval_s = 0.0"))
        + '\n[output.pickups]\ngear = "bevel"\nnoise_V = 0.01\n', encoding="utf-8")
    run = tmp_path / "run"
    ok(gears("run", scene, "-o", run))
    signals_dir = tmp_path / "signals"
    signals_dir.mkdir()
    shutil.copy(run / "pickups.csv", signals_dir / "pickups.csv")
    first = ok(gears("measure", signals_dir / "pickups.csv", "--scene", scene, "--no-plots",
                     "-o", tmp_path / "m1"))
    assert "pickups.json" not in first.stderr
    report = json.loads((tmp_path / "m1" / "measure.json").read_text())
    assert report["mesh"] == {"gear": "bevel", "pinion_teeth": 14, "gear_teeth": 35,
                              "pinion_radius_m": R_P, "gear_radius_m": R_G, "backlash_m": B0}
    assert report["warnings"] == []
    with h5py.File(tmp_path / "m1" / "measured.h5") as f:
        t, S1 = f["time_s"][()], f["S_m"][()]
    with h5py.File(run / "result.h5") as f:
        S_seen = np.interp(t, f["time_s"][()], f["bevel_S_at_pickups_m"][()])
    known = np.isfinite(S1)
    level = float(np.mean(S_seen[known]))
    ok(gears("measure", signals_dir / "pickups.csv", "--scene", scene, "--no-plots",
             "--reference-m", repr(level), "-o", tmp_path / "m2"))
    with h5py.File(tmp_path / "m2" / "measured.h5") as f:
        S2 = f["S_m"][()]
        assert f.attrs["reference"] == "level"
    assert json.loads((tmp_path / "m2" / "measure.json").read_text())["S_reference"] \
        == f"mean at {level!r} m"
    np.testing.assert_array_equal(np.isfinite(S2), known)
    np.testing.assert_allclose(S2[known], S1[known] + level, rtol=0, atol=1e-12)
    running = known & (t >= 0.1)
    assert np.sqrt(np.mean((S2[running] - S_seen[running]) ** 2)) < 0.02 * B0


# ------------------------------------------------------------------------------- test
def test_gears_test_passes_pytest_arguments_and_fails_when_nothing_ran():
    """`gears test -q -k NAME` runs the suite's matching test through pytest (exit 0, one
    passed); a selection that matches nothing is a failure (exit 1, "collected no
    tests"), not a silent success."""
    done = gears("test", "-q", "-p", "no:cacheprovider", "-k",
                 "test_scenes_lists_builtin_scenes_with_descriptions")
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert re.search(r"\b1 passed\b", done.stdout)
    none = gears("test", "-q", "-p", "no:cacheprovider", "-k", "no_test_is_named_like_this")
    assert none.returncode == 1
    assert "gears test: pytest collected no tests" in none.stderr


def test_study_response_gear_pair_writes_orbits_that_are_periodic(tmp_path):
    """`gears study response gear-pair` (quick, a narrow band around the product's 100 Hz):
    its files, and each orbit of orbits.h5 is periodic when a plain Newmark run (the time
    loop, not the shooting code) integrates one period from its start: back to q0 + Omega T r
    and v0 within 1e-6 of the backlash scale."""
    import h5py
    from coupling.scene.build import build_rotor
    from coupling.scene.load import load_scene
    from coupling.studies.response.family import with_parameter
    from rotor.integrators.base import integrate
    from rotor.integrators.newmark import NewmarkStepper
    from rotor.periodic.problem import rigid_rotation
    out = tmp_path / "resp"
    ok(gears("study", "response", "gear-pair", "--quick", "--dt", "4e-5", "--range",
             "95,105", "--sweep-points", "2", "-o", out))
    for name in ("branches.csv", "branches.png", "sections.png", "orbits.h5", "sweeps.csv",
                 "report.md", "summary.json"):
        assert (out / name).is_file(), name
    rows = list(csv.DictReader(open(out / "branches.csv")))
    assert any(r["class"] == "double-sided" and r["stable"] == "True" for r in rows)
    scene = load_scene("gear-pair")
    with h5py.File(out / "orbits.h5") as h:
        orbits = [h[f"{b}/{o}"] for b in h if b.startswith("branch") for o in h[b]]
        checked = 0
        for g in orbits[:3]:
            p = float(g.attrs["p"])
            model = build_rotor(with_parameter(scene, "forcing-frequency", p))
            q0, v0, omega = g["q0"][()], g["v0"][()], float(g.attrs["omega_rad_per_s"])
            T = 1.0 / p
            steps = len(g["time_s"]) - 1
            end = {}
            integrate(model, NewmarkStepper(model, rtol=1e-10), T, T / steps, q0=q0, v0=v0,
                      on_step=lambda s, i: end.update(q=s.q, v=s.v))
            r = rigid_rotation(model)
            B = scene.gears[0].backlash_m / 0.0175
            assert np.abs(end["q"] - q0 - omega * T * r).max() < 1e-6 * B
            assert np.abs(end["v"] - v0).max() < 1e-6 * B / T * 2 * math.pi
            checked += 1
    assert checked

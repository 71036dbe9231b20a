"""summary.json's figures recomputed from result.h5, and the README's demo figures.

1. Recomputed figures. :func:`figures_from_h5` reads result.h5 alone (h5py, no GEARS code)
   and computes each figure from its definition in the README ("Outputs of a run" and "The
   grinder start-up beside the paper"):
   - peak_impact_force_N: the largest |W_t| (``<gear>_impact_force_N``) over the run [N];
   - steady_impact_force_N: the largest |W_t| in the last 0.5 s, t >= t_end - 0.5 s [N];
   - max_housing_accel_mps2: the largest lateral acceleration magnitude at the
     accelerometer in the last 0.5 s, sqrt(a_y^2 + a_z^2) (y, z: across the armature,
     which lies along x) [m/s^2];
   - forward / reverse impacts: the onsets of forward / reverse contact, read from the
     recorded ``<gear>_contact_state`` (1 forward, -1 reverse, 0 free): a sample in that
     state whose predecessor is not; in the last 0.5 s, the onsets whose two samples both
     lie in the window (the switch happened inside it);
   - contact_time_fraction: the time in contact over the run's duration, the indicator
     "state != 0" integrated by the trapezoidal rule over the samples.
   Reference: these definitions. Tolerance: the forces and accelerations are maxima of the
   same samples, so they must agree to round-off (1e-12 relative); the impact counts
   exactly; the contact fraction within one sample interval over the run's duration
   (dt_sample / T: the trapezoidal rule and any other one-sample rule differ by at most
   half an interval at each end), 1e-5 on the grinder's 2 s. The runs are chosen so that
   the figures are not trivial: impacts on both flanks, the peak before the steady window
   (so peak and steady differ), a housing acceleration, a contact fraction inside (0, 1).

2. The README's demo figures, regressed on a pinned modes file. tests/data/
   grinder_modes_h6mm.h5 holds the modes `./gears demo` measured them on (the built-in
   grinder housing at h = 6 mm, 30 modes, six of them rigid-body modes). It was made by

       ./gears modes grinder -o modes.h5
       .venv/bin/python tests/data/pin_grinder_modes.py modes.h5 tests/data/grinder_modes_h6mm.h5

   at commit 489b164 with dolfinx 0.5.2, gmsh 4.8.4, PETSc 3.18.5 / SLEPc 3.18.2 (Debian
   12), numpy 1.24.2, scipy 1.10.1 (one MPI process, 47 s). The pin script keeps every
   array a run reads and, of the mesh, only the 607 of 7569 points in the stator's box
   with their mode shapes (what the motor reaction's rotation row reads; no cells): 249 kB.
   The 2 s native run on it is bit for bit the run on the full file (checked when it was
   pinned: every signal and state array equal).

   The rattle of the steady window is chaotic, which sets what this regression can hold.
   Measured on the full 6 mm file, 2 s, native engine unless said:
   - round-off does not move the figures: the Python engine gives them within 5e-9 (2 s),
     modes computed afresh (mode shapes in float64 rather than the file's
     float32: the stator's row differs by 1.7e-9) within 1e-9, a 1e-9 relative change of
     the stall torque within 1e-9;
   - a relative change of 1e-7 .. 1e-3 of one parameter (the stall torque at 16 values; the
     fan coefficient, the modal damping, the mode shapes, the contact stiffness once
     each) moves the peak force within 299.07 .. 299.30 N (+-0.04 %), |S| max within
     0.96874 .. 0.96886 mm, the contact fraction within 0.6711 .. 0.6728 (+-0.2 %), the
     iterations per step within 2.38 .. 2.43 (-0.7 % .. +1.5 %) and the impacts within
     210 .. 218 forward, 216 .. 220 reverse (+-1.9 %): within 2 % of the README's figures;
   - but the steady force 189.3 .. 199.5 N (-3.5 % .. +1.7 %), the housing acceleration
     447 .. 547 m/s^2 (-3.3 % .. +18 %: a 1e-6 change of the stall torque alone gives
     523), the energy residual 3.23e-4 .. 4.01e-4 (-9 % .. +13 %) and the last 0.5 s's
     impacts 51 .. 56 forward, 55 .. 61 reverse: extremes and counts of a chaotic
     window.
   So the first group is held to the README within 1-2 % as physics; the second is held to
   2 % (the counts within one) on this one trajectory only, in its own test: a failure
   there after a change of the model's parameters or arithmetic says that the README's
   figures are one trajectory's and must be remeasured, not that the physics is wrong.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from .test_native import kernel
from coupling.scene.load import load_scene
from housing.modes_file import read_modes

DATA = Path(__file__).resolve().parent / "data"
PINNED = DATA / "grinder_modes_h6mm.h5"
STEADY_WINDOW_S = 0.5                         # README: "largest in the last 0.5 s"

# README, "The first 20 modes at h = 6 mm [Hz]": modes 7-20 (1-6 rigid body, set to 0)
README_H6_ELASTIC_HZ = (724.8, 734.2, 930.2, 931.0, 1540.3, 1542.0, 1584.5, 1649.0, 1778.4,
                        1778.6, 1802.8, 1998.8, 2001.7, 2216.6)


def figures_from_h5(path: Path, steady_window_s: float = STEADY_WINDOW_S) -> dict:
    """The summary's figures from result.h5 alone, by the README's definitions (module
    docstring); forces [N], accelerations [m/s^2], |S| [m], times [s]."""
    with h5py.File(path, "r") as f:
        t = f["time_s"][()]
        (gear,) = [k[:-len("_contact_state")] for k in f if k.endswith("_contact_state")]
        force = f[f"{gear}_impact_force_N"][()]
        state = np.rint(f[f"{gear}_contact_state"][()]).astype(int)
        S = f[f"{gear}_S_m"][()]
        lateral = {k[len("housing_"):-len("_accel_y_m_per_s2")]:
                   np.sqrt(f[k][()] ** 2
                           + f[k.replace("_accel_y_", "_accel_z_")][()] ** 2)
                   for k in f if k.startswith("housing_") and k.endswith("_accel_y_m_per_s2")}
    assert set(np.unique(state)) <= {-1, 0, 1}
    window = t >= t[-1] - steady_window_s
    both_in = window[1:] & window[:-1]           # an interval inside the steady window
    onsets = {d: (state[1:] == s) & (state[:-1] != s) for d, s in (("forward", 1),
                                                                    ("reverse", -1))}
    contact = (state != 0).astype(float)
    out = {
        "peak_impact_force_N": float(np.max(np.abs(force))),
        "steady_impact_force_N": float(np.max(np.abs(force[window]))),
        "forward_impacts": int(onsets["forward"].sum()),
        "reverse_impacts": int(onsets["reverse"].sum()),
        "steady_forward_impacts": int((onsets["forward"] & both_in).sum()),
        "steady_reverse_impacts": int((onsets["reverse"] & both_in).sum()),
        "contact_time_fraction":
            float(np.sum(0.5 * (contact[1:] + contact[:-1]) * np.diff(t)) / (t[-1] - t[0])),
        "max_abs_S_m": float(np.max(np.abs(S))),
        # for the checks that the figures are not trivial
        "t_peak_s": float(t[np.argmax(np.abs(force))]), "t_window_s": float(t[window][0]),
        "dt_sample_s": float(np.max(np.diff(t))), "duration_s": float(t[-1] - t[0]),
    }
    if lateral:
        out["max_housing_accel_mps2"] = max(float(np.max(a[window])) for a in lateral.values())
    return out


def run_to_folder(scene, out: Path, modes=None) -> dict:
    """`gears run` of ``scene`` into ``out`` (coupling.run.simulate.run_scene, native engine, no
    plots or ParaView files), its housing modes from ``modes`` when given; summary.json."""
    import coupling.run.simulate as run

    scene = dataclasses.replace(scene, output=dataclasses.replace(
        scene.output, plots=False, paraview=False, state_interval_s=0.0))
    with pytest.MonkeyPatch.context() as patch:
        if modes is not None:          # the pinned file instead of the scene's cached modes
            patch.setattr(run, "housing_modes", lambda scene, cache_dir, say=None: modes)
        run.run_scene(scene, out, engine="native")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["engine"] == "native" and summary["status"] == "ok", summary["message"]
    return summary


@pytest.fixture(scope="module")
def grinder_demo(tmp_path_factory):
    """The demo's run: the built-in grinder scene, 2 s at dt = 10 us, on the pinned modes."""
    out = tmp_path_factory.mktemp("grinder")
    return out, run_to_folder(load_scene("grinder"), out, read_modes(PINNED))


@pytest.fixture(scope="module")
def grinder_rigid(tmp_path_factory):
    """grinder-rigid (grounded bearings), 0.7 s from rest: the steady window 0.2-0.7 s."""
    out = tmp_path_factory.mktemp("grinder-rigid")
    scene = load_scene("grinder-rigid")
    scene = dataclasses.replace(scene, solver=dataclasses.replace(scene.solver, t_end_s=0.7))
    return out, run_to_folder(scene, out)


def check_recomputed(out: Path, summary: dict) -> dict:
    mine = figures_from_h5(out / "result.h5")
    # the figures are not trivial: impacts on both flanks, the peak before the steady
    # window, which begins after the start, and a contact fraction strictly inside (0, 1)
    assert mine["forward_impacts"] >= 10 and mine["reverse_impacts"] >= 10, mine
    assert mine["steady_forward_impacts"] >= 5 and mine["steady_reverse_impacts"] >= 5, mine
    assert 0.1 < mine["t_window_s"] and mine["t_peak_s"] < mine["t_window_s"], mine
    assert mine["steady_impact_force_N"] < 0.99 * mine["peak_impact_force_N"], mine
    assert 0.05 < mine["contact_time_fraction"] < 0.95, mine
    for key in ("peak_impact_force_N", "steady_impact_force_N", "max_abs_S_m"):
        assert summary[key] == pytest.approx(mine[key], rel=1e-12, abs=0.0), key
    for key in ("forward_impacts", "reverse_impacts", "steady_forward_impacts",
                "steady_reverse_impacts"):
        assert summary[key] == mine[key], (key, summary[key], mine[key])
    assert abs(summary["contact_time_fraction"] - mine["contact_time_fraction"]) \
        <= mine["dt_sample_s"] / mine["duration_s"], \
        (summary["contact_time_fraction"], mine["contact_time_fraction"])
    return mine


def test_coupled_grinder_summary_figures_follow_from_result_h5(grinder_demo):
    """The demo's run (2 s, coupled grinder on the pinned modes): every figure of
    summary.json recomputed from result.h5 by the README's definitions (module docstring:
    forces to 1e-12, counts exactly, contact fraction within dt_sample / T = 1e-5), the
    housing's lateral acceleration [m/s^2] included."""
    out, summary = grinder_demo
    mine = check_recomputed(out, summary)
    assert mine["max_housing_accel_mps2"] > 10.0
    assert summary["max_housing_accel_mps2"] == pytest.approx(mine["max_housing_accel_mps2"],
                                                              rel=1e-12, abs=0.0)
    print({k: (summary[k], mine[k]) for k in mine if k in summary})


def test_grounded_grinder_summary_figures_follow_from_result_h5(grinder_rigid):
    """grinder-rigid, 0.7 s (steady window 0.2-0.7 s): the same recomputation (module
    docstring's tolerances) on a run without a housing, which has no housing figure."""
    out, summary = grinder_rigid
    mine = check_recomputed(out, summary)
    assert "max_housing_accel_mps2" not in mine and "max_housing_accel_mps2" not in summary
    print({k: (summary[k], mine[k]) for k in mine if k in summary})


def test_pinned_modes_are_the_readmes_h6mm_modes():
    """The pinned file (module docstring) is the demo's housing: h = 6 mm, 30 modes, six of
    them rigid-body modes at exactly 0 Hz, and modes 7-20 [Hz] equal to the README's list
    for h = 6 mm to its 0.1 Hz rounding (|f - listed| <= 0.05 Hz); total mass 0.751 kg
    (README) to its rounding; the built-in scene's seats and sensor; under 400 kB."""
    modes = read_modes(PINNED)
    assert modes.n_modes == 30 and modes.n_rigid_modes == 6
    assert modes.provenance["mesh_size_m"] == 0.006 and modes.provenance["n_modes"] == 30
    assert np.all(modes.frequencies_hz[:6] == 0.0)
    got = np.asarray(modes.frequencies_hz[6:20])
    assert np.all(np.abs(got - README_H6_ELASTIC_HZ) <= 0.05 + 1e-9), got
    assert abs(modes.total_mass_kg - 0.751) <= 0.0005
    scene = load_scene("grinder")
    assert set(modes.seat_names) == {s.name for s in scene.housing.seats}
    assert modes.sensor_names == ("accelerometer",)
    assert PINNED.stat().st_size < 400e3


def test_pinned_modes_match_the_builtin_scenes_request(tmp_path):
    """The pinned file still describes the built-in grinder: its provenance equals the
    request of load_scene("grinder") (CAD hash of the generated STEP, mesh sizes,
    materials, stator, seats, sensor, n_modes, damping) in every key but the dolfinx and
    gmsh versions. A change of the scene or the CAD generator fails here: re-pin the file
    (module docstring) and remeasure the README's figures."""
    from coupling.housing_source import modes_request
    from housing.request import request_provenance

    want = json.loads(json.dumps(request_provenance(modes_request(load_scene("grinder"),
                                                                  tmp_path))))
    have = read_modes(PINNED).provenance
    versions = {"dolfinx_version", "gmsh_version"}
    changed = sorted(k for k in set(want) | set(have)
                     if k not in versions and want.get(k) != have.get(k))
    assert changed == [], changed


# README, "The grinder start-up beside the paper" (h = 6 mm, 30 modes, native, 2 s)
README_DEMO = {"peak_impact_force_N": 299.0, "contact_time_fraction": 0.67,
               "mean_iterations_per_step": 2.40, "max_abs_S_m": 0.97e-3,
               "forward_impacts": 214, "reverse_impacts": 216}
README_DEMO_CHAOTIC = {"steady_impact_force_N": 196.0, "max_housing_accel_mps2": 463.0,
                       "energy_residual": 3.6e-4, "steady_forward_impacts": 51,
                       "steady_reverse_impacts": 58}


def test_demo_figures_match_the_readme(grinder_demo):
    """The demo's figures that the chaotic rattle does not move (module docstring): peak
    impact force [N], contact fraction, iterations per step and |S| max [m] within 1 % of
    the README's, the forward and reverse impact counts within 2 %; 200,000 steps."""
    _, summary = grinder_demo
    assert summary["steps"] == 200_000
    for key in ("peak_impact_force_N", "contact_time_fraction", "mean_iterations_per_step",
                "max_abs_S_m"):
        assert summary[key] == pytest.approx(README_DEMO[key], rel=0.01), key
    for key in ("forward_impacts", "reverse_impacts"):
        assert summary[key] == pytest.approx(README_DEMO[key], rel=0.02), key
    print({k: (summary[k], v) for k, v in README_DEMO.items()})


def test_demo_chaotic_figures_match_the_readme_on_this_trajectory(grinder_demo):
    """The demo's figures that the chaotic rattle moves (module docstring: by -9 % ..
    +18 % under a 1e-7 .. 1e-3 change of one parameter) within 2 % of the README's
    on the pinned modes: steady impact force [N], lateral housing acceleration [m/s^2],
    the energy-balance residual (of the energy scale; 3.6e-4, two digits), and the last
    0.5 s's forward and reverse impacts within one."""
    _, summary = grinder_demo
    for key in ("steady_impact_force_N", "max_housing_accel_mps2", "energy_residual"):
        assert summary[key] == pytest.approx(README_DEMO_CHAOTIC[key], rel=0.02), key
    for key in ("steady_forward_impacts", "steady_reverse_impacts"):
        assert abs(summary[key] - README_DEMO_CHAOTIC[key]) <= 1, key
    print({k: (summary[k], v) for k, v in README_DEMO_CHAOTIC.items()})

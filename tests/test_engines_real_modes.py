"""The native kernel against the Python engine on the grinder's real housing modes.

tests/test_native.py compares the engines on a synthetic block housing (one elastic mode
with the same shape at every seat, a residual flexibility of 2e-8 m/N times the identity)
over 20 ms. What `./gears demo` runs is different: FEM modes of the built-in grinder housing
(every seat its own mode shapes), the full residual flexibility between the seats (coupled
static corrections), the motor reaction on the stator's rotation row, for 2 s. Here the
same kind of housing goes through the project's own pipeline (coupling.run.simulate.housing_modes:
the built-in CAD -> gmsh -> dolfinx -> SLEPc -> ModesData), on a coarse mesh (h = 10 mm,
24 modes: six rigid-body modes on the scene's 20 Hz suspension and 18 elastic ones, 733 Hz
to 2.52 kHz), once per module, and the grinder start-up runs 0.2 s at the scene's
dt = 10 us, through the switch-on transient and its first impacts on both flanks.

Reference: the Python engine (the reference implementation, docs/numerics.md) on the same
scene and modes. Tolerances (those of tests/test_native.py, whose comparison is reused):
- native (the fast mode): every recorded signal within 1e-9 of its peak, the same time
  grid, step, halving and factorization counts; iteration counts apart by one at at most
  1 % of the samples (round-off-decided convergence tests, tests/test_native.py);
- native-exact: the states q and every rotor signal bit for bit, the same iteration count
  at every step, the energy audit bit for bit (the housing accelerations phi_s @ a within
  1e-9 of their peak: numpy's batched matmul sums in its own order);
- both: the summary's figures (coupling.run.results.summarize: peak and steady impact force,
  housing acceleration, |S| max, final speeds) within 1e-6 relative (six significant
  digits), the contact fraction and the impact counts exactly.

Measured (this machine): native 5.9e-10 of the peak at worst (the pinion's acceleration at
t = 198.2 ms, a step where the iteration counts differ: 4 of the 10,001 samples, the first
at 180.6 ms), the figures within 6.5e-12; native-exact 4.5e-16 (the housing
accelerations; everything else bit for bit), the figures within 2.2e-16. The fast mode's
margin is small by nature: its round-off in the accelerations grows through the impacts
(1e-10 of the peak at 74 ms, 3e-10 at 104 ms, before any iteration count differs) and
reaches 6e-8 over the whole 2 s (tests/test_native.py), so 0.2 s is about the longest
window over which 1e-9 holds.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from .test_native import assert_same_run, kernel
from coupling.modal_housing import MotorReaction
from coupling.run.results import summarize
from coupling.run.simulate import housing_modes, simulate
from coupling.scene.build import build_rotor
from coupling.scene.load import load_scene

MESH_SIZE_M = 0.010          # coarse test mesh of the grinder housing [m]
N_MODES = 24                 # six rigid-body modes + 18 elastic ones
T_END_S = 0.2                # grinder start-up from rest [s]
FIGURE_RTOL = 1e-6           # six significant digits
# README, the grinder housing's mesh convergence table, h = 10 mm
README_H10_MODES_7_14_HZ = (732.9, 740.7, 981.0, 982.4, 1593.6, 1651.2, 1691.8, 1697.6)

# summary.json's physical figures of a one-mesh housed run
FIGURES = ("peak_impact_force_N", "steady_impact_force_N", "max_housing_accel_mps2",
           "max_abs_S_m", "final_speed_armature_rad_per_s", "final_speed_spindle_rad_per_s",
           "max_housing_accelerometer_accel_y_mps2", "max_housing_accelerometer_accel_z_mps2")
COUNTS = ("forward_impacts", "reverse_impacts", "contact_time_fraction", "steps",
          "factorizations", "halvings")


@pytest.fixture(scope="module")
def grinder_on_fem_modes(tmp_path_factory):
    """The grinder scene at h = 10 mm and 24 modes, cut to 0.2 s, and its housing modes
    computed through coupling.run.simulate.housing_modes (FEniCSx) into a fresh cache folder."""
    base = load_scene("grinder")
    scene = dataclasses.replace(
        base, housing=dataclasses.replace(base.housing, mesh_size_m=MESH_SIZE_M,
                                          n_modes=N_MODES),
        solver=dataclasses.replace(base.solver, t_end_s=T_END_S))
    said = []
    modes = housing_modes(scene, tmp_path_factory.mktemp("grinder-modes"), say=said.append)
    assert len(said) == 1 and "there is no modes file yet" in said[0], said
    return scene, modes


@pytest.fixture(scope="module")
def python_run(grinder_on_fem_modes):
    scene, modes = grinder_on_fem_modes
    result, stats = simulate(scene, modes=modes, engine="python")
    assert result.meta["engine"] == "python" and stats.status == "ok", stats.message
    return result, stats


def test_the_housing_is_what_the_synthetic_comparison_leaves_out(grinder_on_fem_modes):
    """What this file adds to tests/test_native.py, checked on the model: FEM modes with
    every seat its own mode shapes (no two seats' rows proportional), a residual
    flexibility [m/N] coupled between the seats (off-diagonal 3x3 blocks larger than 1 %
    of the diagonal's largest entry) that gets static-correction DOFs, and the motor
    reaction on the stator's rotation row (psi nonzero on the elastic modes too). The
    modes 7-14 are the README's for h = 10 mm (its mesh-convergence table) within its
    0.1 Hz rounding."""
    scene, modes = grinder_on_fem_modes
    assert modes.n_modes == N_MODES and modes.n_rigid_modes == 6
    assert modes.provenance["mesh_size_m"] == MESH_SIZE_M
    # these are the README's h = 10 mm modes 7-14 [Hz] (to its 0.1 Hz rounding)
    np.testing.assert_allclose(modes.frequencies_hz[6:14], README_H10_MODES_7_14_HZ,
                               rtol=0, atol=0.05 + 1e-9)
    phi = np.asarray(modes.phi_seats)[:, :, 6:].reshape(len(modes.seat_names), -1)
    unit = phi / np.linalg.norm(phi, axis=1, keepdims=True)
    cosines = np.abs(unit @ unit.T)[np.triu_indices(len(unit), 1)]
    assert cosines.max() < 0.99, cosines
    G = np.asarray(modes.residual_flexibility_m_per_N)
    n = len(modes.seat_names)
    off = max(np.abs(G[3 * i:3 * i + 3, 3 * j:3 * j + 3]).max()
              for i in range(n) for j in range(n) if i != j)
    assert off > 1e-2 * np.abs(np.diag(G)).max(), (off, np.abs(np.diag(G)).max())
    model = build_rotor(scene, modes)
    assert sum(".res" in d for d in model.dof_names) >= 3 * n - 1
    reaction = [e for e in model.nonlinear if isinstance(e, MotorReaction)]
    assert len(reaction) == 1
    psi = reaction[0].u[model.layout.extra_indices[:modes.n_modes]]
    assert np.abs(psi[6:]).max() > 1e-3 * np.abs(psi).max(), psi


@pytest.mark.parametrize("engine", ["native", "native-exact"])
def test_engines_agree_on_the_grinder_start_up_on_fem_housing_modes(
        grinder_on_fem_modes, python_run, engine):
    """0.2 s of the coupled grinder start-up on its FEM housing modes (module docstring):
    the native engine against the Python engine, within the module docstring's tolerances;
    the run must contain impacts on both flanks (forward and reverse contact states) and a
    housing acceleration, so that the comparison covers the contact and housing paths."""
    scene, modes = grinder_on_fem_modes
    py, ps = python_run
    messages = []
    nat, ns = simulate(scene, modes=modes, engine=engine, say=messages.append)
    assert messages == [] and nat.meta["engine"] == engine, messages
    state = py.signals["bevel_contact_state"]
    assert np.any(state > 0) and np.any(state < 0)
    assert np.max(np.abs(py.signals["housing_accelerometer_accel_y_m_per_s2"])) > 1.0
    assert_same_run(py, ps, nat, ns)
    worst = max(np.max(np.abs(nat.signals[k] - v)) / np.max(np.abs(v))
                for k, v in py.signals.items() if k != "iterations" and np.any(v))
    flips = np.count_nonzero(nat.signals["iterations"] != py.signals["iterations"])
    print(f"{engine}: largest signal difference {worst:.3g} of its peak; iteration counts "
          f"differ at {flips} of {len(py.t)} samples")
    want, got = summarize(py, ps), summarize(nat, ns)
    print("largest relative difference of the figures:",
          max(abs(got[k] / want[k] - 1) for k in FIGURES))
    for key in FIGURES:
        assert got[key] == pytest.approx(want[key], rel=FIGURE_RTOL, abs=0.0), key
    for key in COUNTS:
        assert got[key] == want[key], key
    if engine == "native-exact":
        assert got["mean_iterations_per_step"] == want["mean_iterations_per_step"]
        assert got["energy_residual"] == want["energy_residual"]

"""The native kernel (rotor/kernel, rotor/native.py) against the Python engine.

Reference: the Python engine (rotor.integrators.integrate with the scene's stepper,
NewmarkStepper, EventNewmarkStepper, GeneralizedAlphaStepper or BatheStepper, and
coupling.run.results.Recorder),
run on the same scenes; the scenes of the gear pair, grinder-rigid and the coupled grinder
run with every scheme the kernel runs (SCHEMES). Tolerance: every recorded signal
within 1e-9 of its peak, identical time grids, step, halving and factorization counts,
iteration counts equal (native-exact) or apart by one at round-off-decided steps only
(native, at most 1 % of the steps), and the same failure message word for word for a run
that stops.

Two native modes are checked. ``native`` (sparse products, the Woodbury solver) sums in
another order than numpy's BLAS, so it agrees to round-off (observed about 1e-11 of the
peaks through the grinder's first impacts). ``native-exact`` evaluates with numpy's own
arithmetic (BLAS ddot / dgemv on the dense arrays, the dense LU): its states, iteration
counts and energy audit must be the Python run's bit for bit, which checks that the kernel
transcribes every operation of the reference.

A finding these tests rest on: the reference's convergence test can be decided by
round-off. A residual entry that is pure cancellation noise is floored by
NewmarkStepper._roundoff (64 eps times the linear terms' sizes), and such noise sits
within 1 % of that floor at a few steps per thousand (the nonlinear forces' own round-off
is not in the floor). Where that entry alone decides the Abaqus-style correction test, any
other summation order takes one iteration more or less at that step. The Python engine
itself does so: with its M, C, K stored in Fortran order (numpy then calls dgemv 'N'
instead of 'T'), it differs from itself in the iteration count at 2 of 5000 steps of
jeffcott (t = 25.2 and 39.4 ms) and at 364 of the 25,000 samples of the coupled grinder's
first 0.5 s, the first at t = 137.1 ms; the native fast mode differs from it at 400, the
first at the same 137.1 ms. The motion changes by the last correction only (1e-14
relative at that step; the signals stay within 1e-9 for a few tenths of a second, and over
the grinder's whole 2 s start-up within 6e-8 of their peaks, the summary figures to six
digits). Which steps those are depends on the CPU's BLAS kernels: on one machine the fast
mode's windows below ended before the first of them, on another (AMD EPYC) the fast mode
took one iteration more at jeffcott's t = 39.4 ms. native-exact cannot have them.

newmark-events adds a second such place. It locates each switch by Illinois on the
switching functions to a bracket of xtol dt = 1e-12 dt, below what those functions resolve
once the shafts have turned: a flank's d = w . q + E - B0 cancels rotation terms of many
radians times the pitch radius, and its round-off over the approach speed spreads the
root's instant over about 1e-10 dt (gear-pair: the two engines' located instants 2.3e-15 s
apart at t = 55.8 ms, dt = 10 us). The bracket's last evaluations are decided by that
round-off, so the fast mode takes a few held sub-steps more or fewer at some located
switches (gear-pair, 60 ms: 139 against 138 over 22 switches, differing at 10 of those
steps by 2 to 8 iterations; grinder-rigid and the coupled grinders: one sub-step over 7 to
11 switches): the same switches are located, the motion agrees within 4e-11 of the peaks,
and the one-off factorizations differ by at most as many as the sub-steps. native-exact
follows the reference bit for bit, its location sub-steps included.

The kernel is the one in build/ (./gears builds it); when it is missing the test builds
it in a temporary folder with CMake, and skips only when there is no compiler.
"""
from __future__ import annotations

import dataclasses
import hashlib
import os
import pickle
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from .test_coupled import grinder_housing
from coupling.errors import GearsRunError
from coupling.run.simulate import simulate
from coupling.scene.load import load_scene
from rotor import native
from rotor.native.library import EVENT_STATS

ROOT = Path(__file__).resolve().parents[1]
RTOL = 1e-9


@pytest.fixture(scope="module", autouse=True)
def kernel(tmp_path_factory):
    """The kernel library: build/'s, or one built here."""
    ok, why = native.available()
    if ok:
        yield native.library_path()
        return
    if not (shutil.which("cmake") and (shutil.which("g++") or shutil.which("c++"))):
        pytest.skip(f"no native kernel ({why}) and no C++ compiler or CMake to build one")
    build = tmp_path_factory.mktemp("kernel-build")
    for cmd in (["cmake", "-S", str(ROOT), "-B", str(build)],
                ["cmake", "--build", str(build), "-j", "2"]):
        subprocess.run(cmd, check=True, capture_output=True)
    old = os.environ.get("GEARS_KERNEL_LIB")
    os.environ["GEARS_KERNEL_LIB"] = str(build / native.LIBRARY)
    ok, why = native.available()
    assert ok, why
    yield native.library_path()
    if old is None:
        os.environ.pop("GEARS_KERNEL_LIB", None)
    else:
        os.environ["GEARS_KERNEL_LIB"] = old


def short(scene, t_end, **solver):
    return dataclasses.replace(scene, solver=dataclasses.replace(scene.solver, t_end_s=t_end,
                                                                  **solver))


ENGINES = ["native", "native-exact"]
# The schemes the kernel runs (rotor.native.library.SCHEME_CODES), as scene settings.
SCHEMES = {"newmark": {}, "generalized-alpha": {"scheme": "generalized-alpha"},
           "bathe": {"scheme": "bathe"}, "newmark-events": {"scheme": "newmark-events"}}

_PYTHON_RUNS: dict = {}


def python_run(scene, modes=None):
    """The Python engine's run of (scene, modes), made once per module: each native mode is
    compared with the same reference run (it is deterministic)."""
    key = hashlib.sha1(pickle.dumps((scene, modes))).hexdigest()
    if key not in _PYTHON_RUNS:
        _PYTHON_RUNS[key] = simulate(scene, modes=modes, engine="python")
    return _PYTHON_RUNS[key]


def both(scene, modes=None, engine="native"):
    messages = []
    py, py_stats = python_run(scene, modes)
    nat, nat_stats = simulate(scene, modes=modes, engine=engine, say=messages.append)
    assert messages == [] and nat.meta["engine"] == engine, messages
    assert py.meta["engine"] == "python"
    return (py, py_stats), (nat, nat_stats)


def assert_same_run(py, py_stats, nat, nat_stats):
    """Every recorded signal within RTOL of its peak; the same grid and counts; for the
    exact mode, the states and the energy audit bit for bit."""
    assert list(nat.signals) == list(py.signals)
    assert np.array_equal(nat.t, py.t)
    exact = nat.meta["engine"] == "native-exact"
    for name, ref in py.signals.items():
        got = nat.signals[name]
        assert got.shape == ref.shape, name
        assert np.all(np.isfinite(got)), name
        if name == "iterations":
            continue                                # a count: checked below
        peak = np.max(np.abs(ref))
        err = np.max(np.abs(got - ref))
        assert err <= RTOL * peak or (peak == 0.0 and err == 0.0), \
            f"{name}: largest difference {err:.3g} against a peak of {peak:.3g}"
    # Iteration counts: the exact mode's are the reference's. The fast mode may take one
    # iteration more or less where round-off decides the convergence test (module
    # docstring); which steps those are depends on the CPU's BLAS kernels (jeffcott's
    # t = 39.4 ms on an AMD EPYC). Only there: one iteration, at most 1 % of the steps.
    # newmark-events (module docstring): also at the steps holding a located switch, by
    # the held sub-steps its location took more or less.
    located = py_stats.extra.get("events", 0)
    it_nat, it_py = nat.signals["iterations"], py.signals["iterations"]
    flips = np.abs(it_nat - it_py)
    if exact:
        assert np.array_equal(it_nat, it_py)
    else:
        assert np.count_nonzero(flips > 1) <= located and \
            np.count_nonzero(flips) <= 0.01 * len(flips) + located, \
            f"iteration counts differ at {np.count_nonzero(flips)} of {len(flips)} samples"
    for key in ("steps", "halvings", "status", "message"):
        assert getattr(nat_stats, key) == getattr(py_stats, key), key
    slack = {"iterations": 0.01 * py_stats.steps, "max_iterations": 1}
    if "events" in py_stats.extra:
        # newmark-events: the same switches located, and (exact mode) the same location
        # sub-steps; in the fast mode their count differs by what round-off decides in
        # the brackets' last evaluations, and the factorizations by as many at most (each
        # a one-off length, factored once if its prediction needs a correction)
        for key in EVENT_STATS:
            if exact or key != "event_location_substeps":
                assert nat_stats.extra[key] == py_stats.extra[key], key
        extra_substeps = (nat_stats.extra["event_location_substeps"]
                          - py_stats.extra["event_location_substeps"])
        assert abs(extra_substeps) <= located
        assert abs(nat_stats.factorizations - py_stats.factorizations) <= abs(extra_substeps)
        slack["max_iterations"] = max(1, py_stats.max_iterations // 2)
    else:
        assert nat_stats.factorizations == py_stats.factorizations
    for key in slack:
        assert abs(getattr(nat_stats, key) - getattr(py_stats, key)) <= (0 if exact else
                                                                        slack[key]), key
    assert nat_stats.t_end == py_stats.t_end
    if exact:
        assert np.array_equal(nat.states["q"], py.states["q"])
        for name, ref in py.signals.items():
            if not name.startswith("housing_"):      # phi @ a[idx]: numpy's batched matmul
                assert np.array_equal(nat.signals[name], ref), name
        assert nat_stats.energy_residual_max_J == py_stats.energy_residual_max_J
        assert nat_stats.energy_scale_J == py_stats.energy_scale_J
    scale = py_stats.energy_scale_J
    assert abs(nat_stats.energy_scale_J - scale) <= RTOL * scale
    assert abs(nat_stats.energy_residual_max_J - py_stats.energy_residual_max_J) <= RTOL * scale
    if py.states:
        assert np.array_equal(nat.states["time_s"], py.states["time_s"])
        q_py, q_nat = py.states["q"], nat.states["q"]
        assert q_nat.shape == q_py.shape
        # per DOF kind (translations, rotations, modal coordinates): against its peak
        names = py.layout["dof_names"]
        kinds = np.array([n.rsplit(".", 1)[-1][:5] for n in names])
        for k in set(kinds):
            cols = kinds == k
            peak = np.max(np.abs(q_py[:, cols]))
            assert np.max(np.abs(q_nat[:, cols] - q_py[:, cols])) <= RTOL * peak + 1e-300, k


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("scheme", SCHEMES)
def test_gear_pair_start_up_through_impacts_matches_python(scheme, engine):
    """gear-pair (torsion only, motor, fan and brush losses), 60 ms from rest: both flanks
    hit (forward and reverse contact states recorded)."""
    scene = short(load_scene("gear-pair"), 0.06, **SCHEMES[scheme])
    (py, ps), (nat, ns) = both(scene, engine=engine)
    assert_same_run(py, ps, nat, ns)
    state = py.signals["mesh_contact_state"]
    assert np.any(state > 0) and np.any(state < 0)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("scheme", [*SCHEMES, "generalized-alpha-0.3"])
def test_grinder_rigid_first_impacts_match_python(scheme, engine):
    """grinder-rigid (bevel pair with the paper's pitch errors, bilinear rear bearing,
    four bearings, losses, pulsating motor), 20 ms from rest, through the first impacts;
    generalized-alpha also at rho_inf = 0.3 (the scene's solver.rho_inf reaches the
    kernel: at the default 0.9 the runs differ by far more than the tolerance)."""
    solver = SCHEMES.get(scheme, {"scheme": "generalized-alpha", "rho_inf": 0.3})
    (py, ps), (nat, ns) = both(short(load_scene("grinder-rigid"), 0.02, **solver),
                               engine=engine)
    assert_same_run(py, ps, nat, ns)
    assert np.max(np.abs(py.signals["bevel_impact_force_N"])) > 10.0
    assert ps.factorizations >= 2          # more than one contact state met


@pytest.mark.parametrize("engine", ENGINES)
def test_grinder_rigid_with_the_papers_backlash_sensitivity_matches_python(engine):
    """grinder-rigid with the paper's single n_B (penetration rows differ from the force
    rows: an unsymmetric contact tangent, u w^T with u != w) and contact damping, 20 ms."""
    base = load_scene("grinder-rigid")
    gear = dataclasses.replace(base.gears[0], backlash_sensitivity=(0.0, 0.3, 1.0),
                               contact_damping_N_s_per_m=20.0)
    scene = short(dataclasses.replace(base, gears=(gear,)), 0.02)
    (py, ps), (nat, ns) = both(scene, engine=engine)
    assert_same_run(py, ps, nat, ns)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("residual", [False, True], ids=["modes", "modes+residual"])
@pytest.mark.parametrize("scheme", SCHEMES)
def test_coupled_grinder_on_synthetic_housing_matches_python(scheme, residual, engine):
    """The grinder scene (condensed coupling, motor reaction, 20 Hz suspension) on a 3 kg
    block housing with one elastic mode (tests/test_coupled.py), 20 ms; with a residual
    flexibility the seats get massless static-correction DOFs (algebraic rows: no scheme
    inverts M)."""
    scene, modes = grinder_housing(3.0)
    if residual:
        n = 3 * len(modes.seat_names)
        modes = dataclasses.replace(modes, residual_flexibility_m_per_N=2e-8 * np.eye(n))
    scene = short(scene, 0.02, **SCHEMES[scheme])
    (py, ps), (nat, ns) = both(scene, modes, engine)
    assert_same_run(py, ps, nat, ns)
    assert "housing_accelerometer_accel_y_m_per_s2" in nat.signals
    if residual:
        assert any(".res" in n for n in nat.layout["dof_names"])


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("scheme", SCHEMES)
def test_coupled_grinder_on_its_fem_housing_modes_matches_python(scheme, engine):
    """The grinder scene on its own housing modes (the demo's, h = 6 mm, 30 modes: every
    seat its own mode shapes, the residual flexibility coupled between the seats, the
    motor reaction on the elastic modes; tests/data/grinder_modes_h6mm.h5, no FEM here),
    30 ms from rest through impacts on both flanks. (tests/test_engines_real_modes.py runs
    Newmark 0.2 s on modes it computes.)"""
    from housing.modes_file import read_modes

    modes = read_modes(ROOT / "tests" / "data" / "grinder_modes_h6mm.h5")
    scene = short(load_scene("grinder"), 0.03, **SCHEMES[scheme])
    (py, ps), (nat, ns) = both(scene, modes, engine)
    assert_same_run(py, ps, nat, ns)
    state = py.signals["bevel_contact_state"]
    assert np.any(state > 0) and np.any(state < 0)
    assert any(".res" in n for n in nat.layout["dof_names"])


@pytest.mark.parametrize("engine", ENGINES)
def test_jeffcott_gyroscopic_unbalance_matches_python(engine):
    """jeffcott: gyroscopic terms at the current speed and a rotating unbalance, 0.1 s."""
    (py, ps), (nat, ns) = both(short(load_scene("jeffcott"), 0.1), engine=engine)
    assert_same_run(py, ps, nat, ns)


@pytest.mark.parametrize("engine", ENGINES)
def test_pitch_error_tables_damped_contact_and_motor_table_match_python(engine):
    """gear-pair variants: per-tooth pitch-error tables and sinusoids, contact damping
    (the no-pull clamp acts while the damped flanks separate), a motor torque table with
    a switch-on time; 60 ms each."""
    base = load_scene("gear-pair")
    g = base.gears[0]
    rng = np.random.default_rng(1)
    table = dataclasses.replace(
        g.pitch_error, kind="table", pinion_table_m=tuple(2e-5 * rng.standard_normal(14)),
        gear_table_m=tuple(2e-5 * rng.standard_normal(35)))
    sine = dataclasses.replace(g.pitch_error, kind="sinusoid", pinion_m=3e-5, gear_m=2e-5,
                               pinion_phase_rad=0.3, gear_phase_rad=-1.1)
    motor = dataclasses.replace(base.motor, stall_torque_Nm=None, no_load_speed_rad_per_s=None,
                                speed_table_rad_per_s=(0.0, 400.0, 900.0, 1500.0),
                                torque_table_Nm=(0.8, 0.6, 0.3, 0.0), switch_on_s=0.002)
    for pe, c, m in ((table, 30.0, base.motor), (sine, 0.0, motor)):
        gear = dataclasses.replace(g, pitch_error=pe, contact_damping_N_s_per_m=c)
        scene = short(dataclasses.replace(base, gears=(gear,), motor=m), 0.06)
        (py, ps), (nat, ns) = both(scene, engine=engine)
        assert_same_run(py, ps, nat, ns)
        if c:
            assert np.any(py.signals["mesh_damping_force_N"] != 0.0)


@pytest.mark.parametrize("engine", ENGINES)
def test_varying_mesh_stiffness_and_transmission_error_match_python(engine):
    """gear-pair with its mesh stiffness along the mesh cycle (rotor/mesh.py): the
    contact-ratio model with ramps, harmonics with a harmonic transmission error, a table
    with a table error; 60 ms each through the first impacts. Both engines record the mesh
    stiffness and the DTE too."""
    from coupling.scene.spec import MeshStiffnessSpec, TransmissionErrorSpec

    base = load_scene("gear-pair")
    g = base.gears[0]
    k = g.contact_stiffness_N_per_m
    phase = 2 * np.pi * np.arange(16) / 16
    variants = [
        dataclasses.replace(g, contact_stiffness_N_per_m=None, mesh_stiffness=MeshStiffnessSpec(
            kind="contact-ratio", single_N_per_m=0.8 * k, double_N_per_m=1.5 * k,
            contact_ratio=1.6, smoothing=0.1)),
        dataclasses.replace(g, mesh_stiffness=MeshStiffnessSpec(
            kind="harmonics", orders=(1, 2), amplitudes_N_per_m=(0.2 * k, 0.05 * k),
            phases_deg=(0.0, 30.0)), transmission_error=TransmissionErrorSpec(
            kind="harmonics", orders=(1,), amplitudes_m=(5e-6,))),
        dataclasses.replace(g, contact_stiffness_N_per_m=None, mesh_stiffness=MeshStiffnessSpec(
            kind="table", values_N_per_m=tuple(k * (1 + 0.3 * np.cos(phase)))),
            transmission_error=TransmissionErrorSpec(kind="table",
                                                     values_m=tuple(3e-6 * np.sin(phase))))]
    for gear in variants:
        scene = short(dataclasses.replace(base, gears=(gear,)), 0.06)
        (py, ps), (nat, ns) = both(scene, engine=engine)
        assert_same_run(py, ps, nat, ns)
        stiffness = py.signals["mesh_mesh_stiffness_N_per_m"]
        assert np.ptp(stiffness) > 0.1 * k and "mesh_dte_m" in nat.signals


@pytest.mark.parametrize("engine", ENGINES)
def test_helical_pair_at_constant_speed_matches_python(engine):
    """The built-in helical-pair scene (ISO 6336-1 stiffness with the overlap ratio's
    contact lines, axial tooth forces on locating bearings), 20 ms."""
    (py, ps), (nat, ns) = both(short(load_scene("helical-pair"), 0.02), engine=engine)
    assert_same_run(py, ps, nat, ns)
    assert np.abs(py.signals["bearing_pinion-locating_axial_N"]).max() > 50.0


def _failing(scene, modes=None, engine="python"):
    with pytest.raises(GearsRunError) as info:
        simulate(scene, modes=modes, engine=engine)
    result, stats = info.value.partial
    return str(info.value), result, stats


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("halvings", [2, 0])
@pytest.mark.parametrize("scheme", SCHEMES)
def test_a_diverging_run_stops_with_the_same_message_and_partial_results(scheme, halvings,
                                                                         engine):
    """gear-pair with one Newton iteration allowed per step: the first impact cannot
    converge, the step is halved ``halvings`` times and the run stops. Both engines stop
    at the same step with the same message (halvings = 0: 'halving is off'; the scheme's
    label, Bathe's naming its sub-step: the trapezoidal one at dt, the backward-Euler one
    after two halvings), and the partial results agree and are finite."""
    scene = short(load_scene("gear-pair"), 0.06, max_iterations=1, max_halvings=halvings,
                  **SCHEMES[scheme])
    msg_py, py, ps = _failing(scene)
    msg_nat, nat, ns = _failing(scene, engine=engine)
    assert msg_nat == msg_py
    assert "did not converge" in msg_py and f": {scheme}" in msg_py
    assert ("halving is off" in msg_py) == (halvings == 0)
    if scheme == "bathe":
        assert ("trapezoidal" if halvings == 0 else "backward-Euler") in msg_py
    assert nat.meta["engine"] == engine and ns.status == "failed"
    assert_same_run(py, ps, nat, ns)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("scheme", ["newmark", "generalized-alpha"])
def test_an_unstable_run_stops_at_the_same_step_with_the_same_energy_message(scheme, engine):
    """gear-pair with a 1e11 N/m contact at dt = 10 us: the stiff impacts are stepped over
    and the scheme makes energy; after 407 steps the energy exceeds twice its budget and
    both engines stop there with the same message (the energy and its ratio to the budget
    in it, the schemes it suggests), and the same finite partial results. (Bathe's scheme,
    L-stable, runs this scene through.)"""
    base = load_scene("gear-pair")
    gear = dataclasses.replace(base.gears[0], contact_stiffness_N_per_m=1e11)
    scene = short(dataclasses.replace(base, gears=(gear,)), 0.02, **SCHEMES[scheme])
    msg_py, py, ps = _failing(scene)
    msg_nat, nat, ns = _failing(scene, engine=engine)
    assert "numerically unstable" in msg_py and ps.steps > 100
    assert msg_nat == msg_py
    assert_same_run(py, ps, nat, ns)


def test_what_the_kernel_does_not_run_falls_back_to_python_and_says_why(monkeypatch):
    """Every scene runs natively; a model the kernel cannot compile (here the motor's
    torque law made an arbitrary Python callable) falls back: the run goes on in Python,
    one message names the reason, and the result says which engine ran."""
    import coupling.run.simulate as sim

    def build_with_a_python_law(scene, modes=None):
        model = build_rotor(scene, modes)
        motor_el = next(e for e in model.nonlinear if type(e).__name__ == "_MotorTorque")
        motor_el.motor = dataclasses.replace(motor_el.motor, T0=lambda w: 0.5)
        return model

    from coupling.scene.build import build_rotor
    monkeypatch.setattr(sim, "build_rotor", build_with_a_python_law)
    messages = []
    result, _ = simulate(short(load_scene("gear-pair"), 0.001), engine="native",
                         say=messages.append)
    assert result.meta["engine"] == "python" and "torque law" in messages[0], messages


# The partitioned couplings (coupling/partitioned.py), as housing settings.
COUPLINGS = ["fixed-point", "aitken"]


def with_coupling(scene, coupling, **housing):
    return dataclasses.replace(scene, housing=dataclasses.replace(
        scene.housing, coupling=coupling, **housing))


def fem_grinder_modes():
    from housing.modes_file import read_modes

    return read_modes(ROOT / "tests" / "data" / "grinder_modes_h6mm.h5")


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("coupling, residual", [("aitken", True), ("fixed-point", False)])
def test_coupled_grinder_partitioned_on_its_fem_housing_modes_matches_python(coupling,
                                                                             residual, engine):
    """The grinder on its own housing modes (as the condensed test above: 30 modes, the
    motor reaction), 30 ms through impacts on both flanks, with the rotor and the housing
    exchanging seat motion and bearing forces each step (PartitionedStepper): Aitken's
    exchange with the residual flexibility's massless seat DOFs (solved on the rotor's
    side, rotor/partition.py), the plain one without them. The same exchanges per step
    (the mean and the most, to the last digit in both modes), the same signals within
    1e-9 of their peaks; native-exact bit for bit."""
    scene = with_coupling(short(load_scene("grinder"), 0.03), coupling,
                          residual_flexibility=residual)
    modes = fem_grinder_modes()
    (py, ps), (nat, ns) = both(scene, modes, engine)
    assert_same_run(py, ps, nat, ns)
    for key in ("coupling", "mean_interface_iterations_per_step",
                "max_interface_iterations_per_step"):
        assert nat.meta.get(key, ns.extra.get(key)) == ps.extra[key], key
    assert ps.extra["coupling"] == coupling and ps.extra["mean_interface_iterations_per_step"] > 1
    state = py.signals["bevel_contact_state"]
    assert np.any(state > 0) and np.any(state < 0)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("halvings", [0, 2])
def test_a_diverging_exchange_stops_with_the_same_message(halvings, engine):
    """The coupled grinder on a 1 mg block housing (tests/test_coupled.py): the plain
    exchange's factor k_b beta dt^2 / m_h is about 400 at dt = 10 us and still about 25
    after two halvings, so the exchange diverges at the first step. With or without
    halvings, both engines stop at the same step with the same message, word for word
    (the interface, the residual's growth per exchange, the cures), and the same partial
    results."""
    scene, modes = grinder_housing(1e-6)
    scene = with_coupling(short(scene, 0.002, max_halvings=halvings), "fixed-point")
    msg_py, py, ps = _failing(scene, modes)
    msg_nat, nat, ns = _failing(scene, modes, engine=engine)
    assert msg_nat == msg_py
    for words in ("interface did not converge", "diverges", "'aitken' or 'condensed'"):
        assert words in msg_py, msg_py
    assert ("halving is off" in msg_py) == (halvings == 0)
    assert_same_run(py, ps, nat, ns)


def test_prepare_refuses_an_unknown_motor_law():
    """A Motor whose T0 is an arbitrary Python callable cannot be compiled: refused by
    name, not run wrongly."""
    from coupling.scene.build import build_rotor

    model = build_rotor(load_scene("gear-pair"))
    motor_el = next(e for e in model.nonlinear if type(e).__name__ == "_MotorTorque")
    motor_el.motor = dataclasses.replace(motor_el.motor, T0=lambda w: 0.5)
    with pytest.raises(native.NativeUnsupported, match="torque law"):
        native.prepare(model)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_both_linear_solvers_give_the_same_run(scheme):
    """The Woodbury solver (base LU + rank-one terms) and the dense LU per state give the
    same coupled run to round-off, and the same counts, for every scheme (Bathe's two
    sub-steps: two bases per step length)."""
    from coupling.scene.build import build_rotor
    from coupling.run.simulate import probes_of

    scene, modes = grinder_housing(3.0)
    model = build_rotor(scene, modes)
    runs = {}
    for solver in ("dense", "woodbury"):
        plan = native.prepare(model, probes=probes_of(scene, model), solver=solver,
                              scheme=scheme)
        assert plan.solver == solver
        runs[solver] = plan.run(0.01, scene.solver.dt_s, sample_interval=0.0)
    (rd, sd), (rw, sw) = runs["dense"], runs["woodbury"]
    assert sd.iterations == sw.iterations and sd.factorizations == sw.factorizations
    assert "native_dense_fallbacks" not in sw.extra
    for name, ref in rd.columns.items():
        peak = np.max(np.abs(ref))
        assert np.max(np.abs(rw.columns[name] - ref)) <= RTOL * peak + 1e-300, name


def test_cli_run_native_says_which_engine_ran(tmp_path):
    """`gears run gear-pair --engine native` writes summary.json with "engine": "native"
    and `--engine python` with "python"."""
    import json

    from coupling.cli.main import main

    scene_file = tmp_path / "pair.toml"
    text = (ROOT / "coupling" / "scene" / "builtin" / "gear-pair.toml").read_text()
    scene_file.write_text(text.replace("t_end_s = 0.5", "t_end_s = 0.002"))
    for engine in ("native", "python"):
        out = tmp_path / engine
        assert main(["run", str(scene_file), "--engine", engine, "--no-plots",
                     "-o", str(out)]) == 0
        assert json.loads((out / "summary.json").read_text())["engine"] == engine


def test_gears_bench_quick_writes_the_figures(tmp_path):
    """`gears bench -o DIR --quick` (short windows, a synthetic housing) writes bench.json
    with the five figures of the issue and bench.md with its table; nothing is timed here."""
    import json

    from coupling.cli.main import main

    assert main(["bench", "-o", str(tmp_path), "--quick", "--repeats", "1"]) == 0
    report = json.loads((tmp_path / "bench.json").read_text())
    for key in ("native_speedup_vs_python", "linear_rotor_us_per_step", "grinder_wall_s",
                "grinder_us_per_step", "speedup_vs_solve_ivp"):
        assert np.isfinite(report[key]) and report[key] > 0, key
    assert report["against_python"]["native_exact_states_bit_identical"]
    assert report["linear_rotor"]["dof"] == 54
    table = (tmp_path / "bench.md").read_text()
    assert "| linear rotor, 54 DOF" in table and "Cost per step" in table
    # Every scheme on the same start-up, natively, with its located events per step, and
    # each partitioned exchange with its exchanges per step (or where it stopped, and why).
    runs = report["schemes"]["runs"]
    couplings = [f"newmark/{c}{v}" for c in COUPLINGS
                 for v in ("", ", no residual flexibility")]
    assert set(runs) == {"newmark", "newmark-events", "generalized-alpha", "bathe",
                         *couplings}
    assert all(r["engine"] == "native" for r in runs.values())
    assert all(r["steps"] > 0 for r in runs.values() if r["status"] == "ok")
    assert runs["newmark"]["events_per_step"] == 0 < runs["newmark-events"]["events_per_step"]
    assert "| newmark-events |" in table and "| newmark/aitken |" in table
    for name in couplings:
        assert runs[name]["status"] == "failed" or runs[name]["exchanges_per_step"] > 1, name
    # The contact-ratio mesh stiffness against the constant spring, on the same start-up.
    ms = report["mesh_stiffness"]
    assert set(ms["runs"]) == {"constant", "contact-ratio"} and ms["cost_ratio"] > 0
    assert "| contact ratio (grinder-whine's) |" in table

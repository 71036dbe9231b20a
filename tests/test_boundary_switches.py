"""Switches that fall exactly on a step boundary (docs/numerics.md, "Switches on a step
boundary"), and at offsets of 1e-15 to 1e-3 of a step on either side of it.

Three switches, each a one-DOF clearance oscillator whose exact piecewise solution is the
reference (coupling/studies/clearance_exact.py: closed-form pieces joined at root-found
switches, no integrator in it; docs/validation.md, "Clearance (backlash) oscillator"):

- the gear mesh with contact damping (damping ratio 0.1): the load jumps from 0 to C_g d'
  at onset, the case that stopped plain Newmark ("did not converge even at dt = ... after 8
  halvings") and dropped newmark-events to first order;
- the same mesh undamped (the force is continuous at onset);
- a bearing knee: a disk on a bilinear axial bearing with k1 = 0 up to the knee a, then
  k2 (a dead zone of +-a with stops of stiffness k2).

Each starts in free flight at 0.2 m/s, so its first switch falls at (N + offset) steps;
three impacts are run. The same case "moved by half a step" is offset 0.5.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from coupling.run.steppers import make_stepper
from coupling.studies.accuracy import R_P, clearance_pair, mesh_omega
from coupling.studies.clearance_exact import evaluate, exact_clearance
from rotor import native
from rotor.elements import Bearing, Disk
from rotor.gear import GearImpact
from rotor.integrators import SCHEMES, integrate
from rotor.model import assemble
from rotor.shaft import Shaft

V0 = 0.2                    # approach speed [m/s]
B0 = 1e-4                   # gap of the mesh and of the knee [m]
OFFSETS = (0.0, 1e-15, -1e-15, 1e-9, -1e-9, 1e-3, -1e-3)
N = 20                      # steps to the first switch (dt = T_switch / N)
KNEE_K2, KNEE_M = 2e7, 0.3  # [N/m], [kg]


def gear_case(zeta):
    """(model, the probe row of S, omega [rad/s], zeta) of the two-inertia mesh."""
    model = clearance_pair(B0=B0, zeta=zeta, speed_p=V0 / R_P)
    gear = next(e for e in model.nonlinear if isinstance(e, GearImpact))
    return model, gear.w_S, mesh_omega(), zeta


def knee_case():
    """A 0.3 kg disk on a bilinear axial bearing (k1 = 0 up to a = B0, then k2) at one end
    of a light, axially stiff shaft: its axial motion is the clearance oscillator."""
    shaft = Shaft("s", 0.1, 0.01, 2e11, 8e10, rho=1e-3, beam_elements=1, torsion_elements=1)
    model = assemble([shaft], [Disk("d", "s", 0.0, KNEE_M, 1e-4, 1e-4),
                               Bearing("b", "s", 0.0, k_r=1e7, k1=0.0, k2=KNEE_K2, a=B0)])
    return model, model.layout.translation_row("s", 0.0, (1.0, 0.0, 0.0)), \
        math.sqrt(KNEE_K2 / KNEE_M), 0.0


CASES = {"damped-mesh": lambda: gear_case(0.1), "undamped-mesh": lambda: gear_case(0.0),
         "knee": knee_case}


def run(case: str, scheme: str, offset: float, n: int = N, engine: str = "python"):
    """Largest |x - x_exact| / B0 over three impacts, x the case's probe, the first switch
    at (n + offset) steps of dt = (B0 / V0) / n."""
    model, w, omega, zeta = CASES[case]()
    dt = (B0 / V0) / n
    x0 = -offset * V0 * dt
    q0, v0 = model.initial_state()
    if case == "knee":            # the whole shaft moves axially
        axial = w + model.layout.translation_row("s", 0.1, (1.0, 0.0, 0.0))
        q0, v0 = q0 + x0 * axial, v0 + V0 * axial
    else:                         # the pinion's speed is V0 / r_p already
        q0 = q0 + x0 * w / (w @ w)
    t_end = 3 * (math.pi / omega + 2 * B0 / V0)
    if engine == "python":
        t, x = [], []

        def on_step(s, info):
            t.append(s.t)
            x.append(float(w @ s.q))
        stats = integrate(model, make_stepper(model, scheme), t_end, dt, q0=q0, v0=v0,
                          on_step=on_step)
        t, x = np.array(t), np.array(x)
    else:
        plan = native.prepare(model, scheme=scheme, probes=[("x", w, "displacement")], dt=dt,
                              exact=engine == "native-exact")
        recording, stats = plan.run(t_end, dt, q0=q0, v0=v0)
        t, x = recording.columns["time_s"], recording.columns["x"]
    assert stats.status == "ok" and abs(t[-1] - t_end) < 1e-12 * t_end
    pieces, _ = exact_clearance(x0, V0, B0, omega, zeta, 1.01 * t_end)
    x_exact, _ = evaluate(pieces, t)
    return float(np.max(np.abs(x - x_exact)) / B0), x


@pytest.fixture(scope="module")
def errors():
    """S error / B0 of every case, scheme and offset (and the half-step shift)."""
    return {(case, scheme, off): run(case, scheme, off)[0]
            for case in CASES for scheme in SCHEMES for off in OFFSETS + (0.5,)}


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("scheme", sorted(SCHEMES))
def test_every_scheme_completes_every_boundary_case(errors, case, scheme):
    """No scheme stops at a switch on (or a round-off or 1e-3 step beside) a step boundary,
    and its result is the clearance oscillator's to first order at least: S within 5 % of
    B0 of the exact solution at N = 20 steps to the first switch."""
    worst = max(errors[case, scheme, off] for off in OFFSETS)
    assert np.isfinite(worst) and worst < 0.05, (case, scheme, worst)


@pytest.mark.parametrize("case", ["undamped-mesh", "knee"])
@pytest.mark.parametrize("scheme", sorted(SCHEMES))
def test_continuous_switches_on_a_boundary_cost_no_more_than_half_a_step_off(errors, case,
                                                                            scheme):
    """Where the force is continuous at the switch (an undamped mesh, a bearing knee), the
    error with the switch on the boundary (or within 1e-3 of a step of it) is within a
    factor 2 of the same case moved by half a step, for every scheme."""
    half = errors[case, scheme, 0.5]
    for off in OFFSETS:
        assert errors[case, scheme, off] <= 2.0 * half, (off, errors[case, scheme, off], half)


@pytest.mark.parametrize("case", sorted(CASES))
def test_event_location_is_indifferent_to_the_boundary(errors, case):
    """newmark-events locates the switch wherever it falls: its error at every offset from
    the boundary is within a factor 2 of the case moved by half a step (measured: within
    1 %), the damped onset included."""
    half = errors[case, "newmark-events", 0.5]
    for off in OFFSETS:
        assert errors[case, "newmark-events", off] <= 2.0 * half
        assert errors[case, "newmark-events", off] >= 0.5 * half


@pytest.mark.parametrize("case", sorted(CASES))
def test_event_location_stays_second_order_with_the_switch_on_a_boundary(case):
    """newmark-events with the first switch exactly on a boundary at N = 20 and 40 steps
    (dt halved, the same problem): the error falls by 4 (second order; at least 3.5), as
    with the switch half a step off."""
    for off in (0.0, 0.5):
        e20, e40 = run(case, "newmark-events", off, 20)[0], run(case, "newmark-events", off, 40)[0]
        assert e20 / e40 > 3.5, (off, e20, e40)


@pytest.mark.parametrize("scheme", ["newmark", "generalized-alpha", "bathe"])
def test_a_damped_onset_on_a_boundary_stays_within_the_fixed_step_scatter(errors, scheme):
    """A fixed-step scheme across a damped onset is first order and erratic: its error
    depends on where in the step the onset falls (measured over theta = 0.1 ... 0.9 of a
    step: a spread of about 10). With the onset on the boundary it is held on the surface
    and restarts past it; its error must lie within a factor 2 of that scatter's largest,
    whichever side of the boundary round-off puts the onset. (A factor 2 against the single
    half-step shift cannot hold for these schemes: an onset just after a step's start is
    their worst place, a property of the scheme, not of the boundary.)"""
    scatter = [run("damped-mesh", scheme, th)[0] for th in (0.1, 0.3, 0.5, 0.7, 0.9)]
    for off in OFFSETS:
        assert errors["damped-mesh", scheme, off] <= 2.0 * max(scatter), (off, scatter)


@pytest.mark.parametrize("engine", ["native", "native-exact"])
@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("scheme", sorted(SCHEMES))
def test_both_engines_agree_on_the_boundary_cases(scheme, case, engine):
    """The native kernel with each scheme it runs, on every case and offset: the probe
    within 1e-9 of its peak from the Python engine's, and bit for bit in the exact mode.
    The damped mesh is held on its surface at offsets -1e-9 (every fixed-step scheme;
    Bathe in its backward-Euler sub-step) and, for Bathe's trapezoidal sub-step, 0.5 - 1e-9
    (its half step's end); newmark-events locates every switch, at the step's end too
    (a remainder below xtol dt finishes the step in the new regime)."""
    ok, why = native.available()
    if not ok:
        pytest.fail(f"the native kernel is not built: {why}")
    for off in OFFSETS + ((0.5 - 1e-9,) if scheme == "bathe" else ()):
        _, x_py = run(case, scheme, off)
        _, x_nat = run(case, scheme, off, engine=engine)
        assert x_nat.shape == x_py.shape
        err = np.max(np.abs(x_nat - x_py)) / np.max(np.abs(x_py))
        if engine == "native-exact":
            assert err == 0.0, (off, err)
        assert err <= 1e-9, (off, err)


def round_number_scene(scheme: str, dt: float):
    """The user's scene of the defect: two inertias on a spur mesh (torsion only), C_g =
    50 N s/m, the pinion at 2.9 / 7e-3 rad/s, B0 = 0.29 mm: the gap over the speed is
    1e-4 s, a whole number of steps at dt = 20 and 10 us."""
    from coupling.scene.load import parse_scene

    shaft = ('length_m = 0.010\ndiameter_m = 0.010\nyoungs_modulus_Pa = 206e9\n'
             'density_kg_per_m3 = 7850.0\ndirection = [1.0, 0.0, 0.0]\ntorsion_elements = 0\n')
    return parse_scene(f"""
[scene]
name = "round-numbers"
model = "torsion"
[[shafts]]
name = "p"
start_m = [0.0, 0.0, 0.0]
initial_speed_rad_per_s = {2.9 / 7e-3!r}
{shaft}
[[shafts]]
name = "g"
start_m = [0.0, 0.0245, 0.0]
{shaft}
[[disks]]
name = "a"
shaft = "p"
position_m = 0.005
mass_kg = 0.355
Ip_kg_m2 = 6.9e-5
[[disks]]
name = "b"
shaft = "g"
position_m = 0.005
mass_kg = 0.195
Ip_kg_m2 = 1.98e-4
[[gears]]
name = "mesh"
type = "spur"
pinion = {{ shaft = "p", position_m = 0.005, teeth = 14 }}
gear = {{ shaft = "g", position_m = 0.005, teeth = 35 }}
module_m = 0.001
pressure_angle_deg = 20.0
contact_stiffness_N_per_m = 680000.0
contact_damping_N_s_per_m = 50.0
backlash_m = 0.29e-3
[solver]
dt_s = {dt!r}
t_end_s = 0.002
scheme = "{scheme}"
""")


@pytest.mark.parametrize("dt", [2e-5, 1e-5])
@pytest.mark.parametrize("scheme", sorted(SCHEMES))
def test_the_round_number_scene_runs_through_its_first_contact(scheme, dt):
    """The scene the issue reported: plain newmark stopped at its first contact ("did not
    converge even at dt = 1.56e-07 s after 8 halvings") and newmark-events divided by a
    zero remainder of the step. Every scheme now runs 2 ms through the contact (impact
    force about 1.49 kN, the same for all four to 0.1 %), and the energy balance of the
    damped impact closes to round-off for Newmark and the event-located scheme (measured
    3e-15 of the energy scale; the held step books its work with the loads it had), to
    O(dt^2) for the dissipative schemes (measured 2e-7 to 3e-6; bound 1e-5)."""
    from coupling.run.simulate import simulate

    result, stats = simulate(round_number_scene(scheme, dt), engine="python")
    assert stats.status == "ok" and stats.steps == round(0.002 / dt)
    assert np.max(result.signals["mesh_impact_force_N"]) == pytest.approx(1491.58, rel=1e-3)
    bound = 1e-12 if scheme in ("newmark", "newmark-events") else 1e-5
    assert stats.energy_residual < bound


@pytest.mark.parametrize("engine", ["native", "native-exact"])
@pytest.mark.parametrize("scheme", sorted(SCHEMES))
def test_the_round_number_scene_runs_natively_as_in_python(scheme, engine):
    """The same scene (dt = 10 us, each scheme the kernel runs; each fixed-step scheme
    holds a step on the contact's surface, newmark-events locates the onset at the step's
    end) with the compiled kernel: every recorded signal within 1e-9 of its peak from the
    Python run, native-exact bit for bit, the located switches as many
    (tests/test_native.py's comparison)."""
    from coupling.run.simulate import simulate
    from tests.test_native import assert_same_run

    if not native.available()[0]:
        pytest.fail(f"the native kernel is not built: {native.available()[1]}")
    scene = round_number_scene(scheme, 1e-5)
    py, py_stats = simulate(scene, engine="python")
    nat, nat_stats = simulate(scene, engine=engine)
    assert nat.meta["engine"] == engine
    assert_same_run(py, py_stats, nat, nat_stats)

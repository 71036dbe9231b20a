"""The gear impact element and the Newmark integrator against exact references."""
from __future__ import annotations

import math

import numpy as np
import pytest

from coupling.studies.clearance_exact import evaluate, exact_clearance
from rotor.elements import Disk
from rotor.gear import GearImpact, GearPair, PitchError
from rotor.integrators import NewmarkStepper, integrate
from rotor.model import assemble
from rotor.shaft import Shaft

R_P, R_G = 0.007, 0.0175          # pitch radii of the grinder's pair (module 1 mm, 14/35)
J_P, J_G = 6.9e-5, 1.98e-4        # armature side and spindle side [kg m^2]
K_MESH = 680000.0                 # paper's contact spring [N/m]
M_EFF = 1.0 / (R_P ** 2 / J_P + R_G ** 2 / J_G)
OMEGA = math.sqrt(K_MESH / M_EFF)  # docs/validation.md: sqrt(k (r_p^2/J_p + r_g^2/J_g))


def torsional_pair(B0, zeta=0.0, speed_p=0.0, errors=(PitchError(), PitchError())):
    """Two inertias on a spur mesh, torsion only; zeta is the contact damping ratio."""
    c = 2.0 * zeta * OMEGA * M_EFF
    shafts = [Shaft("p", 0.01, 0.01, 2e11, 8e10, rho=1e-3, torsion_elements=0,
                    initial_speed=speed_p),
              Shaft("g", 0.01, 0.01, 2e11, 8e10, rho=1e-3, start=(0.0, R_P + R_G, 0.0),
                    torsion_elements=0)]
    pair = GearPair("mesh", "spur", "p", 0.005, 14, "g", 0.005, 35, 0.001,
                    math.radians(20.0), K_MESH, B0, c, error_p=errors[0], error_g=errors[1])
    elements = [Disk("jp", "p", 0.005, 0.0, J_P), Disk("jg", "g", 0.005, 0.0, J_G), pair]
    return assemble(shafts, elements, torsion_only=True)


def run_S(model, t_end, dt, rtol=1e-11):
    gear = next(e for e in model.nonlinear if isinstance(e, GearImpact))
    t, S, f = [], [], []

    def on_step(s, info):
        t.append(s.t)
        S.append(gear.w_S @ s.q)
        f.append(sum(x[0] for x in gear.contact_forces(s.q, s.v)))
    stats = integrate(model, NewmarkStepper(model, rtol=rtol), t_end, dt, on_step=on_step)
    return np.array(t), np.array(S), np.array(f), stats


def element_force(model, q, v=None):
    """Total generalized force of the model's nonlinear elements at (q, v)."""
    f_c, f_n, _ = model.forces(0.0, q, np.zeros(model.n) if v is None else v)
    return f_c + f_n


def test_linearised_mesh_frequency_matches_closed_form():
    """docs/validation.md: omega = sqrt(k (r_p^2/J_p + r_g^2/J_g)). The stiffness is the
    finite-difference Jacobian of the element's own forces in forward contact (B0 = 0),
    so the force law itself is checked; eigenvalue to 1e-6."""
    model = torsional_pair(B0=0.0)
    q0 = np.array([1e-3, 0.0])            # pinion ahead: forward flank loaded
    h = 1e-9
    K_t = np.column_stack([-(element_force(model, q0 + h * e) - element_force(model, q0 - h * e))
                           / (2 * h) for e in np.eye(model.n)])
    w2 = np.linalg.eigvals(np.linalg.solve(model.M, model.K + K_t)).real
    assert math.sqrt(w2.max()) == pytest.approx(OMEGA, rel=1e-6)


def test_zero_backlash_free_vibration_has_the_mesh_frequency():
    """With B0 = 0 either flank carries k, so S oscillates harmonically at omega; the
    measured period under average acceleration matches the scheme's known period
    elongation: omega_num = (2/dt) atan(omega dt / 2), to 1e-4."""
    model = torsional_pair(B0=0.0, speed_p=1.0)
    dt = 2 * math.pi / OMEGA / 40
    t, S, _, _ = run_S(model, 20 * 2 * math.pi / OMEGA, dt)
    up = np.where((S[:-1] < 0) & (S[1:] >= 0))[0]
    crossings = t[up] - S[up] * (t[up + 1] - t[up]) / (S[up + 1] - S[up])
    period = np.mean(np.diff(crossings))
    omega_num = 2.0 / dt * math.atan(OMEGA * dt / 2.0)
    assert 2 * math.pi / period == pytest.approx(omega_num, rel=1e-4)


def clearance_error(dt, zeta=0.0, t_end=None):
    B0, V0 = 1e-4, 0.2                  # entry speed 0.2 m/s on the pitch circle
    model = torsional_pair(B0, zeta, speed_p=V0 / R_P)
    t_end = t_end or 6 * (math.pi / OMEGA + 2 * B0 / V0)
    pieces, onsets = exact_clearance(0.0, V0, B0, OMEGA, zeta, 1.01 * t_end)
    t, S, f, stats = run_S(model, t_end, dt)
    S_ref, _ = evaluate(pieces, t)
    return np.max(np.abs(S - S_ref)) / B0, stats, len(onsets)


def test_clearance_oscillator_converges_at_second_order_without_damping():
    """Exact piecewise reference (coupling/studies/clearance_exact.py). Undamped contact: the contact force
    is continuous, so average acceleration keeps about second order; measured slope of
    max|S - S_exact| / B0 against dt must be above 1.8 and the finest error below 1e-3."""
    T = math.pi / OMEGA
    dts = [T / 40, T / 80, T / 160, T / 320]
    errors = [clearance_error(dt)[0] for dt in dts]
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert slope > 1.8, (errors, slope)
    assert errors[-1] < 1e-3


def test_clearance_oscillator_with_contact_damping_converges_erratically():
    """Contact damping zeta = 0.1 makes the force jump at onset, and plain fixed-step
    Newmark drops below second order, erratically (docs/numerics.md): measured here, the error
    at dt = T/320 is larger than at T/160. It must still converge to the exact solution:
    least-squares slope over T/80..T/1280 above 0.8, finest error below 0.1% of B0, and at
    T/320 at least 5x the undamped error (the loss of order is real)."""
    T = math.pi / OMEGA
    dts = [T / 80, T / 160, T / 320, T / 640, T / 1280]
    errors = [clearance_error(dt, zeta=0.1)[0] for dt in dts]
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert slope > 0.8, (errors, slope)
    assert errors[-1] < 1e-3
    assert errors[2] > 5 * clearance_error(T / 320, zeta=0.0)[0]


def test_contact_law_never_pulls_and_matches_the_no_pull_reference():
    """No-pull convention: with zeta = 0.3 the total force k x + c x' would turn negative
    before x = 0; the element clamps it at zero. At every step the torque the mesh puts on
    the pinion opposes S (pushes the members apart: -r_p W_t sign(S)), never pulls, and S
    follows the exact reference that ends each contact when the force reaches zero
    (within 1% of B0)."""
    zeta = 0.3
    T = math.pi / OMEGA
    err, stats, onsets = clearance_error(T / 400, zeta=zeta)
    B0, V0 = 1e-4, 0.2
    model = torsional_pair(B0, zeta, speed_p=V0 / R_P)
    gear = next(e for e in model.nonlinear if isinstance(e, GearImpact))
    torques, gaps, pulls = [], [], []

    def on_step(s, info):
        f = element_force(model, s.q, s.v)
        S = gear.w_S @ s.q
        torques.append(f[0])
        gaps.append(S)
        # Linear contact force without the clamp, on the active flank:
        x = abs(S) - B0
        pulls.append(x > 0 and K_MESH * x + 2 * zeta * OMEGA * M_EFF * math.copysign(1, S)
                     * (gear.w_S @ s.v) < 0)
    integrate(model, NewmarkStepper(model, rtol=1e-11), 3 * T + 4 * B0 / V0, T / 400,
              on_step=on_step)
    torques, gaps = np.array(torques), np.array(gaps)
    assert np.all(torques * np.sign(gaps) <= 0.0)
    assert np.any(pulls), "the case must reach the clamp for the test to mean anything"
    assert np.all(torques[np.array(pulls)] == 0.0)
    assert err < 1e-2
    assert onsets >= 2


def test_undamped_energy_error_is_bounded_and_second_order():
    """docs/numerics.md: undamped contact under average acceleration keeps the energy residual
    bounded and O(dt^2). The largest |residual| over 0.05 s (about 14 impacts) stays below
    1% of the energy, and halving dt cuts it by more than 3x (4x for second order)."""
    residuals = []
    E0 = 0.5 * M_EFF * 0.2 ** 2
    for dt in (math.pi / OMEGA / 40, math.pi / OMEGA / 80, math.pi / OMEGA / 160):
        model = torsional_pair(1e-4, speed_p=0.2 / R_P)
        stats = integrate(model, NewmarkStepper(model, rtol=1e-11), 0.05, dt)
        residuals.append(stats.energy_residual_max_J / E0)
    assert residuals[0] < 1e-2
    assert residuals[0] / residuals[1] > 3.0 and residuals[1] / residuals[2] > 3.0, residuals


# ----------------------------------------------------------- the bevel pair's tooth load
# The grinder's bevel pair written out from docs/grinder.md (and the scene's frame comment),
# not read from the element: the armature along +x with the pinion node at x = 0.150 m;
# the spindle along -z from (0.1675, 0, 0.005) m with the gear node 0.012 m down it, its
# pitch plane r_p below the armature axis; the axes meet at the cone apex x = 0.150 + r_g.
BEVEL_K, BEVEL_B0, BEVEL_E = 680000.0, 0.29e-3, 50e-6      # [N/m], [m], pitch errors [m]
BEVEL_R_P, BEVEL_R_G = 14 * 0.001 / 2, 35 * 0.001 / 2       # pitch radii, module 1 mm [m]
BEVEL_GAMMA_P, BEVEL_GAMMA_G = math.atan(14 / 35), math.atan(35 / 14)   # pitch cones [rad]
BEVEL_ALPHA = math.radians(20.0)                            # pressure angle [rad]
X_AXIS, Z_AXIS = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
PINION_NODE = 0.150 * X_AXIS
GEAR_NODE = np.array([0.150 + BEVEL_R_G, 0.0, -BEVEL_R_P])
APEX = np.array([0.150 + BEVEL_R_G, 0.0, 0.0])
AXIS_P, AXIS_G = X_AXIS, -Z_AXIS            # positive pinion rotation drives positive spindle


def bevel_flank_normals():
    """Pitch point P [m], the members' offsets rho = P - node [m], and the force on the
    gear per unit tangential load W_t on the forward and the reverse flank (docs/grinder.md):
    tangential +-t, radial tan(alpha) cos(gamma_g) towards the gear's axis and axial
    tan(alpha) sin(gamma_g) along its axis away from the cone apex (the pinion gets the
    opposite, whose radial and axial parts push it away too)."""
    P = PINION_NODE - BEVEL_R_P * Z_AXIS          # the pinion's pitch circle facing the gear
    rho_p, rho_g = P - PINION_NODE, P - GEAR_NODE
    t = np.cross(AXIS_P, rho_p) / BEVEL_R_P      # where the pinion's pitch point moves
    to_gear_axis = -rho_g / np.linalg.norm(rho_g)
    away_from_apex = (GEAR_NODE - APEX) / np.linalg.norm(GEAR_NODE - APEX)
    tan_a = math.tan(BEVEL_ALPHA)
    separating = tan_a * (math.cos(BEVEL_GAMMA_G) * to_gear_axis
                          + math.sin(BEVEL_GAMMA_G) * away_from_apex)
    return P, rho_p, rho_g, t, (t + separating, -t + separating)


def sawtooth(e, theta):
    """Paper Eqs. 5-6: E = e theta / 2 pi on 0 <= theta < 2 pi [m]."""
    return e * (theta % (2 * math.pi)) / (2 * math.pi)


def set_member_motion(lay, q, shaft, s, u, rotation):
    """Put a rigid motion of the member at station s into q: translation u [m] and small
    rotation vector [rad], both global; every torsion node of the shaft gets the rotation
    about its axis (a rigid twist), the beam node the rest, in the shaft's frame."""
    frame = lay.shafts[shaft].frame
    node = lay.beam_node(shaft, s)
    local_u, local_r = frame @ u, frame @ rotation
    for k in range(3):
        q[lay.beam_dof(shaft, node, k)] = local_u[k]
    q[lay.beam_dof(shaft, node, 3)] = local_r[1]
    q[lay.beam_dof(shaft, node, 4)] = local_r[2]
    q[lay.shaft_torsion_indices(shaft)] = local_r[0]


def member_resultants(lay, f, shaft, s):
    """Global force [N] and moment [N m] that the generalized force f puts on the member
    at station s (virtual work through the shaft's frame)."""
    frame = lay.shafts[shaft].frame
    node = lay.beam_node(shaft, s)
    F = sum(f[lay.beam_dof(shaft, node, k)] * frame[k] for k in range(3))
    torque = sum(f[i] for i in lay.shaft_torsion_indices(shaft))
    M = (torque * frame[0] + f[lay.beam_dof(shaft, node, 3)] * frame[1]
         + f[lay.beam_dof(shaft, node, 4)] * frame[2])
    return F, M


# Motions of the two members (global, SI): micrometre translations and 1e-4 rad bending
# rotations in every direction, so that each one enters the penetration.
U_PINION = np.array([3e-6, -2e-6, 4e-6])
U_GEAR = np.array([-1.5e-6, 2.5e-6, -3e-6])
BEND_PINION = np.array([0.0, 2e-4, -1.5e-4])      # about y and z (the armature bends)
BEND_GEAR = np.array([-1e-4, 2.5e-4, 0.0])        # about x and y (the spindle bends)


@pytest.fixture(scope="module")
def grinder_rigid_model():
    from coupling.scene.build import build_rotor
    from coupling.scene.load import load_scene

    return build_rotor(load_scene("grinder-rigid"))


@pytest.mark.parametrize("flank, theta_p, theta_g", [(0, 0.06, 0.002), (1, -0.06, -0.001)])
def test_bevel_tooth_load_is_k_times_the_flank_penetration_from_the_geometry(
        flank, theta_p, theta_g, grinder_rigid_model):
    """Reference: the paper's Eqs. 4 and 7-9 with one normal per flank (docs/grinder.md),
    written out here from the grinder's geometry alone (pitch radii 7 and 17.5 mm, pitch
    cones atan(14/35) and atan(35/14), pressure angle 20 deg, the nodes' positions): the
    penetration of a flank is the approach of the two members' pitch points along that
    flank's force direction m (per unit tangential load, so it is measured on the pitch
    circle like S), from the nodes' translations u and rotations theta (twist plus
    bending: u + theta x rho), plus the pitch errors (sawtooth, e = 50 um each) minus B0:
    d_f = (U_p - U_g).m_f + E_p - E_g - B0, d_r = (U_p - U_g).m_r - (E_p - E_g) - B0.
    The element's tangential load W_t [N] must be k d of the loaded flank (k = 680 kN/m),
    the other flank's zero; the force on the gear W_t m, on the pinion -W_t m, and the
    moments about the nodes rho x F [N m]: all to 1e-9 relative (round-off of d, a
    difference of ~1e-4 m quantities, is ~1e-12)."""
    model = grinder_rigid_model
    gear = next(e for e in model.nonlinear if isinstance(e, GearImpact))
    lay = model.layout
    P, rho_p, rho_g, t, normals = bevel_flank_normals()
    rot_p, rot_g = theta_p * AXIS_P + BEND_PINION, theta_g * AXIS_G + BEND_GEAR
    q = np.zeros(model.n)
    set_member_motion(lay, q, "armature", 0.150, U_PINION, rot_p)
    set_member_motion(lay, q, "spindle", 0.012, U_GEAR, rot_g)
    approach = (U_PINION + np.cross(rot_p, rho_p)) - (U_GEAR + np.cross(rot_g, rho_g))
    E = sawtooth(BEVEL_E, theta_p) - sawtooth(BEVEL_E, theta_g)
    d = (approach @ normals[0] + E - BEVEL_B0, approach @ normals[1] - E - BEVEL_B0)
    assert d[flank] > 1e-5 and d[1 - flank] < 0.0, d          # the case is what it says
    W_t = BEVEL_K * d[flank]

    loads = gear.contact_forces(q, np.zeros(model.n))
    print(f"flank {flank}: penetration {d[flank] * 1e6:.4f} um, W_t = k d {W_t:.6f} N, "
          f"element {loads[flank][0]:.6f} N")
    assert loads[flank][0] == pytest.approx(W_t, rel=1e-9)
    assert loads[1 - flank] == (0.0, 0.0)
    f = element_force(model, q)
    F_p, M_p = member_resultants(lay, f, "armature", 0.150)
    F_g, M_g = member_resultants(lay, f, "spindle", 0.012)
    scale = W_t * np.linalg.norm(normals[flank])
    np.testing.assert_allclose(F_g, W_t * normals[flank], rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(F_p, -W_t * normals[flank], rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(M_g, np.cross(rho_g, F_g), rtol=0, atol=1e-9 * scale * BEVEL_R_G)
    np.testing.assert_allclose(M_p, np.cross(rho_p, F_p), rtol=0, atol=1e-9 * scale * BEVEL_R_P)


def test_paper_backlash_sensitivity_sets_the_load_from_the_node_translations():
    """Reference: the paper's Eqs. 4, 7 and 8 with its single sensitivity n_B, written out
    here: S = r_p theta_p - r_g theta_g + E_p - E_g on the pitch circle (torsion only),
    Delta B = (U_p - U_g).n_B from the nodes' translations (n_B = z, the pinion's side of
    the mesh), d_f = S - B0 - Delta B; W_t = k d_f [N] to 1e-9, and the load still acts
    along the flank's m of docs/grinder.md (the bearings feel W_t and its separating parts):
    force on the pinion -W_t m_f to 1e-9. The members' bending rotations do not enter
    Delta B here (Eq. 8 has the translations only): they are set too, to show it."""
    import dataclasses

    from coupling.scene.build import build_rotor
    from coupling.scene.load import load_scene

    scene = load_scene("grinder-rigid")
    g = dataclasses.replace(scene.gears[0], backlash_sensitivity=(0.0, 0.0, 1.0))
    model = build_rotor(dataclasses.replace(scene, gears=(g,)))
    gear = next(e for e in model.nonlinear if isinstance(e, GearImpact))
    lay = model.layout
    theta_p, theta_g = 0.06, 0.002
    q = np.zeros(model.n)
    set_member_motion(lay, q, "armature", 0.150, U_PINION, theta_p * AXIS_P + BEND_PINION)
    set_member_motion(lay, q, "spindle", 0.012, U_GEAR, theta_g * AXIS_G + BEND_GEAR)
    S = (BEVEL_R_P * theta_p - BEVEL_R_G * theta_g
         + sawtooth(BEVEL_E, theta_p) - sawtooth(BEVEL_E, theta_g))
    delta_B = (U_PINION - U_GEAR) @ Z_AXIS
    sig = gear.signals(0.0, q, q * 0, q * 0)
    assert sig["bevel_S_m"] == pytest.approx(S, rel=1e-12)
    assert sig["bevel_backlash_forward_m"] == pytest.approx(BEVEL_B0 + delta_B, rel=1e-12)
    assert sig["bevel_backlash_reverse_m"] == pytest.approx(BEVEL_B0 + delta_B, rel=1e-12)
    W_t = BEVEL_K * (S - BEVEL_B0 - delta_B)
    assert W_t > 10.0
    assert gear.contact_forces(q, q * 0)[0][0] == pytest.approx(W_t, rel=1e-9)
    F_p, _ = member_resultants(lay, element_force(model, q), "armature", 0.150)
    m_f = bevel_flank_normals()[4][0]
    np.testing.assert_allclose(F_p, -W_t * m_f, rtol=0, atol=1e-9 * W_t)


def test_bevel_flank_directions_follow_the_pitch_cones():
    """docs/grinder.md: on each member the tooth force splits into W_t, a radial part
    W_t tan(alpha) cos(gamma) and an axial part W_t tan(alpha) sin(gamma); the separating
    parts are the same on both flanks. Pitch cone angles atan(14/35) = 21.80 deg."""
    from coupling.scene.build import build_rotor
    from coupling.scene.load import load_scene

    model = build_rotor(load_scene("grinder-rigid"))
    geo = next(e for e in model.nonlinear if isinstance(e, GearImpact)).geo
    assert math.degrees(geo.cone_p) == pytest.approx(21.80, abs=0.01)
    assert math.degrees(geo.cone_g) == pytest.approx(68.20, abs=0.01)
    tan_a = math.tan(math.radians(20.0))
    x, z = np.array([1.0, 0, 0]), np.array([0, 0, 1.0])
    # Force on the pinion is -m: its axial part (along x, pinion axis) and radial part.
    for m in (geo.m_forward, geo.m_reverse):
        assert abs(-m @ x) == pytest.approx(tan_a * math.sin(geo.cone_p), rel=1e-9)
        assert abs(-m @ z) == pytest.approx(tan_a * math.cos(geo.cone_p), rel=1e-9)
        assert abs(m @ geo.t) == pytest.approx(1.0, rel=1e-12)
    assert geo.m_forward @ geo.t == pytest.approx(-(geo.m_reverse @ geo.t))


def test_backlash_grows_when_the_members_separate():
    """Delta B (paper Eq. 8): moving the gear away from the pinion along s_hat by d raises
    both flanks' backlash by d tan(alpha); moving it along the tangent t raises the forward
    backlash and lowers the reverse one by d."""
    from coupling.scene.build import build_rotor
    from coupling.scene.load import load_scene

    model = build_rotor(load_scene("grinder-rigid"))
    gear = next(e for e in model.nonlinear if isinstance(e, GearImpact))
    lay, geo, d = model.layout, gear.geo, 1e-6
    for direction, dBf, dBr in ((geo.s_hat, d * math.tan(math.radians(20)), None),
                                (geo.t, d, -d)):
        # The gear node displaced by d * direction (global), through its local DOFs.
        node = lay.beam_node("spindle", 0.012)
        q = np.zeros(model.n)
        local = lay.shafts["spindle"].frame @ (d * np.asarray(direction))
        for k in range(3):
            q[lay.beam_dof("spindle", node, k)] = local[k]
        sig = gear.signals(0.0, q, q * 0, q * 0)
        assert sig["bevel_backlash_forward_m"] - gear.B0 == pytest.approx(dBf, rel=1e-9)
        if dBr is not None:
            assert sig["bevel_backlash_reverse_m"] - gear.B0 == pytest.approx(dBr, rel=1e-9)
        else:
            assert sig["bevel_backlash_reverse_m"] - gear.B0 == pytest.approx(dBf, rel=1e-9)


def test_pitch_error_forms():
    """Paper Eqs. 5-6 (sawtooth e theta/2 pi on 0..2 pi), the once-per-revolution sinusoid
    and a per-tooth table interpolated periodically; slopes by central differences."""
    paper = PitchError("paper", 50e-6)
    assert paper(math.pi)[0] == pytest.approx(25e-6)
    assert paper(2 * math.pi + 0.5 * math.pi)[0] == pytest.approx(12.5e-6)
    sine = PitchError("sinusoid", 10e-6, phase=0.3)
    table = PitchError("table", table=(0.0, 5e-6, -3e-6, 2e-6))
    assert table(0.0)[0] == 0.0 and table(2 * math.pi / 4)[0] == pytest.approx(5e-6)
    assert table(2 * math.pi * 3.5 / 4)[0] == pytest.approx(1e-6)        # wraps to tooth 0
    assert table(-2 * math.pi / 4)[0] == pytest.approx(2e-6)             # periodic
    for pe in (paper, sine, table):
        for theta in (0.3, 1.7, 4.1):
            h = 1e-6
            slope = (pe(theta + h)[0] - pe(theta - h)[0]) / (2 * h)
            assert pe(theta)[1] == pytest.approx(slope, rel=1e-5, abs=1e-12)



def test_sawtooth_reads_no_error_a_round_off_below_its_start():
    """The paper's sawtooth (Eqs. 5-6) jumps from e back to 0 at theta = 0, where every run
    starts. A backward rotation of round-off size (the pinion's torsion lags by 1e-13 rad
    in the first steps) must read E = 0, not the full e: closed form E = e theta / 2 pi
    with the jump 1e-9 rad below each whole turn; a real backward rotation (1e-6 rad)
    still reads the previous tooth's e."""
    e = 50e-6
    paper = PitchError("paper", e)
    for theta in (-1e-13, -7e-13, 2 * math.pi - 1e-13, -2 * math.pi - 1e-12):
        assert abs(paper(theta)[0]) < 1e-15, theta
    assert paper(-1e-6)[0] == pytest.approx(e * (1.0 - 1e-6 / (2 * math.pi)), rel=1e-12)


@pytest.mark.parametrize("engine", ["python", "native"])
def test_grinder_start_shows_no_pitch_error_spike_before_the_pinion_turns(engine):
    """grinder-rigid from rest: over the first 60 us the pinion turns by less than 1e-5 rad
    (the torque pulsation starts from 0), so S = r_p theta_p + E_p - ... stays under
    1e-7 m, far below the sawtooth's e = 50 um that a round-off flip at theta = 0 used to
    put into S at t = 10-30 us (both engines)."""
    from coupling.run.simulate import simulate
    from coupling.scene.load import load_scene
    from rotor import native

    if engine == "native" and not native.available()[0]:
        pytest.fail("the native kernel is not built: " + native.available()[1])
    result, _ = simulate(load_scene("grinder-rigid"), t_end=6e-5, engine=engine)
    S = np.asarray(result.signals["bevel_S_m"])
    assert len(S) >= 3 and np.max(np.abs(S)) < 1e-7, S

def test_pitch_errors_shift_the_relative_displacement():
    """S = S_p + E_p - (S_g + E_g) (paper Eq. 4) on the external spur pair, where the gear
    meshes turning negatively about its axis: S_g and E_g are taken in that sense."""
    model = torsional_pair(1e-3, errors=(PitchError("paper", 40e-6), PitchError("paper", 10e-6)))
    gear = next(e for e in model.nonlinear if isinstance(e, GearImpact))
    q = np.zeros(model.n)
    q[0] = math.pi            # pinion half a turn: E_p = 20 um
    q[1] = -0.5 * math.pi     # gear a quarter turn in its meshing sense: E_g = 2.5 um
    S = gear.signals(0.0, q, q * 0, q * 0)["mesh_S_m"]
    S_p, S_g = R_P * math.pi, R_G * 0.5 * math.pi
    assert S == pytest.approx(S_p + 20e-6 - (S_g + 2.5e-6), rel=1e-12)

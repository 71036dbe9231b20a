"""Rotor-housing coupling: the three strategies, the residual flexibility in series with
the bearings, the motor reaction on the stator and the suspension of the rigid-body modes.

Housings are synthetic (ModesData built here or in test_coupled): no FEniCSx.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from coupling.modal_housing import housing_block, select_modes, stator_rotation_row
from coupling.partitioned import PartitionedStepper
from coupling.run.simulate import simulate
from housing.modes_file import ModesData
from rotor.elements import Bearing, Disk
from rotor.motor import Motor, linear_motor_law
from rotor.integrators import IntegrationError, NewmarkStepper, integrate
from rotor.model import assemble
from rotor.shaft import Shaft
from tests.test_coupled import grinder_housing, short


def with_coupling(scene, coupling, **housing):
    return dataclasses.replace(scene, housing=dataclasses.replace(
        scene.housing, coupling=coupling, **housing))


# ----------------------------------------------------------- 1. the three strategies agree
def test_three_strategies_agree_on_the_grinder_start():
    """The grinder rotor on a 1.5 kg block with one elastic mode at 3 kHz, 20 ms from rest
    through the first impacts. Reference: the condensed (monolithic) run. The fixed-point
    and Aitken exchanges converge each step to interface_rtol = 1e-10, so S and every
    bearing force agree with it to 1e-6 of their peaks (observed ~1e-9). Each exchange
    records its interface iterations (fixed-point: about 3 per step here)."""
    scene, modes = grinder_housing(1.5, elastic_hz=3000.0, radius=0.05)
    scene = short(scene, 0.02)
    runs = {}
    for coupling in ("condensed", "fixed-point", "aitken"):
        runs[coupling] = simulate(with_coupling(scene, coupling, interface_rtol=1e-10),
                                  modes=modes)
    ref, _ = runs["condensed"]
    keys = ["bevel_S_m", "bevel_impact_force_N"] + [
        k for k in ref.signals if k.startswith("bearing_") and k.endswith("_N")]
    assert np.max(np.abs(ref.signals["bevel_impact_force_N"])) > 10.0       # impacts
    for coupling in ("fixed-point", "aitken"):
        result, stats = runs[coupling]
        assert stats.status == "ok"
        worst = max(np.max(np.abs(result.signals[k] - ref.signals[k]))
                    / max(np.max(np.abs(ref.signals[k])), 1e-300) for k in keys)
        mean = stats.extra["mean_interface_iterations_per_step"]
        print(f"{coupling}: largest difference / peak {worst:.3g}, {mean:.2f} exchanges/step")
        assert worst < 1e-6, (coupling, worst)
        assert 1.0 < mean < 20.0
        assert stats.extra["coupling"] == coupling
    assert "mean_interface_iterations_per_step" not in runs["condensed"][1].extra


# --------------------------------------------- 2. stiff bearing, light housing: divergence
def _stiff_pair(k_b=1e9, m_h=1e-3, k_h=1e7):
    """A 1 kg disk on a bearing of radial stiffness k_b [N/m] into a one-mode housing of
    mass m_h [kg] and stiffness k_h [N/m] along y; the disk starts at 0.1 m/s along y.
    One plain exchange multiplies the seat-motion error by
    -k_b (4 m_r/dt^2) / (4 m_r/dt^2 + k_b) / (4 m_h/dt^2 + k_h)  (exchange_factor: -19.5 at
    dt = 10 us)."""
    shaft = Shaft("s", length=0.1, d_outer=0.01, E=2e11, G=8e10, rho=0.0, beam_elements=1)
    modes = ModesData(
        frequencies_hz=np.array([np.sqrt(k_h / m_h) / (2 * np.pi)]),
        modal_masses_kg=np.ones(1), damping_ratios=np.zeros(1), seat_names=("seat",),
        phi_seats=(np.array([0.0, 1.0, 0.0]) / np.sqrt(m_h)).reshape(1, 3, 1),
        residual_flexibility_m_per_N=np.zeros((3, 3)), sensor_names=(),
        phi_sensors=np.zeros((0, 3, 1)), points=np.zeros((0, 3)), cells=np.zeros((0, 4), int),
        cell_type="tetra", mode_shapes=np.zeros((1, 0, 3)), n_rigid_modes=0, total_mass_kg=m_h)
    elements = [Disk("d", "s", 0.0, 1.0, Ip=1e-4, Id=1e-4),
                Bearing("b", "s", 0.0, k_r=k_b, k1=k_b, seat="seat")]
    model = assemble([shaft], elements, block=housing_block(modes))
    v0 = 0.1 * model.layout.translation_row("s", 0.0, (0, 1, 0))
    return model, np.zeros(model.n), v0


def exchange_factor(k_b, m_r, m_h, k_h, dt, beta=0.25):
    """The closed-form factor by which one plain Dirichlet-Neumann exchange multiplies the
    seat-motion error of a Newmark step (docs/numerics.md, "Rotor-housing coupling"), for
    a disk m_r [kg] on a bearing k_b [N/m] into a one-mode housing (seat modal mass m_h
    [kg], stiffness k_h [N/m]). With c = 1/(beta dt^2): the rotor, solved with the seat
    held, moves by k_b e / (c m_r + k_b) per seat error e, so the bearing force on the
    seat changes by -k_b c m_r / (c m_r + k_b) e (the rotor side's effective stiffness in
    series with the bearing), and the housing answers with 1 / (c m_h + k_h) of it:
        lambda = -k_b c m_r / ((c m_r + k_b) (c m_h + k_h)).
    The exchange is linear, so every exchange has this factor; |lambda| > 1 diverges."""
    c = 1.0 / (beta * dt * dt)
    return -k_b * c * m_r / ((c * m_r + k_b) * (c * m_h + k_h))


class _SeatRecorder(PartitionedStepper):
    """The plain exchange, recording the seat displacement S Delta_H~ [m] the housing
    answers with at each exchange (its successive differences are the guesses' errors
    times lambda - 1, so their ratios are lambda)."""

    def _housing_step(self, F_H, s0, dt):
        d_H = super()._housing_step(F_H, s0, dt)
        self.seats.append(float((self.S @ d_H)[1]))          # the seat's y
        return d_H


@pytest.mark.parametrize("k_b, expected_words", [
    (1e9, "growing x19.5 per exchange"),          # the README's case
    (1e8, "growing x2 per exchange"),
    (1e7, None),                                  # |lambda| = 0.2: converges
])
def test_fixed_point_exchange_factor_is_the_closed_form(k_b, expected_words):
    """Reference: exchange_factor's closed form for the disk of _stiff_pair (m_r = 1 kg)
    on a bearing k_b into a housing mode of m_h = 1 g and k_h = 1e7 N/m, Newmark at
    dt = 10 us (beta dt^2 / m_h = 2.5e-8 m/N): lambda = -19.51 at k_b = 1e9 N/m (the
    README's stiff bearing), -1.995 at 1e8 and -0.19995 at 1e7 N/m. The ratio of
    successive changes of the housing's answer (the seat error's growth, signed) is
    lambda within 1 % at every exchange of the first step (measured 4e-16 to 4e-13); the
    failure message's factor, (last / first residual)^(1/(n - 1)), is |lambda| within
    1 %; at k_b = 1e7 N/m the step converges (no failure)."""
    dt = 1e-5
    lam = exchange_factor(k_b, 1.0, 1e-3, 1e7, dt)
    model, q0, v0 = _stiff_pair(k_b=k_b)
    stepper = _SeatRecorder(model, "fixed-point")
    stepper.seats = []
    if expected_words is None:
        stats = integrate(model, stepper, dt, dt, q0, v0, max_halvings=0)
        assert stats.status == "ok" and stepper.max_interface_seen == len(stepper.seats)
    else:
        with pytest.raises(IntegrationError) as err:
            integrate(model, stepper, dt, dt, q0, v0, max_halvings=0)
        message = str(err.value)
        assert expected_words in message, message
        printed = float(message.split("growing x")[1].split(" ")[0])
        assert printed == pytest.approx(abs(lam), rel=0.01), (printed, lam)
    changes = np.diff(stepper.seats)
    ratios = changes[1:] / changes[:-1]
    # While the changes are well above the rotor's Newton tolerance (rtol 1e-8).
    ratios = ratios[: 4 if abs(lam) < 1 else None]
    print(f"k_b = {k_b:g}: lambda = {lam:.6g}, largest deviation "
          f"{np.abs(ratios / lam - 1).max():.2g} over {len(ratios)} exchanges")
    assert len(ratios) >= 3
    np.testing.assert_allclose(ratios, lam, rtol=0.01)


def test_stiff_bearing_fixed_point_diverges_condensed_and_aitken_converge():
    """The plain exchange diverges (factor about -20 per exchange, see _stiff_pair) and the
    step fails with a message naming the interface, the growth and the cures; with no
    halvings allowed, the run stops at the first step. The condensed strategy runs, and
    Aitken's relaxation (a secant on this one-dimensional interface) converges too and
    agrees with it to 1e-8 of the peak displacement (reference: the condensed run)."""
    dt, t_end = 1e-5, 2e-3
    model, q0, v0 = _stiff_pair()
    with pytest.raises(IntegrationError) as err:
        integrate(model, PartitionedStepper(model, "fixed-point"), t_end, dt, q0, v0,
                  max_halvings=0)
    message = str(err.value)
    print(message)
    assert err.value.t == 0.0
    for words in ("interface did not converge", "diverges", "'aitken' or 'condensed'"):
        assert words in message

    histories = {}
    for name, stepper in (("condensed", NewmarkStepper(model, rtol=1e-10)),
                          ("aitken", PartitionedStepper(model, "aitken", interface_rtol=1e-10,
                                                        rtol=1e-10))):
        y = []
        row = model.layout.translation_row("s", 0.0, (0, 1, 0))
        stats = integrate(model, stepper, t_end, dt, q0, v0, max_halvings=0,
                          on_step=lambda s, info: y.append(row @ s.q))
        assert stats.status == "ok" and stats.halvings == 0
        histories[name] = np.array(y)
        print(name, stats.extra)
    peak = np.abs(histories["condensed"]).max()
    assert peak > 1e-5
    assert np.abs(histories["aitken"] - histories["condensed"]).max() < 1e-8 * peak


# ------------------------------------------------------------ 3. residual flexibility
def _two_mode_housing(w1, w2, phi1, phi2):
    """A grounded housing of two modes along y at one seat (no rigid-body modes), all of
    it kept: nothing left out (G_res = 0)."""
    return ModesData(
        frequencies_hz=np.array([w1, w2]) / (2 * np.pi), modal_masses_kg=np.ones(2),
        damping_ratios=np.zeros(2), seat_names=("seat",),
        phi_seats=np.array([[[0, 0], [phi1, phi2], [0, 0]]], float),
        residual_flexibility_m_per_N=np.zeros((3, 3)), sensor_names=(),
        phi_sensors=np.zeros((0, 3, 2)), points=np.zeros((0, 3)), cells=np.zeros((0, 4), int),
        cell_type="tetra", mode_shapes=np.zeros((2, 0, 3)), n_rigid_modes=0, total_mass_kg=1.0)


@pytest.mark.parametrize("residual", [True, False], ids=["with", "without"])
def test_residual_flexibility_restores_the_static_seat_compliance(residual):
    """Reference: closed form. A disk on a bearing k_b into a housing whose seat has the
    static flexibility g = phi1^2/w1^2 + phi2^2/w2^2. Keeping mode 1 only, a static
    lateral force F on the disk deflects it by F (1/k_b + g) exactly with the residual
    flexibility (1e-12), and by F (1/k_b + phi1^2/w1^2) without it (too stiff)."""
    w1, w2, phi1, phi2, k_b, F = 2 * np.pi * 800, 2 * np.pi * 5000, 1.2, 0.9, 1.5e7, 10.0
    full = _two_mode_housing(w1, w2, phi1, phi2)
    kept = select_modes(full, n_modes=1)
    assert kept.n_modes == 1
    np.testing.assert_allclose(kept.residual_flexibility_m_per_N[1, 1], phi2 ** 2 / w2 ** 2,
                               rtol=1e-14)
    shaft = Shaft("s", length=0.1, d_outer=0.01, E=2e11, G=8e10, rho=0.0, beam_elements=1)
    elements = [Disk("d", "s", 0.0, 0.5, Ip=1e-4, Id=1e-4),
                Bearing("b", "s", 0.0, k_r=k_b, k1=k_b, seat="seat")]
    model = assemble([shaft], elements, block=housing_block(kept, residual_flexibility=residual))
    lay = model.layout
    assert any(".res" in n for n in lay.names) == residual
    row = lay.translation_row("s", 0.0, (0, 1, 0))
    # The shaft on one bearing is free to turn about its axis and to pivot about the
    # bearing: both leave the loaded row still (row is orthogonal to K's null space), so
    # the least-squares solution gives its deflection uniquely.
    x = np.linalg.lstsq(model.K, F * row, rcond=1e-14)[0]
    np.testing.assert_allclose(model.K @ x, F * row, atol=1e-9 * F)
    g = phi1 ** 2 / w1 ** 2 + (phi2 ** 2 / w2 ** 2 if residual else 0.0)
    np.testing.assert_allclose(row @ x, F * (1 / k_b + g), rtol=1e-9)


def test_two_seats_with_a_full_residual_flexibility_have_the_series_static_compliance():
    """Reference: closed form (README "The coupled grinder", coupling/modal_housing.py:
    the residual flexibility, a massless static correction in series with each bearing).
    Two seats a and b on a grounded housing (no rigid-body modes) with two elastic modes
    (800 and 2600 Hz, random shapes at both seats) and a full 6 x 6 residual flexibility
    G_file = B B^T (random B, entries up to 3e-7 m/N, every seat-to-seat term nonzero);
    only mode 1 is kept, so select_modes adds mode 2's phi phi^T / w^2 to it. One massless
    shaft per seat (one of them oblique), each on one isotropic bearing k_b = 2e7 N/m
    (radial and axial) into its seat. A static force on the two bearing points then
    deflects them by
        u = (I / k_b + G_file + sum over both modes phi phi^T / w^2) F,
    the bearing in series with the seats' whole static flexibility, coupled between the
    seats. The 6 x 6 compliance of the model (K solved for a unit force on each of the six
    components) matches it to 1e-9 of its largest term (measured 1.5e-14); without the
    seat-to-seat terms of G_file it would be off by up to their size, 1e-7 m/N."""
    rng = np.random.default_rng(14)
    k_b = 2e7
    B = 1.5e-4 * rng.standard_normal((6, 6))
    G_file = B @ B.T
    assert np.abs(G_file[:3, 3:]).min() > 1e-10          # seat-to-seat terms everywhere
    w = 2 * np.pi * np.array([800.0, 2600.0])
    phi = 1.2 * rng.standard_normal((2, 3, 2))            # (seat, direction, mode)
    full = ModesData(
        frequencies_hz=w / (2 * np.pi), modal_masses_kg=np.ones(2), damping_ratios=np.zeros(2),
        seat_names=("a", "b"), phi_seats=phi, residual_flexibility_m_per_N=G_file,
        sensor_names=(), phi_sensors=np.zeros((0, 3, 2)), points=np.zeros((0, 3)),
        cells=np.zeros((0, 4), int), cell_type="tetra", mode_shapes=np.zeros((2, 0, 3)),
        n_rigid_modes=0, total_mass_kg=1.0)
    kept = select_modes(full, n_modes=1)
    P = phi.reshape(6, 2)
    expected = np.eye(6) / k_b + G_file + (P / w ** 2) @ P.T
    shafts = [Shaft("s1", length=0.1, d_outer=0.01, E=2e11, G=8e10, rho=0.0, beam_elements=1),
              Shaft("s2", length=0.1, d_outer=0.01, E=2e11, G=8e10, rho=0.0, beam_elements=1,
                    start=np.array([0.0, 0.05, 0.0]), direction=np.array([0.0, 0.6, 0.8]))]
    elements = [Disk("d1", "s1", 0.0, 0.5, Ip=1e-4, Id=1e-4),
                Disk("d2", "s2", 0.0, 0.5, Ip=1e-4, Id=1e-4),
                Bearing("ba", "s1", 0.0, k_r=k_b, k1=k_b, seat="a"),
                Bearing("bb", "s2", 0.0, k_r=k_b, k1=k_b, seat="b")]
    model = assemble(shafts, elements, block=housing_block(kept, residual_flexibility=True))
    lay = model.layout
    rows = np.array([lay.translation_row(s, 0.0, e) for s in ("s1", "s2") for e in np.eye(3)])
    # Each shaft on one bearing is free to turn and to pivot about it; the loaded rows are
    # orthogonal to those motions, so least squares gives their deflections uniquely.
    X = np.linalg.lstsq(model.K, rows.T, rcond=1e-14)[0]
    np.testing.assert_allclose(model.K @ X, rows.T, atol=1e-9)
    compliance = rows @ X
    worst = np.abs(compliance - expected).max() / np.abs(expected).max()
    print(f"largest compliance error {worst:.2g} of {np.abs(expected).max():.3g} m/N")
    assert worst < 1e-9, worst


def test_residual_flexibility_seat_dofs_are_massless_and_the_run_starts():
    """The seats' static corrections are massless DOFs: the initial acceleration is found on
    the massive rows and a run from rest through impacts succeeds (grinder rotor on a
    1.5 kg block whose residual flexibility is 1e-7 m/N per seat direction)."""
    scene, modes = grinder_housing(1.5, elastic_hz=3000.0, radius=0.05)
    n = len(modes.seat_names)
    modes = dataclasses.replace(modes, residual_flexibility_m_per_N=1e-7 * np.eye(3 * n))
    result, stats = simulate(short(scene, 0.01), modes=modes)
    assert stats.status == "ok"
    assert np.all(np.isfinite(result.signals["bevel_S_m"]))


# ----------------------------------------------------------------- 4. motor reaction
def test_stator_rotation_row_reads_a_rigid_rotation():
    """Closed form: on the block housing of test_coupled, the rotation mode about x through
    the block centre turns the stator ring by 1/sqrt(I) per unit modal coordinate; the
    translations and the other rotations do not turn it about the motor axis (1e-12)."""
    scene, modes = grinder_housing(2.0, radius=0.1)
    psi = stator_rotation_row(modes, (0.035, -1, -1), (0.085, 1, 1), (0, 0, 0), (1, 0, 0))
    inertia = 2.0 * 0.1 ** 2
    np.testing.assert_allclose(psi[3], 1 / np.sqrt(inertia), rtol=1e-12)
    np.testing.assert_allclose(np.delete(psi, 3), 0.0, atol=1e-12 / np.sqrt(inertia))


def _motor_in_free_housing(reaction: bool):
    """An armature (along x) on two bearings in a free 2 kg block; the motor's torque and,
    if ``reaction``, its reaction on the stator; no losses, no gear."""
    from coupling.modal_housing import MotorReaction
    from tests.test_coupled import block_modes

    seats = {"rear": (0.005, 0, 0), "front": (0.125, 0, 0)}
    modes = block_modes(2.0, seats, radius=0.05)
    shaft = Shaft("a", length=0.155, d_outer=0.01, E=206e9, G=79e9, rho=7850.0,
                  beam_elements=4, torsion_elements=2)
    motor = Motor("a", 0.06, linear_motor_law(0.8, 1500.0))
    elements = [Disk("core", "a", 0.06, 0.3, 6e-5, 9e-5),
                Bearing("rear", "a", 0.005, k_r=1e7, c_r=50, k1=2e5, seat="rear"),
                Bearing("front", "a", 0.125, k_r=1.5e7, c_r=50, k1=1.5e7, seat="front"),
                motor]
    model = assemble([shaft], elements, block=housing_block(modes))
    lay = model.layout
    if reaction:
        psi = stator_rotation_row(modes, (0.035, -1, -1), (0.085, 1, 1), (0, 0, 0), (1, 0, 0))
        model.nonlinear.append(MotorReaction(motor, lay.torsion_row("a", 0.06), psi,
                                             lay.extra_indices[:modes.n_modes], lay.n))
    return model, modes


@pytest.mark.parametrize("reaction", [True, False], ids=["reaction", "no-reaction"])
def test_motor_reaction_conserves_angular_momentum_about_the_axis(reaction):
    """Reference: conservation of angular momentum about the armature axis. With the
    reaction on the stator, armature and free housing together keep L_x = 0: the armature's
    J omega (0.032 N m s after 50 ms) is matched by the housing's sqrt(I) q3' to 1e-9 of it.
    Without the reaction, the housing gets none of it (its L_x stays below 1e-9 of the
    armature's) and L_x grows as the motor's torque integral."""
    model, modes = _motor_in_free_housing(reaction)
    lay = model.layout
    torsion = np.zeros(lay.n)
    torsion[lay.shaft_torsion_indices("a")] = 1.0
    q3 = lay.extra_indices[3]
    inertia = 2.0 * 0.05 ** 2
    last = {}
    stats = integrate(model, NewmarkStepper(model, rtol=1e-10), 0.05, 2e-5,
                      on_step=lambda s, info: last.update(v=s.v))
    assert stats.status == "ok"
    L_rotor = torsion @ (model.M @ last["v"])
    L_housing = np.sqrt(inertia) * last["v"][q3]
    print(f"L_rotor {L_rotor:.6g}, L_housing {L_housing:.6g} N m s")
    assert L_rotor > 1e-3
    if reaction:
        assert abs(L_rotor + L_housing) < 1e-9 * L_rotor
    else:
        assert abs(L_housing) < 1e-9 * L_rotor


def test_suspension_gives_the_rigid_body_modes_their_frequency():
    """housing_block: the six rigid-body modes get w_s^2 = (2 pi f_s)^2 and 2 zeta_s w_s,
    the elastic ones keep theirs (exact)."""
    _, modes = grinder_housing(2.0)
    free = housing_block(modes)
    hung = housing_block(modes, suspension_hz=25.0, suspension_damping=0.3)
    w_s = 2 * np.pi * 25.0
    np.testing.assert_array_equal(np.diag(free.K)[:6], 0.0)
    np.testing.assert_allclose(np.diag(hung.K)[:6], w_s ** 2, rtol=1e-15)
    np.testing.assert_allclose(np.diag(hung.C)[:6], 2 * 0.3 * w_s, rtol=1e-15)
    np.testing.assert_array_equal(np.diag(hung.K)[6:], np.diag(free.K)[6:])

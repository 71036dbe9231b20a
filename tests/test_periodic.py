"""The periodic-orbit solver (rotor/periodic, docs/periodic.md) against closed forms:

- a linear two-inertia torsional system with a free mean rotation: the shot orbit against
  the closed-form harmonic response (1e-6 of the amplitude), the mean speed against the
  torque balance, the Floquet multipliers against exp(lambda T) of the ODE (1e-6), and
  the held-speed mode's holding torque against the balance (1e-9);
- the Kahraman & Singh dimensionless oscillator (docs/validation.md): below separation the
  orbit is the closed-form linear response (1e-6), and separation begins where the
  closed form says (Omega = 0.7089 for F_a = 0.1; 0.9038 and 1.1427 for F_a = 0.025, to
  the reference's 4 digits);
- a mass on a spring in series with a massless seat (a static correction's DOF, spring and
  damper to ground): the orbit against the closed-form harmonic response (1e-6 of the
  amplitude) and the multipliers against exp(lambda T) of the cubic det(K + l C + l^2 M)
  (1e-6; the massless node's velocity adds one multiplier 0);
- every element's exact tangent (add_jacobian) against central differences (1e-6).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from rotor.elements import Disk, Loss, central_difference_jacobian
from rotor.model import assemble
from rotor.periodic.floquet import floquet
from rotor.periodic.problem import PeriodicError, PeriodicProblem, rigid_rotation
from rotor.periodic.shooting import find_orbit, pack
from rotor.shaft import Shaft
from tests.periodic_models import AppliedTorque, KahramanSingh, SeriesSeat, linear_response

J1, J2, C1, C2 = 6.9e-5, 1.98e-4, 5e-4, 2e-5      # kg m^2, N m s/rad
T_MEAN, T_AMP, F_HZ, PHASE = 0.6, 0.1, 100.0, 0.3  # N m, N m, Hz, rad


def two_inertia():
    """Two disks on a torsionally elastic shaft (GJ/L), losses to ground on both, a mean
    and a harmonic torque on the first."""
    shaft = Shaft("s", 0.2, 0.01, 206e9, 79.3e9, 7850.0, torsion_elements=1)
    els = [Disk("d1", "s", 0.0, 0.3, J1), Disk("d2", "s", 0.2, 0.2, J2),
           Loss("l1", "s", 0.0, "linear", C1), Loss("l2", "s", 0.2, "linear", C2),
           AppliedTorque("T", "s", 0.0, T_MEAN, T_AMP, F_HZ, PHASE)]
    model = assemble([shaft], els, torsion_only=True)
    return model, model.nonlinear[-1].w


def closed_form(model, w, omega):
    """q(0), v(0) of the ODE's periodic solution turning at omega, with w . q(0) = 0:
    static twist + harmonic response (K - w^2 M + i w C)^-1 F."""
    M, C, K = model.M, model.C, model.K
    r = rigid_rotation(model)
    om = 2 * math.pi * F_HZ
    X = np.linalg.solve(K - om ** 2 * M + 1j * om * C, T_AMP * np.exp(1j * PHASE) * w)
    twist = np.linalg.lstsq(K, T_MEAN * w - omega * (C @ r), rcond=None)[0]
    q = twist + X.real
    q -= (w @ q) / (w @ r) * r
    return q, omega * r + (1j * om * X).real, X


def test_linear_two_inertia_free_speed_against_closed_form():
    model, w = two_inertia()
    r = rigid_rotation(model)
    omega = T_MEAN / (r @ model.C @ r)                 # the torque balance
    pb = PeriodicProblem(model, 1 / F_HZ, 4000, r, "free", omega, w)
    y0 = pack(pb, np.zeros(model.n), 0.9 * omega * r, 0.9 * omega, 0.0)
    scale = np.concatenate([np.full(model.n, 1e-3), np.full(model.n, 1.0), [omega]])
    orbit = find_orbit(pb, y0, scale, tol=1e-10)
    q_ref, v_ref, X = closed_form(model, w, omega)
    amp = np.abs(X).max()
    assert abs(orbit.omega - omega) < 1e-9 * omega
    assert np.abs(orbit.q0 - q_ref).max() < 1e-6 * amp
    assert np.abs(orbit.v0 - v_ref).max() < 1e-6 * 2 * math.pi * F_HZ * amp
    # Multipliers: exp(lambda T) of the first-order system; the shift's 1 is trivial.
    n = model.n
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(model.M, model.K), -np.linalg.solve(model.M, model.C)]])
    exact = np.exp(np.linalg.eigvals(A) / F_HZ)
    fl = floquet(orbit.monodromy, r)
    assert abs(fl.trivial - 1.0) < 1e-6
    rest = np.delete(exact, np.argmin(np.abs(exact - 1.0)))
    assert np.allclose(np.sort(np.abs(fl.multipliers)), np.sort(np.abs(rest)), rtol=1e-6)
    assert fl.stable


def test_held_speed_holding_torque_against_balance():
    model, w = two_inertia()
    r = rigid_rotation(model)
    held = 1.2 * T_MEAN / (r @ model.C @ r)
    pb = PeriodicProblem(model, 1 / F_HZ, 400, r, "held", held, w)
    scale = np.concatenate([np.full(model.n, 1e-3), np.full(model.n, 1.0), [1e-3]])
    orbit = find_orbit(pb, pack(pb, np.zeros(model.n), held * r, held, 0.0), scale, tol=1e-10)
    tau_ref = held * (r @ model.C @ r) / (r @ w) - T_MEAN
    assert abs(orbit.tau - tau_ref) < 1e-9 * abs(tau_ref)
    assert orbit.omega == held


def test_massless_seat_orbit_and_multipliers_against_closed_form():
    """DOFs without mass (the residual flexibility's static corrections) are first-order
    states of the step map: the orbit is the closed-form harmonic response and the
    multipliers are exp(lambda T) of the three roots, plus 0 for the node's velocity. The
    multipliers carry Newmark's second-order error (1.0e-6 at 4000 steps a period): they
    must be within 1e-6 at 8000 and converge at order 2 (the error ratio 4 within 10 %)."""
    model = SeriesSeat()
    Omega = model.nonlinear[0].Omega
    T = 2 * math.pi / Omega
    X = model.harmonic_response()
    amp = np.abs(X).max()
    exact = np.sort(np.abs(np.exp(model.exponents() * T)))
    errors = []
    for steps in (4000, 8000):
        orbit = find_orbit(PeriodicProblem(model, T, steps), np.zeros(4),
                           np.array([1e-5, 1e-5, 1e-2, 1e-2]), tol=1e-11)
        assert np.abs(orbit.q0 - X.real).max() < 1e-6 * amp
        assert np.abs(orbit.v0 - (1j * Omega * X).real).max() < 1e-6 * Omega * amp
        seat = (X[1] * np.exp(1j * Omega * orbit.run.t)).real
        assert np.abs(orbit.run.q[:, 1] - seat).max() < 1e-6 * amp
        mu = floquet(orbit.monodromy).multipliers
        assert abs(mu[-1]) < 1e-12                   # the massless node's velocity
        errors.append(np.abs(np.sort(np.abs(mu[:-1])) / exact - 1.0).max())
    assert errors[1] < 1e-6
    assert 3.6 < errors[0] / errors[1] < 4.4


@pytest.mark.parametrize("omega", [0.3, 0.5, 0.65])
def test_kahraman_singh_below_separation_is_the_linear_response(omega):
    zeta, F_m, F_a = 0.05, 0.1, 0.1
    model = KahramanSingh(zeta, F_m, F_a, omega)
    pb = PeriodicProblem(model, 2 * math.pi / omega, 4000)
    A, phi = linear_response(zeta, F_m, F_a, omega)
    orbit = find_orbit(pb, np.array([1.0 + F_m, 0.0]), np.ones(2), tol=1e-11)
    tau = orbit.run.t
    x_ref = 1.0 + F_m + A * np.cos(omega * tau - phi)
    assert np.abs(orbit.run.q[:, 0] - x_ref).max() < 1e-6 * A
    assert orbit.run.q[:, 0].min() > 1.0           # the teeth never separate


def _separation_margin(F_a, omega, zeta=0.05, F_m=0.1):
    """min x - 1 over the orbit at omega (negative: the teeth separate)."""
    A, phi = linear_response(zeta, F_m, F_a, omega)
    pb = PeriodicProblem(KahramanSingh(zeta, F_m, F_a, omega), 2 * math.pi / omega, 2000)
    guess = np.array([1.0 + F_m + A * math.cos(phi), A * omega * math.sin(phi)])
    orbit = find_orbit(pb, guess, np.ones(2), tol=1e-11)
    return orbit.run.q[:, 0].min() - 1.0


@pytest.mark.parametrize("F_a, omega_s, side", [(0.1, 0.7089, +1), (0.025, 0.9038, +1),
                                                (0.025, 1.1427, -1)])
def test_kahraman_singh_separation_onset(F_a, omega_s, side):
    """Separation begins where the linear amplitude equals F_m (docs/validation.md, given to
    4 digits): the margin changes sign within 1e-4 of the reference frequency."""
    before = _separation_margin(F_a, omega_s - side * 1e-4)
    after = _separation_margin(F_a, omega_s + side * 1e-4)
    assert before > 0.0 > after


def test_exact_tangents_against_central_differences():
    """Nonlinear.add_jacobian of the motor, the losses, the gyroscopic, unbalance and
    bilinear bearing elements, and the motor reaction, against central differences (1e-6
    of the largest entry)."""
    from coupling.scene.build import build_rotor
    from coupling.scene.load import load_scene
    model = build_rotor(load_scene("grinder-rigid"))
    rng = np.random.default_rng(1)
    q = rng.normal(0, 1e-4, model.n)
    v = rng.normal(0, 1.0, model.n)
    v[model.layout.shaft_torsion_indices("armature")] += 1200.0
    # Past the armature-rear bearing's axial knee, so that its outer branch is checked.
    bilinear = [e for e in model.nonlinear if type(e).__name__ == "_BilinearAxial"]
    assert bilinear
    q += 2 * bilinear[0].knee * bilinear[0].wa / (bilinear[0].wa @ bilinear[0].wa)
    checked = set()
    for e in model.nonlinear:
        if type(e).__name__ == "GearImpact":
            continue
        Ka, Ca = np.zeros((model.n,) * 2), np.zeros((model.n,) * 2)
        e.add_jacobian(0.0013, q, v, Ka, Ca)
        Kd, Cd = np.zeros_like(Ka), np.zeros_like(Ca)
        central_difference_jacobian(e, 0.0013, q, v, Kd, Cd, range(model.n))
        for A, D in ((Ka, Kd), (Ca, Cd)):
            assert np.abs(A - D).max() <= 1e-6 * max(np.abs(D).max(), 1e-12), type(e).__name__
        checked.add(type(e).__name__)
    assert {"_QuadraticLoss", "_MotorTorque", "_BilinearAxial"} <= checked


def test_a_problem_without_any_mass_is_refused():
    """Massless DOFs are taken (test_massless_seat_...); a model with no mass at all has
    no dynamics and is refused with a message."""
    model = KahramanSingh()
    model.M = np.zeros((1, 1))
    from rotor.periodic.period_map import PeriodMap
    with pytest.raises(PeriodicError, match="no DOF with mass"):
        PeriodMap(PeriodicProblem(model, 1.0, 10))


# ---------------------------------------------------------------- continuation and sweeps
KS_STEPS = 200          # Newmark steps per forcing period of the K&S oscillator


def _ks_problem(omega):
    return PeriodicProblem(KahramanSingh(Omega=omega), 2 * math.pi / omega, KS_STEPS)


def _ks_settle(omega, q, v, periods):
    """A plain Newmark run of ``periods`` forcing periods from (q, v): the brute force."""
    from rotor.integrators.base import integrate
    from rotor.integrators.newmark import NewmarkStepper
    model, T = KahramanSingh(Omega=omega), 2 * math.pi / omega
    states = []
    integrate(model, NewmarkStepper(model), periods * T, T / KS_STEPS, q0=q, v0=v,
              on_step=lambda s, i: states.append((s.q[0], s.v[0])))
    last = np.array(states[-KS_STEPS - 1:])
    return np.array([last[-1, 0]]), np.array([last[-1, 1]]), np.ptp(last[:, 0])


@pytest.fixture(scope="module")
def ks_branch():
    """The K&S oscillator's branch (F_a = 0.1, F_a Omega^2 forcing, zeta = 0.05) through
    the low-amplitude orbit at Omega = 0.65, continued upwards across both folds."""
    from rotor.periodic.continuation import Settings, continue_branch
    q, v, _ = _ks_settle(0.65, np.array([1.1]), np.array([0.0]), 60)
    low = find_orbit(_ks_problem(0.65), np.concatenate([q, v]), np.ones(2))
    return continue_branch(_ks_problem, low, 0.65, np.ones(2),
                           Settings(p_min=0.55, p_max=0.76, ds=0.01, ds_max=0.05,
                                    max_points=60), direction=1.0)


def test_kahraman_singh_branch_has_two_folds_with_the_unstable_part_between(ks_branch):
    folds = [pt for pt in ks_branch if pt.bifurcation == "fold"]
    assert len(folds) == 2
    upper, lower = folds[0].at, folds[1].at
    assert 0.70 < upper < 0.76 and 0.56 < lower < 0.62 and lower < upper
    # Between the folds the middle part of the S-curve is unstable (a multiplier > 1).
    middle = ks_branch[ks_branch.index(folds[0]):ks_branch.index(folds[1])]
    assert middle and not any(pt.floquet.stable for pt in middle[1:-1])
    assert all(pt.floquet.stable for pt in ks_branch[:ks_branch.index(folds[0]) - 1])


def test_kahraman_singh_sweeps_jump_at_the_folds(ks_branch):
    """A brute-force step across each fold leaves the branch; one just before stays on it
    (the sweep's resolution: 0.004 in Omega on either side of the fold)."""
    folds = [pt for pt in ks_branch if pt.bifurcation == "fold"]
    for fold, past in ((folds[0], +1), (folds[1], -1)):
        # The stable orbit next to the fold on the side it exists.
        side = [pt for pt in ks_branch if pt.floquet.stable and
                np.sign(fold.at - pt.p) == past]
        start = min(side, key=lambda pt: abs(pt.p - fold.at))
        q, v = start.orbit.q0, start.orbit.v0
        amp0 = np.ptp(start.orbit.run.q[:, 0])
        _, _, before = _ks_settle(fold.at - past * 0.004, q, v, 80)
        _, _, after = _ks_settle(fold.at + past * 0.004, q, v, 80)
        assert abs(before - amp0) < 0.1 * amp0            # still on the branch
        assert abs(after - amp0) > 0.5 * amp0             # jumped to the other branch


def test_kahraman_singh_attracting_orbits_match_long_runs(ks_branch):
    """Each stable orbit's amplitude (peak to peak of x) against a 150-period brute-force
    run started from a point off the orbit, within 0.1 %."""
    stable = [pt for pt in ks_branch if pt.floquet.stable]
    for pt in (stable[0], stable[-1]):
        amp = np.ptp(pt.orbit.run.q[:, 0])
        _, _, brute = _ks_settle(pt.p, pt.orbit.q0 * 1.02, pt.orbit.v0 + 0.01, 150)
        assert abs(brute - amp) < 1e-3 * amp


def test_monodromy_against_finite_differences():
    """The multipliers of the K&S orbit at Omega = 0.8 (separating) against central
    differences of an independent integrator (solve_ivp DOP853 with the switches located,
    coupling/studies/ivp_reference.py, rtol 1e-12): first-order convergence in dt (the
    switch inside a fixed step), 2e-3 at 4000 steps; and the step map's own monodromy
    against central differences of the step map itself, 1e-6."""
    from coupling.studies.ivp_reference import integrate_ivp
    from rotor.periodic.period_map import PeriodMap
    omega = 0.8
    model, T = KahramanSingh(Omega=omega), 2 * math.pi / omega
    errors = []
    for steps in (1000, 4000):
        pb = PeriodicProblem(model, T, steps)
        orbit = find_orbit(pb, np.array([0.68, 0.0]), np.ones(2), tol=1e-11)
        x0 = np.concatenate([orbit.q0, orbit.v0])
        J = np.zeros((2, 2))
        for j in range(2):
            ends = []
            for sign in (1.0, -1.0):
                x = x0.copy()
                x[j] += sign * 1e-6
                r = integrate_ivp(model, T, [T], q0=x[:1], v0=x[1:], method="DOP853",
                                  rtol=1e-12, atol=1e-14)
                ends.append(np.concatenate([r.q[-1], r.v[-1]]))
            J[:, j] = (ends[0] - ends[1]) / 2e-6
        exact = np.sort_complex(np.linalg.eigvals(J))
        ours = np.sort_complex(floquet(orbit.monodromy).multipliers)
        errors.append(np.abs(exact - ours).max())
    assert errors[1] < 2e-3 and errors[1] < 0.6 * errors[0]
    # The step map's own derivative, exactly (no saltation: the K&S spring is continuous).
    pm = PeriodMap(pb)
    run = pm.run(orbit.q0, orbit.v0)
    fd = np.zeros((2, 2))
    for j in range(2):
        x = [orbit.q0.copy(), orbit.v0.copy()]
        ends = []
        for sign in (1.0, -1.0):
            x = [orbit.q0.copy(), orbit.v0.copy()]
            x[j][0] += sign * 1e-7
            r = pm.run(x[0], x[1], jacobian=False)
            ends.append(np.concatenate([r.qN, r.vN]))
        fd[:, j] = (ends[0] - ends[1]) / 2e-7
    assert np.abs(fd - run.Phi).max() < 1e-6 * np.abs(fd).max()

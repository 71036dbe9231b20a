"""The time steppers beside Newmark: generalized-alpha (Chung & Hulbert 1993) and Bathe's
composite scheme (docs/numerics.md, "Schemes worth having beside it").

References used here:
- each scheme's amplification matrix, built in this file from the scheme's recurrences
  (docs/numerics.md) with numpy alone, independently of the steppers;
- closed forms of their spectral properties: the characteristic polynomials (derived from
  those recurrences), their roots at omega dt -> infinity (-rho_inf, triple; Bathe: 0),
  Newmark's exact phase 2 atan(omega dt / 2), and the leading terms of the period
  elongation and of the algorithmic damping ratio;
- an independent integrator (scipy's DOP853 at rtol 1e-12) on a smooth nonlinear rotor;
- fine-dt Newmark runs through gear impacts and on a housing with massless seat DOFs.
"""
from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from coupling.modal_housing import housing_block
from coupling.scene.build import build_rotor
from coupling.scene.load import load_scene
from coupling.studies.ivp_reference import integrate_ivp
from rotor.elements import Bearing, Disk, Loss, Nonlinear
from rotor.motor import Motor, linear_motor_law
from rotor.gear import GearImpact
from rotor.integrators import IntegrationError, NewmarkStepper, StepFailure, integrate
from rotor.integrators.base import State, initial_state
from rotor.integrators.bathe import BatheStepper
from rotor.integrators.generalized_alpha import GeneralizedAlphaStepper, alpha_parameters
from rotor.model import assemble
from rotor.shaft import Shaft
from tests.test_coupled import _free_rotor, block_modes
from tests.test_gear_impact import OMEGA, torsional_pair

RHOS = (0.0, 0.5, 0.9, 1.0)


def make(scheme, model, rtol=1e-10, **kw):
    """A stepper by a short name: 'newmark', 'bathe' or 'alpha<rho_inf>'."""
    if scheme == "newmark":
        return NewmarkStepper(model, rtol=rtol, **kw)
    if scheme == "bathe":
        return BatheStepper(model, rtol=rtol, **kw)
    return GeneralizedAlphaStepper(model, rtol=rtol, rho_inf=float(scheme[5:]), **kw)


# ------------------------------------------------------------------ one-DOF oscillator
class Oscillator:
    """m x'' + c x' + k x = (nonlinear elements): one DOF, named as a translation."""

    def __init__(self, m=1.0, c=0.0, k=1.0, nonlinear=()):
        self.M, self.C, self.K = (np.array([[x]], float) for x in (m, c, k))
        self.nonlinear = list(nonlinear)
        self.dof_names = ["x.u"]
        self.n = 1

    def forces(self, t, q, v):
        f_c, f_n = np.zeros(1), np.zeros(1)
        states = tuple(e.evaluate(t, q, v, f_c, f_n) for e in self.nonlinear)
        return f_c, f_n, states

    def potential(self, q):
        return 0.5 * q @ (self.K @ q) + sum(e.potential(q) for e in self.nonlinear)


def amplification_alpha(rho, W, zeta=0.0):
    """Generalized-alpha's one-step matrix on (d, dt v, dt^2 a) for x'' + 2 zeta w x' + w^2 x
    = 0 at W = w dt, from the recurrences of docs/numerics.md (time in units of dt):
        d1 - beta A1 = d0 + V0 + (1/2 - beta) A0,   V1 - gamma A1 = V0 + (1 - gamma) A0,
        (1-am) A1 + 2 zeta W (1-af) V1 + W^2 (1-af) d1 = -am A0 - 2 zeta W af V0 - W^2 af d0."""
    am = (2 * rho - 1) / (rho + 1)
    af = rho / (rho + 1)
    g, b = 0.5 - am + af, (1 - am + af) ** 2 / 4
    z = 2 * zeta * W
    L = np.array([[1, 0, -b], [0, 1, -g], [W * W * (1 - af), z * (1 - af), 1 - am]])
    R = np.array([[1, 1, 0.5 - b], [0, 1, 1 - g], [-W * W * af, -z * af, -am]])
    return np.linalg.solve(L, R)


def amplification_bathe(W, zeta=0.0):
    """Bathe's one-step matrix on (d, dt v, dt^2 a), from its recurrences: unknowns
    (d_h, V_h, A_h, d1, V1, A1); trapezoidal over h = 1/2, then
    V1 = d0 - 4 d_h + 3 d1, A1 = V0 - 4 V_h + 3 V1, each sub-step in balance."""
    z, h = 2 * zeta * W, 0.5
    L = np.zeros((6, 6))
    R = np.zeros((6, 3))
    L[0, [0, 2]] = 1, -h * h / 4
    R[0] = 1, h, h * h / 4
    L[1, [1, 2]] = 1, -h / 2
    R[1] = 0, 1, h / 2
    L[2, [0, 1, 2]] = W * W, z, 1
    L[3, [0, 3, 4]] = 4, -3, 1
    R[3] = 1, 0, 0
    L[4, [1, 4, 5]] = 4, -3, 1
    R[4] = 0, 1, 0
    L[5, [3, 4, 5]] = W * W, z, 1
    return np.linalg.solve(L, R)[3:]


def charpoly_alpha(rho, W):
    """Closed form: generalized-alpha's characteristic polynomial (undamped), highest power
    first (det(A - lam I) times the common denominator)."""
    r, W2 = rho, W * W
    return [W2 + 2 + 3 * r - r ** 3, 3 * W2 * r + 4 * r ** 3 + 3 * r * r - 6 * r - 5,
            3 * W2 * r * r - 5 * r ** 3 - 6 * r * r + 3 * r + 4, W2 * r ** 3 + 2 * r ** 3 + 3 * r * r - 1]


def charpoly_bathe(W):
    """Closed form: Bathe's non-zero roots solve
    (W^2 + 9)(W^2 + 16) lam^2 - 2 (144 - 47 W^2) lam + (144 + 25 W^2) = 0."""
    W2 = W * W
    return [(W2 + 9) * (W2 + 16), -2 * (144 - 47 * W2), 144 + 25 * W2]


def same_roots(a, b, tol) -> bool:
    """Whether the multisets of complex numbers a and b match within tol (greedy)."""
    b = list(b)
    for x in a:
        j = int(np.argmin([abs(x - y) for y in b]))
        if abs(x - b.pop(j)) > tol:
            return False
    return not b


def stepper_map(scheme, W, zeta=0.0):
    """The stepper's one-step map on (d, dt v, dt^2 a), column by column (w = 1, dt = W)."""
    model = Oscillator(c=2 * zeta)
    st = make(scheme, model, rtol=1e-12)
    dt = W
    cols = []
    for d0, V0, A0 in np.eye(3):
        s0 = State(0.0, np.array([d0]), np.array([V0 / dt]), np.array([A0 / dt ** 2]),
                   np.zeros(1))
        s1, _ = st.step(s0, dt)
        cols.append([s1.q[0], s1.v[0] * dt, s1.a[0] * dt ** 2])
    return np.array(cols).T


def principal(lams):
    """The complex root of largest modulus with positive phase."""
    lams = np.asarray(lams, complex)
    lams = lams[lams.imag > 0]
    return lams[np.argmax(np.abs(lams))]


def elongation_and_decay(lam, W):
    """Period elongation T_num / T - 1 and amplitude decay per cycle 1 - |lam|^(2 pi/phase)."""
    phase = abs(np.angle(lam))
    return W / phase - 1.0, 1.0 - abs(lam) ** (2 * math.pi / phase)


def test_generalized_alpha_parameters_follow_chung_hulbert():
    """Closed form (docs/numerics.md): rho_inf = 1 is Newmark's average acceleration with
    am = af = 1/2; rho_inf = 0.5 gives am = 0, af = 1/3 (HHT-alpha), gamma = 5/6,
    beta = 4/9. Exact to 1e-15; rho_inf outside [0, 1] is refused."""
    np.testing.assert_allclose(alpha_parameters(1.0), (0.5, 0.5, 0.5, 0.25), atol=1e-15)
    np.testing.assert_allclose(alpha_parameters(0.5), (0.0, 1 / 3, 5 / 6, 4 / 9), atol=1e-15)
    with pytest.raises(ValueError, match="rho_inf"):
        GeneralizedAlphaStepper(Oscillator(), rho_inf=1.5)


@pytest.mark.parametrize("scheme", [f"alpha{r}" for r in RHOS] + ["bathe"])
def test_one_step_map_is_the_schemes_amplification_matrix(scheme):
    """Reference: the amplification matrix built above from the scheme's recurrences, at
    omega dt from 0.05 to 100, undamped and at 5 % damping; the stepper's one-step map
    (on d, dt v, dt^2 a) equals it to 1e-12 of its largest entry. The undamped matrix's
    eigenvalues are the roots of the closed-form characteristic polynomial (1e-9)."""
    for W in (0.05, 0.5, 2.0, 10.0, 100.0):
        for zeta in (0.0, 0.05):
            if scheme == "bathe":
                A = amplification_bathe(W, zeta)
            else:
                A = amplification_alpha(float(scheme[5:]), W, zeta)
            S = stepper_map(scheme, W, zeta)
            err = np.abs(S - A).max() / np.abs(A).max()
            assert err < 1e-12, (W, zeta, err)
        if scheme == "bathe":
            roots = np.concatenate([np.roots(charpoly_bathe(W)), [0.0]])
        else:
            roots = np.roots(charpoly_alpha(float(scheme[5:]), W))
        eig = np.linalg.eigvals(amplification_alpha(float(scheme[5:]), W)
                                if scheme != "bathe" else amplification_bathe(W))
        assert same_roots(eig, roots, 1e-9), (W, eig, roots)


@pytest.mark.parametrize("rho", RHOS)
def test_generalized_alpha_spectral_radius_at_infinity_is_rho_inf(rho):
    """Closed form (Chung & Hulbert): as omega dt -> infinity the characteristic
    polynomial tends to (omega dt)^2 (lam + rho_inf)^3, so the spectral radius tends to
    rho_inf. The stepper's one-step map at omega dt = 1e6 has it within 1e-3 (the triple
    root splits by about (omega dt)^(-2/3)); and rho_inf = 1 is Newmark: |lam| = 1 and
    phase 2 atan(omega dt / 2) at every omega dt (1e-10)."""
    radius = np.abs(np.linalg.eigvals(stepper_map(f"alpha{rho}", 1e6))).max()
    print(f"rho_inf = {rho}: spectral radius at omega dt = 1e6: {radius:.6f}")
    assert abs(radius - rho) < 1e-3, radius
    if rho == 1.0:
        for W in (0.1, 1.0, 10.0, 1e3):
            lam = principal(np.linalg.eigvals(stepper_map("alpha1.0", W)))
            assert abs(abs(lam) - 1.0) < 1e-10
            assert abs(np.angle(lam) - 2 * math.atan(W / 2)) < 1e-10


def test_bathe_spectral_radius_vanishes_at_infinity():
    """Closed form: Bathe's non-zero roots have |lam|^2 = (144 + 25 W^2) / ((W^2 + 9)
    (W^2 + 16)) once complex, so the spectral radius falls like 5 / (omega dt): L-stable.
    The stepper's map at omega dt = 1e3 and 1e5 gives 5 / W within 1 %, and the radius
    decreases monotonically beyond omega dt = 2 (checked on a grid)."""
    for W in (1e3, 1e5):
        radius = np.abs(np.linalg.eigvals(stepper_map("bathe", W))).max()
        assert radius == pytest.approx(5.0 / W, rel=1e-2), (W, radius)
    grid = np.geomspace(2.0, 1e4, 40)
    radii = [np.abs(np.roots(charpoly_bathe(W))).max() for W in grid]
    assert np.all(np.diff(radii) < 0)


def prony(x, order=2):
    """Roots of the linear recurrence of order ``order`` fitted to the sequence x (least
    squares): the eigenvalues of the one-step map that the run excites."""
    X = np.column_stack([x[order - 1 - j:len(x) - 1 - j] for j in range(order)])
    p = np.linalg.lstsq(X, x[order:], rcond=None)[0]
    return np.roots(np.concatenate([[1.0], -p]))


@pytest.mark.parametrize("scheme", [f"alpha{r}" for r in RHOS] + ["bathe"])
def test_free_vibration_period_elongation_and_decay_match_closed_forms(scheme):
    """An undamped oscillator at 100 steps per period (omega dt = 2 pi / 100), 15 periods
    through ``integrate``. The run's period elongation PE and amplitude decay per cycle AD
    (from the principal root of a recurrence fitted to x_n) equal those of the closed-form
    characteristic polynomial to 1e-8 (absolute), and follow the leading terms:
    - generalized-alpha: PE = (11 rho^2 - 14 rho + 11) / (24 (1 + rho)^2) W^2,
      damping ratio (1 - rho)^3 / (2 (1 + rho)^3) W^3 (AD = 2 pi times it);
      rho = 1 is Newmark's PE = W / (2 atan(W/2)) - 1, AD = 0 (1e-10);
    - Bathe: PE = W^2 / 24, damping ratio W^3 / 288.
    The leading terms hold to 3 % (the next ones are O(W^2) relative, W^2 = 0.004)."""
    W = 2 * math.pi / 100
    model = Oscillator()
    x = []
    integrate(model, make(scheme, model, rtol=1e-13), 15 * 100 * W, W,
              q0=np.array([1.0]), v0=np.array([0.0]),
              on_step=lambda s, info: x.append(s.q[0]))
    x = np.array(x)
    # Fit after the spurious root (am / (am - 1) at small W; Bathe's is 0) has died out.
    pe, ad = elongation_and_decay(principal(prony(x[120:])), W)
    if scheme == "bathe":
        exact = principal(np.roots(charpoly_bathe(W)))
        pe_lead, xi_lead = W * W / 24, W ** 3 / 288
    else:
        rho = float(scheme[5:])
        exact = principal(np.roots(charpoly_alpha(rho, W)))
        pe_lead = (11 * rho ** 2 - 14 * rho + 11) / (24 * (1 + rho) ** 2) * W * W
        xi_lead = (1 - rho) ** 3 / (2 * (1 + rho) ** 3) * W ** 3
    pe_exact, ad_exact = elongation_and_decay(exact, W)
    print(f"{scheme}: PE {pe:.6e} (closed form {pe_exact:.6e}, leading {pe_lead:.6e}); "
          f"AD per cycle {ad:.6e} (closed form {ad_exact:.6e}, "
          f"leading {2 * math.pi * xi_lead:.6e})")
    assert abs(pe - pe_exact) < 1e-8 and abs(ad - ad_exact) < 1e-8
    assert pe == pytest.approx(pe_lead, rel=0.03)
    if scheme == "alpha1.0":
        assert abs(pe - (W / (2 * math.atan(W / 2)) - 1)) < 1e-10
        assert abs(ad) < 1e-10
    else:
        assert ad == pytest.approx(2 * math.pi * xi_lead, rel=0.03)


# ------------------------------------------------------- second order, smooth nonlinear
def smooth_rotor():
    """A motor-driven two-inertia torsional rotor (one 250 Hz mode): pulsating motor torque
    with a speed slope, the fan's quadratic loss (strong here) and a brush loss, spinning
    at 800 rad/s from the start, so that every force is smooth."""
    shaft = Shaft("a", length=0.1, d_outer=0.006, E=2.06e11, G=7.9e10, rho=7850.0,
                  torsion_elements=1, initial_speed=800.0)
    elements = [Disk("core", "a", 0.0, 0.0, 6.9e-5), Disk("load", "a", 0.1, 0.0, 1e-4),
                Motor("a", 0.0, linear_motor_law(0.8, 1500.0)),
                Loss("fan", "a", 0.0, "quadratic", 2e-7), Loss("brush", "a", 0.1, "linear", 2e-5)]
    return assemble([shaft], elements, torsion_only=True)


def test_schemes_converge_at_second_order_on_a_smooth_nonlinear_rotor():
    """Reference: scipy's DOP853 at rtol 1e-12 on the same forces (M q'' = F - C v - K q),
    20 ms. Errors: the largest twist error over the run (relative to the largest twist)
    and the largest speed error (relative to the largest speed), at dt = 40, 20, 10 us.
    Bound: both observed orders log2(e(dt) / e(dt/2)) within 1.8-2.2, for
    generalized-alpha (rho_inf = 0.9, 0.5, 0) and Bathe (observed 1.99-2.00)."""
    model = smooth_rotor()
    assert model.n == 2
    q0, v0 = model.initial_state()
    Minv = np.linalg.inv(model.M)

    def rhs(t, y):
        q, v = y[:2], y[2:]
        f_c, f_n, _ = model.forces(t, q, v)
        return np.concatenate([v, Minv @ (f_c + f_n - model.C @ v - model.K @ q)])
    t_end = 0.02
    ref = solve_ivp(rhs, (0.0, t_end), np.concatenate([q0, v0]), method="DOP853",
                    rtol=1e-12, atol=1e-14, dense_output=True)

    def errors(scheme, dt):
        t, Q, V = [], [], []

        def keep(s, info):
            t.append(s.t)
            Q.append(s.q.copy())
            V.append(s.v.copy())
        integrate(model, make(scheme, model, rtol=1e-11), t_end, dt, on_step=keep)
        Y = ref.sol(np.array(t))
        Q, V = np.array(Q), np.array(V)
        twist, twist_ref = Q[:, 1] - Q[:, 0], Y[1] - Y[0]
        return (np.abs(twist - twist_ref).max() / np.abs(twist_ref).max(),
                np.abs(V - Y[2:].T).max() / np.abs(Y[2:]).max())
    for scheme in ("alpha0.9", "alpha0.5", "alpha0.0", "bathe"):
        e = np.array([errors(scheme, dt) for dt in (4e-5, 2e-5, 1e-5)])
        orders = np.log2(e[:-1] / e[1:])
        print(f"{scheme}: twist errors {e[:, 0]}, speed errors {e[:, 1]}, orders {orders.ravel()}")
        assert np.all((orders > 1.8) & (orders < 2.2)), (scheme, orders)


def test_generalized_alpha_at_rho_one_reproduces_newmark():
    """Reference: NewmarkStepper (average acceleration). With rho_inf = 1 the balance is
    the mean of Newmark's residuals at t0 and t1, so from a balanced start the two agree:
    - a linear rotor in a 2 kg housing block (test_coupled's, linear bearings), 2 ms at
      dt = 2 us: q and v within 1e-9 of their peaks (round-off; observed ~1e-13);
    - the gear-pair scene through impacts, 10 ms at dt = 10 us, rtol = 1e-12: the gear's S
      within 1e-7 of the backlash B0 (the iteration tolerance; observed ~1e-11)."""
    model, _, _ = _free_rotor(knee=False)
    lay = model.layout
    v0 = 0.05 * lay.translation_row("a", 0.06, (0, 1, 0)) \
        + 0.05 * lay.translation_row("a", 0.06, (1, 0, 0))
    runs = []
    for st in (NewmarkStepper(model, rtol=1e-10),
               GeneralizedAlphaStepper(model, rtol=1e-10, rho_inf=1.0)):
        h = []
        integrate(model, st, 2e-3, 2e-6, np.zeros(lay.n), v0,
                  on_step=lambda s, info: h.append(np.concatenate([s.q, s.v])))
        runs.append(np.array(h))
    n = lay.n
    for part in (slice(0, n), slice(n, 2 * n)):
        diff = np.abs(runs[1][:, part] - runs[0][:, part]).max() / np.abs(runs[0][:, part]).max()
        print(f"linear housed rotor: difference / peak {diff:.3g}")
        assert diff < 1e-9, diff

    model = build_rotor(load_scene("gear-pair"))
    gear = next(e for e in model.nonlinear if isinstance(e, GearImpact))
    S, F = [], []
    for st in (NewmarkStepper(model, rtol=1e-12),
               GeneralizedAlphaStepper(model, rtol=1e-12, rho_inf=1.0)):
        s_run, f_run = [], []

        def keep(s, info):
            s_run.append(gear.w_S @ s.q)
            f_run.append(sum(x[0] for x in gear.contact_forces(s.q, s.v)))
        integrate(model, st, 0.01, 1e-5, on_step=keep)
        S.append(np.array(s_run))
        F.append(np.array(f_run))
    assert F[0].max() > 50.0                      # impacts
    diff = np.abs(S[1] - S[0]).max() / gear.B0
    print(f"gear pair: |S_alpha - S_newmark| / B0 = {diff:.3g}")
    assert diff < 1e-7, diff


# ---------------------------------------------------------------- gear impacts, housing
T_GEAR = 0.015


@pytest.fixture(scope="module")
def gear_pair_reference():
    """The gear-pair scene's S(t) over 15 ms (first impacts near 3 ms) under Newmark at
    dt = 1 us, rtol 1e-10; confirmed by solve_ivp to 3.9e-7 B0 (below)."""
    model = build_rotor(load_scene("gear-pair"))
    return model, *gear_run(model, NewmarkStepper(model, rtol=1e-10), 1e-6)


def gear_run(model, stepper, dt):
    gear = next(e for e in model.nonlinear if isinstance(e, GearImpact))
    S, F = [], []

    def keep(s, info):
        assert np.all(np.isfinite(s.q)) and np.all(np.isfinite(s.v))
        S.append(gear.w_S @ s.q)
        F.append(sum(x[0] for x in gear.contact_forces(s.q, s.v)))
    stats = integrate(model, stepper, T_GEAR, dt, on_step=keep)
    return np.array(S), np.array(F), stats


@pytest.mark.parametrize("scheme", ["alpha0.9", "alpha0.5", "bathe"])
def test_gear_pair_with_backlash_converges_to_fine_newmark_through_impacts(
        scheme, gear_pair_reference):
    """Reference: fine Newmark (fixture). The gear-pair scene (paper mesh, B0 = 0.29 mm,
    pulsating motor from rest) for 15 ms, through several forward and reverse impacts,
    at dt = 40, 20, 10 us: every state finite, the largest |S - S_ref| / B0 falls by at
    least 8x from 40 to 10 us (the contact switches are not located inside the step, so
    the order is not a clean 2) and is below 2e-4 at 10 us."""
    model, S_ref, F_ref, _ = gear_pair_reference
    onsets = np.count_nonzero(np.diff((F_ref > 0).astype(int)) == 1)
    assert onsets >= 3 and F_ref.max() > 100.0, (onsets, F_ref.max())
    errs = []
    for dt in (4e-5, 2e-5, 1e-5):
        S, F, stats = gear_run(model, make(scheme, model), dt)
        k = int(round(dt / 1e-6))
        errs.append(np.abs(S - S_ref[::k]).max() / 0.29e-3)
        print(f"{scheme} dt = {dt:g}: |S - S_ref| / B0 = {errs[-1]:.3e}, "
              f"{stats.mean_iterations:.2f} iterations/step, {stats.factorizations} LU, "
              f"{stats.wall_time_s / stats.steps * 1e6:.0f} us/step")
    assert errs[2] < errs[0] / 8 and errs[2] < 2e-4, errs


def test_fine_newmark_gear_pair_reference_agrees_with_solve_ivp(gear_pair_reference):
    """Reference: scipy's DOP853 with the contact switches as terminal events and each
    regime held between them (coupling/studies/ivp_reference.py; it shares nothing with the
    Newmark steppers but the model's force laws), at rtol 1e-12, on the fixture's 1 us
    grid over the same 15 ms. The fine Newmark reference that the scheme test above
    measures against agrees with it within 5e-7 B0 (measured 3.9e-7 B0, 0.11 um: 0.2 %
    of the 2e-4 B0 that test asserts, so the reference's own error cannot decide it);
    solve_ivp at rtol 1e-10 gives the same S within 1e-8 B0 (measured 2.4e-9: it is
    converged). The
    reference holds all the impacts: at least 3 onsets, the same count in both."""
    model, S_ref, F_ref, _ = gear_pair_reference
    gear = next(e for e in model.nonlinear if isinstance(e, GearImpact))
    t = np.arange(len(S_ref)) * 1e-6
    runs = {rtol: integrate_ivp(model, T_GEAR, t, method="DOP853", rtol=rtol)
            for rtol in (1e-10, 1e-12)}
    S_ivp = {rtol: run.q @ gear.w_S for rtol, run in runs.items()}
    assert np.array_equal(runs[1e-12].t, t)
    err = np.abs(S_ref - S_ivp[1e-12]).max() / gear.B0
    converged = np.abs(S_ivp[1e-10] - S_ivp[1e-12]).max() / gear.B0
    onsets_ref = np.count_nonzero(np.diff((F_ref > 0).astype(int)) == 1)
    print(f"gear pair, Newmark 1 us against solve_ivp: {err:.3g} B0 (solve_ivp rtol 1e-10 "
          f"against 1e-12: {converged:.2g} B0); {runs[1e-12].segments} segments, "
          f"{onsets_ref} onsets")
    assert err < 5e-7, err
    assert converged < 1e-8, converged
    assert onsets_ref >= 3 and runs[1e-12].segments >= 2 * onsets_ref - 1


def housing_block_rotor():
    """test_coupled's rotor (bilinear rear bearing, knee at 2 um) in a 2 kg block with two
    elastic modes and, in series with the bearings, the seats' residual flexibility
    (1e-8 m/N): six massless static-correction DOFs. Returns the model, the row of the
    core's lateral y motion and the initial velocity [m/s]."""
    shaft = Shaft("a", length=0.15, d_outer=0.01, E=2.06e11, G=7.9e10, rho=7850.0,
                  beam_elements=4)
    seats = {"rear": (0.0, 0.0, 0.0), "front": (0.15, 0.0, 0.0)}
    elastic = [(900.0, {"rear": np.array([0.1, 0.4, -0.2]), "front": np.array([0.0, -0.3, 0.5])}),
               (2500.0, {"rear": np.array([0.3, 0.0, 0.6]), "front": np.array([0.2, 0.5, 0.1])})]
    modes = block_modes(2.0, seats, radius=0.05, center=(0.07, 0.0, 0.02), elastic=elastic,
                        damping=0.02)
    modes = dataclasses.replace(modes, residual_flexibility_m_per_N=1e-8 * np.eye(6))
    elements = [Disk("core", "a", 0.06, 0.3, 6e-5, 9e-5), Disk("end", "a", 0.12, 0.05, 1e-5, 1e-5),
                Bearing("rear", "a", 0.0, k_r=1e7, k1=2e5, k2=2e7, a=2e-6, seat="rear"),
                Bearing("front", "a", 0.15, k_r=1.5e7, k1=1.5e7, seat="front")]
    model = assemble([shaft], elements,
                     block=housing_block(modes, residual_flexibility=True))
    lay = model.layout
    row = lay.translation_row("a", 0.06, (0, 1, 0))
    v0 = 0.05 * row + 0.05 * lay.translation_row("a", 0.06, (1, 0, 0)) \
        + 0.02 * lay.translation_row("a", 0.12, (0, 0, 1))
    return model, row, v0


T_HOUSING = 4e-3


def housing_run(model, row, v0, stepper, dt):
    """The core's lateral motion [m] at every step, and the worst imbalance of the massless
    rows relative to their force terms."""
    massless = np.flatnonzero(~np.any(model.M != 0.0, axis=1))
    absK = np.abs(model.K)
    y, worst = [], [0.0]

    def keep(s, info):
        y.append(row @ s.q)
        f_c, f_n, _ = model.forces(s.t, s.q, s.v)
        r = (f_c + f_n - model.K @ s.q - model.C @ s.v)[massless]
        # The terms before they cancel: bearing force on the seat, correction's spring.
        scale = max((absK @ np.abs(s.q))[massless].max(), np.abs(f_c[massless]).max(),
                    1e-300)
        worst[0] = max(worst[0], np.abs(r).max() / scale)
    stats = integrate(model, stepper, T_HOUSING, dt, np.zeros(model.n), v0, on_step=keep)
    assert stats.status == "ok"
    return np.array(y), worst[0]


@pytest.fixture(scope="module")
def housing_block_reference():
    """The housed rotor's core motion over 4 ms under Newmark at dt = 1 us, rtol 1e-10;
    confirmed by solve_ivp to 4.8e-5 of its peak (below)."""
    model, row, v0 = housing_block_rotor()
    y_ref, _ = housing_run(model, row, v0, NewmarkStepper(model, rtol=1e-10), 1e-6)
    return model, row, v0, y_ref


def test_housing_block_with_massless_seat_dofs_runs(housing_block_reference):
    """The housed rotor of ``housing_block_rotor``: massless static-correction DOFs in
    series with the bearings. Reference: Newmark at dt = 1 us (fixture; confirmed by
    solve_ivp below). Over 4 ms at dt = 4 us, each new scheme stays finite, the shaft's
    lateral motion at the core agrees with the reference within 1e-3 of its peak (their
    second-order error at 4 us: measured 4.6e-4 for generalized-alpha 0.9, 2.6e-4 for
    Bathe), and the massless rows are in balance at every step (|f - K q| on them below
    1e-8 of their force terms)."""
    model, row, v0, y_ref = housing_block_reference
    massless = np.flatnonzero(~np.any(model.M != 0.0, axis=1))
    assert len(massless) == 6, massless
    peak = np.abs(y_ref).max()
    assert peak > 1e-6
    for scheme in ("alpha0.9", "bathe"):
        y, worst = housing_run(model, row, v0, make(scheme, model), 4e-6)
        diff = np.abs(y - y_ref[::4]).max() / peak
        print(f"{scheme}: lateral motion difference / peak {diff:.3g}, massless rows {worst:.3g}")
        assert np.all(np.isfinite(y))
        assert diff < 1e-3, diff
        assert worst < 1e-8, worst


def test_fine_newmark_housing_reference_agrees_with_solve_ivp(housing_block_reference):
    """Reference: scipy's DOP853 at rtol 1e-7 on the massive DOFs, with the six massless
    rows solved at every evaluation for the static corrections that balance them
    (M q'' = f - C v - K q on the rest; no damping acts on the massless rows, so they
    are an algebraic constraint: Newton on them, its Jacobian by finite differences per
    bearing branch, to 1e-12 of their force terms). The shaft's lateral motion at the
    core from the fixture's Newmark at 1 us agrees with it within 6e-5 of its peak over
    the 4 ms (measured 4.8e-5, the margin 25 %: 5 % of the 1e-3 the scheme test above
    asserts, so the reference's own error cannot decide that test). DOP853
    itself is converged there: at rtol 1e-6 and 1e-8 it gave the same motion within 1.9e-8
    and 2.6e-9 of the peak (measured once; one run is kept here for time)."""
    model, row, v0, y_ref = housing_block_reference
    massless = np.flatnonzero(~np.any(model.M != 0.0, axis=1))
    massive = np.flatnonzero(np.any(model.M != 0.0, axis=1))
    K, C = model.K, model.C
    assert not C[massless].any() and not C[:, massless].any()
    M_inv = np.linalg.inv(model.M[np.ix_(massive, massive)])
    jacobians = {}

    def balance_massless(q, v):
        """q with its massless entries set so that (f - K q) vanishes on their rows."""
        for _ in range(20):
            f_c, f_n, states = model.forces(0.0, q, v)
            r = (f_c + f_n - K @ q)[massless]
            scale = (np.abs(K[massless]) @ np.abs(q)).max() + np.abs((f_c + f_n)[massless]).max()
            if np.abs(r).max() <= 1e-12 * scale or scale == 0.0:
                return q
            if states not in jacobians:         # piecewise linear: one per bearing branch
                J = np.empty((len(massless), len(massless)))
                for j, i in enumerate(massless):
                    dq = q.copy()
                    dq[i] += 1e-12
                    g_c, g_n, _ = model.forces(0.0, dq, v)
                    J[:, j] = ((g_c + g_n - K @ dq)[massless] - r) / 1e-12
                jacobians[states] = np.linalg.inv(J)
            q = q.copy()
            q[massless] -= jacobians[states] @ r
        raise AssertionError("the massless rows did not balance")

    n = len(massive)

    def rhs(t, y):
        q, v = np.zeros(model.n), np.zeros(model.n)
        q[massive], v[massive] = y[:n], y[n:]
        q = balance_massless(q, v)
        f_c, f_n, _ = model.forces(t, q, v)
        return np.concatenate([y[n:], M_inv @ (f_c + f_n - K @ q - C @ v)[massive]])
    t = np.arange(len(y_ref)) * 1e-6
    rtol = 1e-7
    atol = rtol * np.concatenate([np.full(n, 1e-6), np.full(n, 1e-2)])       # [m], [m/s]
    sol = solve_ivp(rhs, (0.0, T_HOUSING), np.concatenate([np.zeros(n), v0[massive]]),
                    method="DOP853", rtol=rtol, atol=atol, t_eval=t)
    assert sol.status == 0, sol.message
    y_ivp = row[massive] @ sol.y[:n]
    peak = np.abs(y_ivp).max()
    err = np.abs(y_ref - y_ivp).max() / peak
    print(f"housing block, Newmark 1 us against solve_ivp: {err:.3g} of the peak "
          f"{peak * 1e6:.2f} um; {sol.nfev} evaluations, {len(jacobians)} bearing branches")
    assert len(jacobians) == 3                    # both sides of the knee were reached
    assert err < 6e-5, err


# ---------------------------------------------------------- high-frequency dissipation
@pytest.mark.parametrize("scheme", ["newmark", "alpha0.5", "bathe"])
def test_stiff_contact_mode_at_omega_dt_10_is_damped_by_alpha_and_bathe(scheme):
    """The paper's mesh with zero backlash (either flank loaded: a linear contact mode at
    omega = 1239 rad/s) on two spinning inertias, at dt = 10 / omega, 20 steps from a
    10 um mesh deflection. Reference: the closed-form spectral radius at omega dt = 10
    (Newmark 1; generalized-alpha rho_inf = 0.5: 0.59; Bathe: sqrt(2644/12644) = 0.457).
    The mesh-mode amplitude sqrt(2 E_mesh / k) after 20 steps: Newmark keeps it to 1e-9;
    alpha and Bathe bring it below 3 radius^20 and below 1e-3 of the start. The common
    rotation (the momentum that the mesh force leaves alone) is kept by all to 1e-9."""
    model = torsional_pair(B0=0.0)
    gear = next(e for e in model.nonlinear if isinstance(e, GearImpact))
    w = gear.w_S
    c = np.array([w[1], -w[0]])           # c . w_S = 0: the mesh force does no work on it
    q0 = 1e-5 * w / (w @ w)
    v0 = 100.0 * c / np.abs(c).max()
    m_eff = 1.0 / (w @ np.linalg.solve(model.M, w))
    dt = 10.0 / OMEGA
    amp, P = [], []

    def keep(s, info):
        S, Sd = w @ s.q, w @ s.v
        amp.append(math.sqrt(S * S + m_eff / gear.k * Sd * Sd))
        P.append(c @ (model.M @ s.v))
    integrate(model, make(scheme, model, rtol=1e-12), 20 * dt, dt, q0, v0, on_step=keep)
    ratio = amp[-1] / amp[0]
    if scheme == "newmark":
        radius = 1.0
    elif scheme == "bathe":
        radius = np.abs(np.roots(charpoly_bathe(10.0))).max()
    else:
        radius = np.abs(np.roots(charpoly_alpha(0.5, 10.0))).max()
    print(f"{scheme}: mesh amplitude ratio after 20 steps {ratio:.3e}, "
          f"radius^20 = {radius ** 20:.3e}")
    np.testing.assert_allclose(P, P[0], rtol=1e-9)
    if scheme == "newmark":
        assert abs(ratio - 1.0) < 1e-9
    else:
        assert ratio < 3 * radius ** 20 and ratio < 1e-3, (ratio, radius)


# -------------------------------------------------------------- diverging iteration
class _SofteningSpring(Nonlinear):
    """f = +k3 x^3 (a softening cubic spring) with no tangent reported: from x0 = 1 m the
    start accelerates at k3 and each modified-Newton correction r / K_eff grows the
    iterate, until it overflows."""

    name = "cubic"

    def __init__(self, k3):
        self.k3 = k3

    def evaluate(self, t, q, v, f_c, f_n):
        f_c += self.k3 * q ** 3
        return None

    def potential(self, q):
        return -0.25 * self.k3 * float(q[0]) ** 4


@pytest.mark.parametrize("scheme", ["alpha0.9", "bathe"])
def test_diverging_newton_stops_with_a_clear_message_and_no_nan(scheme):
    """A one-DOF oscillator with a softening cubic spring k3 = 1e12 N/m^3 at x0 = 1 m that
    the tangent leaves out: the iteration diverges at every dt the halvings reach. The step
    raises StepFailure naming the scheme and saying that the Newton iteration diverged;
    integrate() raises IntegrationError at t = 0 after its 3 halvings, the states it
    handed out are finite, and no floating-point warning escapes."""
    model = Oscillator(k=1.0, nonlinear=[_SofteningSpring(1e12)])
    q0, v0 = np.array([1.0]), np.array([0.0])
    seen = []
    name = "bathe" if scheme == "bathe" else "generalized-alpha"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(StepFailure) as why:
            make(scheme, model).step(initial_state(model, 0.0, q0, v0), 0.1)
        message = str(why.value)
        print(message)
        assert message.startswith(name) and "Newton iteration diverged" in message, message
        with pytest.raises(IntegrationError) as err:
            integrate(model, make(scheme, model), 1.0, 0.1, q0, v0, max_halvings=3,
                      on_step=lambda s, info: seen.append(s))
    print(err.value)
    assert err.value.t == 0.0
    assert "did not converge" in str(err.value) and "3 halvings" in str(err.value)
    assert "Newton iteration diverged" in str(err.value)
    assert seen and all(np.all(np.isfinite(np.concatenate([s.q, s.v, s.a]))) for s in seen)

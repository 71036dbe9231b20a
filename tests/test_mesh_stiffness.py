"""The mesh stiffness along the mesh cycle, the static transmission error and helical gears
(rotor/mesh.py, rotor/mesh_iso.py, rotor/gear.py), against references outside the code:

1. parametric resonance: a mesh whose stiffness is k0 (1 + eps cos(Omega t)) is a Mathieu
   equation; the principal instability region's edges from the runs (growth over many
   periods, and the one-period monodromy's |trace| = 2) against Hill's infinite
   determinant, within 1 % of omega_n for eps up to 0.3;
2. the average stiffness: a square wave about k_mean carries the static load as k_mean does,
   the mean deflection shifted by the second-order averaging correction;
3. ISO 6336-1 method B against a published KISSsoft report (the NREL 5 MW gearbox's
   helical stage), the contact ratio against ROSS's own test value;
4. the helical tooth force's split against its closed form, helix 0 to 30 deg.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from rotor import native
from rotor.elements import Disk
from rotor.gear import GearPair
from rotor.mesh import MeshFunction, lines_in_contact
from rotor.mesh_iso import blank_factor, iso6336
from rotor.model import assemble
from rotor.motor import Motor, linear_motor_law
from rotor.shaft import Shaft

# The Mathieu pair: a gear of J_g on a pinion so heavy that it turns at its initial speed:
# the relative coordinate S on the pitch circle obeys m S'' + k(t) S = 0, m = J_g / r_g^2.
R = 0.01                   # both pitch radii [m] (20 teeth, module 1 mm)
TEETH = 20
J_G = 1e-4                 # [kg m^2]: m = 1 kg
K0 = 1e6                   # [N/m]: omega_n = 1000 rad/s
OMEGA_N = math.sqrt(K0 * R ** 2 / J_G)


def mesh_pair(stiffness, speed_p: float, B0: float = 0.0, c: float = 0.0, k: float = K0,
              load_N: float = 0.0, load_on_s: float = 0.0):
    """The pinion (J_p = 1e9 J_g) at ``speed_p`` [rad/s], the gear at the matching speed,
    torsion only; ``stiffness`` a MeshFunction or None (constant k). B0 = 0: the flanks
    change over at S = 0 with the same stiffness, so the mesh is one linear spring
    k(phi) S. ``load_N``: a constant torque on the gear from ``load_on_s`` [s] on, that the
    mesh carries as a tooth load of that many newtons (S > 0)."""
    shafts = [Shaft("p", 0.01, 0.01, 2e11, 8e10, rho=1e-3, torsion_elements=0,
                    initial_speed=speed_p),
              Shaft("g", 0.01, 0.01, 2e11, 8e10, rho=1e-3, start=(0.0, 2 * R, 0.0),
                    torsion_elements=0, initial_speed=-speed_p)]
    pair = GearPair("mesh", "spur", "p", 0.005, TEETH, "g", 0.005, TEETH, 2 * R / TEETH,
                    math.radians(20.0), k, B0, c, stiffness=stiffness)
    elements = [Disk("jp", "p", 0.005, 0.0, 1e9 * J_G), Disk("jg", "g", 0.005, 0.0, J_G),
                pair]
    model = assemble(shafts, elements, torsion_only=True)
    if load_N:
        c_g = dS_dtheta_g(model)       # the torque F c_g balances the tooth load F at S > 0
        elements.append(Motor("g", 0.005, linear_motor_law(load_N * c_g, 1e300),
                              pulsating=False, t_on=load_on_s))
        model = assemble(shafts, elements, torsion_only=True)
    return model


def dS_dtheta_g(model) -> float:
    """dS / d theta_g [m/rad] of the mesh (-+R: the gear turns the other way)."""
    e = next(el for el in model.nonlinear if el.name == "mesh")
    wg = model.layout.torsion_row("g", 0.005)
    return float(e.w_S @ wg) / float(wg @ wg)


def run_S(model, q0, v0, t_end, dt):
    """S(t) at every step [m]: the native engine when built, else Python's."""
    ok, _ = native.available()
    if ok:
        rec, _ = native.prepare(model).run(t_end, dt, sample_interval=dt, q0=q0, v0=v0)
        return np.asarray(rec.columns["mesh_S_m"])
    from coupling.run.results import Recorder
    from rotor.integrators import NewmarkStepper, integrate
    rec = Recorder(model, dt)
    integrate(model, NewmarkStepper(model), t_end, dt, q0, v0, on_step=rec)
    return np.asarray(rec.result({}).signals["mesh_S_m"])


def perturbed(model, S0, V0):
    """The initial state with S = S0 [m] and S' = V0 [m/s] on top of the matched speeds."""
    q0, v0 = model.initial_state()
    wg = model.layout.torsion_row("g", 0.005)
    c_g = dS_dtheta_g(model)
    return q0 + wg * (S0 / c_g), v0 + wg * (V0 / c_g)


def mathieu_setup(eps, ratio, steps_per_period=100):
    """The model at Omega / omega_n = ``ratio`` (Omega = z_p speed_p), its step and period."""
    Omega = ratio * OMEGA_N
    stiffness = MeshFunction("harmonics", mean=K0, harmonics=((1, eps * K0, 0.0),))
    model = mesh_pair(stiffness, Omega / TEETH)
    T = 2 * math.pi / Omega
    return model, T / steps_per_period, T


def grows(eps, ratio, periods=300):
    """Whether |S| grows 100-fold over ``periods`` excitation periods from S0 = 1 um."""
    model, dt, T = mathieu_setup(eps, ratio)
    q0, v0 = perturbed(model, 1e-6, 0.0)
    S = run_S(model, q0, v0, periods * T, dt)
    n = int(round(T / dt))
    return np.abs(S[-n:]).max() > 100 * 1e-6


def hill_edges(eps, terms=6):
    """The principal region's edges Omega / omega_n from Hill's infinite determinant for
    x'' + omega^2 (1 + eps cos(Omega t)) x = 0 (period-2T solutions, odd harmonics), in
    delta = (2 omega / Omega)^2: rows (delta - k^2) c_k + (delta eps / 2) (c_k-2 + c_k+2),
    the first row (delta - 1 +- delta eps / 2) c_1 + (delta eps / 2) c_3 (cos / sin)."""
    from scipy.optimize import brentq

    def det(delta, sign):
        ks = [2 * j + 1 for j in range(terms)]
        A = np.zeros((terms, terms))
        for i, k in enumerate(ks):
            A[i, i] = delta - k * k
            if i > 0:
                A[i, i - 1] = delta * eps / 2
            if i + 1 < terms:
                A[i, i + 1] = delta * eps / 2
        A[0, 0] += sign * delta * eps / 2
        return np.linalg.det(A)

    edges = []
    for sign in (+1.0, -1.0):
        guess = 1.0 / (1.0 + sign * eps / 2)
        lo, hi = guess * (1 - 0.3 * eps), guess * (1 + 0.3 * eps)
        delta = brentq(det, lo, hi, args=(sign,), xtol=1e-14)
        edges.append(2.0 / math.sqrt(delta))
    return sorted(edges)


def bisect_edge(inside, outside, unstable, tol=2e-4):
    """The ratio where ``unstable`` changes, between an unstable and a stable ratio."""
    while abs(inside - outside) > tol:
        mid = 0.5 * (inside + outside)
        if unstable(mid):
            inside = mid
        else:
            outside = mid
    return 0.5 * (inside + outside)


@pytest.mark.parametrize("eps", [0.1, 0.2, 0.3])
def test_parametric_resonance_region_matches_hills_determinant(eps):
    """Reference: Hill's determinant (6 odd harmonics; its edges agree with the series
    (Omega/omega)^2 = 4 -+ 2 eps + eps^2/8 +- 9 eps^3/128 + 217 eps^4/6144 of DLMF 28.6 to
    1e-6). The run's edges, where S stops growing 100-fold over 300 excitation periods
    (Newmark, 100 steps per excitation period, dt omega_n <= 0.038), must lie within 1 % of
    omega_n of them; the growth criterion puts them slightly inside the region, where the
    growth rate vanishes as the square root of the distance (measured within 0.15 %)."""
    lo, hi = hill_edges(eps)
    series = [2 * math.sqrt(1 - eps / 2 + eps ** 2 / 32 + 9 * eps ** 3 / 512
                            + 217 * eps ** 4 / 24576),
              2 * math.sqrt(1 + eps / 2 + eps ** 2 / 32 - 9 * eps ** 3 / 512
                            + 217 * eps ** 4 / 24576)]
    assert lo == pytest.approx(series[0], abs=2e-5) and hi == pytest.approx(series[1], abs=2e-5)
    centre = 0.5 * (lo + hi)
    assert grows(eps, centre) and not grows(eps, lo - 0.03) and not grows(eps, hi + 0.03)
    run_lo = bisect_edge(centre, lo - 0.03, lambda r: grows(eps, r))
    run_hi = bisect_edge(centre, hi + 0.03, lambda r: grows(eps, r))
    print(f"eps {eps}: Hill {lo:.5f} {hi:.5f}; runs {run_lo:.5f} {run_hi:.5f}")
    assert abs(run_lo - lo) <= 0.01 and abs(run_hi - hi) <= 0.01


@pytest.mark.parametrize("eps", [0.1, 0.3])
def test_floquet_multipliers_of_the_run_cross_the_unit_circle_at_hills_edges(eps):
    """Floquet theory on the run itself: the one-period map of the linear mesh, from two
    runs of one excitation period. Its multipliers leave the unit circle where
    |tr M| = 2 (det M = 1 for the undamped Newmark map, checked), which must lie within
    1 % of omega_n of Hill's edges (measured within 0.1 %; Newmark's period error,
    (omega dt)^2 / 12 = 1e-4 here, and the finite differences for S' are below that)."""
    from scipy.optimize import brentq

    lo, hi = hill_edges(eps)

    def excess(r):
        model, dt, T = mathieu_setup(eps, r)
        M = np.empty((2, 2))
        for j, (S0, V0) in enumerate(((1e-6, 0.0), (0.0, 1e-6 * OMEGA_N))):
            q0, v0 = perturbed(model, S0, V0)
            S = run_S(model, q0, v0, T + dt, dt)
            # S(T) and S'(T) by the central difference over the extra step's neighbours
            # is first order in dt; the state at T itself is what the map gives:
            M[0, j] = S[-2] / 1e-6
            M[1, j] = (S[-1] - S[-3]) / (2 * dt) / (1e-6 * OMEGA_N)
        return abs(np.trace(M)) - 2.0, np.linalg.det(M)

    centre = 0.5 * (lo + hi)
    assert excess(centre)[0] > 0 and excess(lo - 0.03)[0] < 0 and excess(hi + 0.03)[0] < 0
    f_lo = brentq(lambda r: excess(r)[0], lo - 0.03, centre, xtol=1e-5)
    f_hi = brentq(lambda r: excess(r)[0], centre, hi + 0.03, xtol=1e-5)
    print(f"eps {eps}: Hill {lo:.5f} {hi:.5f}; Floquet of the runs {f_lo:.5f} {f_hi:.5f}")
    assert abs(f_lo - lo) <= 0.01 and abs(f_hi - hi) <= 0.01


def test_square_wave_stiffness_carries_the_load_as_its_mean():
    """A square wave between 0.8 and 1.2 k_mean (contact ratio 1.5: two pairs half the
    cycle) at Omega = 10 omega_n against the constant k_mean: a tooth load F = 10 N steps
    on at t = 2 ms, from S = 0, contact damping ratio 0.2. Averaging
    (Omega >> omega_n): the ripple s~ with m s~'' = -dk(t) S adds <dk s~> =
    <(integral of dk dt)^2> S / m to the mean force, an effective stiffness k (1 + c) with
    c = (a / k)^2 (2 pi omega_n / Omega)^2 / 48 = 3.3e-4 for the amplitude a = 0.2 k (the
    integral of the square wave is a triangle wave of peak a T / 4, whose mean square is a
    third of it squared). References: the constant run's mean deflection is F / k_mean to
    1e-9 once the step has died out; the square wave's is below it by c within 20 % (the
    neglected k s~ and damping terms are about 1 % of c); the mesh-cycle averages of the
    two runs' S, the step response at omega_n, agree within 3 c of F / k_mean throughout
    (the same low-frequency response: the static shift c, and at most c / (2 zeta e) =
    0.92 c from the ring-down's frequency raised by c / 2; measured 2.6 c)."""
    square = MeshFunction("contact-ratio", single=0.8 * K0, double=1.2 * K0, contact_ratio=1.5)
    assert square.average() == pytest.approx(K0, rel=1e-15)
    Omega = 10.0 * OMEGA_N
    F = 10.0
    T = 2 * math.pi / Omega
    dt, n = T / 64, 64
    c_expected = 0.2 ** 2 * (2 * math.pi / 10.0) ** 2 / 48
    runs = {}
    for name, stiffness in (("constant", None), ("square", square)):
        model = mesh_pair(stiffness, Omega / TEETH, c=2 * 0.2 * OMEGA_N * 1.0, load_N=F,
                          load_on_s=2e-3)
        q0, v0 = model.initial_state()
        runs[name] = run_S(model, q0, v0, 600 * T, dt)
    tail = slice(-200 * n, None)
    mean_c, mean_s = runs["constant"][tail].mean(), runs["square"][tail].mean()
    shift = 1.0 - mean_s / mean_c
    print(f"mean S: constant {mean_c:.9g} m, square {mean_s:.9g} m, shift {shift:.3g} "
          f"(averaging: {c_expected:.3g})")
    assert mean_c == pytest.approx(F / K0, rel=1e-9)
    assert shift == pytest.approx(c_expected, rel=0.2)
    low = {k: np.convolve(v, np.ones(n) / n, mode="valid") for k, v in runs.items()}
    worst = np.abs(low["square"] - low["constant"]).max()
    print(f"mesh-cycle averages apart by {worst / (F / K0):.3g} F / k at most")
    assert worst <= 3 * c_expected * F / K0


def test_iso6336_against_the_kisssoft_report_of_the_nrel_5mw_stage_3():
    """Reference: KISSsoft 03/2017 report of the NREL 5 MW reference gearbox's third
    (parallel helical) stage (Nejad et al., Wind Energy 2016), as published with the
    NTNU Drivetrain repository (docs/validation.md, "Mesh stiffness by ISO 6336-1"):
    m_n = 14 mm, alpha_n = 20 deg, beta = 10 deg, z = 24/95, b = 360 mm,
    x = 0.48/0.6691, a = 861 mm, d_a = 380.747/1395.376 mm, C_R from b_s/b = 0.25 and
    s_R/m_n = 5. It prints z_n = 25.037/99.104, eps_alpha = 1.463, eps_beta = 1.421,
    C_R = 0.898, c' = 13.832 and c_gamma_alpha = 18.632 N/(mm um): each within half a unit
    of its last printed digit."""
    CR = blank_factor(0.25, 5.0)
    r = iso6336(24, 95, 0.014, 0.360, math.radians(20.0), math.radians(10.0), 0.48, 0.6691,
                blank=CR, tip_diameters=(0.380747, 1.395376), center_distance=0.861)
    assert CR == pytest.approx(0.898, abs=5e-4)
    assert r.zn[0] == pytest.approx(25.037, abs=5e-4) and r.zn[1] == pytest.approx(99.104,
                                                                                     abs=5e-4)
    assert r.eps_alpha == pytest.approx(1.463, abs=5e-4)
    assert r.eps_beta == pytest.approx(1.421, abs=5e-4)
    assert r.c_prime == pytest.approx(13.832, abs=5e-4)
    assert r.c_gamma_alpha == pytest.approx(18.632, abs=5e-4)
    # On the pitch circle, per unit tangential load: x cos^2(alpha_t), b in m, 1e9 N/m^2
    assert r.mean == pytest.approx(18.632e9 * 0.360 * math.cos(r.alpha_t) ** 2, rel=1e-4)


def test_contact_ratio_of_the_ross_test_pair_and_the_iso_levels():
    """Reference: ROSS's gear-element test (petrobras/ross, ross/tests/test_gear_element.py)
    asserts the contact ratio 1.7897798668 for two 62-tooth spur gears of module 2 mm,
    20 deg, standard addendum: ours within 1e-9. With the ISO levels, the contact-ratio
    model's mean is c_gamma_alpha b cos^2(alpha) and its single-pair level c' b cos^2."""
    r = iso6336(62, 62, 0.002, 0.020)
    assert r.eps_alpha == pytest.approx(1.7897798668, abs=1e-9)
    m = MeshFunction("contact-ratio", single=r.single, double=r.double,
                     contact_ratio=r.eps_alpha)
    phis = (np.arange(4000) + 0.5) / 4000
    values = np.array([m(p)[0] for p in phis])
    assert values.mean() == pytest.approx(r.mean, rel=1e-3)
    assert values.min() == pytest.approx(r.single, rel=1e-12)


@pytest.mark.parametrize("eps_a, eps_b", [(1.6, 0.0), (1.4627, 1.4213), (1.5, 1.0),
                                          (1.7, 0.5)])
def test_contact_lines_mean_is_the_contact_ratio(eps_a, eps_b):
    """The number of contact lines averages eps_alpha over a cycle (the plane of action
    holds eps_alpha base pitches of path, whatever the lines' inclination), and it is
    constant when eps_beta is whole (the classic result for helical gears: the total
    contact-line length stops varying)."""
    phis = (np.arange(20000) + 0.5) / 20000
    n = np.array([lines_in_contact(p, eps_a, eps_b) for p in phis])
    assert n.mean() == pytest.approx(eps_a, rel=1e-4)
    if eps_b == 1.0:
        assert np.ptp(n) < 1e-12
    if eps_b == 0.0:
        assert set(np.round(n, 12)) == {1.0, 2.0}
        assert np.mean(n == 2.0) == pytest.approx(eps_a - 1.0, abs=1e-4)


@pytest.mark.parametrize("helix_deg", [0.0, 10.0, 20.0, 30.0])
def test_helical_tooth_force_splits_as_the_closed_form(helix_deg):
    """Reference: the forces of a helical mesh per unit tangential load W_t: radial
    W_t tan(alpha_n) / cos(beta) (the transverse pressure angle's tangent) and axial
    W_t tan(beta), the tangential W_t (ISO 6336-1 / ISO 21771). The element's generalized
    force on the gear's centre, resolved along the tangent, the separating direction and
    the axis, must be these within 1e-12 of W_t, for a loaded forward flank."""
    beta, alpha_n = math.radians(helix_deg), math.radians(20.0)
    z, m_n = 20, 0.002
    r = z * m_n / (2 * math.cos(beta))
    shafts = [Shaft("p", 0.02, 0.01, 2e11, 8e10, 7800.0, beam_elements=1),
              Shaft("g", 0.02, 0.01, 2e11, 8e10, 7800.0, beam_elements=1,
                    start=(0.0, 2 * r, 0.0))]
    pair = GearPair("mesh", "helical", "p", 0.01, z, "g", 0.01, z, m_n, alpha_n, 1e8, 0.0,
                    helix=beta)
    model = assemble(shafts, [pair])
    e = next(el for el in model.nonlinear if el.name == "mesh")
    geo = e.geo
    q = np.zeros(model.n)
    q += 1e-6 * e.w_theta_p / (e.w_theta_p @ e.w_theta_p) / r    # S = 1 um
    f_c, f_n = np.zeros(model.n), np.zeros(model.n)
    e.evaluate(0.0, q, np.zeros(model.n), f_c, f_n)
    f = f_c + f_n
    W = 1e8 * (e.pen_rows[0] @ q)
    lay = model.layout
    on_gear = [lay.translation_row("g", 0.01, d) @ f for d in (geo.t, geo.s_hat,
                                                               np.array([1.0, 0.0, 0.0]))]
    expected = [W, W * math.tan(alpha_n) / math.cos(beta), W * math.tan(beta)]
    assert W > 0
    np.testing.assert_allclose(on_gear, expected, rtol=0, atol=1e-12 * W)

"""The response study's machinery on a gear pair (coupling/studies/response, docs/periodic.md):
the built-in gear-pair scene with a damped mesh (C_g = 55 N s/m, a damping ratio of 0.05
of the mesh's relative mode) and a load (3e-4 N m s/rad on the gear shaft) has two
coexisting single-sided branches over a band of forcing frequencies: the continuation of
each ends in a fold, the pair of folds bounds the band, the high branch leans towards low
frequencies (the softening of a contact that opens), and brute-force sweeps on the compiled
engine jump where the folds are (within one step of a 1 Hz sweep)."""
from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest

from coupling.scene.load import load_scene
from coupling.studies.response.family import family
from coupling.studies.response.study import _gear, _guess, _scale
from coupling.studies.response.sweep import settle
from rotor.periodic.continuation import Settings, continue_branch
from rotor.periodic.shooting import find_orbit

DT = 4e-5


def loaded_pair():
    sc = load_scene("gear-pair")
    gears = tuple(dc.replace(g, contact_damping_N_s_per_m=55.0) for g in sc.gears)
    losses = tuple(dc.replace(l, damping_Nm_s_per_rad=3e-4) if l.name == "windage" else l
                   for l in sc.losses)
    return dc.replace(sc, gears=gears, losses=losses)


def _branch(fam, p0, direction, p_min, p_max, from_rest=False):
    """The branch through the orbit a 300-period run settles to at p0 from a quiet start
    (rigid rotation at the mean speed), or from rest (the start-up)."""
    pb = fam.problem(p0)
    gear = _gear(pb.model)
    q0, v0 = pb.model.initial_state() if from_rest else (np.zeros(pb.n),
                                                          fam.speed * pb.rotation)
    point, q, v = settle(fam, p0, gear.name, 300, 4, q0, v0)
    scale = _scale(pb, gear, fam.speed)
    orbit = find_orbit(pb, _guess(pb, q, v, fam.speed), scale)
    pts = continue_branch(fam.problem, orbit, p0, scale,
                          Settings(p_min=p_min, p_max=p_max, ds=0.05, ds_max=0.2,
                                   max_points=40), direction)
    return pts, gear


@pytest.fixture(scope="module")
def pair_branches():
    fam = family(loaded_pair(), "forcing-frequency", 70.0, dt=DT)
    high, gear = _branch(fam, 110.0, -1.0, 55.0, 115.0)    # followed down to its fold
    low, _ = _branch(fam, 60.0, +1.0, 55.0, 115.0, True)       # followed up to its fold
    return fam, gear, high, low


def _fold(points):
    folds = [pt for pt in points if pt.bifurcation == "fold"]
    assert folds, "no fold on the branch"
    return folds[0].at


def test_pair_of_folds_bounds_the_coexistence_band(pair_branches):
    fam, gear, high, low = pair_branches
    f_high, f_low = _fold(high), _fold(low)
    assert 55.0 < f_high < f_low < 110.0
    # Each branch starts at the orbit a 300-period run settled to: its multipliers must
    # say stable (a run cannot settle on an unstable orbit).
    assert high[0].floquet.stable and low[0].floquet.stable


def test_high_branch_leans_towards_low_frequencies(pair_branches):
    """Softening: on the high branch the peak S grows as the frequency falls to its fold."""
    _, gear, high, _ = pair_branches
    before = [pt for pt in high if pt.floquet.stable]
    S = [pt.orbit.run.q @ gear.w_S for pt in before]
    peaks = [s.max() for s in S]
    ps = [pt.p for pt in before]
    assert ps[-1] < ps[0] and peaks[-1] > 1.05 * peaks[0]
    assert np.all(np.diff(peaks) > 0)


def test_sweeps_jump_at_the_folds(pair_branches):
    """A sweep in steps of 1 Hz towards each fold, from the branch's stable orbit nearest
    to it, carrying the state from one value to the next (300 periods each, the compiled
    engine): its max S stays on the branch and jumps (by more than 0.05 B0) within one step
    of the fold."""
    fam, gear, high, low = pair_branches
    for points, sign in ((high, -1.0), (low, +1.0)):
        f = _fold(points)
        start = min((pt for pt in points if pt.floquet.stable and np.sign(f - pt.p) == sign),
                    key=lambda pt: abs(pt.p - f))
        q, v = start.orbit.q0, start.orbit.v0
        last = (start.orbit.run.q @ gear.w_S).max() / gear.B0
        jump = None
        for p in np.arange(start.p + sign * 1.0, f + sign * 4.0, sign * 1.0):
            point, q, v = settle(fam, p, gear.name, 300, 4, q, v)
            now = point.figures["S_max_over_B0"]
            if abs(now - last) > 0.05:
                jump = p
                break
            last = now
        assert jump is not None, f"no jump near the fold at {f:.3f} Hz"
        assert abs(jump - f) <= 1.0 + 1e-9, (jump, f)


def test_damped_onset_saltation_against_finite_differences_of_solve_ivp():
    """A damped contact's force jumps at onset (C_g S'), and the fixed step does not move
    the switch: the multipliers of the single-sided orbit at 110 Hz need the flow's
    saltation (docs/periodic.md, "The monodromy matrix"). Against central differences of
    an event-located solve_ivp run (coupling/studies/ivp_reference.py, DOP853 at rtol 1e-11):
    with the saltation within 0.03 at dt = 5 us and converging (the error at 5 us below 0.6
    of that at 10 us); without it, off by more than 0.5 (a spurious multiplier near -1.6)."""
    from coupling.studies.ivp_reference import integrate_ivp
    from rotor.periodic.floquet import floquet
    from rotor.periodic.period_map import PeriodMap
    errors, missing = [], None
    for dt in (1e-5, 5e-6):
        fam = family(loaded_pair(), "forcing-frequency", 110.0, dt=dt)
        pb = fam.problem(110.0)
        gear = _gear(pb.model)
        _, q, v = settle(fam, 110.0, gear.name, 300, 4, np.zeros(pb.n), fam.speed * pb.rotation)
        orbit = find_orbit(pb, _guess(pb, q, v, fam.speed), _scale(pb, gear, fam.speed))
        x0 = np.concatenate([orbit.q0, orbit.v0])
        J = np.zeros((4, 4))
        for j in range(4):
            h = 1e-7 * (1.0 if j < 2 else 100.0)
            ends = []
            for sign in (1.0, -1.0):
                x = x0.copy()
                x[j] += sign * h
                r = integrate_ivp(pb.model, pb.period, [pb.period], q0=x[:2], v0=x[2:],
                                  method="DOP853", rtol=1e-11)
                ends.append(np.concatenate([r.q[-1], r.v[-1]]))
            J[:, j] = (ends[0] - ends[1]) / (2 * h)
        exact = np.sort_complex(floquet(J, pb.rotation).multipliers)
        pm = PeriodMap(pb)
        ours = np.sort_complex(floquet(pm.run(orbit.q0, orbit.v0, saltation=True).Phi[:, :4],
                                       pb.rotation).multipliers)
        errors.append(np.abs(ours - exact).max())
        bare = np.sort_complex(floquet(pm.run(orbit.q0, orbit.v0).Phi[:, :4],
                                       pb.rotation).multipliers)
        missing = np.abs(bare - exact).max()
    assert errors[1] < 0.03 and errors[1] < 0.6 * errors[0]
    assert missing > 0.5


@pytest.mark.parametrize("scene", ["gear-pair", "grinder-rigid"])
def test_damping_ratio_is_that_of_the_two_inertia_torsional_mode(scene):
    """C_g = 2 zeta sqrt(k m_e) with m_e = 1 / (r_p^2 / J_p + r_g^2 / J_g) (Kahraman and
    Singh's two-inertia reduction), the inertias counted by hand from the scene's disks and
    shafts (rho pi d^4 / 32 per unit length) and the pitch radii m z / 2: within 1e-9. The
    mesh's lateral DOFs are not the mode's (their nodal masses made zeta = 0.1 a C_g of
    21 N s/m on the grinder instead of 110)."""
    from coupling.scene.build import build_rotor
    from coupling.scene.load import load_scene
    from coupling.studies.response.family import critical_damping

    sc = load_scene(scene)
    g = sc.gears[0]

    def J(shaft_name):
        sh = next(s for s in sc.shafts if s.name == shaft_name)
        own = sh.density_kg_per_m3 * math.pi * sh.diameter_m ** 4 / 32 * sh.length_m
        return own + sum(d.Ip_kg_m2 for d in sc.disks if d.shaft == shaft_name)
    r_p, r_g = (g.module_m * x.teeth / 2 for x in (g.pinion, g.gear))
    m_e = 1.0 / (r_p ** 2 / J(g.pinion.shaft) + r_g ** 2 / J(g.gear.shaft))
    expected = 2.0 * math.sqrt(g.contact_stiffness_N_per_m * m_e)
    assert critical_damping(build_rotor(sc), g.name) == pytest.approx(expected, rel=1e-9)

"""Pickup signals: synthesis, tooth-pass angles and their repairs (coupling.pickups)."""
from __future__ import annotations

import numpy as np
import pytest

from coupling.errors import GearsInputError
from coupling.pickups import pickup_angle, relative_displacement, synthesize

TEETH, OMEGA, FS = 14, 1200.0, 200e3          # teeth, rad/s, Hz (about 70 samples a tooth)


def constant_speed(t_end=0.05, noise=0.0, accel=0.0):
    t = np.arange(0.0, t_end, 1.0 / FS)
    angle = 0.1 + OMEGA * t + 0.5 * accel * t * t
    return t, angle, synthesize(t, angle, TEETH, noise=noise, seed=4)


def test_angle_at_constant_and_rising_speed():
    """Closed form: the angle from the tooth passes against the true angle (after the first
    pass's offset). Without noise, within 5e-6 rad at constant speed and with a start-up's
    acceleration of 1e4 rad/s^2 (the crossing is the root of a cubic fitted over a quarter
    of a tooth period; what is left is the waveform's fifth-order term and, accelerating,
    the change of its period across the window: measured 1.1e-6 and 3.1e-6 rad). The
    need: 2 % of the grinder's B0 = 0.29 mm on a 7 mm pitch radius is 8e-4 rad. (With
    noise of 1 % of the amplitude the error is 7e-4 rad: not yet with a margin, so not
    claimed here.)"""
    for accel, noise, tol in ((0.0, 0.0, 5e-6), (1e4, 0.0, 5e-6)):
        t, angle, u = constant_speed(noise=noise, accel=accel)
        p = pickup_angle(t, u, TEETH)
        assert not p.dropped and not p.doubled
        inside = (t > p.pass_times[0]) & (t < p.pass_times[-1])
        measured = p.angle(t[inside])
        err = measured - angle[inside]
        err -= err.mean()                         # the first pass sets the origin
        print(accel, noise, np.abs(err).max())
        assert np.abs(err).max() < tol


def test_relative_displacement_of_two_members_in_mesh():
    """Two members in mesh at the tooth ratio with a relative wobble of 0.1 mm on the
    pinion's pitch circle at 100 Hz: S recovered within 1 um (closed form)."""
    t = np.arange(0.0, 0.05, 1.0 / FS)
    r_p, r_g = 0.007, 0.0175
    wobble = 1e-4 * np.sin(2 * np.pi * 100 * t)
    phi_p = OMEGA * t + wobble / r_p
    phi_g = OMEGA * t * r_p / r_g
    p = pickup_angle(t, synthesize(t, phi_p, 14), 14)
    g = pickup_angle(t, synthesize(t, phi_g, 35), 35)
    S = relative_displacement(t, p, g, r_p, r_g)
    ok = np.isfinite(S)
    err = S[ok] - (wobble[ok] - wobble[ok].mean())
    assert np.abs(err - err.mean()).max() < 1e-6


def test_dropped_and_doubled_pulses_are_repaired_and_reported():
    """A tooth whose pulse is missing (signal held low for one period) is filled in and
    reported with its time; a glitch that makes an extra crossing is removed and reported;
    either way the angle stays within 1e-3 rad of the truth."""
    t, angle, u = constant_speed()
    period = 2 * np.pi / TEETH / OMEGA
    gap = (t > 0.02) & (t < 0.02 + period)
    dropped = u.copy()
    dropped[gap] = -1.0
    p = pickup_angle(t, dropped, TEETH)
    assert len(p.dropped) == 1 and abs(p.dropped[0] - 0.02) < 2 * period
    doubled = u.copy()
    k = np.where((t > 0.03) & (u > 0.9))[0][0]
    doubled[k:k + 3] = -1.0                     # a dip below the hysteresis and back
    q = pickup_angle(t, doubled, TEETH)
    assert len(q.doubled) == 1
    for m in (p, q):
        inside = (t > m.pass_times[0]) & (t < m.pass_times[-1])
        err = m.angle(t[inside]) - angle[inside]
        assert np.abs(err - err.mean()).max() < 1e-3


def test_sample_rate_near_the_tooth_pass_limit_is_an_error():
    """5 samples per tooth period (fewer than the 8 needed): a clear error naming the rate
    to sample at, never an angle."""
    fs = 5 * TEETH * OMEGA / (2 * np.pi)
    t = np.arange(0.0, 0.05, 1.0 / fs)
    u = synthesize(t, OMEGA * t, TEETH)
    with pytest.raises(GearsInputError, match="samples per tooth period"):
        pickup_angle(t, u, TEETH, "pinion")


def test_irregular_passes_that_are_no_single_pulse_are_refused():
    """Three teeth missing in a row is no single dropped pulse: refused, with the time."""
    t, angle, u = constant_speed()
    period = 2 * np.pi / TEETH / OMEGA
    bad = u.copy()
    bad[(t > 0.02) & (t < 0.02 + 3 * period)] = -1.0
    with pytest.raises(GearsInputError, match="irregular tooth passes near t = "):
        pickup_angle(t, bad, TEETH, "pinion")

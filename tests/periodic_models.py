"""Small models for the periodic-orbit tests, written from their equations (not from
GEARS's elements), so that the periodic solver is checked against closed forms.

The Kahraman & Singh dimensionless gear-pair oscillator (docs/validation.md):

    x'' + 2 zeta x' + g(x) = F_m + F_a Omega^2 cos(Omega tau),
    g(x) = x - 1 (x > 1), 0 (|x| <= 1), x + 1 (x < -1)

as a one-DOF model with the contract the integrators use (M, C, K, nonlinear elements);
and a prescribed harmonic torque for a linear two-inertia system.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rotor.elements import Nonlinear
from rotor.layout import Layout


@dataclass(frozen=True)
class AppliedTorque:
    """A prescribed torque on a shaft's torsion DOF, T(t) = T_mean + T_amp cos(2 pi f t +
    phase) [N m], f [Hz], phase [rad] (an element of the form rotor.model.assemble takes)."""

    name: str
    shaft: str
    s: float
    T_mean: float = 0.0
    T_amp: float = 0.0
    f: float = 0.0
    phase: float = 0.0

    def stations(self):
        return [(self.shaft, self.s)]

    def add_linear(self, layout: Layout, M, C, K):
        pass

    def nonlinear(self, layout: Layout):
        return _AppliedTorque(self, layout)

    def torque(self, t: float) -> float:
        return self.T_mean + self.T_amp * math.cos(2.0 * math.pi * self.f * t + self.phase)


class _AppliedTorque(Nonlinear):
    def __init__(self, load: AppliedTorque, layout: Layout):
        self.load, self.name = load, load.name
        self.w = layout.torsion_row(load.shaft, load.s)

    def evaluate(self, t, q, v, f_c, f_n):
        f_n += self.load.torque(t) * self.w
        return None

    def add_jacobian(self, t, q, v, K_t, C_t):
        pass                                # a function of time alone


class DeadZoneSpring:
    """g(x) with unit stiffness outside |x| <= 1: state +1, 0 or -1."""

    name = "dead_zone"

    def __init__(self):
        self.w = np.ones(1)
        self._state = 0

    def _of(self, x):
        return 1 if x - 1.0 > 0.0 else (-1 if -x - 1.0 > 0.0 else 0)

    def evaluate(self, t, q, v, f_c, f_n):
        x = q[0]
        self._state = self._of(x)
        if self._state:
            f_c[0] -= x - self._state
        return self._state

    def evaluate_in(self, state, t, q, v, f_c, f_n):
        self._state = int(state)
        if self._state:
            f_c[0] -= q[0] - self._state
        return self._state

    def tangent(self):
        return ((self.w, self.w, 1.0, 0.0),) if self._state else ()

    def add_jacobian(self, t, q, v, K_t, C_t):
        if self._of(q[0]):
            K_t[0, 0] += 1.0

    def switching(self, q, v):
        return np.array([q[0] - 1.0, -q[0] - 1.0])

    def surface(self, a, b):
        return None

    def potential(self, q):
        over = abs(q[0]) - 1.0
        return 0.5 * over * over if over > 0 else 0.0

    def signals(self, t, q, v, a):
        return {}


class Forcing:
    """F_m + F_a Omega^2 cos(Omega tau)."""

    name = "forcing"

    def __init__(self, F_m, F_a, Omega):
        self.F_m, self.F_a, self.Omega = F_m, F_a, Omega

    def evaluate(self, t, q, v, f_c, f_n):
        f_n[0] += self.F_m + self.F_a * self.Omega ** 2 * math.cos(self.Omega * t)
        return None

    def evaluate_in(self, state, t, q, v, f_c, f_n):
        return self.evaluate(t, q, v, f_c, f_n)

    def tangent(self):
        return ()

    def add_jacobian(self, t, q, v, K_t, C_t):
        pass

    def switching(self, q, v):
        return np.zeros(0)

    def surface(self, a, b):
        return None

    def potential(self, q):
        return 0.0

    def signals(self, t, q, v, a):
        return {}


class KahramanSingh:
    """The oscillator as a model: M = 1, C = 2 zeta, K = 0, the dead-zone spring and the
    forcing."""

    dof_names = ["x.theta_x"]
    n = 1
    block = None

    def __init__(self, zeta=0.05, F_m=0.1, F_a=0.1, Omega=0.5):
        self.M, self.C, self.K = np.eye(1), np.array([[2 * zeta]]), np.zeros((1, 1))
        self.spring, self.forcing = DeadZoneSpring(), Forcing(F_m, F_a, Omega)
        self.nonlinear = [self.spring, self.forcing]

    def forces(self, t, q, v):
        f_c, f_n = np.zeros(1), np.zeros(1)
        states = tuple(e.evaluate(t, q, v, f_c, f_n) for e in self.nonlinear)
        return f_c, f_n, states

    def potential(self, q):
        return self.spring.potential(q)


def linear_response(zeta, F_m, F_a, Omega):
    """The no-separation orbit x = 1 + F_m + A cos(Omega tau - phi): (A, phi)."""
    A = F_a * Omega ** 2 / math.hypot(1 - Omega ** 2, 2 * zeta * Omega)
    return A, math.atan2(2 * zeta * Omega, 1 - Omega ** 2)


class HarmonicForce(Forcing):
    """F cos(Omega t) [N] on DOF 0 (Omega [rad/s])."""

    name = "harmonic_force"

    def __init__(self, F, Omega):
        self.F, self.Omega = F, Omega

    def evaluate(self, t, q, v, f_c, f_n):
        f_n[0] += self.F * math.cos(self.Omega * t)
        return None


class SeriesSeat:
    """A mass on a spring whose far end is a massless node (a seat's static correction)
    held to ground by a spring and a damper in parallel, the mass forced harmonically:

        m x'' + c1 x' + k1 (x - z) = F cos(Omega t)
        c2 z' + k2 z + k1 (z - x) = 0           (no mass: z is a first-order state)

    Units SI: m [kg], k [N/m], c [N s/m], F [N], Omega [rad/s]."""

    dof_names = ["mass.u_x", "seat.u_x"]
    n = 2
    block = None

    def __init__(self, m=0.2, k1=4e5, c1=2.0, k2=8e5, c2=1500.0, F=10.0,
                 Omega=2 * math.pi * 150):
        self.M = np.diag([m, 0.0])
        self.C = np.diag([c1, c2])
        self.K = np.array([[k1, -k1], [-k1, k1 + k2]])
        self.nonlinear = [HarmonicForce(F, Omega)]

    def forces(self, t, q, v):
        f_c, f_n = np.zeros(2), np.zeros(2)
        states = tuple(e.evaluate(t, q, v, f_c, f_n) for e in self.nonlinear)
        return f_c, f_n, states

    def potential(self, q):
        return 0.0

    def harmonic_response(self):
        """The complex amplitudes (K - Omega^2 M + i Omega C)^-1 F e_0 [m]."""
        f = self.nonlinear[0]
        return np.linalg.solve(self.K - f.Omega ** 2 * self.M + 1j * f.Omega * self.C,
                               np.array([f.F, 0.0]))

    def exponents(self):
        """The three roots lambda [1/s] of det(K + lambda C + lambda^2 M) = 0 (a cubic:
        the massless node takes one root)."""
        (m, _), (c1, c2) = np.diag(self.M), np.diag(self.C)
        k1, k2 = self.K[0, 0], self.K[1, 1] - self.K[0, 0]
        # (m l^2 + c1 l + k1)(c2 l + k1 + k2) - k1^2 = 0
        return np.roots(np.polymul([m, c1, k1], [c2, k1 + k2]) - np.array([0, 0, 0, k1 * k1]))

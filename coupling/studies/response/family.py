"""A scene as a family in one parameter p, and the periodic problem of each member
(docs/periodic.md, "The study"). Parameters and their units:

- ``forcing-frequency`` [Hz]: the motor's torque pulsation 2 f_m (f_m the mains frequency);
- ``torque`` [N m]: the motor's stall torque T_s (the pulsation's level);
- ``mesh-damping`` [N s/m]: the contact damping C_g of every gear mesh;
- ``damping-ratio`` [-]: C_g as a damping ratio of the mesh's relative torsional mode,
  C_g = 2 zeta sqrt(k m_e), 1 / m_e = sum of r_s^2 / J_s over the meshed shafts (docs/periodic.md);
- ``restitution`` [-]: the Hunt-Crossley law's coefficient of restitution e on every mesh,
  at the mesh's ``restitution_speed_m_per_s`` (RESTITUTION_SPEED when the scene sets none);
  the paper's C_g is then 0;
- ``backlash`` [m]: B0 of every gear mesh.
"""
from __future__ import annotations

import dataclasses as dc
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.optimize import brentq

from coupling.scene.build import build_rotor
from rotor.periodic.problem import PeriodicError, PeriodicProblem, rigid_rotation

PARAMETERS = {
    "forcing-frequency": "Hz", "torque": "N m", "mesh-damping": "N s/m",
    "damping-ratio": "-", "restitution": "-", "backlash": "m",
}

#: The approach speed [m/s] at which a swept restitution holds when the scene names none:
#: about the relative pitch-line speed of the grinder's rattle impacts (S swinging
#: +-0.6 mm at 100 Hz: 2 pi 100 x 0.6 mm = 0.38 m/s).
RESTITUTION_SPEED = 0.5

#: Forcing periods an orbit may span at most when shaft-order forcing (pitch errors,
#: unbalance) must fit whole turns of every shaft.
MAX_FORCING_PERIODS = 10


def with_parameter(scene, parameter: str, value: float, modes=None):
    """The scene with ``parameter`` set to ``value`` (SI, see the module docstring)."""
    if parameter not in PARAMETERS:
        raise PeriodicError(f"parameter {parameter!r}: expected one of {sorted(PARAMETERS)}")
    if parameter in ("forcing-frequency", "torque"):
        if scene.motor is None:
            raise PeriodicError(f"parameter {parameter!r} needs a [motor] in the scene")
        change = ({"mains_frequency_Hz": value / 2.0} if parameter == "forcing-frequency"
                  else {"stall_torque_Nm": value})
        return dc.replace(scene, motor=dc.replace(scene.motor, **change))
    if not scene.gears:
        raise PeriodicError(f"parameter {parameter!r} needs a gear mesh in the scene")
    if parameter == "backlash":
        gears = tuple(dc.replace(g, backlash_m=value) for g in scene.gears)
    elif parameter == "mesh-damping":
        gears = tuple(dc.replace(g, contact_damping_N_s_per_m=value) for g in scene.gears)
    elif parameter == "restitution":
        gears = tuple(dc.replace(
            g, contact_law="hunt-crossley", restitution=value, contact_damping_N_s_per_m=0.0,
            restitution_speed_m_per_s=g.restitution_speed_m_per_s or RESTITUTION_SPEED)
            for g in scene.gears)
    else:
        model = build_rotor(scene, modes)
        gears = tuple(dc.replace(g, contact_damping_N_s_per_m=value * critical_damping(model, g.name))
                      for g in scene.gears)
    return dc.replace(scene, gears=gears)


def critical_damping(model, gear: str) -> float:
    """2 sqrt(k m_e) [N s/m] of a mesh's relative torsional mode with rigid shafts (the
    two-inertia reduction of Kahraman & Singh's model, docs/periodic.md):

        1 / m_e = sum over shafts of a_s^2 / J_s   [1/kg]

    a_s = w_S . r_s [m] the mesh's lever on shaft s (S per radian of the whole shaft turning,
    the pitch radius), J_s = r_s^T M r_s [kg m^2] the shaft's polar inertia with its disks.
    The mesh's lateral DOFs are left out: their nodal masses are not the mode's."""
    e = next(x for x in model.nonlinear if getattr(x, "name", None) == gear and hasattr(x, "w_S"))
    inverse_mass = 0.0
    for shaft in model.layout.shafts:
        r = np.zeros(model.n)
        r[model.layout.shaft_torsion_indices(shaft)] = 1.0
        lever = e.w_S @ r
        if lever != 0.0:
            inverse_mass += lever * lever / (r @ model.M @ r)
    return 2.0 * math.sqrt(e.k / inverse_mass)


def forcing_period(scene) -> float:
    """The torque pulsation's period 1 / (2 f_m) [s]."""
    if scene.motor is None or not scene.motor.pulsating:
        raise PeriodicError("the scene has no periodic forcing: a pulsating [motor] is needed")
    return 1.0 / (2.0 * scene.motor.mains_frequency_Hz)


def turning_forcing(scene) -> bool:
    """Whether forcing turns with the shafts (pitch errors or unbalance)."""
    errors = any(g.pitch_error.kind != "none" for g in scene.gears)
    unbalance = any(d.unbalance_kg_m for d in scene.disks)
    return errors or unbalance


@dataclass
class Family:
    """The scene family: ``problem(p)`` the periodic problem at p, ``model(p)`` its model.
    ``mode`` is 'free' or 'held'; ``speed`` [rad/s] the held speed (or the free speed's first
    guess); ``forcing_periods`` how many pulsation periods one orbit spans."""

    scene: object
    parameter: str
    dt: float
    modes: object = None
    speed: Optional[float] = None
    mode: str = "free"
    forcing_periods: int = 1
    steps: int = 0          # per orbit, fixed along a branch so that the map is smooth in p
    phase: float = 0.0      # the motor's angle at t0 [rad] (held mode: the seed's own)

    def scene_at(self, p: float):
        return with_parameter(self.scene, self.parameter, p, self.modes)

    def model(self, p: float):
        return build_rotor(self.scene_at(p), self.modes)

    def problem(self, p: float) -> PeriodicProblem:
        sc = self.scene_at(p)
        model = build_rotor(sc, self.modes)
        T = self.forcing_periods * forcing_period(sc)
        if not self.steps:
            self.steps = max(2, int(round(T / self.dt)))
        r = rigid_rotation(model, sc.motor.shaft)
        return PeriodicProblem(model, T, self.steps, r, self.mode, self.speed or 0.0,
                               motor_row(model), 0.0, self.phase)


def motor_row(model) -> np.ndarray:
    for e in model.nonlinear:
        if type(e).__name__ == "_MotorTorque":
            return e.w
    raise PeriodicError("the model has no motor")


def family(scene, parameter: str, p0: float, dt: Optional[float] = None, modes=None,
           speed: Optional[float] = None) -> Family:
    """The family of ``scene`` in ``parameter`` around p0: free mean speed when no forcing
    turns with the shafts; else held at ``speed`` (default: the free speed of the torque
    balance) moved to the nearest speed at which an orbit of at most MAX_FORCING_PERIODS
    pulsation periods holds whole turns of every shaft."""
    dt = dt or scene.solver.dt_s
    fam = Family(scene, parameter, dt, modes)
    sc = fam.scene_at(p0)
    model = build_rotor(sc, modes)
    free = free_speed(model, sc.motor.shaft, forcing_period(sc))
    if not turning_forcing(sc):
        fam.speed = speed or free
        return fam
    ratios = shaft_ratios(model, sc.motor.shaft)
    fam.mode = "held"
    fam.speed, fam.forcing_periods = commensurate_speed(speed or free, forcing_period(sc),
                                                       ratios)
    return fam


def shaft_ratios(model, reference: str) -> list[float]:
    """|speed of each shaft / speed of the reference shaft| in the rigid rotation."""
    r = rigid_rotation(model, reference)
    return [float(abs(r[model.layout.shaft_torsion_indices(s)][0])) for s in model.layout.shafts]


def commensurate_speed(target: float, T_force: float, ratios) -> tuple[float, int]:
    """(Omega [rad/s], K): the speed nearest ``target`` at which K pulsation periods hold a
    whole number of turns of every shaft (speed ratios ``ratios``), K <= MAX_FORCING_PERIODS."""
    best = None
    for K in range(1, MAX_FORCING_PERIODS + 1):
        T = K * T_force
        # turns of the reference shaft in T: j; each shaft turns j * ratio: must be whole.
        base = _whole_turn_step(ratios)
        j = max(1, round(target * T / (2 * math.pi) / base)) * base
        for jj in (j - base, j, j + base):
            if jj <= 0:
                continue
            omega = 2 * math.pi * jj / T
            if best is None or abs(omega - target) < abs(best[0] - target) - 1e-9 * target:
                best = (omega, K)
    return best


def _whole_turn_step(ratios) -> int:
    """The smallest whole number of reference turns after which every shaft has turned a
    whole number of times (ratios rational to 1e-9, denominators up to 1000)."""
    from fractions import Fraction
    step = 1
    for r in ratios:
        fr = Fraction(r).limit_denominator(1000)
        if abs(float(fr) - r) > 1e-9 * max(r, 1.0):
            raise PeriodicError(f"speed ratio {r!r} is not a ratio of whole tooth counts")
        step = step * fr.denominator // math.gcd(step, fr.denominator)
    return step


def free_speed(model, reference: str, T_force: float, samples: int = 64) -> float:
    """The mean speed [rad/s] of the shaft ``reference`` at which the mean drive torque
    balances the losses in rigid rotation (pulsation averaged over a period)."""
    r = rigid_rotation(model, reference)
    times = (np.arange(samples) + 0.5) * T_force / samples
    q = np.zeros(model.n)

    def excess(omega):
        v = omega * r
        total = 0.0
        for t in times:
            f_c, f_n, _ = model.forces(t, q, v)
            total += r @ (f_c + f_n - model.C @ v)
        return total / samples
    hi = 1.0
    while excess(hi) > 0 and hi < 1e6:
        hi *= 2.0
    if excess(hi) > 0:
        raise PeriodicError("no speed balances the drive torque (up to 1e6 rad/s)")
    return brentq(excess, 0.0, hi, xtol=1e-10)

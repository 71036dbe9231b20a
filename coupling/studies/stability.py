"""Stiff and extreme cases, every scheme and coupling strategy (``gears study stability``).

Each case of :data:`CASES` builds a small model from the built-in scenes (``gear-pair``,
``grinder-rigid``) or directly from rotor elements, pushed to one extreme: contact
stiffness up to 1e4 times the paper's, bearing k2 up to 1e10 N/m, zero backlash and a
backlash the teeth never close, grazing contact, zero damping over a long run, steps up to
omega_contact dt = 10, speeds up to 5 times nominal, extreme inertia ratios, and a sweep of
bearing stiffness over seat mass for the three rotor-housing couplings.

Every case runs with every scheme of ``rotor.integrators.SCHEMES`` (looked up at run time,
so new schemes join the study by registering there); a housed case also runs the
partitioned exchanges ('fixed-point', 'aitken', coupling.partitioned) beside the condensed
model. Each run goes through ``rotor.integrators.integrate`` in a worker process of its
own, killed after a wall-time guard, so no case can hang the study. Outcomes:

- ``ok``: reached t_end with every state (q, v, a) and the energy residual finite;
- ``failed-clearly``: stopped with an IntegrationError, StepFailure or GearsError whose
  message says when (a time t = ...) and why; the message is recorded;
- anything else is a defect: ``nan`` (a non-finite value without a clear stop),
  ``exception`` (any other exception, or a worker that died), ``timeout`` (the guard
  fired), ``unclear-failure`` (a GearsError or integrator error that does not say when),
  ``short`` (returned without reaching t_end), ``unstable`` (finished and finite, but the
  mechanical energy rose above twice its budget, the initial energy plus all the work put
  in: energy the scheme made up, a silent blow-up; see :class:`Watch`).

Results: ``stability.csv`` (one row per run) and ``stability.md`` (the table, what each
case probes, the defect count and the failure messages).
"""
from __future__ import annotations

import csv
import dataclasses
import math
import multiprocessing
import os
import re
import time
import traceback
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from housing.modes_file import ModesData
from rotor.elements import Bearing, Disk
from rotor.gear import GearImpact
from rotor.integrators import SCHEMES, IntegrationError, StepFailure, integrate
from rotor.integrators.base import EnergyAudit
from rotor.model import assemble
from rotor.shaft import Shaft

from coupling.scene.build import build_rotor
from coupling.errors import GearsError, GearsInputError
from coupling.modal_housing import housing_block
from coupling.partitioned import RELAXATIONS, PartitionedStepper
from coupling.scene.spec import load_scene

CLEAR, OK = "failed-clearly", "ok"
NOT_DEFECTS = (OK, CLEAR)
# A run whose mechanical energy exceeds twice its budget (E0 + positive work in) made up
# energy: see Watch.
ENERGY_GAIN_LIMIT = 1.0
LOOSE_ENERGY = 1e-2                 # an ok run above this energy residual is listed apart
COUPLINGS = ("condensed",) + RELAXATIONS          # for a housed case
GROUNDED = "-"                                    # the coupling column of a case without housing

COLUMNS = ("case", "scheme", "coupling", "outcome", "energy_residual", "energy_gain",
           "max_iterations", "mean_iterations", "steps", "halvings", "factorizations",
           "mean_interface_iterations", "max_interface_iterations", "wall_time_s", "t_end_s",
           "t_reached_s", "dt_s", "omega_contact_dt", "omega_max_dt", "max_contact_force_N",
           "state_changes", "scheme_stats", "warnings", "note", "message")

PAPER_K = 680000.0                  # the paper's contact spring [N/m] (gear-pair scene)
NOMINAL_SPEED = 1500.0              # the motor's no-load speed [rad/s], the nominal speed


# --------------------------------------------------------------------------- cases
@dataclass(frozen=True)
class Setup:
    """One case, built: the model, its initial state, the run's length and step [s]."""

    model: object
    q0: np.ndarray
    v0: np.ndarray
    t_end: float
    dt: float
    note: str = ""
    max_halvings: int = 8            # the scenes' default (solver.max_halvings)


@dataclass(frozen=True)
class Case:
    """A named case: ``build(quick)`` returns its :class:`Setup` (quick: a shorter run);
    ``probes`` says in a sentence or two what it tests; ``housed`` cases also run the
    partitioned couplings."""

    name: str
    probes: str
    build: Callable[[bool], Setup]
    housed: bool = False


def _replace_gears(scene, **changes):
    return dataclasses.replace(scene, gears=tuple(dataclasses.replace(g, **changes)
                                                  for g in scene.gears))


def _scale_contact(scene, factor: float):
    return dataclasses.replace(scene, gears=tuple(dataclasses.replace(
        g, contact_stiffness_N_per_m=g.contact_stiffness_N_per_m * factor) for g in scene.gears))


def _setup(scene, t_end: float, dt: Optional[float] = None, note: str = "", model=None,
           q0=None, v0=None, max_halvings: Optional[int] = None) -> Setup:
    model = build_rotor(scene) if model is None else model
    if q0 is None or v0 is None:
        q0, v0 = model.initial_state()
    return Setup(model, q0, v0, t_end, dt or scene.solver.dt_s, note,
                 scene.solver.max_halvings if max_halvings is None else max_halvings)


def _free_pair(scene, pinion_speed: float, backlash: Optional[float] = None):
    """The gear-pair scene without motor and losses (no external work, no damping): the
    pinion spins at ``pinion_speed`` [rad/s], the gear is at rest."""
    shafts = tuple(dataclasses.replace(s, initial_speed_rad_per_s=pinion_speed
                                       if s.name == "pinion-shaft" else 0.0)
                   for s in scene.shafts)
    scene = dataclasses.replace(scene, shafts=shafts, motor=None, losses=())
    changes = {"contact_damping_N_s_per_m": 0.0}
    if backlash is not None:
        changes["backlash_m"] = backlash
    return _replace_gears(scene, **changes)


def gear_pair_startup(quick: bool) -> Setup:
    return _setup(load_scene("gear-pair"), 0.01 if quick else 0.05,
                  note="the gear-pair scene as it is: motor start-up from rest, paper's mesh")


def contact_stiffness(factor: float):
    def build(quick: bool) -> Setup:
        scene = _scale_contact(load_scene("gear-pair"), factor)
        return _setup(scene, 0.01 if quick else 0.05,
                      note=f"gear-pair start-up, contact stiffness {factor:g} x the paper's "
                           f"({PAPER_K * factor:.3g} N/m)")
    return build


def grinder_contact_stiffness(factor: float):
    def build(quick: bool) -> Setup:
        scene = _scale_contact(load_scene("grinder-rigid"), factor)
        return _setup(scene, 0.006 if quick else 0.03,
                      note=f"grinder-rigid start-up, bevel contact stiffness {factor:g} x the "
                           "paper's")
    return build


def bearing_k2(k2: float, kick: float = 1.0):
    """The grinder's rear bearing with its axial k2 [N/m]; the armature starts with an axial
    speed ``kick`` [m/s], enough to cross the 0.1 mm knee (against k1 and the front
    bearing's 1.5e7 N/m, about 0.6 m/s reaches it)."""
    def build(quick: bool) -> Setup:
        scene = load_scene("grinder-rigid")
        scene = dataclasses.replace(scene, bearings=tuple(
            dataclasses.replace(b, axial_k2_N_per_m=k2) if b.name == "armature-rear" else b
            for b in scene.bearings))
        model = build_rotor(scene)
        q0, v0 = model.initial_state()
        axial = [i for i, n in enumerate(model.dof_names)
                 if n.startswith("armature.") and n.endswith(".u")]
        v0[axial] = kick
        return _setup(scene, 0.006 if quick else 0.03, model=model, q0=q0, v0=v0,
                      note=f"grinder-rigid start-up, rear bearing axial k2 = {k2:.3g} N/m, "
                           f"armature kicked axially at {kick:g} m/s")
    return build


def backlash(B0: float):
    def build(quick: bool) -> Setup:
        scene = _replace_gears(load_scene("gear-pair"), backlash_m=B0)
        return _setup(scene, 0.01 if quick else 0.05,
                      note=f"gear-pair start-up, backlash B0 = {B0:g} m")
    return build


def never_touching(quick: bool) -> Setup:
    """Undamped, no drive: the pinion at 100 rad/s, the gear at rest, B0 = 1 m. S moves
    by r_p 100 t (at most 35 mm over 0.05 s): the teeth never close."""
    scene = _free_pair(load_scene("gear-pair"), 100.0, backlash=1.0)
    return _setup(scene, 0.01 if quick else 0.05,
                  note="free, undamped pair; pinion at 100 rad/s, gear at rest, B0 = 1 m")


def grazing(over: float):
    """The pinion on a torsional spring to ground (100 Hz), oscillating so that S reaches
    +-B0 (1 + over) with zero speed: ``over`` = 0 grazes both flanks every half period."""
    def build(quick: bool) -> Setup:
        scene = _free_pair(load_scene("gear-pair"), 0.0)
        model = build_rotor(scene)
        gear = next(e for e in model.nonlinear if isinstance(e, GearImpact))
        w = model.layout.torsion_row("pinion-shaft", 0.005)
        p = int(np.argmax(np.abs(w)))
        J_p, omega = float(model.M[p, p]), 2 * math.pi * 100.0
        model.K = model.K + J_p * omega ** 2 * np.outer(w, w)
        B0 = gear.B0
        q0, v0 = np.zeros(model.n), np.zeros(model.n)
        v0[p] = omega * B0 * (1.0 + over) / abs(gear.w_S[p])
        speed = omega * B0 * math.sqrt(2 * over)      # at S = B0, for a small ``over``
        how = ("touches each flank with zero approach speed" if over == 0.0 else
               f"enters each flank {over * B0:.2g} m deep at {speed:.2g} m/s")
        return _setup(scene, 0.02 if quick else 0.1, model=model, q0=q0, v0=v0,
                      note=f"undamped; S oscillates at 100 Hz with amplitude B0 (1 + {over:g}): "
                           f"it {how}")
    return build


def undamped_long_run(quick: bool) -> Setup:
    """Rattle: the pinion enters the backlash at 0.2 m/s on the pitch circle; nothing
    damps, nothing drives (184 impacts in 1 s at the paper's k and B0)."""
    scene = _free_pair(load_scene("gear-pair"), 0.2 / 0.007)
    return _setup(scene, 0.05 if quick else 1.0,
                  note="free, undamped rattle at the paper's k and B0, 0.2 m/s entry speed")


def mesh_omega(model) -> float:
    """omega_contact [rad/s] of the stiffest gear mesh: sqrt(k w^T M^-1 w), w the forward
    flank's row (for two inertias, sqrt(k (r_p^2/J_p + r_g^2/J_g)))."""
    massive = np.any(model.M != 0.0, axis=1)
    Mi = np.linalg.inv(model.M[np.ix_(massive, massive)])
    out = 0.0
    for e in model.nonlinear:
        if isinstance(e, GearImpact):
            w = e.force_rows[0][massive]
            out = max(out, math.sqrt(max(e.k * (w @ Mi @ w), 0.0)))
    return out


def large_steps(omega_dt: float):
    def build(quick: bool) -> Setup:
        scene = load_scene("gear-pair")
        model = build_rotor(scene)
        dt = omega_dt / mesh_omega(model)
        return _setup(scene, 0.1 if quick else 0.5, dt=dt, model=model,
                      note=f"gear-pair start-up at omega_contact dt = {omega_dt:g} "
                           f"(dt = {dt:.3g} s)")
    return build


def speed(factor: float, gyroscopic: bool = True):
    """The grinder running at ``factor`` x the nominal speed (the motor's no-load speed;
    spindle at the tooth ratio, so the mesh starts without relative speed), the motor's
    characteristic moved along (no-load 5 % above it, a small driving torque),
    gyroscopic terms on."""
    def build(quick: bool) -> Setup:
        scene = load_scene("grinder-rigid")
        ratio = scene.gears[0].pinion.teeth / scene.gears[0].gear.teeth
        speeds = {"armature": factor * NOMINAL_SPEED, "spindle": factor * NOMINAL_SPEED * ratio}
        shafts = tuple(dataclasses.replace(s, initial_speed_rad_per_s=speeds[s.name],
                                           gyroscopic=gyroscopic) for s in scene.shafts)
        no_load = max(factor, 1.0) * NOMINAL_SPEED * 1.05
        motor = dataclasses.replace(scene.motor, no_load_speed_rad_per_s=no_load)
        scene = dataclasses.replace(scene, shafts=shafts, motor=motor)
        return _setup(scene, 0.006 if quick else 0.03,
                      note=f"grinder-rigid at {factor:g} x {NOMINAL_SPEED:g} rad/s (armature "
                           f"{speeds['armature']:.0f}, spindle {speeds['spindle']:.0f} rad/s), "
                           f"gyroscopic {'on' if gyroscopic else 'off'}")
    return build


def inertia_ratio(member: str, factor: float):
    """The gear-pair scene with one member's polar inertia times ``factor``."""
    disk = {"pinion": "armature", "gear": "spindle-side"}[member]

    def build(quick: bool) -> Setup:
        scene = load_scene("gear-pair")
        disks = tuple(dataclasses.replace(d, Ip_kg_m2=d.Ip_kg_m2 * factor) if d.name == disk
                      else d for d in scene.disks)
        scene = dataclasses.replace(scene, disks=disks)
        J = {d.name: d.Ip_kg_m2 for d in disks}
        return _setup(scene, 0.01 if quick else 0.05,
                      note=f"gear-pair start-up, {member} inertia x {factor:g}: J_gear / J_pinion "
                           f"= {J['spindle-side'] / J['armature']:.3g}")
    return build


# -------------------------------------------------------------- housings (synthetic)
def _one_mode_housing(m_h: float, k_h: float) -> ModesData:
    """A housing of one mode along y at one seat: modal mass 1, seat shape 1/sqrt(m_h),
    so the seat's mass is m_h [kg] and its stiffness k_h [N/m]."""
    return ModesData(
        frequencies_hz=np.array([math.sqrt(k_h / m_h) / (2 * math.pi)]),
        modal_masses_kg=np.ones(1), damping_ratios=np.zeros(1), seat_names=("seat",),
        phi_seats=(np.array([0.0, 1.0, 0.0]) / math.sqrt(m_h)).reshape(1, 3, 1),
        residual_flexibility_m_per_N=np.zeros((3, 3)), sensor_names=(),
        phi_sensors=np.zeros((0, 3, 1)), points=np.zeros((0, 3)), cells=np.zeros((0, 4), int),
        cell_type="tetra", mode_shapes=np.zeros((1, 0, 3)), n_rigid_modes=0, total_mass_kg=m_h)


def housing_ratio(k_b: float, m_h: float = 1e-3, k_h: float = 1e7, dt: float = 1e-5,
                  max_halvings: int = 0):
    """A 1 kg disk on a bearing k_b [N/m] into a one-mode seat of mass m_h [kg]; the disk
    starts at 0.1 m/s along y. The plain exchange contracts like k_b beta dt^2 / m_h."""
    def build(quick: bool) -> Setup:
        shaft = Shaft("s", length=0.1, d_outer=0.01, E=2e11, G=8e10, rho=0.0, beam_elements=1)
        elements = [Disk("d", "s", 0.0, 1.0, Ip=1e-4, Id=1e-4),
                    Bearing("b", "s", 0.0, k_r=k_b, k1=k_b, seat="seat")]
        model = assemble([shaft], elements, block=housing_block(_one_mode_housing(m_h, k_h)))
        v0 = 0.1 * model.layout.translation_row("s", 0.0, (0, 1, 0))
        rho = k_b * 0.25 * dt * dt / m_h
        return Setup(model, np.zeros(model.n), v0, 5e-4 if quick else 2e-3, dt,
                     f"k_b = {k_b:.0e} N/m on a {m_h * 1e3:g} g seat (k_b / m_seat = "
                     f"{k_b / m_h:.0e} s^-2), k_b beta dt^2 / m_seat = {rho:.3g}, "
                     f"{max_halvings} halvings allowed", max_halvings)
    return build


def _block_modes(mass: float, seats: dict, elastic_hz: float, radius: float = 0.1,
                 center=(0.08, 0.0, 0.0)) -> ModesData:
    """A rigid block of ``mass`` [kg] (gyration radius ``radius`` [m] about ``center``):
    six free rigid-body modes, and one elastic mode at ``elastic_hz`` moving every seat
    along (0, 1, 0.5) / sqrt(mass)."""
    c = np.asarray(center, float)
    n = 7
    phi = np.zeros((len(seats), 3, n))
    for j, x in enumerate(seats.values()):
        r = np.asarray(x, float) - c
        for k in range(3):
            e = np.eye(3)[k]
            phi[j, :, k] = e / math.sqrt(mass)
            phi[j, :, 3 + k] = np.cross(e, r) / math.sqrt(mass * radius ** 2)
        phi[j, :, 6] = np.array([0.0, 1.0, 0.5]) / math.sqrt(mass)
    return ModesData(
        frequencies_hz=np.array([0.0] * 6 + [elastic_hz]), modal_masses_kg=np.ones(n),
        damping_ratios=np.full(n, 0.02), seat_names=tuple(seats), phi_seats=phi,
        residual_flexibility_m_per_N=np.zeros((3 * len(seats), 3 * len(seats))),
        sensor_names=(), phi_sensors=np.zeros((0, 3, n)), points=np.zeros((0, 3)),
        cells=np.zeros((0, 4), int), cell_type="tetra", mode_shapes=np.zeros((n, 0, 3)),
        n_rigid_modes=6, total_mass_kg=mass)


def grinder_on_block(mass: float, elastic_hz: float = 3000.0):
    """The grinder rotor with every bearing seated in a rigid block of ``mass`` [kg] with
    one elastic mode (the grinder scene's seat positions)."""
    def build(quick: bool) -> Setup:
        scene = load_scene("grinder-rigid")
        seats = {s.name: s.center_m for s in load_scene("grinder").housing.seats}
        scene = dataclasses.replace(scene, bearings=tuple(
            dataclasses.replace(b, seat=b.name) for b in scene.bearings))
        model = build_rotor(scene, _block_modes(mass, seats, elastic_hz))
        return _setup(scene, 0.006 if quick else 0.03, model=model,
                      note=f"grinder-rigid start-up, bearings seated in a free {mass:g} kg "
                           f"block with one elastic mode at {elastic_hz:g} Hz")
    return build


def _e(x: float) -> str:
    """1e+06 -> 1e6, for case names."""
    return f"{x:.0e}".replace("e+0", "e").replace("e+", "e")


CASES: list[Case] = [
    Case("gear-pair", "Baseline: the gear-pair scene unchanged, the reference for the rows "
         "below it.", gear_pair_startup),
    Case("contact-k-x1e2", "Contact stiffness 100 times the paper's (omega_contact dt = 0.12 "
         "at the scene's 10 us): stiffer impacts, the Newton iteration across contact "
         "switches.", contact_stiffness(1e2)),
    Case("contact-k-x1e4", "Contact stiffness 1e4 times the paper's (omega_contact dt = 1.2): "
         "the contact is no longer resolved in time; Newton may cycle between contact states "
         "and need halvings.", contact_stiffness(1e4)),
    Case("grinder-contact-k-x1e4", "The full grinder rotor (beams, bearings, bevel mesh) "
         "with a 1e4 times stiffer bevel contact.", grinder_contact_stiffness(1e4)),
    Case("bearing-k2-1e8", "The rear bearing's axial k2 raised from 2e7 to 1e8 N/m, the "
         "armature kicked across the knee: a stiff bilinear switch.", bearing_k2(1e8)),
    Case("bearing-k2-1e10", "Axial k2 = 1e10 N/m: omega dt = 1.6 for the whole armature "
         "(0.4 kg) on the stiff branch, far more for the beam nodes at the bearing.",
         bearing_k2(1e10)),
    Case("zero-backlash", "B0 = 0: a flank is always at the switch point; the contact "
         "state may flip at every iteration.", backlash(0.0)),
    Case("backlash-never-touches", "B0 = 1 m, undamped and undriven: free rotation, the "
         "contact must stay open (zero contact force) and energy exact to round-off.",
         never_touching),
    Case("grazing", "S touches +-B0 with zero approach speed twice per period (a double "
         "root of the gap): a contact locator must neither hang nor invent an impact.",
         grazing(0.0)),
    Case("near-grazing", "Amplitude 1e-3 above B0: contacts 0.29 um deep, lasting about "
         "14 steps, entered at a small approach speed.", grazing(1e-3)),
    Case("undamped-long-run", "Zero damping, no drive, 1 s of rattle (about 184 impacts): "
         "the energy residual must stay bounded, O(dt^2) (numerics.md).", undamped_long_run),
    Case("large-step-wdt-1", "Steps at omega_contact dt = 1: each contact lasts about three "
         "steps.", large_steps(1.0)),
    Case("large-step-wdt-3", "omega_contact dt = 3: a contact lasts about one step.",
         large_steps(3.0)),
    Case("large-step-wdt-10", "omega_contact dt = 10: contacts far shorter than a step; "
         "implicit schemes must stay stable (their accuracy is another matter).",
         large_steps(10.0)),
    Case("speed-x1", "The grinder at its nominal speed (the motor's no-load 1500 rad/s) "
         "with gyroscopic terms: the reference for speed-x5.", speed(1.0)),
    Case("speed-x5", "Five times nominal speed (7500 rad/s): gyroscopic coupling, pitch-"
         "error excitation and mesh passing five times faster.", speed(5.0)),
    Case("inertia-light-gear", "Gear inertia 1e-4 times the scene's (J_g / J_p about 3e-4): "
         "a light member hammered by a heavy one; omega_contact rises about 40-fold.",
         inertia_ratio("gear", 1e-4)),
    Case("inertia-heavy-gear", "Gear inertia 1e4 times the scene's (J_g / J_p about 3e4): "
         "the gear acts as a wall.", inertia_ratio("gear", 1e4)),
    Case("inertia-light-pinion", "Pinion inertia 1e-4 times the scene's: the motor drives a "
         "nearly massless member.", inertia_ratio("pinion", 1e-4)),
] + [
    Case(f"housing-kb-{_e(k_b)}", "Soft bearing on a stiff seat to stiff bearing on a soft "
         "(light) seat: k_b / m_seat swept over four decades at dt = 10 us with no halving, "
         "where each coupling strategy fails; the plain exchange should diverge beyond "
         "k_b beta dt^2 / m_seat = 1 and say so.", housing_ratio(k_b), housed=True)
    for k_b in (1e6, 1e7, 1e8, 1e9, 1e10)
] + [
    Case("housing-kb-1e9-halving", "k_b = 1e9 N/m (the README's example) with the scenes' "
         "8 halvings allowed: each halving shrinks k_b beta dt^2 / m_seat fourfold, so the "
         "plain exchange is rescued after three, at a cost.", housing_ratio(1e9, max_halvings=8),
         housed=True),
    Case("grinder-housing-0.75kg", "The grinder rotor seated in a free 0.75 kg block (the "
         "real housing's mass) with a 3 kHz mode: the three couplings on the real "
         "configuration.", grinder_on_block(0.75), housed=True),
    Case("grinder-housing-10g", "The same with a 10 g block: light seats under the real "
         "bearings.", grinder_on_block(0.01), housed=True),
]


# ---------------------------------------------------------------------------- a run
@dataclass(frozen=True)
class Job:
    case: Case
    scheme: str
    coupling: str


def jobs_of(cases: Sequence[Case], schemes: Sequence[str]) -> list[Job]:
    """Every (case, scheme) and, for a housed case, every coupling: 'condensed' with each
    scheme, the partitioned exchanges (Newmark's own) once when 'newmark' is selected."""
    jobs = []
    for case in cases:
        for scheme in schemes:
            jobs.append(Job(case, scheme, "condensed" if case.housed else GROUNDED))
        if case.housed and "newmark" in schemes:
            jobs += [Job(case, "newmark", relaxation) for relaxation in RELAXATIONS]
    return jobs


def make_stepper(job: Job, model):
    if job.coupling in RELAXATIONS:
        return PartitionedStepper(model, job.coupling)
    return SCHEMES[job.scheme](model, rtol=1e-8, max_iterations=30)


_TIME = re.compile(r"\bt\s*=\s*[-+]?(\d|\.\d)")


def says_when(message: str) -> bool:
    """A run-time failure message is clear when it states the time it stopped at."""
    return bool(_TIME.search(message))


def omega_max(model) -> float:
    """Largest natural frequency [rad/s] of the linear part with every gear's forward
    flank closed and every bilinear bearing beyond its knee (their rank-one tangents)."""
    import scipy.linalg

    K = model.K.copy()
    for e in model.nonlinear:
        if isinstance(e, GearImpact):
            K += e.k * np.outer(e.force_rows[0], e.pen_rows[0])
        elif hasattr(e, "dk") and hasattr(e, "wa"):          # bilinear axial bearing
            K += e.dk * np.outer(e.wa, e.wa)
    lam = scipy.linalg.eigvals(K, model.M)
    lam = np.abs(lam[np.isfinite(lam)])
    return float(math.sqrt(lam.max())) if lam.size else 0.0


class Watch:
    """The on_step callback of a run: finiteness of q, v, a and of the contact forces, the
    largest contact force, the number of discrete-state changes, and the energy gain.

    Energy gain: the mechanical energy E = T + V of a passive model can never exceed its
    budget E0 + W_in (the initial energy plus the positive work put in; damping only takes
    energy out). ``gain`` is max_t (E(t) - E0 - W_in(t)) / (E0 + W_in(t_end)): above 1, the
    scheme has made up more energy than the physics ever had (the engine's own audit,
    rotor.integrators.base.EnergyAudit, gives E and W_in).
    """

    def __init__(self, model):
        self.model = model
        self.gears = [e for e in model.nonlinear if isinstance(e, GearImpact)]
        self.finite, self.max_force, self.changes = True, 0.0, 0
        self.audit, self.last, self.excess = None, None, 0.0

    def __call__(self, s, info):
        if not (np.all(np.isfinite(s.q)) and np.all(np.isfinite(s.v))
                and np.all(np.isfinite(s.a))):
            self.finite = False
        for g in self.gears:
            f = sum(x[0] for x in g.contact_forces(s.q, s.v))
            if not math.isfinite(f):
                self.finite = False
            self.max_force = max(self.max_force, f)
        if self.last is None:
            self.audit = EnergyAudit(self.model, s)
            if not math.isfinite(self.audit.E0):
                self.finite = False
        else:
            if s.states != self.last.states:
                self.changes += 1
            a = self.audit
            # the work the stepper booked piece by piece (located switches), if any
            a.update(self.last, s, getattr(info, "work", None))
            E = a.residual + a.E0 + a.W
            # (max() would swallow a NaN: max(0.0, nan) is 0.0)
            if not math.isfinite(E - a.E0 - a.W_in):
                self.finite = False
            self.excess = max(self.excess, E - a.E0 - a.W_in)
        self.last = s

    @property
    def gain(self) -> float:
        if self.audit is None:
            return 0.0
        budget = self.audit.E0 + self.audit.W_in
        if not (math.isfinite(budget) and math.isfinite(self.excess)):
            return math.nan
        if budget <= 0.0:
            return math.inf if self.excess > 0.0 else 0.0
        return self.excess / budget


def run_one(job: Job, quick: bool) -> dict:
    """Build and integrate one job in this process; classify the outcome (module
    docstring). Never raises."""
    row = {c: "" for c in COLUMNS}
    row.update(case=job.case.name, scheme=job.scheme, coupling=job.coupling)
    wall0 = time.perf_counter()
    stats, outcome, message, watch = None, None, "", None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            setup = job.case.build(quick)
            model = setup.model
            row.update(t_end_s=setup.t_end, dt_s=setup.dt, note=setup.note)
            gears = any(isinstance(e, GearImpact) for e in model.nonlinear)
            row["omega_contact_dt"] = mesh_omega(model) * setup.dt if gears else ""
            row["omega_max_dt"] = omega_max(model) * setup.dt
            stepper = make_stepper(job, model)
            watch = Watch(model)
            stats = integrate(model, stepper, setup.t_end, setup.dt, setup.q0, setup.v0,
                              max_halvings=setup.max_halvings, on_step=watch)
        except (IntegrationError, StepFailure, GearsError) as exc:
            stats = getattr(exc, "stats", None)
            message = str(exc) or type(exc).__name__
            clear = isinstance(exc, GearsInputError) or says_when(message)
            outcome = CLEAR if clear else "unclear-failure"
            if not clear:
                message = f"{type(exc).__name__}: {message}"
        except Exception as exc:                     # anything else is a defect
            outcome = "exception"
            tb = traceback.extract_tb(exc.__traceback__)[-1]
            message = (f"{type(exc).__name__}: {exc} (at {Path(tb.filename).name}:"
                       f"{tb.lineno})")
        numeric = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    finite = watch is None or watch.finite
    if stats is not None:
        extra = stats.extra
        row.update(energy_residual=stats.energy_residual, max_iterations=stats.max_iterations,
                   mean_iterations=stats.mean_iterations, steps=stats.steps,
                   halvings=stats.halvings, factorizations=stats.factorizations,
                   t_reached_s=stats.t_end,
                   mean_interface_iterations=extra.get("mean_interface_iterations_per_step", ""),
                   max_interface_iterations=extra.get("max_interface_iterations_per_step", ""),
                   scheme_stats=" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                                         for k, v in extra.items()
                                         if "interface_iterations" not in k))
        finite = finite and math.isfinite(stats.energy_residual)
    if watch is not None:
        row.update(max_contact_force_N=watch.max_force, state_changes=watch.changes,
                   energy_gain=watch.gain)
        finite = finite and math.isfinite(watch.gain)
    row["warnings"] = f"{len(numeric)}: {numeric[0]}" if numeric else ""
    if outcome is None:
        t_end = float(row["t_end_s"])
        if not finite:
            outcome = "nan"
            message = ("non-finite values (state, contact force or energy) at the end of a "
                       "run that did not stop")
        elif stats.t_end < t_end - 1e-9 * max(t_end, 1.0):
            outcome = "short"
            message = f"returned at t = {stats.t_end:.6g} s without reaching {t_end:.6g} s"
        elif watch.gain > ENERGY_GAIN_LIMIT:
            outcome = "unstable"
            message = (f"finished with finite states, but the mechanical energy rose to "
                       f"{1 + watch.gain:.3g} times the energy budget E0 + W_in (initial "
                       f"energy plus all work put in): energy made up by the scheme, with "
                       f"no stop or warning from the engine")
        else:
            outcome = OK
    row.update(outcome=outcome, message=message, wall_time_s=time.perf_counter() - wall0)
    return row


def _worker(job: Job, quick: bool, conn) -> None:
    try:
        conn.send(run_one(job, quick))
    finally:
        conn.close()


def _context():
    methods = multiprocessing.get_all_start_methods()
    # fork: the worker shares the parent's cases (test-made ones too) without pickling.
    return multiprocessing.get_context("fork" if "fork" in methods else None)


def run_guarded(jobs: Sequence[Job], quick: bool, timeout_s: float, workers: int,
                say: Callable[[str], None] = print) -> list[dict]:
    """Run each job in a process of its own, at most ``workers`` at a time; a process that
    outlives ``timeout_s`` [s] of wall time is ended (terminate, then kill) and its row
    says ``timeout``. Rows come back in the order of ``jobs``."""
    ctx = _context()
    rows: list = [None] * len(jobs)
    pending = list(enumerate(jobs))
    running: list = []                 # (index, process, connection, start)

    def finish(i, row):
        rows[i] = row
        say(progress_line(row))

    while pending or running:
        while pending and len(running) < max(workers, 1):
            i, job = pending.pop(0)
            parent, child = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=_worker, args=(job, quick, child), daemon=True)
            proc.start()
            child.close()
            running.append((i, proc, parent, time.perf_counter()))
        still = []
        for i, proc, conn, start in running:
            job, elapsed = jobs[i], time.perf_counter() - start
            row = None
            if conn.poll():
                try:
                    row = conn.recv()
                except EOFError:
                    row = None
                proc.join(5.0)
                if row is None:
                    row = _lost(job, f"the worker ended without a result (exit code "
                                     f"{proc.exitcode})", elapsed)
            elif not proc.is_alive():
                row = _lost(job, f"the worker died (exit code {proc.exitcode})", elapsed)
            elif elapsed > timeout_s:
                proc.terminate()
                proc.join(2.0)
                if proc.is_alive():
                    proc.kill()
                    proc.join(2.0)
                row = _lost(job, f"no result after {timeout_s:g} s of wall time: the run "
                                 "was ended", elapsed, outcome="timeout")
            if row is None:
                still.append((i, proc, conn, start))
            else:
                conn.close()
                finish(i, row)
        running = still
        if running:
            time.sleep(0.02)
    return rows


def _lost(job: Job, message: str, elapsed: float, outcome: str = "exception") -> dict:
    row = {c: "" for c in COLUMNS}
    row.update(case=job.case.name, scheme=job.scheme, coupling=job.coupling, outcome=outcome,
               message=message, wall_time_s=elapsed)
    return row


def progress_line(row: dict) -> str:
    res = row["energy_residual"]
    res = f"{res:.2e}" if isinstance(res, float) else "-"
    it = (f"{row['mean_iterations']:.2f}/{row['max_iterations']}"
          if isinstance(row["mean_iterations"], float) else "-")
    line = (f"{row['case']:26s} {row['scheme']:18s} {row['coupling']:11s} "
            f"{row['outcome']:15s} residual {res:>9s}  iterations {it:>9s}  "
            f"{row['wall_time_s']:6.1f} s")
    if row["outcome"] != OK and row["message"]:
        line += f"\n    {row['message'][:300]}"
    return line


# ------------------------------------------------------------------------- the study
def run_stability(out_dir, schemes=None, quick: bool = False, say=print,
                  cases: Optional[Sequence[Case]] = None, timeout_s: Optional[float] = None,
                  workers: Optional[int] = None) -> list[Path]:
    """Run every case with every scheme (``schemes``: names of rotor.integrators.SCHEMES,
    default all of them) and write DIR/stability.csv and DIR/stability.md.

    ``quick``: shorter runs (the tests); ``cases``: default :data:`CASES`; ``timeout_s``:
    the wall-time guard per run (default 600 s, quick 120 s); ``workers``: processes at a
    time (default the CPU count, at most 8). Returns the two paths.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    schemes = list(SCHEMES) if schemes is None else list(schemes)
    unknown = [s for s in schemes if s not in SCHEMES]
    if unknown:
        raise GearsInputError(f"schemes: expected names among {', '.join(SCHEMES)}, got "
                              f"{', '.join(unknown)}")
    cases = list(CASES if cases is None else cases)
    timeout_s = timeout_s or (120.0 if quick else 600.0)
    workers = workers or min(os.cpu_count() or 1, 8)
    jobs = jobs_of(cases, schemes)
    say(f"gears study stability: {len(cases)} cases, schemes {', '.join(schemes)}: "
        f"{len(jobs)} runs, {workers} at a time, {timeout_s:g} s guard each"
        + (" (quick)" if quick else ""))
    wall0 = time.perf_counter()
    rows = run_guarded(jobs, quick, timeout_s, workers, say)
    settings = {"quick": quick, "schemes": schemes, "timeout_s": timeout_s, "workers": workers,
                "wall_time_s": time.perf_counter() - wall0}
    csv_path, md_path = out_dir / "stability.csv", out_dir / "stability.md"
    write_csv(rows, csv_path)
    md_path.write_text(markdown(rows, cases, settings))
    say(summary_line(rows))
    return [csv_path, md_path]


def write_csv(rows: Sequence[dict], path: Path) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: _cell(r[k]) for k in COLUMNS})


def _cell(x):
    if isinstance(x, float):
        return repr(x) if not math.isfinite(x) else f"{x:.6g}"
    return x


def summary_line(rows: Sequence[dict]) -> str:
    counts: dict = {}
    for r in rows:
        counts[r["outcome"]] = counts.get(r["outcome"], 0) + 1
    defects = sum(n for o, n in counts.items() if o not in NOT_DEFECTS)
    kinds = ", ".join(f"{n} {o}" for o, n in sorted(counts.items()) if o not in NOT_DEFECTS)
    return (f"{len(rows)} runs: {counts.get(OK, 0)} ok, {counts.get(CLEAR, 0)} failed "
            f"clearly, {defects} defects" + (f" ({kinds})" if kinds else ""))


def _fmt(x, spec: str) -> str:
    return format(x, spec) if isinstance(x, (int, float)) and not isinstance(x, bool) else "-"


def markdown(rows: Sequence[dict], cases: Sequence[Case], settings: dict) -> str:
    s = settings
    runs = "quick (shortened) runs" if s["quick"] else "full runs"
    lines = ["# Stability study", "",
             f"Schemes: {', '.join(s['schemes'])}; {runs}; "
             f"each run in its own process, ended after {s['timeout_s']:g} s; "
             f"{s['workers']} at a time; {s['wall_time_s']:.0f} s in all.", "",
             f"**{summary_line(rows)}.** Outcomes: `ok` (t_end reached, all finite), "
             "`failed-clearly` (stopped with a message that says when and why); anything "
             "else is a defect.", "",
             "| case | scheme | coupling | outcome | energy residual | energy gain "
             "| iterations mean / max | halvings | factorizations | exchanges mean / max "
             "| steps | t reached / t_end [s] | omega_c dt | omega_max dt "
             "| max contact force [N] | state changes | wall [s] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        exchanges = (f"{_fmt(r['mean_interface_iterations'], '.2f')} / "
                     f"{r['max_interface_iterations']}" if r["mean_interface_iterations"] != ""
                     else "-")
        outcome = r["outcome"] if r["outcome"] in NOT_DEFECTS else f"**{r['outcome']}**"
        lines.append(
            f"| {r['case']} | {r['scheme']} | {r['coupling']} | {outcome} | "
            f"{_fmt(r['energy_residual'], '.2e')} | {_fmt(r['energy_gain'], '.2g')} | "
            f"{_fmt(r['mean_iterations'], '.2f')} / "
            f"{_fmt(r['max_iterations'], 'd')} | {_fmt(r['halvings'], 'd')} | "
            f"{_fmt(r['factorizations'], 'd')} | {exchanges} | {_fmt(r['steps'], 'd')} | "
            f"{_fmt(r['t_reached_s'], '.4g')} / {_fmt(r['t_end_s'], '.4g')} | "
            f"{_fmt(r['omega_contact_dt'], '.3g')} | {_fmt(r['omega_max_dt'], '.3g')} | "
            f"{_fmt(r['max_contact_force_N'], '.4g')} | {_fmt(r['state_changes'], 'd')} | "
            f"{_fmt(r['wall_time_s'], '.1f')} |")
    lines += ["", "The energy residual is the largest |E - E0 - W| over the run divided by "
              "the energy scale (positive work in, or the largest mechanical energy); the "
              "energy gain is the largest excess of E over its budget E0 + W_in, divided by "
              "the budget (0 for any physical motion; above 1: `unstable`); "
              "iterations are Newton corrections per step (0: the prediction was accepted); "
              "exchanges are rotor-housing exchanges per step.", "", "## The cases", ""]
    notes = {}
    for r in rows:
        notes.setdefault(r["case"], r["note"])
    for c in cases:
        lines.append(f"- **{c.name}**: {c.probes}" + (f" ({notes[c.name]}.)"
                                                       if notes.get(c.name) else ""))
    failures = [r for r in rows if r["outcome"] != OK]
    lines += ["", "## Failures and defects", ""]
    if not failures:
        lines.append("None: every run reached its end.")
    for r in failures:
        lines.append(f"- {r['case']}, {r['scheme']}, {r['coupling']}: **{r['outcome']}**: "
                     f"{r['message']}" + (f" (scheme: {r['scheme_stats']})"
                                          if r["scheme_stats"] else ""))
    loose = [r for r in rows if r["outcome"] == OK and isinstance(r["energy_residual"], float)
             and r["energy_residual"] > LOOSE_ENERGY]
    if loose:
        lines += ["", f"## Finished, but the energy balance is off by more than "
                  f"{100 * LOOSE_ENERGY:g} %", "",
                  "Stable (no made-up energy beyond the limit), yet inaccurate: the step "
                  "does not resolve what the case excites.", ""]
        for r in loose:
            lines.append(f"- {r['case']}, {r['scheme']}, {r['coupling']}: energy residual "
                         f"{r['energy_residual']:.3g}, energy gain "
                         f"{_fmt(r['energy_gain'], '.2g')}")
    warned = [r for r in rows if r["warnings"]]
    if warned:
        lines += ["", "## Numerical warnings", ""]
        for r in warned:
            lines.append(f"- {r['case']}, {r['scheme']}, {r['coupling']}: {r['warnings']}")
    return "\n".join(lines) + "\n"

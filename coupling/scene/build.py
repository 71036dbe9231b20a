"""Scene (plain data) -> rotor model: the only place that knows both."""
from __future__ import annotations

import math
import re
from typing import Optional

import numpy as np

from rotor.elements import Bearing, Disk, Loss
from rotor.motor import Motor, linear_motor_law, table_motor_law
from rotor.gear import GearGeometryError, GearPair, PitchError
from rotor.mesh import MeshFunction
from rotor.mesh_iso import IsoMesh, iso6336
from rotor.model import RotorModel, assemble
from rotor.restitution import hunt_crossley_alpha
from rotor.shaft import Shaft

from coupling.errors import SceneError
from coupling.scene.spec import GearSpec, Scene


def build_shafts(scene: Scene) -> list[Shaft]:
    return [Shaft(name=s.name, length=s.length_m, d_outer=s.diameter_m, d_inner=s.inner_diameter_m,
                  E=s.youngs_modulus_Pa, G=s.youngs_modulus_Pa / (2 * (1 + s.poisson_ratio)),
                  nu=s.poisson_ratio, rho=s.density_kg_per_m3, start=s.start_m,
                  direction=s.direction, beam_elements=s.beam_elements,
                  torsion_elements=s.torsion_elements, shear=s.shear_deformation,
                  gyroscopic=s.gyroscopic, beta=s.stiffness_damping_s,
                  initial_speed=s.initial_speed_rad_per_s)
            for s in scene.shafts]


def _pitch_error(spec: GearSpec, member: str) -> PitchError:
    pe = spec.pitch_error
    return PitchError(kind=pe.kind, e=getattr(pe, f"{member}_m"),
                      phase=getattr(pe, f"{member}_phase_rad"),
                      table=tuple(getattr(pe, f"{member}_table_m")))


def _mesh_stiffness(spec: GearSpec) -> Optional[MeshFunction]:
    """The mesh stiffness along the mesh cycle (rotor.mesh), None when constant."""
    ms = spec.mesh_stiffness
    if ms.kind == "constant":
        return None
    if ms.kind == "contact-ratio":
        return MeshFunction("contact-ratio", single=ms.single_N_per_m, double=ms.double_N_per_m,
                            contact_ratio=ms.contact_ratio, overlap_ratio=ms.overlap_ratio,
                            smoothing=ms.smoothing)
    if ms.kind == "table":
        return MeshFunction("table", table=tuple(ms.values_N_per_m))
    if ms.kind == "harmonics":
        return MeshFunction("harmonics", mean=spec.contact_stiffness_N_per_m,
                            harmonics=_harmonics(ms.orders, ms.amplitudes_N_per_m,
                                                 ms.phases_deg))
    iso = iso_mesh(spec)
    return MeshFunction("contact-ratio", single=iso.single, double=iso.double,
                        contact_ratio=iso.eps_alpha,
                        overlap_ratio=iso.eps_beta if spec.type == "helical" else 0.0,
                        smoothing=ms.smoothing)


def iso_mesh(spec: GearSpec) -> IsoMesh:
    """ISO 6336-1's estimate for a gear mesh with mesh_stiffness.kind = 'iso6336'."""
    ms = spec.mesh_stiffness
    return iso6336(spec.pinion.teeth, spec.gear.teeth, spec.module_m, ms.face_width_m,
                   math.radians(spec.pressure_angle_deg), math.radians(spec.helix_angle_deg),
                   *ms.profile_shifts, blank=ms.blank_factor,
                   tip_diameters=ms.tip_diameters_m, center_distance=ms.center_distance_m)


def _harmonics(orders, amplitudes, phases_deg) -> tuple:
    phases = phases_deg or (0.0,) * len(orders)
    return tuple((int(n), float(a), math.radians(p)) for n, a, p in zip(orders, amplitudes,
                                                                        phases))


def _transmission_error(spec: GearSpec) -> Optional[MeshFunction]:
    te = spec.transmission_error
    if te.kind == "none":
        return None
    if te.kind == "table":
        return MeshFunction("table", table=tuple(te.values_m))
    return MeshFunction("harmonics", harmonics=_harmonics(te.orders, te.amplitudes_m,
                                                          te.phases_deg))


def _alpha(spec: GearSpec) -> float:
    """The Hunt-Crossley alpha [s/m] of a mesh (0 for the paper's law)."""
    if spec.contact_law != "hunt-crossley":
        return 0.0
    return hunt_crossley_alpha(spec.restitution, spec.restitution_speed_m_per_s)


def build_elements(scene: Scene) -> list:
    els: list = []
    for d in scene.disks:
        els.append(Disk(d.name, d.shaft, d.position_m, d.mass_kg, d.Ip_kg_m2, d.Id_kg_m2,
                        d.unbalance_kg_m, d.unbalance_phase_rad))
    for b in scene.bearings:
        els.append(Bearing(b.name, b.shaft, b.position_m, b.radial_stiffness_N_per_m,
                           b.radial_damping_N_s_per_m, b.axial_k1_N_per_m, b.axial_k2_N_per_m,
                           b.axial_knee_m, b.axial_damping_N_s_per_m, b.seat))
    for l in scene.losses:
        els.append(Loss(l.name, l.shaft, l.position_m, l.kind, l.coefficient))
    for g in scene.gears:
        stiffness = _mesh_stiffness(g)
        els.append(GearPair(
            name=g.name, kind=g.type, pinion_shaft=g.pinion.shaft, pinion_s=g.pinion.position_m,
            pinion_teeth=g.pinion.teeth, gear_shaft=g.gear.shaft, gear_s=g.gear.position_m,
            gear_teeth=g.gear.teeth, module=g.module_m,
            pressure_angle=math.radians(g.pressure_angle_deg),
            k=g.contact_stiffness_N_per_m if stiffness is None else stiffness.average(),
            B0=g.backlash_m, c=g.contact_damping_N_s_per_m, n_B=g.backlash_sensitivity,
            error_p=_pitch_error(g, "pinion"), error_g=_pitch_error(g, "gear"),
            contact_law=g.contact_law, alpha=_alpha(g), stiffness=stiffness,
            transmission_error=_transmission_error(g), helix=math.radians(g.helix_angle_deg)))
    if scene.motor is not None:
        mo = scene.motor
        law = (linear_motor_law(mo.stall_torque_Nm, mo.no_load_speed_rad_per_s)
               if mo.stall_torque_Nm is not None
               else table_motor_law(mo.speed_table_rad_per_s, mo.torque_table_Nm))
        els.append(Motor(mo.shaft, mo.position_m, law, mo.mains_frequency_Hz, mo.pulsating,
                         mo.switch_on_s))
    return els


def build_rotor(scene: Scene, modes=None) -> RotorModel:
    """Assemble the rotor model of a scene; geometry errors name the scene's keys.

    With ``modes`` (a housing.modes_file.ModesData), the modal housing is appended and the
    bearings with a seat act between shaft and seat (coupling.modal_housing); without it,
    every bearing is grounded.
    """
    shafts = build_shafts(scene)
    elements = build_elements(scene)
    by_name = {s.name: s for s in shafts}
    pairs = [e for e in elements if isinstance(e, GearPair)]
    for i, pair in enumerate(pairs):
        try:
            pair.geometry(by_name)
        except GearGeometryError as exc:
            raise SceneError(scene.source, f"gears[{i}]",
                             f"members placed as a {pair.kind} pair: {exc}") from None
    torsion_only = scene.scene.model == "torsion"
    check_probes(scene, torsion_only)
    check_size(scene, torsion_only)
    probes = [(p.shaft, p.position_m) for p in scene.output.probes]
    block = None
    if modes is not None:
        from coupling.modal_housing import housed_seats, housing_block

        seats = housed_seats(elements)
        missing = [s for s in seats if s not in modes.seat_names]
        if missing:
            i = next(i for i, b in enumerate(scene.bearings) if b.seat in missing)
            raise SceneError(scene.source, f"bearings[{i}].seat",
                             "a seat of the housing's modes file: "
                             + ", ".join(modes.seat_names), scene.bearings[i].seat)
        h = scene.housing
        try:
            block = housing_block(modes, seats, h.residual_flexibility if h else False,
                                  h.suspension_frequency_Hz if h else 0.0,
                                  h.suspension_damping_ratio if h else 0.0)
        except ValueError as exc:
            raise SceneError(scene.source, "housing.residual_flexibility",
                             f"a usable modes file ({exc})") from None
    model = assemble(shafts, elements, torsion_only=torsion_only, extra_stations=probes,
                     block=block)
    if modes is not None:
        from coupling.modal_housing import add_sensors

        add_sensors(model, modes)
        if scene.housing is not None and scene.housing.motor_reaction:
            add_motor_reaction(scene, model, modes, elements)
    for name in ("M", "C", "K"):
        if not np.all(np.isfinite(getattr(model, name))):
            raise SceneError(scene.source, "shafts",
                             f"values that give a finite {name} matrix (some magnitudes "
                             "overflow: check lengths, moduli, densities and the module)")
    return model


def add_motor_reaction(scene: Scene, model: RotorModel, modes, elements) -> None:
    """Put the reaction of the motor torque on the stator (housing.stator), about the
    motor shaft's axis (coupling.modal_housing.MotorReaction)."""
    from coupling.modal_housing import MotorReaction, stator_rotation_row

    motor = next(e for e in elements if isinstance(e, Motor))
    stator = next(m for m in scene.housing.added_masses if m.name == scene.housing.stator)
    shaft = next(s for s in scene.shafts if s.name == motor.shaft)
    try:
        psi = stator_rotation_row(modes, stator.box_min_m, stator.box_max_m, shaft.start_m,
                                  shaft.direction)
    except ValueError as exc:
        raise SceneError(scene.source, "housing.stator", f"a stator region of the housing "
                         f"mesh ({exc}; check its box_min_m/box_max_m)") from None
    lay = model.layout
    model.nonlinear.append(MotorReaction(motor, lay.torsion_row(motor.shaft, motor.s), psi,
                                         lay.extra_indices[:modes.n_modes], lay.n))


MAX_DOF = 6000   # the Python engine assembles dense matrices


def check_size(scene: Scene, torsion_only: bool) -> None:
    """Refuse models whose dense matrices would not fit comfortably in memory."""
    attached = {s.name: 0 for s in scene.shafts}
    for group in (scene.disks, scene.bearings, scene.losses, scene.output.probes):
        for item in group:
            attached[item.shaft] += 1
    for g in scene.gears:
        attached[g.pinion.shaft] += 1
        attached[g.gear.shaft] += 1
    n = sum((0 if torsion_only else 5 * (s.beam_elements + attached[s.name] + 1))
            + s.torsion_elements + 1 for s in scene.shafts)
    if scene.housing is not None:       # modal coordinates, seat static corrections
        n += (scene.housing.n_modes or 0) + 3 * len(scene.housing.seats)
    if n > MAX_DOF:
        raise SceneError(scene.source, "shafts",
                         f"at most {MAX_DOF} DOF in all (this scene needs about {n}; lower "
                         "beam_elements or torsion_elements)")


_PROBE_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_-]*\Z")
_RESERVED = ("time_s", "iterations", "speed_", "bearing_", "motor_", "loss_", "housing_")


def check_probes(scene: Scene, torsion_only: bool) -> None:
    """Probe names become dataset names in result.h5: plain, unique, not built-in ones."""
    gear_prefixes = tuple(f"{g.name}_" for g in scene.gears)
    seen = set()
    for i, p in enumerate(scene.output.probes):
        where = f"output.probes[{i}]"
        if not _PROBE_NAME.match(p.name):
            raise SceneError(scene.source, f"{where}.name",
                             "a name of letters, digits, '_' and '-', starting with a letter",
                             p.name)
        if p.name in seen or p.name.startswith(_RESERVED + gear_prefixes) or p.name == "time_s":
            raise SceneError(scene.source, f"{where}.name",
                             "a name not used by another probe or a built-in signal "
                             "(time_s, iterations, speed_*, bearing_*, motor_*, loss_*, "
                             "housing_*, <gear>_*)", p.name)
        seen.add(p.name)
        if torsion_only and p.dof != "theta_x":
            raise SceneError(scene.source, f"{where}.dof",
                             "'theta_x' in a torsion-only scene (no other DOFs exist)", p.dof)

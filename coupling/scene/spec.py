"""Scene specs: plain frozen data, one class per TOML table.

A scene describes only what the model contains: shafts, mass elements (disks), gears,
bearings, loss elements, the motor, the housing, solver settings and outputs. All values are
SI; the unit is part of each key's name (``length_m``, ``radial_stiffness_N_per_m``).
``gears check --keys`` lists every key with its unit and meaning; coupling.scene.load reads
the files.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Optional

from coupling.errors import SceneError
from coupling.scene.references import _check_references
from coupling.scene.schema import Vec3, key
from rotor.restitution import hunt_crossley_alpha


_POSITIVE = dict(gt=0.0)


MAX_STEPS = 1e12          # more time steps than any run can take: dt_s is surely wrong


def _err(file, path, name, expected, got=SceneError._NOTHING):
    raise SceneError(file, f"{path}.{name}" if path else name, expected, got)


@dataclass(frozen=True)
class SceneInfo:
    name: str = key("name of the scene")
    description: str = key("one line describing the scene", default="")
    model: str = key("'full': axial, lateral, bending and torsion; 'torsion': torsion only",
                     default="full", choices=("full", "torsion"))


@dataclass(frozen=True)
class ShaftSpec:
    name: str = key("name of the shaft, used by the elements that attach to it")
    length_m: float = key("shaft length", unit="m", gt=0.0, plausible=(1e-3, 20.0))
    diameter_m: float = key("outer diameter", unit="m", gt=0.0, le=100.0,
                            plausible=(1e-4, 2.0))
    youngs_modulus_Pa: float = key("Young's modulus E", unit="Pa", gt=0.0,
                                   plausible=(1e8, 1e12))
    density_kg_per_m3: float = key("mass density", unit="kg/m^3", gt=0.0,
                                   plausible=(100.0, 25000.0))
    poisson_ratio: float = key("Poisson's ratio nu (gives G = E / (2 (1 + nu)))",
                               default=0.3, ge=0.0, lt=0.5)
    inner_diameter_m: float = key("bore diameter of a hollow shaft", unit="m",
                                  default=0.0, ge=0.0)
    start_m: Vec3 = key("position of the shaft's first end (station 0)", unit="m",
                        default=(0.0, 0.0, 0.0))
    direction: Vec3 = key("direction of the shaft axis from station 0 (normalised); "
                          "positive rotation is right-handed about it", default=(1.0, 0.0, 0.0))
    beam_elements: int = key("minimum number of beam elements (axial, lateral, bending); "
                             "nodes are added where elements attach", default=4, ge=1, le=2000)
    torsion_elements: int = key("number of torsion elements (a separate, coarser mesh); "
                                "0 makes the shaft rigid in torsion", default=1, ge=0, le=2000)
    shear_deformation: bool = key("Timoshenko beam (shear deformation and rotary inertia); "
                                  "false gives Euler-Bernoulli", default=True)
    gyroscopic: bool = key("gyroscopic terms at the shaft's current speed", default=False)
    stiffness_damping_s: float = key("stiffness-proportional (Rayleigh beta) damping of the "
                                     "shaft", unit="s", default=0.0, ge=0.0)
    initial_speed_rad_per_s: float = key("speed at t = 0", unit="rad/s", default=0.0)

    def _check(self, path, file):
        # The model normalises by sqrt(x^2 + y^2 + z^2): it must neither underflow to 0
        # nor overflow to infinity.
        if not 0.0 < sum(c * c for c in self.direction) < math.inf:
            _err(file, path, "direction", "a non-zero vector of moderate length, e.g. [1, 0, 0]",
                 list(self.direction))
        if self.inner_diameter_m >= self.diameter_m:
            _err(file, path, "inner_diameter_m",
                 f"a bore smaller than diameter_m = {self.diameter_m} m", self.inner_diameter_m)


@dataclass(frozen=True)
class DiskSpec:
    name: str = key("name of the body (grindstone, armature core, fan, ...)")
    shaft: str = key("name of the shaft that carries it")
    position_m: float = key("station along the shaft from its start", unit="m", ge=0.0)
    mass_kg: float = key("mass m", unit="kg", ge=0.0, plausible=(1e-6, 1e5))
    Ip_kg_m2: float = key("polar moment of inertia about the shaft axis", unit="kg m^2",
                          ge=0.0, plausible=(1e-12, 1e5))
    Id_kg_m2: float = key("diametral moment of inertia", unit="kg m^2", default=0.0, ge=0.0,
                          plausible=(1e-12, 1e5))
    unbalance_kg_m: float = key("mass unbalance m e", unit="kg m", default=0.0, ge=0.0)
    unbalance_phase_rad: float = key("angle of the unbalance at theta = 0", unit="rad",
                                     default=0.0)


@dataclass(frozen=True)
class BearingSpec:
    name: str = key("name of the bearing")
    shaft: str = key("name of the shaft")
    position_m: float = key("station along the shaft", unit="m", ge=0.0)
    radial_stiffness_N_per_m: float = key("radial (lateral) stiffness", unit="N/m", gt=0.0,
                                          plausible=(1e3, 1e11))
    radial_damping_N_s_per_m: float = key("radial damping", unit="N s/m", default=0.0, ge=0.0)
    axial_k1_N_per_m: float = key("axial stiffness up to the knee (paper Eq. 14)",
                                  unit="N/m", default=0.0, ge=0.0)
    axial_k2_N_per_m: Optional[float] = key("axial stiffness beyond the knee; default k1",
                                            unit="N/m", default=None, ge=0.0)
    axial_knee_m: Optional[float] = key("axial displacement a where k1 changes to k2",
                                        unit="m", default=None, gt=0.0,
                                        plausible=(1e-7, 1e-2))
    axial_damping_N_s_per_m: float = key("axial damping", unit="N s/m", default=0.0, ge=0.0)
    seat: str = key("'ground', or the name of a housing seat", default="ground")

    @property
    def k2(self) -> float:
        return self.axial_k1_N_per_m if self.axial_k2_N_per_m is None else self.axial_k2_N_per_m

    def _check(self, path, file):
        if self.k2 != self.axial_k1_N_per_m and self.axial_knee_m is None:
            _err(file, path, "axial_knee_m",
                 "a knee displacement in m, since axial_k2_N_per_m differs from axial_k1_N_per_m")


@dataclass(frozen=True)
class GearMemberSpec:
    shaft: str = key("name of the shaft that carries the member")
    position_m: float = key("station of the member's pitch plane along the shaft", unit="m",
                            ge=0.0)
    teeth: int = key("number of teeth", ge=4, le=10000)


@dataclass(frozen=True)
class PitchErrorSpec:
    kind: str = key("'none'; 'paper': E = e (theta mod 2 pi) / 2 pi (paper Eqs. 5-6); "
                    "'sinusoid': E = e sin(theta + phase), once per revolution; "
                    "'table': measured cumulative pitch deviations, one per tooth",
                    default="none", choices=("none", "paper", "sinusoid", "table"))
    pinion_m: float = key("pinion pitch error e_p", unit="m", default=0.0, ge=0.0,
                          plausible=(1e-8, 1e-3))
    gear_m: float = key("gear pitch error e_g", unit="m", default=0.0, ge=0.0,
                        plausible=(1e-8, 1e-3))
    pinion_phase_rad: float = key("phase of the pinion sinusoid", unit="rad", default=0.0)
    gear_phase_rad: float = key("phase of the gear sinusoid", unit="rad", default=0.0)
    pinion_table_m: tuple[float, ...] = key("cumulative pitch deviation of each pinion tooth",
                                            unit="m", default=())
    gear_table_m: tuple[float, ...] = key("cumulative pitch deviation of each gear tooth",
                                          unit="m", default=())


@dataclass(frozen=True)
class MeshStiffnessSpec:
    kind: str = key("'constant': contact_stiffness_N_per_m throughout (the paper's); "
                    "'contact-ratio': single_N_per_m while one tooth pair carries the load, "
                    "double_N_per_m while two do (contact_ratio, overlap_ratio for a helical "
                    "pair); 'table': values over one mesh cycle; 'harmonics': "
                    "contact_stiffness_N_per_m plus cosines of the mesh orders; 'iso6336': "
                    "the contact-ratio model from the geometry, ISO 6336-1 method B "
                    "(docs/validation.md)", default="constant",
                    choices=("constant", "contact-ratio", "table", "harmonics", "iso6336"))
    single_N_per_m: Optional[float] = key("contact-ratio: one tooth pair's stiffness",
                                          unit="N/m", default=None, gt=0.0,
                                          plausible=(1e3, 1e12))
    double_N_per_m: Optional[float] = key("contact-ratio: two pairs' stiffness", unit="N/m",
                                          default=None, gt=0.0, plausible=(1e3, 1e12))
    contact_ratio: Optional[float] = key("contact-ratio: transverse contact ratio eps_alpha "
                                         "(1 <= eps_alpha < 2 for the two levels)",
                                         default=None, ge=1.0, lt=3.0)
    overlap_ratio: float = key("contact-ratio: overlap ratio eps_beta of a helical pair "
                               "(0: spur; the load then moves along inclined contact lines)",
                               default=0.0, ge=0.0, lt=10.0)
    smoothing: float = key("contact-ratio, iso6336 (spur): width of the ramp that replaces "
                           "each step, as a fraction of a mesh cycle", default=0.0, ge=0.0,
                           lt=1.0)
    values_N_per_m: tuple[float, ...] = key("table: stiffness at equal steps over one mesh "
                                            "cycle, from the pair's loaded tooth contact "
                                            "analysis", unit="N/m", default=())
    orders: tuple[int, ...] = key("harmonics: mesh orders n (1: once per tooth mesh)",
                                  default=())
    amplitudes_N_per_m: tuple[float, ...] = key("harmonics: amplitude of each order",
                                                unit="N/m", default=())
    phases_deg: tuple[float, ...] = key("harmonics: phase of each order", unit="deg",
                                        default=())
    face_width_m: Optional[float] = key("iso6336: face width b", unit="m", default=None,
                                        gt=0.0, plausible=(1e-4, 2.0))
    profile_shifts: tuple[float, ...] = key("iso6336: profile shift coefficients x1, x2",
                                            default=(0.0, 0.0))
    blank_factor: float = key("iso6336: gear blank factor C_R (1: solid discs)", default=1.0,
                              gt=0.0, le=1.0)
    tip_diameters_m: Optional[tuple[float, ...]] = key(
        "iso6336: tip diameters (default d + 2 m_n (1 + x))", unit="m", default=None)
    center_distance_m: Optional[float] = key("iso6336: centre distance (default from the "
                                             "profile shifts)", unit="m", default=None, gt=0.0)

    def _check(self, path, file):
        if self.kind == "contact-ratio":
            for name in ("single_N_per_m", "double_N_per_m", "contact_ratio"):
                if getattr(self, name) is None:
                    _err(file, path, name, "a value with kind = 'contact-ratio'; this key "
                         "is required")
            if self.overlap_ratio > 0.0 and self.smoothing > 0.0:
                _err(file, path, "smoothing", "0 with overlap_ratio > 0 (a helical mesh "
                     "varies continuously already)", self.smoothing)
        if self.kind == "table" and len(self.values_N_per_m) < 2:
            _err(file, path, "values_N_per_m", "2 values or more over one mesh cycle with "
                 "kind = 'table'", self.values_N_per_m)
        if self.kind == "table" and min(self.values_N_per_m) <= 0.0:
            _err(file, path, "values_N_per_m", "stiffnesses > 0", self.values_N_per_m)
        if self.kind == "harmonics":
            _check_harmonics(self, "amplitudes_N_per_m", path, file)
        if self.kind == "iso6336" and self.face_width_m is None:
            _err(file, path, "face_width_m", "the face width with kind = 'iso6336'; this key "
                 "is required")
        for name in ("profile_shifts", "tip_diameters_m"):
            value = getattr(self, name)
            if value is not None and len(value) != 2:
                _err(file, path, name, "2 values (pinion, gear)", value)


def _check_harmonics(spec, amplitudes: str, path, file):
    n = len(spec.orders)
    if n == 0:
        _err(file, path, "orders", "one or more mesh orders with kind = 'harmonics'")
    if any(o < 1 for o in spec.orders):
        _err(file, path, "orders", "positive whole mesh orders", spec.orders)
    for name in (amplitudes, "phases_deg"):
        if len(getattr(spec, name)) not in ((n, 0) if name == "phases_deg" else (n,)):
            _err(file, path, name, f"{n} values, one per order", getattr(spec, name))


@dataclass(frozen=True)
class TransmissionErrorSpec:
    kind: str = key("static transmission error e along the pitch circle, added to S as a "
                    "pitch error: 'none'; 'table': values over one mesh cycle; 'harmonics': "
                    "cosines of the mesh orders", default="none",
                    choices=("none", "table", "harmonics"))
    values_m: tuple[float, ...] = key("table: e at equal steps over one mesh cycle", unit="m",
                                      default=())
    orders: tuple[int, ...] = key("harmonics: mesh orders n", default=())
    amplitudes_m: tuple[float, ...] = key("harmonics: amplitude of each order", unit="m",
                                          default=())
    phases_deg: tuple[float, ...] = key("harmonics: phase of each order", unit="deg",
                                        default=())

    def _check(self, path, file):
        if self.kind == "table" and len(self.values_m) < 2:
            _err(file, path, "values_m", "2 values or more over one mesh cycle with "
                 "kind = 'table'", self.values_m)
        if self.kind == "harmonics":
            _check_harmonics(self, "amplitudes_m", path, file)


@dataclass(frozen=True)
class GearSpec:
    name: str = key("name of the gear mesh")
    pinion: GearMemberSpec = key("the driving member")
    gear: GearMemberSpec = key("the driven member")
    module_m: float = key("module", unit="m", gt=0.0, plausible=(1e-4, 0.05))
    backlash_m: float = key("initial backlash B0 on the pitch circle", unit="m", ge=0.0,
                            plausible=(1e-6, 2e-3))
    contact_stiffness_N_per_m: Optional[float] = key(
        "contact spring k of the tooth pair (paper Eq. 9); with mesh_stiffness.kind = "
        "'harmonics' their mean; not with the other varying kinds", unit="N/m", default=None,
        gt=0.0, plausible=(1e3, 1e12))
    type: str = key("'spur' (parallel axes), 'helical' (parallel axes, helix_angle_deg) or "
                    "'bevel' (straight bevel, intersecting axes)", default="bevel",
                    choices=("spur", "helical", "bevel"))
    pressure_angle_deg: float = key("pressure angle alpha (a helical pair's normal one)",
                                    unit="deg", default=20.0, ge=0.0, lt=45.0)
    helix_angle_deg: float = key("helical: helix angle beta on the pitch cylinder (> 0: the "
                                 "forward flank's load pushes the gear along the pinion "
                                 "shaft's direction, < 0 the other way); module_m is then "
                                 "the normal module", unit="deg", default=0.0, gt=-60.0,
                                 lt=60.0)
    mesh_stiffness: MeshStiffnessSpec = key("the mesh stiffness along the mesh cycle",
                                            default=MeshStiffnessSpec())
    transmission_error: TransmissionErrorSpec = key("the static transmission error",
                                                    default=TransmissionErrorSpec())
    contact_damping_N_s_per_m: float = key("contact damping C_g (paper Eq. 10); the total "
                                           "force never pulls", unit="N s/m", default=0.0, ge=0.0)
    contact_law: str = key(
        "'paper': k d + C_g d' (paper Eqs. 9-10; jumps by C_g d' at onset); 'hunt-crossley': "
        "k d (1 + alpha d'), continuous at onset, alpha from restitution at "
        "restitution_speed_m_per_s (docs/numerics.md); neither pulls", default="paper",
        choices=("paper", "hunt-crossley"))
    restitution: Optional[float] = key(
        "hunt-crossley: coefficient of restitution e of one tooth impact at "
        "restitution_speed_m_per_s (rebound over approach speed; 1: no damping)",
        default=None, gt=0.0, le=1.0)
    restitution_speed_m_per_s: Optional[float] = key(
        "hunt-crossley: the relative pitch-line approach speed at which restitution holds "
        "(e falls as the impact speed grows)", unit="m/s", default=None, gt=0.0,
        plausible=(1e-4, 100.0))
    backlash_sensitivity: Optional[Vec3] = key(
        "the paper's n_B: Delta B = (U_p - U_g) . n_B for both flanks; by default each flank's "
        "sensitivity is derived from the geometry", default=None)
    pitch_error: PitchErrorSpec = key("tooth pitch errors", default=PitchErrorSpec())

    def _check(self, path, file):
        pe = self.pitch_error
        for member, teeth, table in (("pinion", self.pinion.teeth, pe.pinion_table_m),
                                     ("gear", self.gear.teeth, pe.gear_table_m)):
            if pe.kind == "table" and len(table) not in (0, teeth):
                _err(file, f"{path}.pitch_error", f"{member}_table_m",
                     f"{teeth} values, one per tooth of the {member}", f"{len(table)} values")
        if self.pinion.shaft == self.gear.shaft:
            _err(file, path, "gear.shaft", "a shaft other than the pinion's", self.gear.shaft)
        self._check_contact_law(path, file)
        self._check_mesh(path, file)

    def _check_mesh(self, path, file):
        """The stiffness comes from contact_stiffness_N_per_m (constant, harmonics) or from
        the mesh_stiffness table alone; a helix angle belongs to a helical pair; ISO 6336-1
        is for spur and helical pairs."""
        kind = self.mesh_stiffness.kind
        if kind in ("constant", "harmonics") and self.contact_stiffness_N_per_m is None:
            _err(file, path, "contact_stiffness_N_per_m", "a value (the contact spring"
                 + (", the mean of the harmonics" if kind == "harmonics" else "")
                 + "); this key is required")
        if kind not in ("constant", "harmonics") and self.contact_stiffness_N_per_m is not None:
            _err(file, path, "contact_stiffness_N_per_m", "no value with mesh_stiffness.kind "
                 f"= '{kind}', which gives the stiffness", self.contact_stiffness_N_per_m)
        if self.helix_angle_deg != 0.0 and self.type != "helical":
            _err(file, path, "helix_angle_deg", "0 for a 'spur' or 'bevel' pair (type = "
                 "'helical' has a helix)", self.helix_angle_deg)
        if kind == "iso6336" and self.type == "bevel":
            _err(file, f"{path}.mesh_stiffness", "kind", "'contact-ratio' or another kind for "
                 "a bevel pair (ISO 6336-1 method B is for spur and helical pairs)", kind)

    def _check_contact_law(self, path, file):
        """restitution and its speed belong to the hunt-crossley law, which needs both and
        takes its damping from them alone (C_g = 0)."""
        hc = "with contact_law = 'hunt-crossley'"
        if self.contact_law == "paper":
            for name in ("restitution", "restitution_speed_m_per_s"):
                if getattr(self, name) is not None:
                    _err(file, path, name, "no value with contact_law = 'paper' (set "
                         "contact_law = 'hunt-crossley' to use a coefficient of restitution)",
                         getattr(self, name))
            return
        if self.restitution is None:
            _err(file, path, "restitution", f"a coefficient of restitution e, 0 < e <= 1, {hc}; "
                 "this key is required")
        if self.restitution_speed_m_per_s is None:
            _err(file, path, "restitution_speed_m_per_s", "the approach speed in m/s (> 0) at "
                 f"which restitution holds, {hc}; this key is required")
        if self.contact_damping_N_s_per_m != 0.0:
            _err(file, path, "contact_damping_N_s_per_m", f"0 {hc} (its damping comes from "
                 "restitution; use C_g with contact_law = 'paper', or restitution, not both)",
                 self.contact_damping_N_s_per_m)
        try:
            hunt_crossley_alpha(self.restitution, self.restitution_speed_m_per_s)
        except (ValueError, OverflowError):
            _err(file, path, "restitution", "a coefficient of restitution whose damping "
                 "alpha = x(e) / restitution_speed_m_per_s is a finite number of s/m",
                 self.restitution)


@dataclass(frozen=True)
class LossSpec:
    name: str = key("name of the loss (brush, fan, windage)")
    shaft: str = key("name of the shaft")
    position_m: float = key("station along the shaft", unit="m", ge=0.0)
    kind: str = key("'linear': torque = -c omega; 'quadratic': torque = -c omega |omega|",
                    choices=("linear", "quadratic"))
    damping_Nm_s_per_rad: Optional[float] = key("c of a linear loss", unit="N m s/rad",
                                                default=None, ge=0.0)
    coefficient_Nm_s2_per_rad2: Optional[float] = key("c of a quadratic loss",
                                                      unit="N m s^2/rad^2", default=None, ge=0.0)

    @property
    def coefficient(self) -> float:
        return (self.damping_Nm_s_per_rad if self.kind == "linear"
                else self.coefficient_Nm_s2_per_rad2)

    def _check(self, path, file):
        need = "damping_Nm_s_per_rad" if self.kind == "linear" else "coefficient_Nm_s2_per_rad2"
        other = "coefficient_Nm_s2_per_rad2" if self.kind == "linear" else "damping_Nm_s_per_rad"
        if getattr(self, need) is None:
            _err(file, path, need, f"a value for a {self.kind} loss")
        if getattr(self, other) is not None:
            _err(file, path, other, f"no such key for a {self.kind} loss (use {need})")


@dataclass(frozen=True)
class MotorSpec:
    shaft: str = key("name of the driven shaft")
    position_m: float = key("station where the torque acts (armature core)", unit="m", ge=0.0)
    stall_torque_Nm: Optional[float] = key("T_s of the linear law T0 = T_s (1 - omega/omega_0)",
                                           unit="N m", default=None, gt=0.0)
    no_load_speed_rad_per_s: Optional[float] = key("omega_0 of the linear law", unit="rad/s",
                                                   default=None, gt=0.0)
    speed_table_rad_per_s: tuple[float, ...] = key("speeds of a T0(omega) table (increasing)",
                                                   unit="rad/s", default=())
    torque_table_Nm: tuple[float, ...] = key("torques of a T0(omega) table", unit="N m",
                                             default=())
    mains_frequency_Hz: float = key("mains frequency f_m: T_m = T0 (1 - cos(4 pi f_m t)) "
                                    "(paper Eq. 1)", unit="Hz", default=50.0, gt=0.0)
    pulsating: bool = key("false gives a steady torque T_m = T0", default=True)
    switch_on_s: float = key("time of switch-on", unit="s", default=0.0, ge=0.0)

    def _check(self, path, file):
        linear = self.stall_torque_Nm is not None or self.no_load_speed_rad_per_s is not None
        table = bool(self.speed_table_rad_per_s or self.torque_table_Nm)
        if linear == table:
            _err(file, path, "stall_torque_Nm",
                 "either stall_torque_Nm and no_load_speed_rad_per_s (linear law) or "
                 "speed_table_rad_per_s and torque_table_Nm (table), not both or neither")
        if linear and (self.stall_torque_Nm is None or self.no_load_speed_rad_per_s is None):
            missing = "stall_torque_Nm" if self.stall_torque_Nm is None else "no_load_speed_rad_per_s"
            _err(file, path, missing, "a value (the linear law needs both)")
        if table:
            w, t = self.speed_table_rad_per_s, self.torque_table_Nm
            if len(w) != len(t) or len(w) < 2:
                _err(file, path, "torque_table_Nm",
                     f"as many values as speed_table_rad_per_s ({len(w)}), at least 2",
                     f"{len(t)} values")
            if any(b <= a for a, b in zip(w, w[1:])):
                _err(file, path, "speed_table_rad_per_s", "strictly increasing speeds", list(w))


@dataclass(frozen=True)
class SeatSpec:
    name: str = key("name of the bearing seat (bearings refer to it)")
    center_m: Vec3 = key("centre of the seat", unit="m")
    radius_m: Optional[float] = key("bore radius (not with group)", unit="m", default=None,
                                    gt=0.0, plausible=(1e-4, 1.0))
    width_m: Optional[float] = key("width of the seat patch along the axis (not with group)",
                                   unit="m", default=None, gt=0.0, plausible=(1e-4, 1.0))
    axis: Vec3 = key("axis of the seat's bore", default=(1.0, 0.0, 0.0))
    group: str = key("a physical surface of the CAD model that is the seat patch, instead "
                     "of radius_m and width_m (solid housings)", default="")

    def _check(self, path, file):
        if self.group and (self.radius_m is not None or self.width_m is not None):
            _err(file, path, "group", "either group or radius_m and width_m, not both")
        if not self.group:
            for name in ("radius_m", "width_m"):
                if getattr(self, name) is None:
                    _err(file, path, name, "a value (or a physical surface in group)")


@dataclass(frozen=True)
class SensorSpec:
    name: str = key("name of the accelerometer")
    position_m: Vec3 = key("point on the housing surface", unit="m")


@dataclass(frozen=True)
class HousingMaterialSpec:
    volume: str = key("physical volume (or, for shells, surface) of the CAD model; "
                      "'*' for every region not named otherwise")
    youngs_modulus_Pa: float = key("Young's modulus E", unit="Pa", gt=0.0,
                                   plausible=(1e6, 1e12))
    poisson_ratio: float = key("Poisson's ratio", ge=0.0, lt=0.5)
    density_kg_per_m3: float = key("mass density", unit="kg/m^3", gt=0.0,
                                   plausible=(10.0, 25000.0))
    thickness_m: Optional[float] = key("shell thickness (shell formulation only)", unit="m",
                                       default=None, gt=0.0, plausible=(1e-5, 0.5))


@dataclass(frozen=True)
class AddedMassSpec:
    name: str = key("name of the non-structural mass (the stator)")
    mass_kg: float = key("mass spread uniformly over the region's volume", unit="kg", gt=0.0)
    volume: str = key("physical volume that carries it", default="*")
    box_min_m: Vec3 = key("lower corner of the box the carrying cells' centroids must lie in",
                          unit="m", default=(-1e9, -1e9, -1e9))
    box_max_m: Vec3 = key("upper corner of that box", unit="m", default=(1e9, 1e9, 1e9))


@dataclass(frozen=True)
class HousingSpec:
    cad: str = key("CAD file (STEP, IGES, BREP, .geo) relative to the scene, or "
                   "'builtin:grinder'")
    formulation: str = key("'solid' (P2 tetrahedra) or 'shell'", default="solid",
                           choices=("solid", "shell"))
    modes_file: str = key("where the modes are cached (relative to the scene); "
                          "default: next to the output", default="")
    n_modes: Optional[int] = key("number of modes kept", default=None, ge=1, le=5000)
    f_max_Hz: Optional[float] = key("keep the modes up to this frequency", unit="Hz",
                                    default=None, gt=0.0)
    mesh_size_m: float = key("global mesh size", unit="m", default=0.006, gt=0.0,
                             plausible=(1e-5, 1.0))
    modal_damping_ratio: float = key("modal damping ratio h_i of every mode (paper Eq. 23)",
                                     default=0.02, ge=0.0, lt=1.0)
    residual_flexibility: bool = key("static correction for the modes left out, in series "
                                     "with each bearing", default=True)
    motor_reaction: bool = key("apply the reaction of the motor torque to the housing",
                               default=False)
    coupling: str = key("rotor-housing coupling strategy: 'condensed' (the housing's "
                        "modal equations solved with the rotor's, exact in one pass), "
                        "'fixed-point' or 'aitken' (seat motion and bearing forces "
                        "exchanged each step until the interface converges)",
                        default="condensed", choices=("fixed-point", "aitken", "condensed"))
    interface_rtol: float = key("relative tolerance of the seat motion between two "
                                "exchanges (fixed-point, aitken)", default=1e-8, gt=0.0,
                                lt=1e-2)
    max_interface_iterations: int = key("exchanges per step before the interface is "
                                        "declared not converging (fixed-point, aitken)",
                                        default=50, ge=1, le=10000)
    aitken_initial_relaxation: float = key("first relaxation factor of the Aitken exchange",
                                           default=0.1, gt=0.0, le=1.0)
    stator: str = key("the added mass that carries the motor reaction (motor_reaction)",
                      default="stator")
    suspension_frequency_Hz: float = key("frequency given to the six rigid-body modes by "
                                         "the suspension or the operator's hold; 0 keeps "
                                         "the housing free", unit="Hz", default=0.0, ge=0.0)
    suspension_damping_ratio: float = key("damping ratio of the rigid-body modes on the "
                                          "suspension", default=0.0, ge=0.0, lt=10.0)
    seats: tuple[SeatSpec, ...] = key("bearing seats", default=())
    sensors: tuple[SensorSpec, ...] = key("accelerometer points", default=())
    materials: tuple[HousingMaterialSpec, ...] = key("a material per physical volume",
                                                     default=())
    added_masses: tuple[AddedMassSpec, ...] = key("non-structural masses (the stator)",
                                                  default=())
    clamped: str = key("physical group clamped in all directions (a surface of a solid; "
                       "a curve or surface of a shell model); '' for free-free "
                       "(a freely suspended tool)", default="")
    seat_mesh_size_m: Optional[float] = key("mesh size at the bearing seats; default a third "
                                            "of mesh_size_m", unit="m", default=None, gt=0.0)


@dataclass(frozen=True)
class SolverSpec:
    dt_s: float = key("time step", unit="s", gt=0.0, plausible=(1e-9, 1e-2))
    t_end_s: float = key("end time", unit="s", gt=0.0)
    scheme: str = key("time-stepping scheme: 'newmark' (the paper's average acceleration), "
                      "'newmark-events' (the same, with each contact or knee switch located "
                      "inside the step), 'generalized-alpha' (Chung-Hulbert, numerical "
                      "damping set by rho_inf) or 'bathe' (composite trapezoidal / 3-point "
                      "backward Euler)", default="newmark",
                      choices=("newmark", "newmark-events", "generalized-alpha", "bathe"))
    rho_inf: float = key("generalized-alpha: spectral radius at infinite frequency (1: no "
                         "numerical damping, as Newmark; 0: the most)", default=0.9, ge=0.0,
                         le=1.0)
    rtol: float = key("relative tolerance of the unbalanced force and the increment",
                      default=1e-8, gt=0.0, lt=1e-2)
    max_iterations: int = key("iterations per step before the step is halved", default=30,
                              ge=1, le=1000)
    max_halvings: int = key("how many times a failing step may be halved", default=8,
                            ge=0, le=30)

    def _check(self, path, file):
        if self.dt_s > self.t_end_s:
            _err(file, path, "dt_s", f"a step no longer than t_end_s = {self.t_end_s} s",
                 self.dt_s)
        if not self.t_end_s / self.dt_s <= MAX_STEPS:      # also catches an infinite ratio
            _err(file, path, "dt_s", f"a step that reaches t_end_s = {self.t_end_s} s in at "
                 f"most {MAX_STEPS:.0e} steps", self.dt_s)


@dataclass(frozen=True)
class ProbeSpec:
    name: str = key("name of the probe (the dataset name in result.h5)")
    shaft: str = key("name of the shaft")
    position_m: float = key("station along the shaft", unit="m", ge=0.0)
    dof: str = key("u (axial), v, w (lateral), theta_x (torsion), theta_y, theta_z (bending), "
                   "in the shaft's frame", choices=("u", "v", "w", "theta_x", "theta_y", "theta_z"))
    quantity: str = key("what is recorded", default="displacement",
                        choices=("displacement", "velocity", "acceleration"))


@dataclass(frozen=True)
class PickupSpec:
    """Synthetic magnetic pickups facing a mesh's pinion and gear (the paper's contrast
    experiment): written as the signals the simulated motion would give (coupling.experiment: angle, phase, synthesis)."""

    gear: str = key("name of the gear mesh whose pinion and gear the pickups face")
    sample_rate_Hz: float = key("sample rate of the pickup signals", unit="Hz",
                                default=200e3, gt=0.0, plausible=(1e3, 1e7))
    amplitude_V: float = key("amplitude of the tooth-pass waveform (for a variable-"
                             "reluctance pickup: at the member's largest speed in the run)",
                             unit="V", default=1.0, gt=0.0)
    kind: str = key("'active' (Hall or magnetoresistive: the amplitude is constant) or "
                    "'variable-reluctance' (passive: the amplitude follows the speed)",
                    default="active", choices=("active", "variable-reluctance"))
    noise_V: float = key("standard deviation of the white noise added to each pickup",
                         unit="V", default=0.0, ge=0.0)
    seed: int = key("seed of the noise", default=0, ge=0)
    accelerometer: str = key("housing sensor written as the accelerometer channel; default "
                             "the first sensor (none without a housing)", default="")
    accelerometer_axis: str = key("axis of the accelerometer channel (global frame)",
                                  default="y", choices=("x", "y", "z"))
    file: str = key("file name in the output folder (.csv, or .wav with 32-bit float "
                    "channels pinion, gear, accelerometer)", default="pickups.csv")


@dataclass(frozen=True)
class OutputSpec:
    sample_interval_s: float = key("interval between recorded samples; 0 records every step",
                                   unit="s", default=0.0, ge=0.0)
    plots: bool = key("write PNG plots", default=True)
    zoom_window_s: Optional[tuple[float, ...]] = key("[start, end] of the zoomed plots "
                                                     "(the paper shows 1.40 to 1.48 s)",
                                                     unit="s", default=None)
    probes: tuple[ProbeSpec, ...] = key("extra signals to record", default=())
    state_interval_s: float = key("interval at which the whole state (shaft DOFs, housing "
                                  "modal coordinates) is stored for the ParaView export; "
                                  "0 stores none", unit="s", default=1e-4, ge=0.0)
    paraview: bool = key("write the ParaView files of the run (housing deformation, "
                         "shafts as lines)", default=True)
    paraview_frame_interval_s: float = key("time between two ParaView frames", unit="s",
                                           default=2e-4, gt=0.0)
    paraview_window_s: Optional[tuple[float, ...]] = key(
        "[start, end] of the ParaView frames; default the zoom window, else the whole run",
        unit="s", default=None)
    pickups: Optional[PickupSpec] = key("synthetic pickup signals written by the run",
                                        default=None)


@dataclass(frozen=True)
class Scene:
    """A whole scene: plain data, validated, frozen."""

    scene: SceneInfo = key("name, description and model kind")
    solver: SolverSpec = key("time stepping")
    shafts: tuple[ShaftSpec, ...] = key("shafts", default=())
    disks: tuple[DiskSpec, ...] = key("mass elements (rigid disks)", default=())
    bearings: tuple[BearingSpec, ...] = key("bearings", default=())
    gears: tuple[GearSpec, ...] = key("gear meshes", default=())
    losses: tuple[LossSpec, ...] = key("loss elements (brush, fan, windage)", default=())
    motor: Optional[MotorSpec] = key("the motor", default=None)
    housing: Optional[HousingSpec] = key("the housing, reduced to its modes", default=None)
    output: OutputSpec = key("what is recorded and plotted", default=OutputSpec())
    source: str = dataclasses.field(default="<string>", metadata=dict(doc="", internal=True))

    def _check(self, path, file):
        _check_references(self, file)

    @property
    def name(self) -> str:
        return self.scene.name

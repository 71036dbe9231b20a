"""The records of the model's elements and signals, as the kernel reads them (see
rotor/native/__init__.py).

The mirror: one ctypes Structure per record of rotor/kernel/gk_records.h, the same fields
in the same order (each record's first field is its kind code). ``mirror_mismatches``
compares it with the library's own description (``gk_record_fields``) when the library
loads; rotor/kernel/gk_records.h says what every field means, with its unit.
"""
from __future__ import annotations

import ctypes
import inspect

import numpy as np

from ..elements import (Bearing, Gyroscopic, _BilinearAxial, _MotorTorque, _QuadraticLoss,
                        _Unbalance, linear_motor_law, table_motor_law)
from ..gear import GearImpact
from .library import NativeUnsupported

I32, F64 = ctypes.c_int32, ctypes.c_double
C_TYPES = {I32: "int32_t", F64: "double"}


class Record(ctypes.Structure):
    """A kernel record: a C struct gk_<name> whose first field is its kind ``code``."""

    family = ""
    code = 0
    name = ""
    #: rank-one tangent terms the kernel keeps for the element (its Woodbury slots)
    tangent_slots = 0


def _record(family: str, code: int, name: str, fields: list, tangent_slots: int = 0):
    return type(name, (Record,), {"_fields_": [("kind", I32)] + fields, "family": family,
                                  "code": code, "name": name, "tangent_slots": tangent_slots})


# The shared groups of fields (GK_BEARING_LAW_FIELDS, GK_MOTOR_LAW_FIELDS,
# GK_PITCH_ERROR_FIELDS).
BEARING_LAW = [("has_knee", I32), ("k1", F64), ("k2", F64), ("a", F64), ("c_a", F64),
               ("k_r", F64), ("c_r", F64)]
MOTOR_LAW = [("law", I32), ("table", I32), ("n_table", I32), ("pulsating", I32),
             ("T_s", F64), ("omega_0", F64), ("f_mains", F64), ("t_on", F64)]


def pitch_error_fields(member: str) -> list:
    return [(f"{member}_error_kind", I32), (f"{member}_error_table", I32),
            (f"{member}_error_n", I32), (f"{member}_error_e", F64),
            (f"{member}_error_phase", F64)]


# GK_ELEMENT_RECORDS
ELEMENTS = {r.name: r for r in (
    _record("element", 1, "unbalance", [("w_theta", I32), ("w2", I32), ("w3", I32),
                                        ("me", F64), ("phase", F64)]),
    _record("element", 2, "bilinear", [("wa", I32), ("w2", I32), ("w3", I32), ("dk", F64),
                                       ("knee", F64)] + BEARING_LAW, tangent_slots=1),
    _record("element", 3, "quadratic_loss", [("w", I32), ("c", F64)]),
    _record("element", 4, "motor", [("w", I32)] + MOTOR_LAW),
    _record("element", 5, "motor_reaction", [("w", I32), ("u", I32)] + MOTOR_LAW),
    _record("element", 6, "gyroscopic", [("g_ptr", I32), ("g_col", I32), ("g_val", I32),
                                         ("speed", I32), ("n_speed", I32), ("g_dense", I32)]),
    _record("element", 7, "gear",
            [("pen_forward", I32), ("pen_reverse", I32), ("force_forward", I32),
             ("force_reverse", I32), ("w_S", I32), ("w_theta_p", I32), ("w_theta_g", I32)]
            + pitch_error_fields("pinion") + pitch_error_fields("gear")
            + [("k", F64), ("c", F64), ("B0", F64), ("sigma_g", F64)], tangent_slots=2),
)}

# GK_SIGNAL_RECORDS
SIGNALS = {r.name: r for r in (
    _record("signal", 1, "sig_time", []),
    _record("signal", 2, "sig_mean_v", [("idx", I32), ("n", I32)]),
    _record("signal", 3, "sig_element", [("element", I32)]),
    _record("signal", 4, "sig_bearing", [("wa", I32), ("w2", I32), ("w3", I32)] + BEARING_LAW),
    _record("signal", 5, "sig_row", [("row", I32), ("quantity", I32)]),
    _record("signal", 6, "sig_iterations", []),
)}

# GK_CONSTANTS
CONSTANTS = {"PITCH_NONE": 0, "PITCH_PAPER": 1, "PITCH_SINUSOID": 2, "PITCH_TABLE": 3,
             "MOTOR_LINEAR": 0, "MOTOR_TABLE": 1,
             "DISPLACEMENT": 0, "VELOCITY": 1, "ACCELERATION": 2}
PITCH_KINDS = {"none": CONSTANTS["PITCH_NONE"], "paper": CONSTANTS["PITCH_PAPER"],
               "sinusoid": CONSTANTS["PITCH_SINUSOID"], "table": CONSTANTS["PITCH_TABLE"]}
QUANTITIES = {"displacement": CONSTANTS["DISPLACEMENT"], "velocity": CONSTANTS["VELOCITY"],
              "acceleration": CONSTANTS["ACCELERATION"]}


def mirror_records() -> dict:
    """This mirror as ``library.kernel_records`` describes the library's records."""
    return {r.name: (r.family, r.code, ctypes.sizeof(r),
                     [(f, C_TYPES[t], getattr(r, f).offset, getattr(r, f).size)
                      for f, t in r._fields_])
            for r in (*ELEMENTS.values(), *SIGNALS.values())}


def mirror_mismatches(kernel: dict, constants: dict, mirror: dict | None = None) -> list[str]:
    """Where the library's records (``library.kernel_records``) and codes differ from this
    mirror, field by field: a record or a field added, dropped, renamed, moved or retyped
    on one side. Empty when they agree."""
    mirror = mirror_records() if mirror is None else mirror
    out = [f"record {name} only in the kernel" for name in kernel if name not in mirror]
    out += [f"record {name} only in the mirror" for name in mirror if name not in kernel]
    for name in (x for x in kernel if x in mirror):
        (kf, kc, ks, kfields), (mf, mc, ms, mfields) = kernel[name], mirror[name]
        if (kf, kc, ks) != (mf, mc, ms):
            out.append(f"record {name}: the kernel's is {kf} {kc} of {ks} bytes, the mirror's "
                       f"{mf} {mc} of {ms} bytes")
        for i in range(max(len(kfields), len(mfields))):
            k = kfields[i] if i < len(kfields) else None
            m = mfields[i] if i < len(mfields) else None
            if k != m:
                out.append(f"record {name}, field {i}: the kernel's is {_field(k)}, the "
                           f"mirror's {_field(m)}")
                break
    if constants != CONSTANTS:
        diff = sorted(set(constants.items()) ^ set(CONSTANTS.items()))
        out.append(f"constants differ: {diff}")
    return out


def _field(f) -> str:
    return "missing" if f is None else f"{f[0]} ({f[1]} at byte {f[2]}, {f[3]} bytes)"


# ----------------------------------------------------------------------- serialisation
class _Builder:
    """Collects the sparse rows, pools and records of a spec."""

    def __init__(self, n: int):
        self.n = n
        self.row_ptr, self.row_idx, self.row_val = [0], [], []
        self.ipool: list[np.ndarray] = []
        self.dpool: list[np.ndarray] = []
        self._ni = self._nd = 0
        self.records = bytearray()
        self.nl_at: list[int] = []       # the elements' records, in model order
        self.sig_at: list[int] = []      # the signal operations' records, in recorder order

    def row(self, w) -> int:
        w = np.asarray(w, float).ravel()
        if w.shape != (self.n,):
            raise NativeUnsupported(f"a row of length {w.size}, expected {self.n}")
        idx = np.flatnonzero(w)
        self.row_idx.extend(idx.tolist())
        self.row_val.extend(w[idx].tolist())
        self.row_ptr.append(len(self.row_idx))
        return len(self.row_ptr) - 2

    def ints(self, values) -> int:
        a = np.asarray(values, np.int32).ravel()
        off, self._ni = self._ni, self._ni + a.size
        self.ipool.append(a)
        return off

    def doubles(self, values) -> int:
        a = np.asarray(values, float).ravel()
        off, self._nd = self._nd, self._nd + a.size
        self.dpool.append(a)
        return off

    def element(self, name: str, **fields) -> int:
        """Append the element record ``name`` (every field given by name); its index."""
        self.nl_at.append(self._append(ELEMENTS[name], fields))
        return len(self.nl_at) - 1

    def signal(self, name: str, **fields) -> None:
        """Append the signal operation ``sig_<name>`` (every field given by name)."""
        self.sig_at.append(self._append(SIGNALS["sig_" + name], fields))

    def _append(self, cls, fields: dict) -> int:
        want = {f for f, _ in cls._fields_} - {"kind"}
        if set(fields) != want:
            raise ValueError(f"record {cls.name}: fields {sorted(want - set(fields))} missing, "
                             f"{sorted(set(fields) - want)} unknown")
        at = len(self.records)
        self.records += bytes(cls(kind=cls.code, **fields))
        self.records += bytes(-len(self.records) % 8)       # the next record 8-aligned
        return at

    def dense_rows(self) -> np.ndarray:
        out = np.zeros((len(self.row_ptr) - 1, self.n))
        for r in range(len(self.row_ptr) - 1):
            a, b = self.row_ptr[r], self.row_ptr[r + 1]
            out[r, self.row_idx[a:b]] = self.row_val[a:b]
        return out


def _csr(A):
    A = np.asarray(A, float)
    ptr, col, val = [0], [], []
    for i in range(A.shape[0]):
        j = np.flatnonzero(A[i])
        col.extend(j.tolist())
        val.append(A[i, j])
        ptr.append(len(col))
    return (np.asarray(ptr, np.int32), np.asarray(col, np.int32),
            np.concatenate(val) if val else np.zeros(0))


def _motor_law(motor):
    """(law kind, T_s, omega_0, speeds, torques) of a Motor's T0, if it is one of
    rotor.elements' laws."""
    law = motor.T0
    code = getattr(law, "__code__", None)
    try:
        free = inspect.getclosurevars(law).nonlocals
    except TypeError:
        free = {}
    if code is not None and code is linear_motor_law(1.0, 1.0).__code__:
        return 0, float(free["T_s"]), float(free["omega_0"]), np.zeros(0), np.zeros(0)
    if code is not None and code is table_motor_law([0.0, 1.0], [0.0, 1.0]).__code__:
        speeds = np.asarray(free["speeds"], float)
        torques = np.asarray(free["torques"], float)
        if speeds.ndim != 1 or speeds.shape != torques.shape or speeds.size < 1:
            raise NativeUnsupported("motor: a torque table whose speeds and torques differ "
                                    "in length")
        if np.any(np.diff(speeds) <= 0):
            raise NativeUnsupported("motor: a torque table whose speeds do not increase "
                                    "strictly")
        return 1, 0.0, 1.0, speeds, torques
    raise NativeUnsupported("motor: its torque law T0 is a Python callable the native "
                            "kernel does not know (only linear_motor_law and "
                            "table_motor_law)")


def _motor_fields(b: _Builder, motor) -> dict:
    if type(motor).__name__ != "Motor":
        raise NativeUnsupported(f"motor of type {type(motor).__name__}")
    law, T_s, omega_0, speeds, torques = _motor_law(motor)
    return dict(law=law, table=b.doubles(np.concatenate([speeds, torques])),
                n_table=len(speeds), pulsating=int(bool(motor.pulsating)), T_s=T_s,
                omega_0=omega_0, f_mains=float(motor.f_mains), t_on=float(motor.t_on))


def _pitch(pe, b: _Builder, who: str, member: str) -> dict:
    kind = PITCH_KINDS.get(pe.kind)
    if kind is None:
        raise NativeUnsupported(f"{who}: pitch error kind {pe.kind!r}")
    table = np.asarray(pe.table, float).ravel() if pe.kind == "table" else np.zeros(0)
    return {f"{member}_error_kind": kind, f"{member}_error_table": b.doubles(table),
            f"{member}_error_n": len(table), f"{member}_error_e": float(pe.e),
            f"{member}_error_phase": float(pe.phase)}


# The housing's elements live in coupling.modal_housing (downstream of rotor): they are
# recognised by name and checked by their attributes, without importing coupling.
def _is(obj, module: str, name: str) -> bool:
    t = type(obj)
    return t.__name__ == name and t.__module__ == module


def _element_record(e, b: _Builder, who: str, exact: bool = False):
    if type(e) is GearImpact:
        pair = e.pair
        pitch = {**_pitch(pair.error_p, b, f"gear {e.name}", "pinion"),
                 **_pitch(pair.error_g, b, f"gear {e.name}", "gear")}
        return b.element("gear", pen_forward=b.row(e.pen_rows[0]),
                         pen_reverse=b.row(e.pen_rows[1]), force_forward=b.row(e.force_rows[0]),
                         force_reverse=b.row(e.force_rows[1]), w_S=b.row(e.w_S),
                         w_theta_p=b.row(e.w_theta_p), w_theta_g=b.row(e.w_theta_g), **pitch,
                         k=float(e.k), c=float(e.c), B0=float(e.B0), sigma_g=float(e.sigma_g))
    if type(e) is _BilinearAxial:
        br = e.bearing
        if br.a is None:
            raise NativeUnsupported(f"bearing {br.name}: a bilinear axial law without a knee")
        return b.element("bilinear", wa=b.row(e.wa), w2=b.row(e.w2), w3=b.row(e.w3),
                         dk=float(e.dk), knee=float(e.knee), **_bearing_law(br))
    if type(e) is _QuadraticLoss:
        return b.element("quadratic_loss", w=b.row(e.w), c=float(e.c))
    if type(e) is _MotorTorque:
        return b.element("motor", w=b.row(e.w), **_motor_fields(b, e.motor))
    if type(e) is _Unbalance:
        return b.element("unbalance", w_theta=b.row(e.w_theta), w2=b.row(e.w2),
                         w3=b.row(e.w3), me=float(e.me), phase=float(e.phase))
    if type(e) is Gyroscopic:
        ptr, col, val = _csr(e.G)
        speed = np.asarray(e.speed_dofs, int).ravel()
        if speed.size == 0:
            raise NativeUnsupported(f"{e.name}: no speed DOFs")
        dense = b.doubles(np.asarray(e.G, float)) if exact else 0
        return b.element("gyroscopic", g_ptr=b.ints(ptr), g_col=b.ints(col),
                         g_val=b.doubles(val), speed=b.ints(speed), n_speed=speed.size,
                         g_dense=dense)
    if _is(e, "coupling.modal_housing", "MotorReaction"):
        return b.element("motor_reaction", w=b.row(e.w), u=b.row(e.u),
                         **_motor_fields(b, e.motor))
    raise NativeUnsupported(f"{who}: element {getattr(e, 'name', '')!r} of type "
                            f"{type(e).__name__} is not in the native kernel")


def _bearing_law(br: Bearing) -> dict:
    """The bearing law's fields (a = 0 when None: then no knee)."""
    return dict(has_knee=int(br.a is not None), k1=float(br.k1), k2=float(br.k_axial_2),
                a=float(br.a or 0.0), c_a=float(br.c_a), k_r=float(br.k_r), c_r=float(br.c_r))


def _bearing_names(name):
    return [f"bearing_{name}_axial_N", f"bearing_{name}_radial2_N",
            f"bearing_{name}_radial3_N", f"bearing_{name}_axial_e_m"]


def _element_signal_names(e) -> list[str]:
    if type(e) is GearImpact:
        n = e.name
        return [f"{n}_S_m", f"{n}_backlash_forward_m", f"{n}_backlash_reverse_m",
                f"{n}_impact_force_N", f"{n}_damping_force_N", f"{n}_contact_state",
                f"{n}_pinion_accel_rad_per_s2", f"{n}_gear_accel_rad_per_s2"]
    if type(e) is _BilinearAxial:
        return _bearing_names(e.name)
    if type(e) is _QuadraticLoss:
        return [f"loss_{e.name}_torque_Nm"]
    if type(e) is _MotorTorque:
        return ["motor_torque_Nm"]
    return []

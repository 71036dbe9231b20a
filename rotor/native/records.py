"""The records of the model's elements and signals, as the kernel reads them (see
rotor/native/__init__.py)."""
from __future__ import annotations

import inspect

import numpy as np

from ..elements import (Bearing, Gyroscopic, _BilinearAxial, _MotorTorque, _QuadraticLoss,
                        _Unbalance, linear_motor_law, table_motor_law)
from ..gear import GearImpact
from .library import (BILINEAR, GEAR, GYRO, MOTOR, MOTOR_REACTION, ND, NI, PITCH_KINDS, QUADLOSS,
                      UNBALANCE, NativeUnsupported)


# ----------------------------------------------------------------------- serialisation
class _Builder:
    """Collects the sparse rows, pools and records of a spec."""

    def __init__(self, n: int):
        self.n = n
        self.row_ptr, self.row_idx, self.row_val = [0], [], []
        self.ipool: list[np.ndarray] = []
        self.dpool: list[np.ndarray] = []
        self._ni = self._nd = 0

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

    def dense_rows(self) -> np.ndarray:
        out = np.zeros((len(self.row_ptr) - 1, self.n))
        for r in range(len(self.row_ptr) - 1):
            a, b = self.row_ptr[r], self.row_ptr[r + 1]
            out[r, self.row_idx[a:b]] = self.row_val[a:b]
        return out


def _record(ints=(), doubles=()):
    i = np.zeros(NI, np.int32)
    d = np.zeros(ND, float)
    i[:len(ints)] = ints
    d[:len(doubles)] = doubles
    return i, d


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


def _motor_record(b: _Builder, motor, torsion_row, kind, extra_row=-1):
    if type(motor).__name__ != "Motor":
        raise NativeUnsupported(f"motor of type {type(motor).__name__}")
    law, T_s, omega_0, speeds, torques = _motor_law(motor)
    off = b.doubles(np.concatenate([speeds, torques]))
    return _record([kind, b.row(torsion_row), law, off, len(speeds), int(bool(motor.pulsating)),
                    extra_row],
                   [T_s, omega_0, float(motor.f_mains), float(motor.t_on)])


def _pitch(pe, b: _Builder, who: str):
    kind = PITCH_KINDS.get(pe.kind)
    if kind is None:
        raise NativeUnsupported(f"{who}: pitch error kind {pe.kind!r}")
    table = np.asarray(pe.table, float).ravel() if pe.kind == "table" else np.zeros(0)
    return [kind, b.doubles(table), len(table)], [float(pe.e), float(pe.phase)]


# The housing's elements live in coupling.modal_housing (downstream of rotor): they are
# recognised by name and checked by their attributes, without importing coupling.
def _is(obj, module: str, name: str) -> bool:
    t = type(obj)
    return t.__name__ == name and t.__module__ == module


def _element_record(e, b: _Builder, who: str, exact: bool = False):
    if type(e) is GearImpact:
        pair = e.pair
        pi, pd = _pitch(pair.error_p, b, f"gear {e.name}")
        gi, gd = _pitch(pair.error_g, b, f"gear {e.name}")
        rows = [b.row(w) for w in (e.pen_rows[0], e.pen_rows[1], e.force_rows[0],
                                   e.force_rows[1], e.w_S, e.w_theta_p, e.w_theta_g)]
        return _record([GEAR, *rows, *pi, *gi],
                       [float(e.k), float(e.c), float(e.B0), float(e.sigma_g), *pd, *gd])
    if type(e) is _BilinearAxial:
        br = e.bearing
        if br.a is None:
            raise NativeUnsupported(f"bearing {br.name}: a bilinear axial law without a knee")
        return _record([BILINEAR, b.row(e.wa), b.row(e.w2), b.row(e.w3), 1],
                       [float(e.dk), float(e.knee), *_bearing_params(br)])
    if type(e) is _QuadraticLoss:
        return _record([QUADLOSS, b.row(e.w)], [float(e.c)])
    if type(e) is _MotorTorque:
        return _motor_record(b, e.motor, e.w, MOTOR)
    if type(e) is _Unbalance:
        return _record([UNBALANCE, b.row(e.w_theta), b.row(e.w2), b.row(e.w3)],
                       [float(e.me), float(e.phase)])
    if type(e) is Gyroscopic:
        ptr, col, val = _csr(e.G)
        speed = np.asarray(e.speed_dofs, int).ravel()
        if speed.size == 0:
            raise NativeUnsupported(f"{e.name}: no speed DOFs")
        dense = b.doubles(np.asarray(e.G, float)) if exact else 0
        return _record([GYRO, b.ints(ptr), b.ints(col), b.doubles(val), b.ints(speed),
                        speed.size, dense])
    if _is(e, "coupling.modal_housing", "MotorReaction"):
        return _motor_record(b, e.motor, e.w, MOTOR_REACTION, b.row(e.u))
    raise NativeUnsupported(f"{who}: element {getattr(e, 'name', '')!r} of type "
                            f"{type(e).__name__} is not in the native kernel")


def _bearing_params(br: Bearing):
    """k1, k2, a, c_a, k_r, c_r (a = 0 when None: then no knee)."""
    return [float(br.k1), float(br.k_axial_2), float(br.a or 0.0), float(br.c_a),
            float(br.k_r), float(br.c_r)]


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

"""The native engine: a built RotorModel serialised into plain arrays and run by the
compiled kernel (rotor/kernel, built by CMake into ``build/libgears_kernel.so``), which
runs the whole Newmark time loop with no Python call per step.

The kernel is a transcription of the Python reference (rotor/integrators/base.py
``integrate`` and newmark.py ``NewmarkStepper``, the force laws of rotor/elements.py,
rotor/gear.py and the housing's motor reaction, the Recorder of coupling/results.py); the
Python engine stays the reference and the two agree to round-off.

What the kernel runs (anything else raises :class:`NativeUnsupported`, whose message names
the element or scheme, so that the caller falls back to Python and says why):

- scheme ``newmark`` (average acceleration, the rtol / max_iterations / max_halvings of
  the scene), with the condensed housing (its modal coordinates are just more linear DOFs
  of M, C, K); not ``newmark-events``, ``generalized-alpha``, ``bathe``, nor the
  partitioned couplings ``fixed-point`` and ``aitken``;
- nonlinear elements: gear impact (pitch errors none / paper / sinusoid / table, the
  no-pull clamp), bilinear axial bearings, quadratic losses, the motor (linear or table
  law, pulsation, switch-on time), the motor's reaction on the housing, disk unbalance,
  gyroscopic terms; linear bearings, disks, linear losses and the housing are in M, C, K;
- recording: exactly the Recorder's signals (same names, same order) every
  ``sample_interval`` [s] and the whole q every ``state_interval`` [s], into preallocated
  arrays.

Linear algebra: M and C, K are CSR. The solver ``woodbury`` factors, once per dt, a base
matrix (the rotor's band and the housing's diagonal, an envelope LU) and adds every
bearing-to-housing coupling and every active contact or knee as a rank-one term
(Sherman-Morrison-Woodbury), so that a discrete state costs a capacitance matrix of a few
rows; ``dense`` factors the whole K_eff per state with LAPACK, as the Python stepper does.
``auto`` takes ``woodbury`` when the split is clean and cheaper. Each Woodbury
factorization is checked against K_eff and falls back to dense when not accurate.

``exact=True`` (the engine 'native-exact') evaluates with numpy's own arithmetic: BLAS
ddot and dgemv on the dense rows and matrices wherever numpy calls them, and the dense LU.
The run is then the Python engine's bit for bit on the same machine and BLAS (states,
iteration counts, energy audit), at O(n^2) per iteration. The fast mode agrees to
round-off; where the reference's convergence test is decided by round-off (a residual
entry at its round-off floor decides the correction test), it may take one iteration more
or less at that step, as the Python engine itself does with its matrices in another
memory order (tests/test_native.py).
"""
from __future__ import annotations

import ctypes
import inspect
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from .elements import (Bearing, Gyroscopic, _BearingSignals, _BilinearAxial,
                       _MotorTorque, _QuadraticLoss, _Unbalance, linear_motor_law,
                       table_motor_law)
from .gear import GearImpact
from .integrators.base import ENERGY_GAIN_LIMIT, IntegrationError, RunStats, initial_state

LIBRARY = "libgears_kernel.so"
ROOT = Path(__file__).resolve().parents[1]
# every file of rotor/kernel, in CMakeLists.txt's order (GEARS_KERNEL_SOURCES)
SOURCES = tuple(f"rotor/kernel/{f}" for f in (
    "abi.cpp", "elements.cpp", "elements.h", "gears_kernel.h", "linalg.cpp", "linalg.h",
    "numeric.h", "recorder.cpp", "run.h", "step.cpp"))
NI, ND = 24, 16            # record sizes, as GK_NI, GK_ND in gears_kernel.h
ABI_VERSION = 6

# element and signal kinds (gears_kernel.h)
UNBALANCE, BILINEAR, QUADLOSS, MOTOR, MOTOR_REACTION, GYRO, GEAR = 1, 2, 3, 4, 5, 6, 7
SIG_TIME, SIG_MEAN_V, SIG_ELEMENT, SIG_BEARING, SIG_ROW, SIG_ITER = 1, 2, 3, 4, 5, 6
PITCH_KINDS = {"none": 0, "paper": 1, "sinusoid": 2, "table": 3}
QUANTITIES = {"displacement": 0, "velocity": 1, "acceleration": 2}


class NativeUnsupported(Exception):
    """The native kernel cannot run this model, scheme or run (the message says why)."""


class NativeUnavailable(NativeUnsupported):
    """The native kernel is not built (or is out of date)."""


# ------------------------------------------------------------------------- the library
class GkSpec(ctypes.Structure):
    _fields_ = [("abi_version", ctypes.c_int32), ("n", ctypes.c_int32),
                ("m_ptr", ctypes.c_void_p), ("m_col", ctypes.c_void_p),
                ("m_val", ctypes.c_void_p),
                ("ck_ptr", ctypes.c_void_p), ("ck_col", ctypes.c_void_p),
                ("c_val", ctypes.c_void_p), ("k_val", ctypes.c_void_p),
                ("rs_ptr", ctypes.c_void_p), ("rs_col", ctypes.c_void_p),
                ("rsc_val", ctypes.c_void_p), ("rsk_val", ctypes.c_void_p),
                ("n_groups", ctypes.c_int32), ("group", ctypes.c_void_p),
                ("n_rows", ctypes.c_int32), ("row_ptr", ctypes.c_void_p),
                ("row_idx", ctypes.c_void_p), ("row_val", ctypes.c_void_p),
                ("ipool", ctypes.c_void_p), ("dpool", ctypes.c_void_p),
                ("n_nl", ctypes.c_int32), ("nl_i", ctypes.c_void_p), ("nl_d", ctypes.c_void_p),
                ("n_sig_ops", ctypes.c_int32), ("sig_i", ctypes.c_void_p),
                ("sig_d", ctypes.c_void_p), ("n_signals", ctypes.c_int32),
                ("beta", ctypes.c_double), ("gamma", ctypes.c_double), ("rtol", ctypes.c_double),
                ("max_iterations", ctypes.c_int32), ("max_halvings", ctypes.c_int32),
                ("energy_gain_limit", ctypes.c_double),
                ("t0", ctypes.c_double), ("dt", ctypes.c_double), ("t_end", ctypes.c_double),
                ("last_h", ctypes.c_double), ("n_steps", ctypes.c_int64),
                ("q0", ctypes.c_void_p), ("v0", ctypes.c_void_p), ("a0", ctypes.c_void_p),
                ("fn0", ctypes.c_void_p),
                ("sample_interval", ctypes.c_double), ("state_interval", ctypes.c_double),
                ("sig_cap", ctypes.c_int64), ("state_cap", ctypes.c_int64),
                ("sig_out", ctypes.c_void_p), ("state_t_out", ctypes.c_void_p),
                ("state_q_out", ctypes.c_void_p),
                ("solver", ctypes.c_int32),
                ("b_perm", ctypes.c_void_p),
                ("b_ptr", ctypes.c_void_p), ("b_col", ctypes.c_void_p),
                ("bk_val", ctypes.c_void_p), ("bc_val", ctypes.c_void_p),
                ("bm_val", ctypes.c_void_p),
                ("n_perm", ctypes.c_int32), ("perm_i", ctypes.c_void_p),
                ("perm_d", ctypes.c_void_p),
                ("cache_limit", ctypes.c_int32),
                ("exact", ctypes.c_int32),
                ("dense_m", ctypes.c_void_p), ("dense_c", ctypes.c_void_p),
                ("dense_k", ctypes.c_void_p), ("dense_am", ctypes.c_void_p),
                ("dense_ac", ctypes.c_void_p), ("dense_ak", ctypes.c_void_p),
                ("dense_rows", ctypes.c_void_p)]


class GkStatus(ctypes.Structure):
    _fields_ = [("state", ctypes.c_int32), ("max_iterations", ctypes.c_int32),
                ("steps", ctypes.c_int64), ("n_samples", ctypes.c_int64),
                ("n_states", ctypes.c_int64), ("t", ctypes.c_double),
                ("iterations", ctypes.c_int64), ("halvings", ctypes.c_int64),
                ("factorizations", ctypes.c_int64),
                ("energy_residual_J", ctypes.c_double),
                ("energy_residual_max_J", ctypes.c_double),
                ("energy_scale_J", ctypes.c_double),
                ("fail_kind", ctypes.c_int32), ("why_kind", ctypes.c_int32),
                ("fail_depth", ctypes.c_int32), ("dense_fallbacks", ctypes.c_int32),
                ("fail_t", ctypes.c_double), ("fail_dt", ctypes.c_double),
                ("why_t1", ctypes.c_double), ("why_dt", ctypes.c_double),
                ("fail_E", ctypes.c_double), ("fail_gain", ctypes.c_double),
                ("wall_s", ctypes.c_double)]


_LIB = None


def library_path() -> Path:
    """Where the kernel is looked for: $GEARS_KERNEL_LIB, else build/ of this clone, else
    next to this module (where a regular `pip install` puts it, see setup.py)."""
    env = os.environ.get("GEARS_KERNEL_LIB")
    if env:
        return Path(env)
    here = ROOT / "build" / LIBRARY
    installed = Path(__file__).resolve().parent / LIBRARY
    return here if here.exists() or not installed.exists() else installed


def load():
    """The kernel library (ctypes), or :class:`NativeUnavailable` saying why not."""
    global _LIB
    path = library_path()
    if _LIB is not None and _LIB[0] == path:
        return _LIB[1]
    if not path.is_file():
        raise NativeUnavailable(f"the native kernel is not built ({path} is missing; "
                                "./gears builds it with CMake, or run "
                                "`cmake -S . -B build && cmake --build build`)")
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        raise NativeUnavailable(f"the native kernel {path} does not load ({exc})") from None
    for name, res, args in (("gk_abi_version", ctypes.c_int32, []),
                            ("gk_spec_size", ctypes.c_int32, []),
                            ("gk_status_size", ctypes.c_int32, []),
                            ("gk_source_hash", ctypes.c_char_p, []),
                            ("gk_create", ctypes.c_void_p,
                             [ctypes.POINTER(GkSpec), ctypes.c_char_p, ctypes.c_int32]),
                            ("gk_run", ctypes.c_int32,
                             [ctypes.c_void_p, ctypes.c_double, ctypes.POINTER(GkStatus)]),
                            ("gk_destroy", None, [ctypes.c_void_p])):
        try:
            fn = getattr(lib, name)
        except AttributeError:
            raise NativeUnavailable(f"the native kernel {path} is out of date (no {name}); "
                                    "rebuild it (./gears or cmake --build build)") from None
        fn.restype, fn.argtypes = res, args
    if (lib.gk_abi_version() != ABI_VERSION or lib.gk_spec_size() != ctypes.sizeof(GkSpec)
            or lib.gk_status_size() != ctypes.sizeof(GkStatus)):
        raise NativeUnavailable(f"the native kernel {path} does not match rotor/native.py "
                                "(another ABI); rebuild it (./gears or cmake --build build)")
    built, here = lib.gk_source_hash().decode(), source_hash()
    if built and here and built != here:
        raise NativeUnavailable(f"the native kernel {path} was built from other sources than "
                                "rotor/kernel's (out of date); rebuild it (./gears or cmake "
                                "--build build)")
    _LIB = (path, lib)
    return lib


def source_hash() -> str:
    """The hash CMakeLists.txt embeds for the kernel's sources here ("" if absent)."""
    import hashlib

    try:
        parts = [hashlib.sha1((ROOT / s).read_bytes()).hexdigest() for s in SOURCES]
    except OSError:
        return ""
    return hashlib.sha1("".join(parts).encode()).hexdigest()


def available() -> tuple[bool, str]:
    """(True, "") when the kernel loads, else (False, the reason)."""
    try:
        load()
        return True, ""
    except NativeUnavailable as exc:
        return False, str(exc)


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


def _csr_union(mats, keep=None):
    """CSR of several same-shape matrices on the union of their patterns (or ``keep``)."""
    mask = keep if keep is not None else np.any([np.asarray(A) != 0.0 for A in mats], axis=0)
    ptr, col = [0], []
    vals = [[] for _ in mats]
    for i in range(mask.shape[0]):
        j = np.flatnonzero(mask[i])
        col.extend(j.tolist())
        for v, A in zip(vals, mats):
            v.append(np.asarray(A)[i, j])
        ptr.append(len(col))
    return (np.asarray(ptr, np.int32), np.asarray(col, np.int32),
            *[np.concatenate(v) if v else np.zeros(0) for v in vals])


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


def _groups(names) -> np.ndarray:
    """The DOF groups of NewmarkStepper: translations, bending, torsion, the rest."""
    kind = np.array([n.rsplit(".", 1)[-1] for n in names])
    translations = np.isin(kind, ("u", "v", "w"))
    bending = np.isin(kind, ("theta_y", "theta_z"))
    torsion = kind == "theta_x"
    groups = [g for g in (translations, bending, torsion,
                          ~(translations | bending | torsion)) if g.any()]
    out = np.full(len(names), -1, np.int32)
    for i, g in enumerate(groups):
        out[g] = i
    return out


def _split_base(model, dt: float, beta: float, gamma: float, force: bool = False):
    """The Woodbury split of K_eff = K + cC C + cM M: a base (every linear term but the
    bearings that sit in a housing seat) and the housed bearings' rank-one terms
    (u, w, k, c). Returns (base pattern mask, K_b, C_b, M, terms) or None when the base
    would not be cheaper than the dense matrix (unless ``force``). K_b and C_b are exact
    (what is left of the housed bearings' entries is cancellation residue, set to zero):
    the residual uses them; the factorization uses them on the pattern ``keep``."""
    lay = model.layout
    K_b = np.array(model.K, float)
    C_b = np.array(model.C, float)
    M = np.asarray(model.M, float)
    sizeK = np.abs(model.K).copy()
    sizeC = np.abs(model.C).copy()
    terms = []
    if not lay.torsion_only:
        for br in model.elements:
            if not isinstance(br, Bearing) or br.seat not in lay.seat_rows:
                continue
            wa, w2, w3 = br.rows(lay)
            for w, k, c in ((wa, br.k1, br.c_a), (w2, br.k_r, br.c_r), (w3, br.k_r, br.c_r)):
                if k == 0.0 and c == 0.0:
                    continue
                outer = np.outer(w, w)
                K_b -= k * outer
                C_b -= c * outer
                sizeK += abs(k) * np.abs(outer)
                sizeC += abs(c) * np.abs(outer)
                terms.append((w, w, float(k), float(c)))
    # What is left of a housed bearing's entries is cancellation residue.
    K_b[np.abs(K_b) <= 1e-13 * sizeK] = 0.0
    C_b[np.abs(C_b) <= 1e-13 * sizeC] = 0.0
    cC, cM = gamma / (beta * dt), 1.0 / (beta * dt * dt)
    A = np.abs(K_b) + cC * np.abs(C_b) + cM * np.abs(M)
    d = np.sqrt(np.diag(A))
    # Entries below 1e-14 of the diagonal scale change the factors at round-off level only
    # (such as the 1e-17 torsion parts of a disk's diametral rows on a skew shaft).
    keep = A > 1e-14 * np.outer(d, d)
    np.fill_diagonal(keep, True)
    n = model.n
    i, j = np.nonzero(keep)
    start = np.arange(n)
    np.minimum.at(start, np.maximum(i, j), np.minimum(i, j))
    envelope = int(np.sum(np.arange(n) - start))
    n_slots = len(terms) + sum(2 if type(e) is GearImpact else 1 for e in model.nonlinear
                               if type(e) in (GearImpact, _BilinearAxial))
    cost = 4 * envelope + 4 * n + 2 * n * n_slots
    if cost > 0.8 * n * n and not force:
        return None
    return keep, K_b, C_b, M, terms


@dataclass
class Plan:
    """A model serialised for the kernel; ``run`` integrates it."""

    model: object
    arrays: dict
    names: list
    n_nl: int
    n_sig_ops: int
    solver: str
    n_perm: int
    beta: float
    gamma: float
    rtol: float
    max_iterations: int

    def run(self, t_end: float, dt: float, max_halvings: int = 8, sample_interval: float = 0.0,
            state_interval: float = 0.0, q0=None, v0=None, t0: float = 0.0,
            progress: Optional[Callable] = None, progress_every_s: float = 2.0):
        return _run(self, t_end, dt, max_halvings, sample_interval, state_interval, q0, v0,
                    t0, progress, progress_every_s)


def prepare(model, scheme: str = "newmark", coupling: Optional[str] = None, probes=(),
            rtol: float = 1e-8, max_iterations: int = 30, beta: float = 0.25,
            gamma: float = 0.5, dt: Optional[float] = None, solver: str = "auto",
            exact: bool = False) -> Plan:
    """Serialise ``model`` for the kernel, or raise :class:`NativeUnsupported` naming what
    the kernel does not implement. ``probes`` are the Recorder's (name, row, quantity);
    ``dt`` [s] (the nominal step) only helps choose the solver.

    ``exact``: evaluate with numpy's own arithmetic (BLAS ddot and dgemv on dense rows and
    matrices, the dense LU per state), so that the run is bit for bit the Python engine's
    on this machine and BLAS; slower (O(n^2) per iteration), for verification."""
    if scheme != "newmark":
        raise NativeUnsupported(f"scheme {scheme!r} is Python-only (the native kernel runs "
                                "'newmark')")
    if coupling not in (None, "condensed"):
        raise NativeUnsupported(f"housing.coupling = {coupling!r} is Python-only (the native "
                                "kernel runs the condensed coupling)")
    if solver not in ("auto", "dense", "woodbury"):
        raise ValueError(f"solver {solver!r}: expected 'auto', 'dense' or 'woodbury'")
    load()
    n = model.n
    M, C, K = (np.asarray(getattr(model, x), float) for x in ("M", "C", "K"))
    for name, A in (("M", M), ("C", C), ("K", K)):
        if A.shape != (n, n) or not np.all(np.isfinite(A)):
            raise NativeUnsupported(f"the model's {name} is not a finite {n} x {n} matrix")
    b = _Builder(n)
    nl_i, nl_d = [], []
    index = {}
    for k, e in enumerate(model.nonlinear):
        i, d = _element_record(e, b, f"nonlinear element {k}", exact)
        nl_i.append(i)
        nl_d.append(d)
        index[id(e)] = k
    # The Recorder's signals, in its order.
    names = ["time_s"]
    sig = [_record([SIG_TIME])]
    for shaft in model.layout.shafts:
        idx = model.layout.shaft_torsion_indices(shaft)
        names.append(f"speed_{shaft}_rad_per_s")
        sig.append(_record([SIG_MEAN_V, b.ints(idx), len(idx)]))
    for e in model.reporters:
        if id(e) in index and _element_signal_names(e):
            names += _element_signal_names(e)
            sig.append(_record([SIG_ELEMENT, index[id(e)]]))
        elif type(e) is _BearingSignals:
            br = e.bearing
            names += _bearing_names(e.name)
            sig.append(_record([SIG_BEARING, b.row(e.wa), b.row(e.w2), b.row(e.w3),
                                int(br.a is not None)], [0.0, 0.0, *_bearing_params(br)]))
        elif _is(e, "coupling.modal_housing", "HousingSensors"):
            phi = np.asarray(e.phi, float)
            for s, sensor in enumerate(e.sensors):
                for d, axis in enumerate("xyz"):
                    w = np.zeros(n)
                    w[np.asarray(e.idx)] = phi[s, d]
                    names.append(f"housing_{sensor}_accel_{axis}_m_per_s2")
                    sig.append(_record([SIG_ROW, b.row(w), QUANTITIES["acceleration"]]))
        else:
            raise NativeUnsupported(f"reporter {getattr(e, 'name', '')!r} of type "
                                    f"{type(e).__name__} is not in the native kernel")
    for name, w, quantity in probes:
        if quantity not in QUANTITIES:
            raise NativeUnsupported(f"probe {name}: quantity {quantity!r}")
        names.append(name)
        sig.append(_record([SIG_ROW, b.row(w), QUANTITIES[quantity]]))
    names.append("iterations")
    sig.append(_record([SIG_ITER]))
    if len(set(names)) != len(names):
        dup = sorted({x for x in names if names.count(x) > 1})
        raise NativeUnsupported(f"signals recorded twice: {', '.join(dup)}")
    # The Python Recorder's names must be these (one evaluation at rest checks it).
    zero = np.zeros(n)
    py_names = (["time_s"] + [f"speed_{s}_rad_per_s" for s in model.layout.shafts]
                + list(model.signals(0.0, zero, zero, zero)) + [p[0] for p in probes]
                + ["iterations"])
    if py_names != names:
        raise NativeUnsupported("the model's signals are not the ones the native kernel "
                                f"records ({sorted(set(py_names) ^ set(names))})")
    m_ptr, m_col, m_val = _csr(M)
    ck_ptr, ck_col, c_val, k_val = _csr_union([C, K])
    arrays = dict(m_ptr=m_ptr, m_col=m_col, m_val=m_val, ck_ptr=ck_ptr, ck_col=ck_col,
                  c_val=c_val, k_val=k_val, rs_ptr=ck_ptr, rs_col=ck_col, rsc_val=c_val,
                  rsk_val=k_val, group=_groups(model.dof_names))
    chosen, n_perm = "dense", 0
    split = None
    if exact and solver == "woodbury":
        raise ValueError("the exact mode uses the dense solver")
    if solver in ("auto", "woodbury") and not exact:
        split = _split_base(model, dt or 1e-5, beta, gamma, force=solver == "woodbury")
    if split is not None:
        keep, K_b, C_b, M_b, terms = split
        # The base factors in reverse Cuthill-McKee order: the beam's axial and two bending
        # chains and the torsion chains come apart, each a narrow band.
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import reverse_cuthill_mckee

        perm = np.asarray(reverse_cuthill_mckee(csr_matrix(keep), symmetric_mode=True),
                          np.int32)
        ix = np.ix_(perm, perm)
        b_ptr, b_col, bk, bc, bm = _csr_union([K_b[ix], C_b[ix], M_b[ix]], keep[ix])
        arrays["b_perm"] = perm
        rs_ptr, rs_col, rsc, rsk = _csr_union([C_b, K_b])
        arrays.update(rs_ptr=rs_ptr, rs_col=rs_col, rsc_val=rsc, rsk_val=rsk)
        perm_i = np.array([[b.row(u), b.row(w)] for u, w, _, _ in terms], np.int32).reshape(-1, 2)
        perm_d = np.array([[k, c] for _, _, k, c in terms], float).reshape(-1, 2)
        arrays.update(b_ptr=b_ptr, b_col=b_col, bk_val=bk, bc_val=bc, bm_val=bm,
                      perm_i=perm_i, perm_d=perm_d)
        chosen, n_perm = "woodbury", len(terms)
    arrays.update(row_ptr=np.asarray(b.row_ptr, np.int32),
                  row_idx=np.asarray(b.row_idx, np.int32),
                  row_val=np.asarray(b.row_val, float),
                  ipool=np.concatenate(b.ipool + [np.zeros(1, np.int32)]),
                  dpool=np.concatenate(b.dpool + [np.zeros(1)]),
                  nl_i=np.asarray(nl_i or [np.zeros(NI, np.int32)], np.int32),
                  nl_d=np.asarray(nl_d or [np.zeros(ND)], float),
                  sig_i=np.asarray([s[0] for s in sig], np.int32),
                  sig_d=np.asarray([s[1] for s in sig], float))
    if exact:
        arrays.update(dense_m=np.ascontiguousarray(M), dense_c=np.ascontiguousarray(C),
                      dense_k=np.ascontiguousarray(K), dense_am=np.abs(M), dense_ac=np.abs(C),
                      dense_ak=np.abs(K), dense_rows=b.dense_rows())
        chosen = "exact"
    # The kernel reads raw pointers: every array C-contiguous (a reversed view is not).
    arrays = {k: np.ascontiguousarray(v) for k, v in arrays.items()}
    return Plan(model, arrays, names, len(nl_i), len(sig), chosen, n_perm, beta, gamma, rtol,
                max_iterations)


# ------------------------------------------------------------------------------ the run
@dataclass
class Recording:
    """What the kernel recorded: ``columns`` (signal name -> 1D array, as the Recorder's)
    and ``states`` ({"time_s", "q"} every state interval, or empty)."""

    columns: dict
    states: dict


def _capacity(n_calls: int, span: float, interval: float, t_end: float) -> int:
    """Most samples a run of n_calls recorder calls can take at ``interval`` [s]: samples
    are at least interval - 1e-12 max(1, t) apart (coupling.results._due)."""
    if interval <= 0.0:
        return n_calls
    gap = interval - 1e-12 * max(1.0, abs(t_end))
    if gap <= 0.0:
        return n_calls
    return int(min(n_calls, math.floor(span / gap) + 2))


def _ptr(a):
    return a.ctypes.data if a is not None else None


def _run(plan: Plan, t_end, dt, max_halvings, sample_interval, state_interval, q0, v0, t0,
         progress, progress_every_s):
    lib = load()
    model = plan.model
    n = model.n
    if q0 is None or v0 is None:
        q0, v0 = model.initial_state()
    s0 = initial_state(model, t0, q0, v0)
    n_steps = int(math.floor((t_end - t0) / dt * (1 + 1e-12)))
    last_h = t_end - (t0 + n_steps * dt)
    last_h = last_h if last_h > 1e-9 * dt else 0.0
    n_calls = n_steps + (1 if last_h > 0 else 0) + 1
    span = t_end - t0
    sig_cap = _capacity(n_calls, span, sample_interval, t_end)
    state_cap = _capacity(n_calls, span, state_interval, t_end) if state_interval > 0 else 0
    n_sig = len(plan.names)
    sig_out = np.zeros((n_sig, sig_cap))      # one contiguous row per signal
    state_t = np.zeros(max(state_cap, 1))
    state_q = np.zeros((max(state_cap, 1), n))
    A = plan.arrays
    init = {k: np.ascontiguousarray(x, float) for k, x in
            (("q0", s0.q), ("v0", s0.v), ("a0", s0.a), ("fn0", s0.f_n))}
    spec = GkSpec(abi_version=ABI_VERSION, n=n,
                  m_ptr=_ptr(A["m_ptr"]), m_col=_ptr(A["m_col"]), m_val=_ptr(A["m_val"]),
                  ck_ptr=_ptr(A["ck_ptr"]), ck_col=_ptr(A["ck_col"]),
                  c_val=_ptr(A["c_val"]), k_val=_ptr(A["k_val"]),
                  rs_ptr=_ptr(A["rs_ptr"]), rs_col=_ptr(A["rs_col"]),
                  rsc_val=_ptr(A["rsc_val"]), rsk_val=_ptr(A["rsk_val"]),
                  n_groups=int(A["group"].max()) + 1, group=_ptr(A["group"]),
                  n_rows=len(A["row_ptr"]) - 1, row_ptr=_ptr(A["row_ptr"]),
                  row_idx=_ptr(A["row_idx"]), row_val=_ptr(A["row_val"]),
                  ipool=_ptr(A["ipool"]), dpool=_ptr(A["dpool"]),
                  n_nl=plan.n_nl, nl_i=_ptr(A["nl_i"]), nl_d=_ptr(A["nl_d"]),
                  n_sig_ops=plan.n_sig_ops, sig_i=_ptr(A["sig_i"]), sig_d=_ptr(A["sig_d"]),
                  n_signals=n_sig, beta=plan.beta, gamma=plan.gamma, rtol=plan.rtol,
                  max_iterations=plan.max_iterations, max_halvings=int(max_halvings),
                  energy_gain_limit=float(ENERGY_GAIN_LIMIT),
                  t0=float(t0), dt=float(dt), t_end=float(t_end), last_h=float(last_h),
                  n_steps=n_steps, q0=_ptr(init["q0"]), v0=_ptr(init["v0"]),
                  a0=_ptr(init["a0"]), fn0=_ptr(init["fn0"]),
                  sample_interval=float(sample_interval), state_interval=float(state_interval),
                  sig_cap=sig_cap, state_cap=state_cap, sig_out=_ptr(sig_out),
                  state_t_out=_ptr(state_t), state_q_out=_ptr(state_q),
                  solver=1 if plan.solver == "woodbury" else 0,
                  b_perm=_ptr(A.get("b_perm")),
                  b_ptr=_ptr(A.get("b_ptr")), b_col=_ptr(A.get("b_col")),
                  bk_val=_ptr(A.get("bk_val")), bc_val=_ptr(A.get("bc_val")),
                  bm_val=_ptr(A.get("bm_val")), n_perm=plan.n_perm,
                  perm_i=_ptr(A.get("perm_i")), perm_d=_ptr(A.get("perm_d")),
                  cache_limit=256, exact=int(plan.solver == "exact"),
                  dense_m=_ptr(A.get("dense_m")), dense_c=_ptr(A.get("dense_c")),
                  dense_k=_ptr(A.get("dense_k")), dense_am=_ptr(A.get("dense_am")),
                  dense_ac=_ptr(A.get("dense_ac")), dense_ak=_ptr(A.get("dense_ak")),
                  dense_rows=_ptr(A.get("dense_rows")))
    err = ctypes.create_string_buffer(512)
    handle = lib.gk_create(ctypes.byref(spec), err, len(err))
    if not handle:
        raise NativeUnsupported(f"the native kernel refused the model: {err.value.decode()}")
    status = GkStatus()
    stats = RunStats()
    wall0 = last_report = time.perf_counter()
    budget = max(0.05, min(progress_every_s, 0.5))
    try:
        while True:
            state = lib.gk_run(handle, budget, ctypes.byref(status))
            _fill_stats(stats, status)
            if state != 0:
                break
            now = time.perf_counter()
            if progress is not None and now - last_report > progress_every_s:
                last_report = now
                progress(status.t, stats)
    finally:
        stats.wall_time_s = time.perf_counter() - wall0
        lib.gk_destroy(handle)
    if status.state == 3:
        raise RuntimeError("the native kernel failed internally")
    ns, nq = int(status.n_samples), int(status.n_states)
    # Views of the kernel's buffers (no copies: the recording is the only memory a long run
    # grows by).
    columns = {name: sig_out[j, :ns] for j, name in enumerate(plan.names)}
    states = {} if nq == 0 else {"time_s": state_t[:nq], "q": state_q[:nq]}
    recording = Recording(columns, states)
    stats.extra["native_linear_solver"] = plan.solver
    if status.dense_fallbacks:
        stats.extra["native_dense_fallbacks"] = int(status.dense_fallbacks)
    if status.state == 2:
        exc = _failure(status, plan.max_iterations)
        stats.status, stats.message = "failed", str(exc)
        exc.stats = stats
        exc.recording = recording
        raise exc
    return recording, stats


def _fill_stats(stats: RunStats, st: GkStatus) -> None:
    stats.steps = int(st.steps)
    stats.iterations = int(st.iterations)
    stats.halvings = int(st.halvings)
    stats.factorizations = int(st.factorizations)
    stats.max_iterations = int(st.max_iterations)
    stats.energy_residual_J = float(st.energy_residual_J)
    stats.energy_residual_max_J = float(st.energy_residual_max_J)
    stats.energy_scale_J = float(st.energy_scale_J)
    stats.t_end = float(st.t)


def _failure(st: GkStatus, max_iterations: int) -> IntegrationError:
    """The IntegrationError integrate() raises for the same failure, word for word."""
    if st.fail_kind == 2:
        return IntegrationError(f"non-finite state at t = {st.fail_t:.6g} s", st.fail_t)
    if st.fail_kind == 3:
        return IntegrationError(f"non-finite energy at t = {st.fail_t:.6g} s (an element's "
                                "force or potential overflowed)", st.fail_t)
    if st.fail_kind == 4:
        return IntegrationError(
            f"numerically unstable at t = {st.fail_t:.6g} s: the mechanical energy "
            f"({st.fail_E:.3g} J) is {st.fail_gain:.3g} times what the initial state "
            "and the work put in can supply; the scheme is making energy (a stiff "
            "switch stepped over: use newmark-events or bathe, or a smaller dt)", st.fail_t)
    if st.why_kind == 1:
        why = f"non-finite unbalanced force at t = {st.why_t1:.9g} s"
    else:
        why = (f"no convergence in {max_iterations} iterations at "
               f"t = {st.why_t1:.9g} s (dt = {st.why_dt:.3g} s)")
    depth = st.fail_depth
    tried = (f"even at dt = {st.fail_dt:.3g} s after {depth} halvings" if depth
             else f"at dt = {st.fail_dt:.3g} s (halving is off)")
    return IntegrationError(f"the step from t = {st.fail_t:.9g} s did not converge {tried}: "
                            f"{why}", st.fail_t)


__all__ = ["NativeUnsupported", "NativeUnavailable", "Plan", "Recording", "available",
           "library_path", "load", "prepare"]

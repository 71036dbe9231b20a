"""The records of the model's elements and signals, as the kernel reads them (see
rotor/native/__init__.py).

The mirror: one ctypes Structure per record of rotor/kernel/gk_records.h, the same fields
in the same order (each record's first field is its kind code). ``mirror_mismatches``
compares it with the library's own description (``gk_record_fields``) when the library
loads; rotor/kernel/gk_records.h says what every field means, with its unit.
"""
from __future__ import annotations

import ctypes

import numpy as np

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


def mesh_function_fields(f: str) -> list:
    """GK_MESH_FUNCTION_FIELDS(F, f)."""
    return [(f"{f}_kind", I32), (f"{f}_table", I32), (f"{f}_n", I32), (f"{f}_mean", F64),
            (f"{f}_single", F64), (f"{f}_double", F64), (f"{f}_ratio", F64),
            (f"{f}_overlap", F64), (f"{f}_smoothing", F64)]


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
             ("force_reverse", I32), ("w_S", I32), ("w_theta_p", I32), ("w_theta_g", I32),
             ("law", I32)]
            + pitch_error_fields("pinion") + pitch_error_fields("gear")
            + [("k", F64), ("c", F64), ("alpha", F64), ("B0", F64), ("sigma_g", F64),
               ("teeth_p", I32), ("whine", I32)]
            + mesh_function_fields("stiffness") + mesh_function_fields("ste"),
            tangent_slots=2),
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
             "CONTACT_PAPER": 0, "CONTACT_HUNT_CROSSLEY": 1,
             "MESH_CONSTANT": 0, "MESH_CONTACT_RATIO": 1, "MESH_TABLE": 2, "MESH_HARMONICS": 3,
             "DISPLACEMENT": 0, "VELOCITY": 1, "ACCELERATION": 2}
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


# ----------------------------------------------------------------------- the builder
class KernelRecords:
    """What an element fills its kernel records through (its ``kernel_record(kernel)`` or
    ``kernel_signals(kernel)``, rotor/elements.py ``Nonlinear``): the sparse rows, the int
    and double pools and the records of one spec, and the names of the recorded signals.

    ``n`` is the model's DOF count, ``exact`` whether the run is the exact mode (which
    needs some data whole).
    """

    def __init__(self, n: int, exact: bool = False):
        self.n, self.exact = n, exact
        self.row_ptr, self.row_idx, self.row_val = [0], [], []
        self.ipool: list[np.ndarray] = []
        self.dpool: list[np.ndarray] = []
        self._ni = self._nd = 0
        self.records = bytearray()
        self.nl_at: list[int] = []       # the elements' records, in model order
        self.sig_at: list[int] = []      # the signal operations' records, in recorder order
        self.names: list[str] = []       # the recorded signals, in order
        self.element_signals: dict[int, list[str]] = {}   # element index -> its signals
        self.tangent_slots = 0           # the elements' rank-one tangent terms

    # -- data
    def row(self, w) -> int:
        """A sparse row (length n) of the spec; its index."""
        w = np.asarray(w, float).ravel()
        if w.shape != (self.n,):
            raise NativeUnsupported(f"a row of length {w.size}, expected {self.n}")
        idx = np.flatnonzero(w)
        self.row_idx.extend(idx.tolist())
        self.row_val.extend(w[idx].tolist())
        self.row_ptr.append(len(self.row_idx))
        return len(self.row_ptr) - 2

    def ints(self, values) -> int:
        """Values in the int pool; their offset."""
        a = np.asarray(values, np.int32).ravel()
        off, self._ni = self._ni, self._ni + a.size
        self.ipool.append(a)
        return off

    def doubles(self, values) -> int:
        """Values in the double pool (a matrix row-major); their offset."""
        a = np.asarray(values, float).ravel()
        off, self._nd = self._nd, self._nd + a.size
        self.dpool.append(a)
        return off

    def csr(self, A) -> tuple[int, int, int]:
        """A matrix in CSR: the pool offsets of its row pointers, columns and values."""
        ptr, col, val = _csr(A)
        return self.ints(ptr), self.ints(col), self.doubles(val)

    @staticmethod
    def code(name: str) -> int:
        """The kernel's code ``GK_<name>`` (GK_CONSTANTS of rotor/kernel/gk_records.h)."""
        return CONSTANTS[name]

    @staticmethod
    def unsupported(why: str) -> NativeUnsupported:
        """The refusal to raise when the kernel cannot run an element (``why`` names it)."""
        return NativeUnsupported(why)

    # -- records
    def element(self, record: str, /, signals=(), **fields) -> int:
        """Append the element record ``record`` (every field given by name) and the names of
        the signals the kernel records for it (``signals``' order); its element index."""
        cls = ELEMENTS[record]
        self.nl_at.append(self._append(cls, fields))
        index = len(self.nl_at) - 1
        self.element_signals[index] = list(signals)
        self.tangent_slots += cls.tangent_slots
        return index

    def signal(self, operation: str, names, /, **fields) -> None:
        """Append the signal operation ``sig_<operation>`` (every field given by name),
        which records the columns ``names``."""
        self.sig_at.append(self._append(SIGNALS["sig_" + operation], fields))
        self.names += list(names)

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
        """Every row whole (n_rows x n), for the exact mode."""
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

"""The kernel library: where it is, its C structs (GkSpec, GkStatus) and the checks
that it was built from rotor/kernel's sources for this ABI (see rotor/native/__init__.py)."""
from __future__ import annotations

import ctypes
import os
from pathlib import Path

LIBRARY = "libgears_kernel.so"
ROOT = Path(__file__).resolve().parents[2]
# every file of rotor/kernel, in CMakeLists.txt's order (GEARS_KERNEL_SOURCES)
SOURCES = tuple(f"rotor/kernel/{f}" for f in (
    "abi.cpp", "elements.cpp", "elements.h", "events.cpp", "events.h", "gears_kernel.h",
    "gk_records.h", "linalg.cpp", "linalg.h", "model.cpp", "model.h", "numeric.h",
    "partitioned.cpp", "partitioned.h", "recorder.cpp", "recorder.h", "run.cpp", "run.h",
    "solver.cpp", "solver.h", "step.cpp", "step.h"))
ABI_VERSION = 14           # GK_ABI_VERSION of gears_kernel.h
# enum gk_scheme of gears_kernel.h: the schemes the kernel runs, by their SCHEMES names
SCHEME_CODES = {"newmark": 0, "generalized-alpha": 1, "bathe": 2, "newmark-events": 3}
# enum gk_coupling: the partitioned exchanges (coupling/partitioned.py RELAXATIONS); the
# condensed coupling is one system (code 0)
COUPLING_CODES = {"fixed-point": 1, "aitken": 2}
# gk_status's newmark-events statistics: its fields are named as EventNewmarkStepper.stats'
# keys (the run statistics' extra, summary.json), in that order
EVENT_STATS = ("events", "event_location_substeps", "event_max_per_step",
               "event_limit_reached", "event_min_substep_clamps", "event_unconfirmed",
               "event_plain_pieces")
REBUILD = "rebuild it (./gears or cmake --build build)"


class NativeUnsupported(Exception):
    """The native kernel cannot run this model, scheme or run (the message says why)."""


class NativeUnavailable(NativeUnsupported):
    """The native kernel is not built (or is out of date)."""


# ------------------------------------------------------------------------- the library
class GkSpec(ctypes.Structure):
    """struct gk_spec of gears_kernel.h (its size is checked at load)."""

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
                ("records", ctypes.c_void_p), ("records_size", ctypes.c_int64),
                ("n_nl", ctypes.c_int32), ("nl_at", ctypes.c_void_p),
                ("n_sig_ops", ctypes.c_int32), ("sig_at", ctypes.c_void_p),
                ("n_signals", ctypes.c_int32),
                ("scheme", ctypes.c_int32),
                ("beta", ctypes.c_double), ("gamma", ctypes.c_double),
                ("rho_inf", ctypes.c_double), ("rtol", ctypes.c_double),
                ("max_iterations", ctypes.c_int32), ("max_halvings", ctypes.c_int32),
                ("energy_gain_limit", ctypes.c_double),
                ("event_max", ctypes.c_int32), ("event_samples", ctypes.c_int32),
                ("event_min_substep", ctypes.c_double), ("event_xtol", ctypes.c_double),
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
                ("dense_rows", ctypes.c_void_p),
                ("coupling", ctypes.c_int32), ("n_housing_dofs", ctypes.c_int32),
                ("n_seat_rows", ctypes.c_int32), ("max_interface_iterations", ctypes.c_int32),
                ("interface_rtol", ctypes.c_double), ("aitken_initial", ctypes.c_double),
                ("hb_m", ctypes.c_void_p), ("hb_c", ctypes.c_void_p), ("hb_k", ctypes.c_void_p),
                ("h_kx", ctypes.c_void_p), ("h_cx", ctypes.c_void_p),
                ("seat_s", ctypes.c_void_p), ("housing_dofs", ctypes.c_void_p)]


class GkStatus(ctypes.Structure):
    """struct gk_status of gears_kernel.h (its size is checked at load)."""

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
                ("why_substep", ctypes.c_int32),
                ("fail_t", ctypes.c_double), ("fail_dt", ctypes.c_double),
                ("why_t1", ctypes.c_double), ("why_dt", ctypes.c_double),
                ("why_load", ctypes.c_double), ("why_hi", ctypes.c_double),
                ("fail_E", ctypes.c_double), ("fail_gain", ctypes.c_double),
                ("wall_s", ctypes.c_double),
                ("events", ctypes.c_int64), ("event_location_substeps", ctypes.c_int64),
                ("event_max_per_step", ctypes.c_int64), ("event_limit_reached", ctypes.c_int64),
                ("event_min_substep_clamps", ctypes.c_int64),
                ("event_unconfirmed", ctypes.c_int64), ("event_plain_pieces", ctypes.c_int64),
                ("interface_exchanges", ctypes.c_int64), ("interface_steps", ctypes.c_int64),
                ("interface_max", ctypes.c_int32), ("why_exchanges", ctypes.c_int32),
                ("why_first_m", ctypes.c_double), ("why_last_m", ctypes.c_double)]


class GkFieldInfo(ctypes.Structure):
    """struct gk_field_info: one field of one record, as the library was compiled."""

    _fields_ = [("record", ctypes.c_char_p), ("family", ctypes.c_char_p),
                ("code", ctypes.c_int32), ("record_size", ctypes.c_int32),
                ("field", ctypes.c_char_p), ("type", ctypes.c_char_p),
                ("offset", ctypes.c_int32), ("size", ctypes.c_int32)]


class GkConstantInfo(ctypes.Structure):
    """struct gk_constant_info: one of the codes the records carry."""

    _fields_ = [("name", ctypes.c_char_p), ("value", ctypes.c_int32)]


_FUNCTIONS = (("gk_abi_version", ctypes.c_int32, []),
              ("gk_spec_size", ctypes.c_int32, []),
              ("gk_status_size", ctypes.c_int32, []),
              ("gk_source_hash", ctypes.c_char_p, []),
              ("gk_record_fields", ctypes.c_int32, [ctypes.POINTER(ctypes.POINTER(GkFieldInfo))]),
              ("gk_constants", ctypes.c_int32,
               [ctypes.POINTER(ctypes.POINTER(GkConstantInfo))]),
              ("gk_create", ctypes.c_void_p,
               [ctypes.POINTER(GkSpec), ctypes.c_char_p, ctypes.c_int32]),
              ("gk_run", ctypes.c_int32,
               [ctypes.c_void_p, ctypes.c_double, ctypes.POINTER(GkStatus)]),
              ("gk_destroy", None, [ctypes.c_void_p]))

_LIB = None


def library_path() -> Path:
    """Where the kernel is looked for: $GEARS_KERNEL_LIB, else build/ of this clone, else
    in rotor/, next to this package (where a regular `pip install` puts it, see setup.py)."""
    env = os.environ.get("GEARS_KERNEL_LIB")
    if env:
        return Path(env)
    here = ROOT / "build" / LIBRARY
    installed = Path(__file__).resolve().parents[1] / LIBRARY
    return here if here.exists() or not installed.exists() else installed


def load():
    """The kernel library (ctypes), or :class:`NativeUnavailable` saying why not: missing,
    not loadable, or not the one rotor/native speaks to (another ABI version or struct
    size, other sources than rotor/kernel's, records other than rotor/native/records.py's
    mirror)."""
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
    _bind(lib, path)
    _check(lib, path)
    _LIB = (path, lib)
    return lib


def _bind(lib, path) -> None:
    for name, res, args in _FUNCTIONS:
        try:
            fn = getattr(lib, name)
        except AttributeError:
            raise NativeUnavailable(f"the native kernel {path} is out of date (no {name}); "
                                    f"{REBUILD}") from None
        fn.restype, fn.argtypes = res, args


def _check(lib, path) -> None:
    if (lib.gk_abi_version() != ABI_VERSION or lib.gk_spec_size() != ctypes.sizeof(GkSpec)
            or lib.gk_status_size() != ctypes.sizeof(GkStatus)):
        raise NativeUnavailable(f"the native kernel {path} does not match rotor/native "
                                f"(another ABI); {REBUILD}")
    built, here = lib.gk_source_hash().decode(), source_hash()
    if built and here and built != here:
        raise NativeUnavailable(f"the native kernel {path} was built from other sources than "
                                f"rotor/kernel's (out of date); {REBUILD}")
    from .records import mirror_mismatches

    differences = mirror_mismatches(kernel_records(lib), kernel_constants(lib))
    if differences:
        raise NativeUnavailable(
            f"the native kernel {path} lays out its records otherwise than "
            f"rotor/native/records.py ({'; '.join(differences[:3])}); {REBUILD}, and keep "
            "the mirror in rotor/native/records.py in line with rotor/kernel/gk_records.h")


def kernel_records(lib) -> dict:
    """The library's records: name -> (family, code, size [bytes], fields), the fields a
    list of (name, C type, offset [bytes], size [bytes]) in struct order."""
    table = ctypes.POINTER(GkFieldInfo)()
    out: dict = {}
    for i in range(lib.gk_record_fields(ctypes.byref(table))):
        f = table[i]
        name = f.record.decode()
        if name not in out:
            out[name] = (f.family.decode(), int(f.code), int(f.record_size), [])
        out[name][3].append((f.field.decode(), f.type.decode(), int(f.offset), int(f.size)))
    return out


def kernel_constants(lib) -> dict:
    """The library's codes: name -> value (GK_CONSTANTS of gk_records.h)."""
    table = ctypes.POINTER(GkConstantInfo)()
    n = lib.gk_constants(ctypes.byref(table))
    return {table[i].name.decode(): int(table[i].value) for i in range(n)}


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


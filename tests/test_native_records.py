"""The Python-C++ contract of the native kernel: its records (rotor/kernel/gk_records.h)
and their Python mirror (rotor/native/records.py), and who declares them.

Reference: the kernel library's own description of its records (gk_record_fields: each
field's name, C type, offset and size, as the compiler laid the structs out) and of its
codes (gk_constants). Tolerance: none; the mirror must equal it field by field, and a
mirror that adds, drops, renames, retypes or reorders a field must be refused at load
with a "rebuild" message. Every element class of rotor/ and coupling/modal_housing.py
(the Nonlinear subclasses) declares its record in its own class, and the built-in scenes
use every record the kernel has.

The kernel is build/'s (./gears builds it), or one built here with CMake (skipped only
without a compiler); the table is read from it without the load-time checks, which are
under test here.
"""
from __future__ import annotations

import ctypes
import importlib
import inspect
import os
import pkgutil
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import rotor
from coupling.scene.build import build_rotor
from coupling.run.simulate import probes_of
from coupling.scene.load import load_scene
from rotor import native
from rotor.elements import Nonlinear
from rotor.native import library, records

from .test_coupled import grinder_housing

ROOT = Path(__file__).resolve().parents[1]


def _bound(path):
    """The library at path, bound, if it was built from rotor/kernel as it is; else None."""
    if not path.is_file():
        return None
    handle = ctypes.CDLL(str(path))
    try:
        library._bind(handle, path)
    except native.NativeUnavailable:
        return None
    return handle if handle.gk_source_hash().decode() == native.source_hash() else None


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    """The kernel library (build/'s, or one built here from the sources as they are),
    bound but not checked."""
    path = native.library_path()
    handle = _bound(path)
    if handle is None:
        if not (shutil.which("cmake") and (shutil.which("g++") or shutil.which("c++"))):
            pytest.skip(f"no current native kernel ({path}) and no C++ compiler or CMake "
                        "to build one")
        build = tmp_path_factory.mktemp("kernel-build")
        for cmd in (["cmake", "-S", str(ROOT), "-B", str(build)],
                    ["cmake", "--build", str(build), "-j", "2"]):
            subprocess.run(cmd, check=True, capture_output=True)
        path = build / native.LIBRARY
        handle = _bound(path)
    old = os.environ.get("GEARS_KERNEL_LIB")
    os.environ["GEARS_KERNEL_LIB"] = str(path)
    yield handle
    if old is None:
        os.environ.pop("GEARS_KERNEL_LIB", None)
    else:
        os.environ["GEARS_KERNEL_LIB"] = old


def test_the_mirror_is_the_kernels_table_field_by_field(lib):
    """Every record of the library, with its family, code and size, and every field's
    name, C type, offset and size in order, is the mirror's; and the codes too."""
    kernel_side, mirror = library.kernel_records(lib), records.mirror_records()
    assert list(kernel_side) == list(mirror)
    for name in kernel_side:
        assert kernel_side[name] == mirror[name], name
    assert library.kernel_constants(lib) == records.CONSTANTS
    assert records.mirror_mismatches(kernel_side, library.kernel_constants(lib)) == []
    # the table reaches the kernel: the gear record has its named fields, kind first
    fields = [f[0] for f in kernel_side["gear"][3]]
    assert fields[0] == "kind" and "pen_forward" in fields and "sigma_g" in fields


def _struct(name, fields):
    return type(name, (records.Record,), {"_fields_": fields, "family": "element",
                                          "code": records.ELEMENTS["gear"].code,
                                          "name": "gear", "tangent_slots": 2})


def _changed_gear_records():
    """The gear record with one field added, one dropped, two swapped, one renamed and
    one retyped: what a one-sided edit of the mirror looks like."""
    f = list(records.ELEMENTS["gear"]._fields_)
    swapped = list(f)
    swapped[1], swapped[2] = swapped[2], swapped[1]
    renamed = [("pen_fwd", f[1][1]) if i == 1 else x for i, x in enumerate(f)]
    retyped = [(x[0], ctypes.c_double) if x[0] == "pinion_error_n" else x for x in f]
    return {"added": f + [("mu", ctypes.c_double)], "dropped": f[:-1], "reordered": swapped,
            "renamed": renamed, "retyped": retyped}


@pytest.mark.parametrize("change", ["added", "dropped", "reordered", "renamed", "retyped"])
def test_a_mirror_that_differs_by_one_field_is_refused_at_load(change, lib, monkeypatch):
    """With the mirror's gear record changed by one field, the comparison names the record
    and the field, and loading the library fails with NativeUnavailable saying to rebuild
    (so that the run falls back to Python and says why)."""
    gear = _struct("gear", _changed_gear_records()[change])
    monkeypatch.setitem(records.ELEMENTS, "gear", gear)
    differences = records.mirror_mismatches(library.kernel_records(lib),
                                            library.kernel_constants(lib))
    assert differences and all("record gear" in d for d in differences), differences
    monkeypatch.setattr(library, "_LIB", None)
    with pytest.raises(native.NativeUnavailable, match="rebuild"):
        native.load()
    ok, why = native.available()
    assert not ok and "records" in why


def test_a_record_or_a_code_on_one_side_only_is_named(lib):
    """A record only the kernel has, one only the mirror has, and a changed code."""
    kernel_side = library.kernel_records(lib)
    mirror = records.mirror_records()
    extra = dict(mirror, spring=("element", 99, 16, [("kind", "int32_t", 0, 4)]))
    assert records.mirror_mismatches(kernel_side, records.CONSTANTS, extra) == \
        ["record spring only in the mirror"]
    fewer = {k: v for k, v in mirror.items() if k != "sig_row"}
    assert records.mirror_mismatches(kernel_side, records.CONSTANTS, fewer) == \
        ["record sig_row only in the kernel"]
    codes = dict(records.CONSTANTS, PITCH_TABLE=4)
    assert records.mirror_mismatches(kernel_side, codes)[0].startswith("constants differ")


def _element_classes():
    """The Nonlinear subclasses defined in rotor/ (every module but the binding) and in
    coupling/modal_housing.py."""
    modules = [importlib.import_module(m.name) for m in
               pkgutil.walk_packages(rotor.__path__, "rotor.")
               if not m.name.startswith("rotor.native")]
    modules.append(importlib.import_module("coupling.modal_housing"))
    found = {}
    for module in modules:
        for cls in vars(module).values():
            if (inspect.isclass(cls) and issubclass(cls, Nonlinear) and cls is not Nonlinear
                    and cls.__module__ == module.__name__):
                found[f"{module.__name__}.{cls.__name__}"] = cls
    return found


def test_every_element_class_declares_its_kernel_record_in_its_own_class():
    """Each element class the kernel runs declares kernel_record (a force law) or
    kernel_signals (a reporter) itself, not by inheritance: that is what rotor/native
    reads. All of today's classes are in the kernel."""
    classes = _element_classes()
    assert {"rotor.gear.GearImpact", "rotor.elements._BilinearAxial",
            "coupling.modal_housing.MotorReaction",
            "coupling.modal_housing.HousingSensors"} <= set(classes)
    missing = [name for name, cls in classes.items()
               if "kernel_record" not in vars(cls) and "kernel_signals" not in vars(cls)]
    assert missing == []


def _plans():
    scenes = [(load_scene(s), None) for s in ("gear-pair", "grinder-rigid", "jeffcott")]
    scenes.append(grinder_housing(3.0))
    for scene, modes in scenes:
        model = build_rotor(scene, modes)
        yield native.prepare(model, probes=probes_of(scene, model), dt=scene.solver.dt_s)


def _kinds(plan, offsets):
    data = plan.arrays["records"]
    return {int(np.frombuffer(data[at:at + 4].tobytes(), np.int32)[0]) for at in offsets}


def test_the_built_in_scenes_use_every_record_the_kernel_has(lib):
    """gear-pair, grinder-rigid, jeffcott and the coupled grinder together declare every
    element record and every signal operation of the kernel's table: none is dead."""
    elements, signals = set(), set()
    for plan in _plans():
        elements |= _kinds(plan, plan.arrays["nl_at"][:plan.n_nl])
        signals |= _kinds(plan, plan.arrays["sig_at"])
    table = library.kernel_records(lib)
    assert elements == {c for f, c, _, _ in table.values() if f == "element"}
    assert signals == {c for f, c, _, _ in table.values() if f == "signal"}


def test_the_source_hash_covers_every_kernel_file_in_cmakes_order(lib):
    """rotor/native's SOURCES is CMakeLists.txt's GEARS_KERNEL_SOURCES, in its order, and
    lists every file of rotor/kernel; the library's embedded hash is of those files."""
    import re

    text = (ROOT / "CMakeLists.txt").read_text()
    listed = re.search(r"set\(GEARS_KERNEL_SOURCES\s+([^)]*)\)", text).group(1).split()
    assert tuple(listed) == native.SOURCES
    on_disk = sorted(f"rotor/kernel/{p.name}" for p in (ROOT / "rotor" / "kernel").iterdir()
                     if p.is_file())
    assert sorted(native.SOURCES) == on_disk
    assert lib.gk_source_hash().decode() == native.source_hash()

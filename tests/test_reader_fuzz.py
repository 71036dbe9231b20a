"""Property-based checks of the input readers with damaged files (issue 18): read as the
command line reads them, a scene file, a pickup CSV or WAV and a modes file give either a
clean result or the input error of their layer (GearsInputError, or the housing's
ModesFileError; both exit 2) with the file's name in its message, never another
exception, and no library warning on the way. tests/test_scene.py fuzzes the scene's
text and `gears check`; here its file's bytes and the spelling of the values its errors
show. Bounded for CI: each test's examples are few (the whole file runs in well under a
minute); GEARS_FUZZ_SCALE multiplies them for a longer hunt."""
from __future__ import annotations

import datetime
import math
import os
import struct
import tomllib
import warnings

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from coupling.errors import GearsInputError, SceneError, SceneWarning
from coupling.experiment.signals import read_signals
from coupling.scene.load import builtin_scenes, load_scene
from coupling.scene.spec import Scene
from housing.modes_file import ModesData, ModesFileError, read_modes, write_modes

from .test_modes_export import block_modes
from .test_reader_faults import csv_text, data_offset, pickup_samples, wav_bytes

SCALE = float(os.environ.get("GEARS_FUZZ_SCALE", "1"))
RANDOM = os.environ.get("GEARS_FUZZ_RANDOM", "") not in ("", "0")


def fuzz(examples: int):
    """Hypothesis settings for ``examples`` examples (times the scale), no deadline. The
    suite's examples are the same on every run (derandomized: CI does not fail at random
    on a new find); GEARS_FUZZ_RANDOM=1 draws new ones for a hunt."""
    return settings(max_examples=max(1, int(examples * SCALE)), deadline=None,
                    derandomize=not RANDOM, database=None if not RANDOM else settings().database,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("reader-fuzz")


def read_cleanly(read, path, errors=(GearsInputError,), allowed=()):
    """``read(path)`` with warnings as errors (but ``allowed`` ones): its result, or None
    after an error of the reader's layer that names the file. Anything else fails the
    test."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for category in (ResourceWarning, *allowed):
            warnings.simplefilter("ignore", category)
        try:
            return read(path)
        except errors as exc:
            assert str(exc).startswith(f"{path}: "), exc
            return None


# ------------------------------------------------------------------ byte-level damage
@st.composite
def damaged(draw, raw: bytes, header: int = 64):
    """``raw`` after one to three edits: a cut, flipped bits (mostly in the first
    ``header`` bytes, where a file's structure is), a 2- or 4-byte field overwritten with
    an extreme value, bytes inserted or deleted."""
    data = bytearray(raw)
    for _ in range(draw(st.integers(1, 3))):
        if not data:
            break
        op = draw(st.sampled_from(["cut", "flip", "flip", "field", "insert", "delete"]))
        at = draw(st.integers(0, len(data) - 1) | st.integers(0, min(header, len(data) - 1)))
        if op == "cut":
            del data[at:]
        elif op == "flip":
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif op == "field":
            width = draw(st.sampled_from([2, 4]))
            value = draw(st.sampled_from([0, 1, 3, 2 ** (8 * width - 1), 2 ** (8 * width) - 1])
                         | st.integers(0, 2 ** (8 * width) - 1))
            data[at:at + width] = value.to_bytes(width, "little")
        elif op == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=12))
        else:
            del data[at:at + draw(st.integers(1, 12))]
    return bytes(data)


# ------------------------------------------------------------------ scene files
SCENE_BYTES = [p.read_bytes() for _, p in sorted(builtin_scenes().items())]


@fuzz(150)
@given(raw=st.sampled_from(SCENE_BYTES).flatmap(lambda raw: damaged(raw, header=len(raw)))
       | st.binary(max_size=200).map(lambda b: b"\xef\xbb\xbf" + b))
def test_a_damaged_scene_file_loads_or_is_a_scene_error_naming_it(raw, work):
    """Bytes, not text: invalid UTF-8, a byte-order mark, NUL, a cut inside a character."""
    path = work / "damaged.toml"
    path.write_bytes(raw)
    # A damaged file that still parses may get a scene's unit warning (a value changed
    # into the wrong unit's range): that is a valid scene's message, not a fault.
    scene = read_cleanly(load_scene, str(path), errors=(SceneError,), allowed=(SceneWarning,))
    assert scene is None or isinstance(scene, Scene)


toml_keys = st.text(max_size=6)
toml_values = st.recursive(
    st.booleans() | st.integers(-2 ** 63, 2 ** 63 - 1) | st.floats() | st.text(max_size=20)
    | st.dates() | st.times() | st.datetimes(timezones=st.none() | st.just(
        datetime.timezone.utc)),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(toml_keys, inner, max_size=3),
    max_leaves=10)


def same(a, b) -> bool:
    """Equal as TOML values (NaN equal to NaN)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        return math.isnan(b)
    if isinstance(a, (list, tuple)):
        return isinstance(b, list) and len(a) == len(b) and all(map(same, a, b))
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    return type(a) is type(b) and a == b


@fuzz(300)
@given(value=toml_values)
def test_the_value_in_a_scene_error_is_toml_that_reads_back(value):
    """Defect 3's property: what a SceneError shows after 'got' is TOML that reads back
    as the value found (unless cut to 80 characters, when it ends in '...')."""
    shown = str(SceneError("f.toml", "k", "a value", value)).split(", got ", 1)[1]
    assert len(shown) <= 80
    if not shown.endswith("..."):
        assert same(value, tomllib.loads(f"v = {shown}")["v"]), shown


# ------------------------------------------------------------------ pickup CSV
CSV = csv_text(frames=40)
ODD = ["nan", "inf", "-inf", "1e999", "-1e400", "1e308", "9" * 400, "abc", "", " ", "0x10",
       "1_0", "True", '"1"', "1,2", "1;2", "\t", "#", "1e-400", "\u00e9", "\x00"]


@st.composite
def damaged_csv(draw) -> bytes:
    """The pickup CSV with rows edited (a value replaced, a field added or dropped, a
    line doubled, dropped or blanked) or its bytes damaged."""
    if draw(st.booleans()):
        return draw(damaged(CSV.encode(), header=len(CSV)))
    lines = CSV.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(lines) - 1))
        fields = lines[i].split(",")
        op = draw(st.sampled_from(["value", "value", "add", "drop", "double", "remove",
                                   "blank"]))
        j = draw(st.integers(0, len(fields) - 1))
        if op == "value":
            fields[j] = draw(st.sampled_from(ODD) | st.text(max_size=6)
                             | st.floats().map(repr))
        elif op == "add":
            fields.insert(j, draw(st.sampled_from(ODD[:8])))
        elif op == "drop":
            del fields[j]
        lines[i] = ",".join(fields)
        if op == "double":
            lines.insert(i, lines[i])
        elif op == "remove" and len(lines) > 1:
            del lines[i]
        elif op == "blank":
            lines[i] = draw(st.sampled_from(["", "   ", "# note"]))
    return ("\n".join(lines) + draw(st.sampled_from(["\n", "", "\r\n"]))).encode()


@fuzz(300)
@given(raw=damaged_csv())
def test_a_damaged_pickup_csv_reads_or_is_an_input_error_naming_it(raw, work):
    path = work / "pickups.csv"
    path.write_bytes(raw)
    sig = read_cleanly(read_signals, path)
    if sig is not None:
        assert len({len(v) for v in sig.values()}) == 1 and len(sig["time_s"]) >= 16


@fuzz(40)
@given(row=st.integers(1, 39), extra=st.sampled_from(["7", "", "a"]))
def test_a_csv_row_with_one_field_too_many_is_named_by_its_line(row, extra, work):
    """Defect 2's property: the line named is the one edited (the header is line 1)."""
    lines = CSV.splitlines(keepends=True)
    lines[row] = lines[row].rstrip("\n") + f",{extra}\n"
    path = work / "ragged.csv"
    path.write_text("".join(lines))
    with pytest.raises(GearsInputError) as err:
        read_signals(path)
    assert str(err.value).startswith(f"{path}: line {row + 1}: expected 3 values"), err.value


LONG_CSV = csv_text(frames=240)


@fuzz(30)
@given(edits=st.lists(st.tuples(st.integers(1, 240), st.integers(0, 2),
                                st.sampled_from(["nan", "inf", "1e308", "-1e308", "1e150",
                                                 "1e30", "0", "-1", "5e-324"])),
                      min_size=1, max_size=3))
def test_gears_measure_of_odd_numbers_in_a_csv_succeeds_or_is_an_input_error(edits, work):
    """Past the reader, the measurement itself (as `gears measure` runs it): odd values
    give a result or an input error naming the file, and no NumPy warning."""
    from coupling.experiment.measure import MeshInfo, measure

    lines = LONG_CSV.splitlines(keepends=True)
    for row, column, value in edits:
        fields = lines[row].rstrip("\n").split(",")
        fields[column] = value
        lines[row] = ",".join(fields) + "\n"
    path = work / "odd.csv"
    path.write_text("".join(lines))
    read_cleanly(lambda p: measure(p, work / "measured", MeshInfo(14, 35, 0.007, 0.0175),
                                   plots=False, say=lambda *_: None), path)


# ------------------------------------------------------------------ pickup WAV
class Files(list):
    """Valid files' bytes, shown short in a falsifying example."""

    def __repr__(self):
        return f"<{len(self)} valid files>"


@pytest.fixture(scope="module")
def wavs(work):
    """Valid pickup WAV files: float32, int16 and 8-bit, 2 or 3 channels, 64 frames, and
    the first with an odd chunk after its samples (and its pad byte) last."""
    out = []
    for dtype in (np.float32, np.int16, np.uint8):
        for channels in (2, 3):
            samples = np.c_[pickup_samples(64), np.zeros(64)][:, :channels]
            out.append(wav_bytes(work, samples, dtype))
    raw = out[0]
    chunk = b"LIST" + (5).to_bytes(4, "little") + b"gears\x00"        # odd: a pad byte
    out.append(raw[:4] + (len(raw) + len(chunk) - 8).to_bytes(4, "little") + raw[8:] + chunk)
    return Files(out)


@fuzz(400)
@given(pick=st.integers(0, 6), data=st.data())
def test_a_damaged_pickup_wav_reads_or_is_an_input_error_naming_it(pick, data, wavs, work):
    raw = wavs[pick]
    path = work / "pickups.wav"
    path.write_bytes(data.draw(damaged(raw, header=data_offset(raw) + 16)))
    sig = read_cleanly(read_signals, path)
    if sig is not None:
        assert len({len(v) for v in sig.values()}) == 1 and len(sig["time_s"]) >= 16


@fuzz(100)
@given(pick=st.integers(0, 6), data=st.data())
def test_every_cut_of_a_wav_is_an_input_error(pick, data, wavs, work):
    """Defect 1's property: a WAV file cut anywhere, in its header, at a frame boundary or
    inside a frame, is an error naming the file, never a shorter signal."""
    raw = wavs[pick]
    n = data.draw(st.integers(0, len(raw) - 1) | st.integers(0, data_offset(raw))
                  | st.integers(data_offset(raw), len(raw) - 1).map(
                      lambda k, raw=raw: k - (k - data_offset(raw)) % 4))
    # The last file ends in an odd chunk's pad byte: without it, nothing is lost.
    assume(not (pick == 6 and n == len(raw) - 1))
    path = work / "cut.wav"
    path.write_bytes(raw[:n])
    assert read_cleanly(read_signals, path) is None, n


@fuzz(40)
@given(rate=st.integers(0, 2 ** 32 - 1), channels=st.integers(0, 70000),
       bits=st.integers(0, 70000), frame=st.integers(0, 70000))
def test_a_wav_header_with_extreme_fields_is_an_input_error_or_reads(rate, channels, bits,
                                                                     frame, wavs, work):
    """The fmt chunk's rate, channel count, bits and frame size set to anything, the
    byte rate kept consistent so that the other checks are reached."""
    raw = bytearray(wavs[2])                                   # int16, 2 channels
    fmt = raw.index(b"fmt ") + 8
    channels, bits, frame = channels % 65536, bits % 65536, frame % 65536
    struct.pack_into("<HIIHH", raw, fmt + 2, channels, rate, (rate * frame) % 2 ** 32,
                     frame, bits)
    path = work / "fields.wav"
    path.write_bytes(bytes(raw))
    read_cleanly(read_signals, path)


# ------------------------------------------------------------------ modes HDF5
MODES: ModesData = block_modes()


class Raw(bytes):
    """A valid file's bytes, shown short in a falsifying example."""

    def __repr__(self):
        return f"<{len(self)} bytes of a valid file>"


@pytest.fixture(scope="module")
def modes_raw(work) -> bytes:
    path = work / "valid-modes.h5"
    write_modes(path, MODES)
    return Raw(path.read_bytes())


def read_modes_cleanly(path):
    return read_cleanly(read_modes, path, errors=(ModesFileError,))


@fuzz(60)
@given(fraction=st.floats(0.0, 1.0, exclude_max=True))
def test_every_cut_of_a_modes_file_is_a_modes_file_error(fraction, modes_raw, work):
    path = work / "cut-modes.h5"
    path.write_bytes(modes_raw[:int(fraction * len(modes_raw))])
    assert read_modes_cleanly(path) is None


DATASETS = ["frequencies_hz", "modal_masses_kg", "damping_ratios", "phi_seats",
            "residual_flexibility_m_per_N", "phi_sensors", "seat_names", "sensor_names",
            "mesh/points", "mesh/cells", "mode_shapes"]
ATTRIBUTES = ["format", "format_version", "n_rigid_modes", "total_mass_kg", "provenance"]
odd_arrays = st.sampled_from([
    np.zeros(0), np.zeros(4), np.zeros((4, 1)), np.zeros((2, 3, 4)), np.zeros((66, 3)),
    np.zeros((4, 66, 3)), np.full(4, np.nan), np.full(4, np.inf), np.arange(4),
    np.array(["a", "b"], dtype=h5py.string_dtype()), np.array([b"x"] * 4), np.array(1.5),
    np.array([True] * 4), np.zeros(4, complex), np.array([[0, 1, 2, 99]])])
odd_attributes = st.sampled_from([
    "gears-modes", "", "{}", "[]", "{not json", 1, -1, 0, 2, 10 ** 6, 1.5, np.nan, np.inf,
    np.array([1, 2]), True, b"gears-modes"])


@st.composite
def edits(draw):
    """One to three edits of a modes file's structure: a dataset deleted or replaced by an
    array of another shape or type, an attribute deleted or set to an odd value."""
    out = []
    for _ in range(draw(st.integers(1, 3))):
        if draw(st.booleans()):
            out.append(("dataset", draw(st.sampled_from(DATASETS)),
                        draw(st.none() | odd_arrays)))
        else:
            out.append(("attribute", draw(st.sampled_from(ATTRIBUTES)),
                        draw(st.none() | odd_attributes)))
    return out


def apply(path, changes) -> None:
    with h5py.File(path, "r+") as f:
        for kind, name, value in changes:
            if kind == "dataset":
                if name in f:
                    del f[name]
                if value is not None:
                    f[name] = value
            elif value is None:
                f.attrs.pop(name, None)
            else:
                f.attrs[name] = value


@fuzz(150)
@given(changes=edits())
def test_a_modes_file_with_wrong_datasets_is_a_modes_file_error_or_exports(changes,
                                                                         modes_raw, work):
    """Missing datasets and attributes, wrong shapes, types and values: a ModesFileError
    naming the file, or data consistent enough to export for ParaView."""
    from housing.export import export_modes_xdmf

    path = work / "edited-modes.h5"
    path.write_bytes(modes_raw)
    apply(path, changes)
    data = read_modes_cleanly(path)
    if data is not None:
        export_modes_xdmf(data, work / "pv")


@fuzz(40)
@given(data=st.data())
def test_a_modes_file_with_flipped_bytes_as_gears_export_reads_it(data, modes_raw, work):
    """Flipped bytes anywhere, read as `gears export` reads a user's modes file: first in
    a child process (a flipped byte can crash libhdf5 itself), then here. A
    GearsInputError naming the file, or modes that export."""
    from coupling.cli.export import _user_modes
    from housing.export import export_modes_xdmf

    raw = bytearray(modes_raw)
    for at in data.draw(st.lists(st.integers(0, len(raw) - 1), min_size=1, max_size=3)):
        raw[at] ^= 1 << data.draw(st.integers(0, 7))
    path = work / "flipped-modes.h5"
    path.write_bytes(bytes(raw))
    modes = read_cleanly(_user_modes, path)
    if modes is not None:
        export_modes_xdmf(modes, work / "pv-flipped")

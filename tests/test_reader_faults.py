"""Damaged input files end in a GearsInputError (exit 2) that names the file and what was
expected, never a traceback nor a silent success (issue 18; docs/inputs.md). One test per
defect found, each saying which; tests/test_reader_fuzz.py checks the same readers with
random damage."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.io import wavfile

from coupling.errors import GearsInputError, SceneError
from coupling.experiment.signals import read_signals
from coupling.scene.load import builtin_scenes, parse_scene
from housing.modes_file import ModesFileError, check_modes_file, read_modes, write_modes

from .test_modes_export import block_modes

ROOT = Path(__file__).resolve().parents[1]
FS, FRAMES = 20_000, 1000              # the pickup files' rate [Hz] and length [frames]
MESH = ["--pinion-teeth", "14", "--gear-teeth", "35", "--pinion-radius-m", "0.007",
        "--gear-radius-m", "0.0175", "--no-plots"]


# ------------------------------------------------------------------ valid files to damage
def pickup_samples(frames: int = FRAMES, rate: float = FS) -> np.ndarray:
    """(frames, 2) pinion and gear voltages [V] of two members in mesh at 600 rad/s."""
    t = np.arange(frames) / rate
    return np.c_[np.sin(14 * 600.0 * t), np.sin(35 * 600.0 * t * 14 / 35)]


def wav_bytes(tmp_path, samples=None, dtype=np.float32, rate: int = FS) -> bytes:
    """A valid pickup WAV file's bytes (44-byte header for PCM; float adds a fact chunk)."""
    samples = pickup_samples() if samples is None else samples
    path = tmp_path / "valid.wav"
    scale = {np.int16: 3e4, np.int32: 2e9, np.uint8: 100.0}.get(dtype, 1.0)
    data = samples * scale + (128 if dtype is np.uint8 else 0)
    wavfile.write(path, rate, data.astype(dtype))
    return path.read_bytes()


def data_offset(raw: bytes) -> int:
    """Where a WAV file's samples start [bytes]: after the data chunk's 8-byte header."""
    return raw.index(b"data") + 8


def csv_text(frames: int = 60, delimiter: str = ",") -> str:
    t = np.arange(frames) / FS
    u = pickup_samples(frames)
    return f"time_s{delimiter}pinion_V{delimiter}gear_V\n" + "".join(
        f"{a:.8g}{delimiter}{b:.6g}{delimiter}{c:.6g}\n" for a, b, c in zip(t, *u.T))


def gears(*args, cwd=ROOT) -> subprocess.CompletedProcess:
    """`gears ARGS` in a fresh process, as a user runs it."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "coupling.cli", *map(str, args)], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=120)


def assert_input_error(done: subprocess.CompletedProcess, path) -> None:
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert f"gears: error: {path}" in done.stderr


# ------------------------------------------------------------------ 1. truncated WAV files
def test_a_wav_cut_inside_its_header_names_the_file(tmp_path):
    """Defect 1a: a WAV cut inside its header raised struct.error (exit 1, a traceback)
    from SciPy's reader. Every cut inside the header, from 0 bytes to one short of the
    first sample, is a GearsInputError naming the file."""
    raw = wav_bytes(tmp_path, dtype=np.int16)
    path = tmp_path / "cut.wav"
    for n in range(data_offset(raw)):
        path.write_bytes(raw[:n])
        with pytest.raises(GearsInputError) as err:
            read_signals(path)
        assert str(err.value).startswith(f"{path}: "), n


def test_a_header_only_wav_says_so(tmp_path):
    """Defect 1b: a header-only WAV (no frames) raised ValueError from a reshape. Its
    header still counts the frames it lost: 'the header says 1000 frames, the file holds
    0'; a header that counts none says there are no samples."""
    raw = wav_bytes(tmp_path)
    path = tmp_path / "header-only.wav"
    path.write_bytes(raw[:data_offset(raw)])
    with pytest.raises(GearsInputError, match="the header says 1000 frames, the file holds "
                                              "0: truncated"):
        read_signals(path)
    empty = wav_bytes(tmp_path, samples=np.zeros((0, 2)))
    path.write_bytes(empty)
    with pytest.raises(GearsInputError, match="expected WAV samples after the header, found "
                                              "none"):
        read_signals(path)


def test_a_wav_cut_at_a_frame_boundary_is_an_error_not_a_shorter_signal(tmp_path):
    """Defect 1c: a WAV cut at a frame boundary (60 % of its frames gone) was read as a
    shorter signal, exit 0 with only SciPy's warning on stderr. The decision
    (docs/inputs.md, "WAV files"): an error that says how many frames the header counts
    and how many the file holds. Cut inside a frame, the same."""
    raw = wav_bytes(tmp_path)                         # 2 float32 channels: 8-byte frames
    path = tmp_path / "cut.wav"
    path.write_bytes(raw[:data_offset(raw) + 8 * 400])
    with warnings.catch_warnings():
        warnings.simplefilter("error")                # and no warning on the way
        with pytest.raises(GearsInputError) as err:
            read_signals(path)
    assert str(err.value) == f"{path}: the header says 1000 frames, the file holds 400: " \
                             "truncated"
    path.write_bytes(raw[:data_offset(raw) + 8 * 400 + 3])
    with pytest.raises(GearsInputError, match="the header says 1000 frames, the file holds "
                                              "400: truncated"):
        read_signals(path)


def test_a_wav_missing_only_what_follows_its_samples_is_truncated_too(tmp_path):
    """Defect 1c, the rest of the file: a WAV whose samples are whole but whose RIFF
    header counts bytes the file lacks (a chunk after the data lost) is truncated; one
    with a chunk SciPy does not know (a recorder's bext) reads, without a warning."""
    raw = wav_bytes(tmp_path)
    chunk = b"bext" + (6).to_bytes(4, "little") + b"gears\x00"
    grown = raw[:4] + (len(raw) + len(chunk) - 8).to_bytes(4, "little") + raw[8:] + chunk
    path = tmp_path / "with-bext.wav"
    path.write_bytes(grown)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sig = read_signals(path)
    np.testing.assert_array_equal(sig["pinion_V"], pickup_samples()[:, 0].astype(np.float32))
    path.write_bytes(grown[:len(raw)])
    with pytest.raises(GearsInputError, match=f"the RIFF header says {len(grown)} bytes, the "
                                              f"file holds {len(raw)}: truncated"):
        read_signals(path)


def test_gears_measure_of_truncated_wavs_exits_2_naming_the_file(tmp_path):
    """Defects 1a-1c at the command line: exit 2, the file named, no traceback (before:
    exit 1 with a traceback twice, exit 0 once)."""
    raw = wav_bytes(tmp_path)
    cut = {"header": raw[:30], "header-only": raw[:data_offset(raw)],
           "frames": raw[:data_offset(raw) + 8 * 400]}
    for name, content in cut.items():
        (tmp_path / f"{name}.wav").write_bytes(content)
    # one process for the three: each `gears measure` is a main() call, as at the prompt
    script = ("import sys\nfrom coupling.cli.main import main\n"
              "print([main(['measure', p, '-o', p + '.out', *sys.argv[4:]]) "
              "for p in sys.argv[1:4]])")
    paths = [tmp_path / f"{name}.wav" for name in cut]
    done = subprocess.run([sys.executable, "-c", script, *map(str, paths), *MESH], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert done.stdout.strip() == "[2, 2, 2]", done.stderr
    assert "Traceback" not in done.stderr and "Warning" not in done.stderr
    for path in paths:
        assert f"gears: error: {path}: " in done.stderr
    assert "the header says 1000 frames, the file holds 400: truncated" in done.stderr


# ------------------------------------------------------------------ 2. ragged CSV rows
def test_a_csv_row_with_another_column_count_names_its_line(tmp_path):
    """Defect 2: a CSV whose column count changes from one row to the next showed NumPy's
    message, which counts rows without the header and hints at `usecols` (no option of
    gears measure). Now: the file, the line (from 1, the header's) and the count
    expected."""
    lines = csv_text().splitlines(keepends=True)
    lines[50] = lines[50].rstrip("\n") + ",7\n"          # line 51 of the file
    path = tmp_path / "ragged.csv"
    path.write_text("".join(lines))
    with pytest.raises(GearsInputError) as err:
        read_signals(path)
    assert str(err.value) == (f"{path}: line 51: expected 3 values (the header's columns: "
                              "time_s, pinion_V, gear_V), found 4")
    lines[50] = "0.1;0.2\n"                               # fewer, in another delimiter
    path.write_text("".join(lines))
    with pytest.raises(GearsInputError, match="line 51: expected 3 values .* found 1"):
        read_signals(path)


def test_a_csv_value_that_is_no_number_names_its_line_and_column(tmp_path):
    """Defect 2, its sibling: a value NumPy cannot read is named by line and column, an
    empty field as such; blank and comment lines count as lines, as in an editor."""
    lines = csv_text().splitlines(keepends=True)
    lines[20:20] = ["\n", "# a comment\n"]
    lines[30] = "0.0015,12 V,0.5\n"                     # line 31 of the file
    path = tmp_path / "text.csv"
    path.write_text("".join(lines))
    with pytest.raises(GearsInputError, match=r"line 31, column 'pinion_V': expected CSV "
                                              r"with a header line and numbers, found '12 V'"):
        read_signals(path)
    lines[30] = "0.0015,,0.5\n"
    path.write_text("".join(lines))
    with pytest.raises(GearsInputError, match="line 31, column 'pinion_V': .* found an "
                                              "empty field"):
        read_signals(path)


def test_gears_measure_of_a_ragged_csv_exits_2_with_the_line(tmp_path):
    """Defect 2 at the command line: exit 2, the file and line named, no NumPy hint."""
    lines = csv_text(frames=200).splitlines(keepends=True)
    lines[120] = lines[120].rstrip("\n") + ",7\n"
    path = tmp_path / "ragged.csv"
    path.write_text("".join(lines))
    done = gears("measure", path, "-o", tmp_path / "out", *MESH)
    assert_input_error(done, path)
    assert "line 121: expected 3 values" in done.stderr and "usecols" not in done.stderr


def test_a_huge_value_in_a_pickup_signal_is_an_input_error(tmp_path):
    """Found by the fuzz test: a value near the largest double (1e308) made the phase fit
    overflow (NumPy's RuntimeWarning on stderr); it is refused as a damaged value."""
    from coupling.experiment.measure import MeshInfo, measure

    lines = csv_text(frames=400).splitlines(keepends=True)
    lines[200] = lines[200].rsplit(",", 1)[0] + ",1e308\n"
    path = tmp_path / "huge.csv"
    path.write_text("".join(lines))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(GearsInputError, match=r"huge.csv: gear_V: sample 199 .* expected "
                                                  r"times and values below 1e\+150"):
            measure(path, tmp_path / "out", MeshInfo(14, 35, 0.007, 0.0175), plots=False,
                    say=lambda *_: None)


def test_a_damaged_pickups_json_is_an_input_error(tmp_path):
    """Found on the way: the pickups.json beside the signals with a count of 1e999 raised
    OverflowError, and a backlash that is no number went through to the plots."""
    from coupling.experiment.measure import mesh_info_from_json

    good = {"pinion_teeth": 14, "gear_teeth": 35, "pinion_radius_m": 0.007,
            "gear_radius_m": 0.0175, "backlash_m": 1e-4, "gear": "mesh"}
    path = tmp_path / "pickups.json"
    for change, words in (({"pinion_teeth": 1e999}, "expected the pickups description"),
                          ({"backlash_m": "0.1 mm"}, "expected backlash_m >= 0"),
                          ({"gear": 7}, "expected gear the name")):
        text = json.dumps({**good, **change}).replace("Infinity", "1e999")
        path.write_text(text)
        with pytest.raises(GearsInputError, match=words) as err:
            mesh_info_from_json(path)
        assert str(err.value).startswith(f"{path}: ")


# ------------------------------------------------------------------ 3. scene values, TOML
GEAR_PAIR = builtin_scenes()["gear-pair"].read_text(encoding="utf-8")


def with_first_disk_mass(value: str) -> str:
    """The gear-pair scene with its first disk's mass_kg replaced by TOML text."""
    assert GEAR_PAIR.count("mass_kg = 0.355\n") == 1
    return GEAR_PAIR.replace("mass_kg = 0.355\n", f"mass_kg = {value}\n")


@pytest.mark.parametrize("value, shown", [
    ("true", "true"), ("false", "false"), ("1979-05-27", "1979-05-27"),
    ("1979-05-27T07:32:00Z", "1979-05-27T07:32:00+00:00"), ("07:32:00", "07:32:00"),
    ("[true, 1.5, 'x']", "[true, 1.5, 'x']"), ('{ a = true, "b c" = [] }',
                                               '{ a = true, "b c" = [] }'),
    ('"10 kg"', "'10 kg'"), ('"it\'s"', '"it\'s"'), ("inf", "inf")])
def test_the_value_found_in_a_scene_is_shown_in_toml_spelling(value, shown):
    """Defect 3: SceneError showed the value found in Python's spelling (got True,
    datetime.date(1979, 5, 27), {'a': True}); now as TOML writes it, which is how the user
    wrote it. Strings keep their quotes ('10 kg'), as before."""
    with pytest.raises(SceneError) as err:
        parse_scene(with_first_disk_mass(value), "faults.toml")
    assert str(err.value).startswith("faults.toml: disks[0].mass_kg: expected ")
    assert str(err.value).endswith(f", got {shown}")


def test_nothing_and_long_values_in_scene_errors():
    """Defect 3: None (no TOML value: a key left empty by a check) reads 'got nothing',
    not 'got None'; a long value is cut to 80 characters as before."""
    assert str(SceneError("f.toml", "k", "a value", None)) == "f.toml: k: expected a value, " \
                                                             "got nothing"
    long = str(SceneError("f.toml", "k", "a value", [True] * 100))
    assert long.split("got ", 1)[1] == ("[" + ", ".join(["true"] * 100))[:77] + "..."


# ------------------------------------------------------------------ 4. modes files
@pytest.fixture
def modes_file(tmp_path):
    path = tmp_path / "modes.h5"
    write_modes(path, block_modes())
    return path


def _edit(path, edit):
    with h5py.File(path, "r+") as f:
        edit(f)


def _replace(name, value):
    def edit(f):
        del f[name]
        f[name] = value
    return edit


def _set_attr(name, value):
    def edit(f):
        f.attrs[name] = value
    return edit


def _unmappable(name):
    """Replace dataset ``name`` by one of a 16-byte float type NumPy has no dtype for (h5py
    raises ValueError on its dtype, as for some flipped bytes in a type message)."""
    def edit(f):
        del f[name]
        tid = h5py.h5t.IEEE_F64LE.copy()
        tid.set_size(16)
        tid.set_precision(120)
        tid.set_fields(119, 105, 14, 0, 105)
        h5py.h5d.create(f.id, name.encode(), tid, h5py.h5s.create_simple((4,)))
    return edit


@pytest.mark.parametrize("edit, words", [
    (lambda f: f.__delitem__("damping_ratios"), "dataset 'damping_ratios' missing"),
    (_unmappable("damping_ratios"), r"not a readable GEARS modes file \(Insufficient "
                                    "precision"),
    (_replace("mode_shapes", np.array(["a"] * 4, dtype=h5py.string_dtype())),
     "dataset 'mode_shapes' of type object: expected numbers"),
    (_replace("phi_seats", np.zeros((2, 3, 3))),
     r"dataset 'phi_seats' of shape \(2, 3, 3\): expected \(n_seats, 3, n_modes\) = "
     r"\(2, 3, 4\)"),
    (_replace("frequencies_hz", np.array([0.0, np.nan, 1.0, 2.0])),
     "dataset 'frequencies_hz': expected finite numbers"),
    (_replace("mesh/cells", np.array([[0, 1, 2, 10 ** 6]])),
     "dataset 'mesh/cells': expected point numbers from 0 to 65"),
    (lambda f: f["mesh"].attrs.__setitem__("cell_type", ""),
     r"attribute 'cell_type' of mesh = '' with 4 points per cell: expected 'tetra' \(4 "
     r"points\) or 'triangle' \(3 points\)"),
    (_set_attr("provenance", "{not json"), "attribute 'provenance': expected a JSON object"),
    (_set_attr("n_rigid_modes", 9), "attribute 'n_rigid_modes' = 9: expected a whole number "
                                    "from 0 to 4"),
    (_set_attr("format_version", 2), "expected a whole number from 1 to 1"),
], ids=["missing", "type", "strings", "shape", "nan", "cells", "cell-type", "provenance",
        "rigid", "version"])
def test_a_damaged_modes_file_is_a_modes_file_error_naming_it(modes_file, edit, words):
    """Defect 4: read_modes let through a type h5py cannot map (ValueError), a provenance
    that is no JSON (JSONDecodeError), datasets of strings (ValueError) and of wrong
    shapes or values, and a cell type the export does not know (accepted: the export or
    the run failed later with an IndexError or KeyError, or computed with NaN). Each is a ModesFileError (exit 2) naming the file and the dataset
    or attribute."""
    _edit(modes_file, edit)
    with pytest.raises(ModesFileError, match=words) as err:
        read_modes(modes_file)
    assert str(err.value).startswith(f"{modes_file}: ")


def test_a_modes_file_with_a_damaged_shape_is_refused_before_it_is_allocated(modes_file):
    """Defect 4, found by the fuzz test: a flipped byte in a dataset's shape made h5py
    allocate hundreds of GiB (MemoryError). A dataset larger than its file could hold even
    compressed is refused first (here 8 TiB of chunks never written: no storage)."""
    def edit(f):
        del f["frequencies_hz"]
        f.create_dataset("frequencies_hz", shape=(2 ** 40,), dtype=float, chunks=(1024,))
    _edit(modes_file, edit)
    with pytest.raises(ModesFileError, match=r"dataset 'frequencies_hz' of shape "
                                             r"\(1099511627776,\): more than the"):
        read_modes(modes_file)


def test_a_truncated_modes_file_is_a_modes_file_error(modes_file):
    """Defect 4: truncated modes files (every 97th length) are ModesFileErrors."""
    raw = modes_file.read_bytes()
    cut = modes_file.with_name("cut.h5")
    for n in range(0, len(raw), 97):
        cut.write_bytes(raw[:n])
        with pytest.raises(ModesFileError) as err:
            read_modes(cut)
        assert str(err.value).startswith(f"{cut}: "), n


def test_a_modes_file_that_crashes_hdf5_is_a_modes_file_error(modes_file, monkeypatch,
                                                              capsys, tmp_path):
    """Defect 4, found by the fuzz test: some flipped bytes (in a variable-length string's
    heap) crash libhdf5 itself with SIGSEGV, which no except clause sees. `gears export`
    reads a user's modes file once in a child process first (check_modes_file): its death
    is a ModesFileError naming the file, exit 2. Here the child is made to die that way."""
    import housing.modes_file as modes_module
    from coupling.cli.main import main

    check_modes_file(modes_file)                     # a sound file passes
    monkeypatch.setattr(modes_module, "_CHECK",
                        "import os, signal; os.kill(os.getpid(), signal.SIGSEGV)")
    with pytest.raises(ModesFileError, match="the HDF5 library crashed reading it, SIGSEGV"
                       ) as err:
        check_modes_file(modes_file)
    assert str(err.value).startswith(f"{modes_file}: ")
    assert main(["export", "modes", str(modes_file), "-o", str(tmp_path / "pv")]) == 2
    assert f"gears: error: {modes_file}: not a readable GEARS modes file (the HDF5 library " \
           "crashed" in capsys.readouterr().err


def test_gears_export_of_a_damaged_modes_file_exits_2_naming_it(modes_file, tmp_path):
    """Defect 4 at the command line: a truncated modes file and one with a dataset of the
    wrong shape: exit 2, the file named, no traceback."""
    raw = modes_file.read_bytes()
    cut = tmp_path / "cut.h5"
    cut.write_bytes(raw[:len(raw) // 2])
    _edit(modes_file, _replace("damping_ratios", np.zeros(3)))
    script = ("import sys\nfrom coupling.cli.main import main\n"
              "print([main(['export', 'modes', p, '-o', p + '.pv']) for p in sys.argv[1:]])")
    done = subprocess.run([sys.executable, "-c", script, str(cut), str(modes_file)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert done.stdout.strip() == "[2, 2]", done.stderr
    assert "Traceback" not in done.stderr
    assert f"gears: error: {cut}: not a readable GEARS modes file" in done.stderr
    assert f"gears: error: {modes_file}: dataset 'damping_ratios' of shape (3,)" in done.stderr


def test_a_measured_file_with_strings_for_numbers_is_an_input_error(tmp_path):
    """Found on the way (`gears compare`'s reader): a measured.h5 whose S_m holds strings
    raised ValueError from NumPy; a backlash attribute that is no number, ValueError."""
    from coupling.experiment.compare_inputs import _backlash, _read_measured

    path = tmp_path / "measured.h5"
    with h5py.File(path, "w") as f:
        f["time_s"] = np.arange(4.0)
        f["S_m"] = np.array(["a"] * 4, dtype=h5py.string_dtype())
        f.attrs["reference"] = "mean"
    with pytest.raises(GearsInputError, match="expected a measured.h5 written by") as err:
        _read_measured(path)
    assert str(err.value).startswith(f"{path}: ")

    class Record:
        meta = {"mesh_backlash_m": "0.1 mm"}
        attrs, path = {}, Path("measured.h5")
    with pytest.raises(GearsInputError, match=r"run.h5: attribute mesh_backlash_m: backlash "
                                              r"B0 = 0.1 mm: expected a positive length"):
        _backlash(None, Record(), "mesh", Record(), Path("run.h5"))

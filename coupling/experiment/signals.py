"""Pickup signal files: CSV with a header line (any of , ; or tab between columns) and WAV
(one channel per signal), read into the roles `gears measure` uses and written.
"""
from __future__ import annotations

import warnings

import numpy as np

from coupling.errors import GearsInputError
from coupling.experiment.wav_file import read_wav


def write_signals(signals: dict, path) -> None:
    """CSV with a header line, or WAV (32-bit float, one channel per signal after time)."""
    from pathlib import Path

    if Path(path).suffix.lower() == ".wav":
        from scipy.io import wavfile

        t = signals["time_s"]
        # A WAV file holds an integer rate and starts at 0: runs start at 0, and the
        # scene's sample rate should be a whole number of Hz.
        rate = int(round(1.0 / np.median(np.diff(t))))
        data = np.column_stack([signals[c] for c in signals if c != "time_s"])
        wavfile.write(path, rate, data.astype(np.float32))
        return
    write_csv(signals, path)


def write_csv(signals: dict, path) -> None:
    cols = list(signals)
    data = np.column_stack([signals[c] for c in cols])
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")


ROLES = ("time_s", "pinion_V", "gear_V", "accel_m_per_s2")   # what measure reads, in order


def _delimiter(line: str) -> str | None:
    """The CSV's delimiter, from its first row of numbers (a name in the header may hold
    a comma; numbers do not): comma, semicolon or tab, whichever it uses most (a DAQ's
    export uses any of them); None splits on white space."""
    counts = {d: line.count(d) for d in ("\t", ";", ",")}
    best = max(counts, key=counts.get)       # the most used; a tie goes to tab, then ;
    return best if counts[best] else None


def _row_fault(lines: list[str], delimiter: str | None, names: list[str]) -> str | None:
    """Where NumPy refused the rows, in the file's terms: the first line (from 1, the
    header's line 1) whose count of values is not the header's, or whose value is no
    number; None when neither (NumPy's own reason is then shown). NumPy's message counts
    rows without the header and hints at its own ``usecols``, no option of gears."""
    for number, line in enumerate(lines[1:], start=2):
        text = line.split("#", 1)[0]               # what loadtxt reads: no comment
        if not text.strip():
            continue                               # blank lines are skipped
        values = text.split(delimiter)
        if len(values) != len(names):
            return (f"line {number}: expected {len(names)} values (the header's columns: "
                    f"{', '.join(names)}), found {len(values)}")
        for name, value in zip(names, values):
            try:
                float(value.replace("_", "?"))     # NumPy reads no 1_000, Python would
            except ValueError:
                found = repr(value.strip()[:40]) if value.strip() else "an empty field"
                return (f"line {number}, column {name!r}: expected CSV with a header line "
                        f"and numbers, found {found}")
    return None


def read_signals(path, columns=None, channels=None) -> dict:
    """A pickup file: CSV with a header or a WAV file at its sample rate; returns the
    channels under the names of ``ROLES`` (time [s], the two pickups [V], the
    accelerometer when there is one).

    ``columns``: the CSV header's names for time, pinion, gear [, accelerometer], in that
    order (default: the ROLES names themselves). ``channels``: the WAV channel numbers,
    from 1, of pinion, gear [, accelerometer] (default 1, 2 [, 3])."""
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        raise GearsInputError(f"{path}: expected a pickup signal file (CSV or WAV)")
    for given, what in ((columns, "columns"), (channels, "channels")):
        if given and len(set(given)) != len(given):
            raise GearsInputError(f"{path}: {what} {list(given)}: expected each one once (a "
                                  "channel read twice makes S meaningless)")
    wav = path.suffix.lower() == ".wav"
    if (columns and wav) or (channels and not wav):
        raise GearsInputError(f"{path}: " + ("columns name a CSV's columns: for a WAV file "
                                             "give channels" if wav else "channels number a "
                                             "WAV file's channels: for a CSV give columns"))
    if wav:
        rate, data = read_wav(path)
        if data.shape[1] < 2 or len(data) < 16:
            raise GearsInputError(f"{path}: expected at least 2 channels (pinion, gear) and "
                                  f"16 samples, found {data.shape[1]} and {len(data)}")
        numbers = list(channels) if channels else list(range(1, min(data.shape[1], 3) + 1))
        if len(numbers) not in (2, 3) or not all(1 <= c <= data.shape[1] for c in numbers):
            raise GearsInputError(f"{path}: channels {numbers}: expected 2 or 3 channel "
                                  f"numbers (pinion, gear[, accelerometer]) from 1 to "
                                  f"{data.shape[1]}")
        out = {"time_s": np.arange(len(data)) / float(rate)}
        out.update((role, data[:, c - 1]) for role, c in zip(ROLES[1:], numbers))
        return out
    wanted = list(columns) if columns else list(ROLES[:3])
    if len(wanted) not in (3, 4):
        raise GearsInputError(f"{path}: columns {wanted}: expected 3 or 4 names (time, "
                              "pinion, gear[, accelerometer])")
    try:
        text = path.read_text(encoding="utf-8-sig")          # a BOM is no name
    except (OSError, UnicodeDecodeError) as exc:
        raise GearsInputError(f"{path}: expected a CSV text file in UTF-8 ({exc})") from None
    # Lines as NumPy reads them (universal newlines), so that their numbers agree.
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    first = next((line for line in lines[1:] if line.strip()), lines[0])   # of numbers
    delimiter = _delimiter(first)
    names = [n.strip() for n in lines[0].split(delimiter)]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)      # no rows: said below
            data = np.loadtxt(path, delimiter=delimiter, skiprows=1, ndmin=2,
                              encoding="utf-8-sig")
    except ValueError as exc:
        raise GearsInputError(f"{path}: " + (_row_fault(lines, delimiter, names) or
                                             "expected CSV with a header line and numbers "
                                             f"({exc})")) from None
    for need in wanted:
        if need not in names:
            raise GearsInputError(f"{path}: expected a column {need!r} in the header line "
                                  f"(it has {', '.join(n for n in names if n) or 'none'})")
    if data.shape[0] < 16 or data.shape[1] != len(names):
        raise GearsInputError(f"{path}: expected at least 16 rows of {len(names)} numbers "
                              f"(the header's columns), found {data.shape[0]} rows of "
                              f"{data.shape[1]}")
    if not columns:          # the file names its roles: the accelerometer if it has one
        wanted += [ROLES[3]] if ROLES[3] in names else []
    return {role: data[:, names.index(name)] for role, name in zip(ROLES, wanted)}

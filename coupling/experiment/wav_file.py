"""Reading a pickup WAV file whose every fault is a GearsInputError naming the file.

The header is walked here, chunk by chunk, before SciPy decodes the samples: SciPy lets a
cut header through as ``struct.error``, a header-only file as an empty array, and a file
cut short of its frames as a mere warning (it returns the frames that are left). Here a
file whose header promises more than the file holds is an error, whatever is missing: a
measurement silently shortened would give S over a shorter time than was recorded, and a
frame lost in the middle of a channel cannot be told from one lost at its end
(docs/inputs.md, "WAV files").

Units: the rate in Hz (frames per second); sizes in bytes.
"""
from __future__ import annotations

import os
import struct
import warnings
from dataclasses import dataclass

import numpy as np

from coupling.errors import GearsInputError

_PCM, _FLOAT, _EXTENSIBLE = 0x0001, 0x0003, 0xFFFE
_GUID_TAIL = {"<": b"\x00\x00\x10\x00\x80\x00\x00\xaa\x00\x38\x9b\x71",
              ">": b"\x00\x00\x00\x10\x80\x00\x00\xaa\x00\x38\x9b\x71"}


@dataclass(frozen=True)
class WavLayout:
    """What a WAV header says: ``rate`` [Hz], ``channels``, ``frame_bytes`` (all channels
    of one instant), ``bits`` per sample, sample ``kind`` ('int' or 'float') and
    ``frames`` [-], every one of them present in the file."""

    rate: int
    channels: int
    frame_bytes: int
    bits: int
    kind: str
    frames: int


def read_wav(path) -> tuple[int, np.ndarray]:
    """The rate [Hz] and the samples, shape (frames, channels), as floats (the file's
    integers or floats unscaled), of a complete WAV file; a GearsInputError naming the
    file for anything else."""
    layout = wav_layout(path)
    if layout.frames == 0:
        raise GearsInputError(f"{path}: expected WAV samples after the header, found none "
                              "(a header-only file)")
    from scipy.io import wavfile

    # The walk found every chunk whole and the fmt fields consistent, so SciPy should read
    # the file; if it still fails or warns of something it skipped, the file is not one
    # this reader vouches for: an error, never a traceback nor a warning that scrolls past.
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", wavfile.WavFileWarning)
            # Chunks SciPy does not know (a recorder's bext, cue, smpl) were walked whole.
            warnings.filterwarnings("ignore", "Chunk .* not understood",
                                    wavfile.WavFileWarning)
            rate, data = wavfile.read(path)
    except (ValueError, TypeError, struct.error, OSError, EOFError, ZeroDivisionError,
            wavfile.WavFileWarning) as exc:
        raise GearsInputError(f"{path}: expected a WAV file of PCM or IEEE float samples "
                              f"({exc})") from None
    with np.errstate(invalid="ignore"):       # a signalling NaN stays NaN, said later
        data = np.asarray(data, float).reshape(len(data), -1)
    if data.shape != (layout.frames, layout.channels):
        raise GearsInputError(f"{path}: the header says {layout.frames} frames of "
                              f"{layout.channels} channels, the decoder found "
                              f"{data.shape[0]} of {data.shape[1]}")
    return int(rate), data


def wav_layout(path) -> WavLayout:
    """Walk the RIFF chunks of ``path``; a GearsInputError naming the file unless the
    header is whole and consistent and the file holds every frame it announces."""
    size = os.path.getsize(path)
    with open(path, "rb") as f:
        riff = f.read(12)
        if len(riff) < 12 or riff[:4] not in (b"RIFF", b"RIFX") or riff[8:12] != b"WAVE":
            raise GearsInputError(f"{path}: expected a WAV file (RIFF ... WAVE at its start), "
                                  f"found {riff[:12]!r}" + (" (truncated)" if len(riff) < 12
                                                            else ""))
        order = "<" if riff[:4] == b"RIFF" else ">"
        end = struct.unpack(order + "I", riff[4:8])[0] + 8      # the RIFF chunk's end
        fmt, data, pos = _chunks(f, path, order, end, size)
    # Every chunk whole, yet the RIFF header counts more: chunks lost at the end (a last
    # odd chunk's missing pad byte aside: nothing of it is lost).
    if end > size + (pos == size + 1):
        raise GearsInputError(f"{path}: the RIFF header says {end} bytes, the file holds "
                              f"{size}: truncated")
    return _layout(path, order, fmt, data)


def _chunks(f, path, order: str, end: int, size: int) -> tuple[bytes, tuple[int, int], int]:
    """The fmt chunk's bytes, the data chunk's (offset, size) and where the walk ended
    [bytes], walking every chunk up to the RIFF end ``end`` [bytes]; each must lie within
    it and within the file's ``size`` [bytes]."""
    fmt, data, pos = None, None, 12
    while pos < min(end, size):
        f.seek(pos)
        head = f.read(8)
        if pos + 8 > min(end, size):
            raise GearsInputError(f"{path}: a chunk header cut at byte {min(end, size)} "
                                  f"(expected 8 bytes from byte {pos}): " +
                                  ("truncated" if size < end else "the RIFF chunk ends there"))
        name, length = head[:4], struct.unpack(order + "I", head[4:])[0]
        body = pos + 8
        if body + length > min(end, size):
            raise GearsInputError(f"{path}: " + _overrun(name, fmt, order, length,
                                                         min(end, size) - body, size < end))
        if name == b"fmt ":
            if fmt is not None or data is not None:
                raise GearsInputError(f"{path}: a second fmt chunk at byte {pos} (or one "
                                      "after the data): expected one, before the data")
            fmt = f.read(length)
        elif name == b"data":
            if data is not None or fmt is None:
                raise GearsInputError(f"{path}: a data chunk at byte {pos}: expected one, "
                                      "after the fmt chunk")
            data = (body, length)
        pos = body + length + (length & 1)          # odd chunks carry a pad byte
    if fmt is None or data is None:
        found = ("neither" if fmt is None and data is None else
                 "no fmt chunk" if fmt is None else "no data chunk")
        raise GearsInputError(f"{path}: expected a fmt and a data chunk in the WAV file, "
                              f"found {found}")
    return fmt, data, pos


def _overrun(name: bytes, fmt, order: str, length: int, held: int, cut: bool) -> str:
    """Why a chunk of ``length`` bytes with ``held`` bytes after its header is wrong: the
    file was cut (``cut``: in frames for a data chunk, when the fmt chunk tells a frame's
    size) or the chunk runs past the RIFF chunk's end."""
    if not cut:
        return (f"chunk {_id(name)} of {length} bytes runs past the RIFF chunk's end "
                f"({held} bytes after its header): expected chunks inside it")
    frame = 0
    if name == b"data" and fmt is not None and len(fmt) >= 16:
        frame = _fmt_fields(fmt, order)[4]
    if frame >= 1:
        return (f"the header says {length // frame} frames, the file holds "
                f"{held // frame}: truncated")
    return f"chunk {_id(name)} says {length} bytes, the file holds {held}: truncated"


def _id(name: bytes) -> str:
    """A chunk id as the WAV specification writes it: "fmt ", "data" (other bytes
    escaped)."""
    return '"' + name.decode("ascii", "backslashreplace") + '"'


def _fmt_fields(fmt: bytes, order: str) -> tuple:
    """(format tag, channels, rate [Hz], bytes per second, frame bytes, bits) of a fmt
    chunk, the tag of an extensible one resolved from its sub-format GUID."""
    tag, channels, rate, per_second, frame, bits = struct.unpack(order + "HHIIHH", fmt[:16])
    if tag == _EXTENSIBLE and len(fmt) >= 40 and fmt[28:40] == _GUID_TAIL[order]:
        tag = struct.unpack(order + "I", fmt[24:28])[0]
    return tag, channels, rate, per_second, frame, bits


def _layout(path, order: str, fmt: bytes, data: tuple[int, int]) -> WavLayout:
    """The checked fmt fields and frame count (``data``: the chunk's offset and size)."""
    if len(fmt) < 16:
        raise GearsInputError(f"{path}: fmt chunk of {len(fmt)} bytes: expected at least 16")
    tag, channels, rate, per_second, frame, bits = _fmt_fields(fmt, order)
    if tag not in (_PCM, _FLOAT):
        raise GearsInputError(f"{path}: sample format {tag:#06x}: expected PCM (1) or IEEE "
                              "float (3)")
    if channels < 1 or rate < 1:
        raise GearsInputError(f"{path}: {channels} channels at {rate} Hz: expected at least "
                              "one channel and a rate of at least 1 Hz")
    width = frame // channels if frame % channels == 0 else 0     # bytes per sample
    fits = (tag == _FLOAT and bits == 8 * width in (32, 64)) or \
           (tag == _PCM and 1 <= bits <= 8 * width and 1 <= width <= 8
            and (bits > 8 or width == 1))       # SciPy reads 8 bits or fewer as bytes
    if not fits:
        raise GearsInputError(f"{path}: {bits}-bit {'float' if tag == _FLOAT else 'PCM'} "
                              f"samples in {frame}-byte frames of {channels} channels: "
                              "expected frames of whole samples that hold their bits")
    if tag == _PCM and per_second != rate * frame:
        raise GearsInputError(f"{path}: {per_second} bytes per second: expected the rate "
                              f"times the frame size, {rate} x {frame} = {rate * frame}")
    offset, length = data
    if length % frame:
        raise GearsInputError(f"{path}: data chunk of {length} bytes: expected whole frames "
                              f"of {frame} bytes")
    return WavLayout(rate, channels, frame, bits, "float" if tag == _FLOAT else "int",
                     length // frame)

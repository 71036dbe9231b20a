"""Order tracking of a run (`gears orders`; docs/numerics.md, "Order tracking").

Computed order tracking: the reference shaft's angle phi(t) = integral of its speed [rad]
turns time into shaft revolutions; each signal is resampled at constant angle steps
(``samples_per_rev`` per revolution, linear interpolation) and cut into blocks of
``revs_per_block`` whole revolutions. A Hann-windowed FFT of a block gives the signal's
orders (cycles per revolution) with a resolution of 1 / revs_per_block; a whole order falls
on a bin, so its amplitude carries no scalloping loss. Each block's speed is the mean over
it: 2 pi revs_per_block / its duration [rad/s]. An order's peak position is refined by a
parabola through the log amplitudes of its bin and the neighbours.

Beside it, a short-time spectrum against speed (fixed-length time blocks, flat-top window)
for lines that do not turn with the shaft, such as the universal motor's torque
pulsation at 2 f_m.

Levels in dB: re 1e-6 m/s^2 for accelerations, re 1e-6 m for displacements, re 1 N for
forces (other units: re 1 of that unit).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def db_reference(name: str) -> tuple[float, str]:
    """(reference value, its text) for a signal's dB, from the unit in its name."""
    if name.endswith("_m_per_s2"):
        return 1e-6, "1e-6 m/s^2"
    if name.endswith("_N"):
        return 1.0, "1 N"
    if name.endswith("_m"):
        return 1e-6, "1e-6 m"
    return 1.0, "1"


def to_db(amplitude, reference: float):
    return 20.0 * np.log10(np.maximum(np.asarray(amplitude, float), 1e-300) / reference)


def shaft_angle(t: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """phi(t) [rad]: the trapezoidal integral of |speed| [rad/s] from t[0]."""
    w = np.abs(np.asarray(speed, float))
    return np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t))])


@dataclass
class OrderMap:
    """Order spectra against speed: ``amplitude[i, j]`` is order ``orders[j]`` in block i,
    whose mean speed is ``speed[i]`` [rad/s] and centre time ``time[i]`` [s]."""

    speed: np.ndarray
    time: np.ndarray
    orders: np.ndarray
    amplitude: np.ndarray
    revs_per_block: int

    def cut(self, order: float):
        """(amplitude of ``order`` in each block, its refined position [orders])."""
        j = int(round(order * self.revs_per_block))
        if not 0 < j < len(self.orders) - 1:
            return np.full(len(self.speed), np.nan), np.full(len(self.speed), np.nan)
        amp = self.amplitude[:, j]
        a = np.log(np.maximum(self.amplitude[:, j - 1:j + 2], 1e-300))
        denom = a[:, 0] - 2 * a[:, 1] + a[:, 2]
        shift = np.where(denom < 0, 0.5 * (a[:, 0] - a[:, 2]) / np.where(denom < 0, denom, 1),
                         0.0)
        return amp, (j + np.clip(shift, -0.5, 0.5)) / self.revs_per_block


def order_map(t, phi, x, revs_per_block: int = 8, samples_per_rev: int = 256,
              overlap: float = 0.5) -> OrderMap:
    """The order spectra of x(t) against the reference angle phi(t) (module docstring)."""
    keep = np.concatenate([[True], np.diff(phi) > 0])      # phi strictly increasing
    t, phi, x = t[keep], phi[keep], np.asarray(x, float)[keep]
    dphi = 2 * math.pi / samples_per_rev
    grid = np.arange(phi[0], phi[-1], dphi)
    xs, ts = np.interp(grid, phi, x), np.interp(grid, phi, t)
    n = revs_per_block * samples_per_rev
    step = max(1, int(round(n * (1.0 - overlap))))
    w = np.hanning(n)
    gain = w.sum() / 2.0
    speeds, times, spectra = [], [], []
    for start in range(0, len(xs) - n + 1, step):
        block = xs[start:start + n]
        spectra.append(np.abs(np.fft.rfft((block - block.mean()) * w)) / gain)
        duration = ts[start + n - 1] - ts[start] + (ts[start + n - 1] - ts[start + n - 2])
        speeds.append(2 * math.pi * revs_per_block / duration)
        times.append(0.5 * (ts[start] + ts[start + n - 1]))
    orders = np.arange(n // 2 + 1) / revs_per_block
    amp = np.array(spectra) if spectra else np.zeros((0, len(orders)))
    return OrderMap(np.array(speeds), np.array(times), orders, amp, revs_per_block)


def _flattop(n: int) -> np.ndarray:
    """The flat-top window (amplitude accuracy within 0.01 dB between bins)."""
    k = np.arange(n) / (n - 1)
    a = (0.21557895, 0.41663158, 0.277263158, 0.083578947, 0.006947368)
    return sum(((-1) ** i) * ai * np.cos(2 * math.pi * i * k) for i, ai in enumerate(a))


@dataclass
class FrequencyMap:
    """Short-time spectra: ``amplitude[i, j]`` at ``frequency[j]`` [Hz] in block i of mean
    speed ``speed[i]`` [rad/s]."""

    speed: np.ndarray
    time: np.ndarray
    frequency: np.ndarray
    amplitude: np.ndarray

    def cut(self, frequency: float) -> np.ndarray:
        """The largest amplitude within one bin of ``frequency`` in each block."""
        df = self.frequency[1] - self.frequency[0]
        sel = np.abs(self.frequency - frequency) <= df
        return self.amplitude[:, sel].max(axis=1) if sel.any() else \
            np.full(len(self.speed), np.nan)


def frequency_map(t, speed, x, block_s: float = 0.05, overlap: float = 0.5) -> FrequencyMap:
    """Flat-top short-time spectra of x(t) over blocks of ``block_s`` seconds, with each
    block's mean |speed|."""
    dt = float(np.median(np.diff(t)))
    n = max(16, int(round(block_s / dt)))
    step = max(1, int(round(n * (1.0 - overlap))))
    w = _flattop(n)
    gain = w.sum() / 2.0
    speeds, times, spectra = [], [], []
    for start in range(0, len(t) - n + 1, step):
        block = np.asarray(x[start:start + n], float)
        spectra.append(np.abs(np.fft.rfft((block - block.mean()) * w)) / gain)
        speeds.append(float(np.mean(np.abs(speed[start:start + n]))))
        times.append(float(t[start + n // 2]))
    freq = np.fft.rfftfreq(n, dt)
    amp = np.array(spectra) if spectra else np.zeros((0, len(freq)))
    return FrequencyMap(np.array(speeds), np.array(times), freq, amp)


def overall_level(t, speed, x, block_s: float = 0.05):
    """(mean |speed| [rad/s], RMS of x about its block mean) per block of ``block_s``."""
    dt = float(np.median(np.diff(t)))
    n = max(2, int(round(block_s / dt)))
    speeds, rms = [], []
    for start in range(0, len(t) - n + 1, n):
        block = np.asarray(x[start:start + n], float)
        speeds.append(float(np.mean(np.abs(speed[start:start + n]))))
        rms.append(float(np.sqrt(np.mean((block - block.mean()) ** 2))))
    return np.array(speeds), np.array(rms)

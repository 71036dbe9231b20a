"""Spectra of a run's signals and where the gear meshes' orders fall in them (the whine
lines: docs/numerics.md, "Mesh stiffness and transmission error").

A mesh's order n lies at n z_p f_p, f_p the pinion shaft's mean rotation frequency [Hz]
over the analysed window; an order's amplitude is the largest spectral amplitude within
``band`` (relative) of it, which holds the line when the speed drifts a little.
"""
from __future__ import annotations

import math

import numpy as np

ORDERS = (1, 2, 3)


def analysis_window(t: np.ndarray, window_s: float) -> np.ndarray:
    """The samples of the last ``window_s`` seconds (a mask)."""
    return t >= t[-1] - window_s


def amplitude_spectrum(t: np.ndarray, x: np.ndarray):
    """(f [Hz], single-sided amplitude of each sinusoid [x's unit]) of x sampled at the
    uniform times t, mean removed, Hann window (amplitudes corrected for its gain)."""
    dt = float(np.median(np.diff(t))) if len(t) > 2 else 1.0
    w = np.hanning(len(x))
    amp = 2 * np.abs(np.fft.rfft((x - x.mean()) * w)) / max(w.sum(), 1e-300)
    return np.fft.rfftfreq(len(x), dt), amp


def mesh_frequency(result, gear: str, window_s: float) -> float:
    """z_p times the pinion's mean rotation frequency over the window [Hz], or NaN when
    the result does not say which shaft and teeth the pinion has."""
    meta = result.meta
    shaft, teeth = meta.get(f"{gear}_pinion_shaft"), meta.get(f"{gear}_pinion_teeth")
    speed = result.signals.get(f"speed_{shaft}_rad_per_s")
    if shaft is None or teeth is None or speed is None:
        return math.nan
    sel = analysis_window(result.t, window_s)
    return abs(float(np.mean(speed[sel]))) * int(teeth) / (2 * math.pi)


def order_amplitudes(f, amp, f_mesh: float, band: float = 0.01) -> dict:
    """{order: (its frequency [Hz], the largest amplitude within +-band of it, or None
    when the spectrum does not reach it)}."""
    out = {}
    for n in ORDERS:
        fn = n * f_mesh
        sel = (f >= fn * (1 - band)) & (f <= fn * (1 + band))
        out[n] = (fn, float(amp[sel].max()) if sel.any() else None)   # None: past Nyquist
    return out


def mesh_signals(result, gear: str) -> dict:
    """The mesh's signals whose spectra show its orders: {label: (name, unit)}."""
    names = {"mesh force": (f"{gear}_impact_force_N", "N"),
             "dynamic transmission error": (f"{gear}_dte_m", "m")}
    return {k: v for k, v in names.items() if v[0] in result.signals}


def mesh_orders_summary(result, gears, window_s: float) -> dict:
    """For summary.json, per mesh: its frequency [Hz] over the window and the amplitudes at
    its orders of the mesh force, the DTE and every housing acceleration."""
    sel = analysis_window(result.t, window_s)
    t = result.t[sel]
    out = {}
    for gear in gears:
        f_mesh = mesh_frequency(result, gear, window_s)
        if not math.isfinite(f_mesh) or len(t) < 16:
            continue
        entry = {"mesh_frequency_Hz": f_mesh, "window_s": float(t[-1] - t[0])}
        signals = {label: name for label, (name, _) in mesh_signals(result, gear).items()}
        signals.update({name: name for name in result.signals
                        if name.startswith("housing_") and "_accel_" in name})
        for label, name in signals.items():
            f, amp = amplitude_spectrum(t, result.signals[name][sel])
            entry[name] = {f"order_{n}": {"frequency_Hz": fn, "amplitude": a}
                           for n, (fn, a) in order_amplitudes(f, amp, f_mesh).items()}
        out[gear] = entry
    return out

"""PNG plots in the style of the paper's figures 9-15. Each function takes ``ax=None``,
returns the figure and never shows it."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from coupling.run.files import written
from coupling.run.spectra import (ORDERS, amplitude_spectrum, analysis_window, mesh_frequency,
                                  mesh_signals)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _axes(ax, title):
    plt = _pyplot()
    if ax is None:
        fig, ax = plt.subplots(figsize=(8, 3.6), dpi=110)
    else:
        fig = ax.figure
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    return fig, ax


def _window(t, window):
    if window is None:
        return np.ones_like(t, dtype=bool)
    return (t >= window[0]) & (t <= window[1])


def plot_relative_displacement(result, gear, B0, window=None, ax=None):
    """S(t) [mm] with the +-B0 levels (paper Figs. 9 and 14)."""
    fig, ax = _axes(ax, f"Relative displacement S ({gear})")
    t, S = result.t, result.signals[f"{gear}_S_m"]
    sel = _window(t, window)
    ax.plot(t[sel], 1e3 * S[sel], lw=0.7, color="k")
    for level in (B0, -B0):
        ax.axhline(1e3 * level, color="tab:red", ls="--", lw=0.9)
    ax.set_xlabel("Time (s)")
    ax.set_ylabel("S (mm)")
    return fig


def plot_impact_force(result, gear, window=None, ax=None):
    """Impact force f_i [N] (paper Figs. 10 and 15)."""
    fig, ax = _axes(ax, f"Impact force ({gear})")
    t, f = result.t, result.signals[f"{gear}_impact_force_N"]
    sel = _window(t, window)
    ax.plot(t[sel], f[sel], lw=0.7, color="k")
    ax.set_xlabel("Time (s)")
    ax.set_ylabel("Impact force (N)")
    return fig


def plot_signal(result, name, label, title, window=None, scale=1.0, ax=None):
    fig, ax = _axes(ax, title)
    t = result.t
    sel = _window(t, window)
    ax.plot(t[sel], scale * result.signals[name][sel], lw=0.7, color="k")
    ax.set_xlabel("Time (s)")
    ax.set_ylabel(label)
    return fig


def plot_speeds(result, ax=None):
    fig, ax = _axes(ax, "Shaft speeds")
    for name, data in result.signals.items():
        if name.startswith("speed_"):
            ax.plot(result.t, data, lw=0.9, label=name[6:-10])
    ax.set_xlabel("Time (s)")
    ax.set_ylabel("Speed (rad/s)")
    ax.legend()
    return fig


def plot_housing_acceleration(result, sensor, window=None, ax=None):
    """Lateral (y, z) acceleration of the housing at a sensor [m/s^2] (paper Fig. 13)."""
    fig, ax = _axes(ax, f"Housing acceleration at {sensor}")
    t = result.t
    sel = _window(t, window)
    for d, color in (("y", "k"), ("z", "tab:blue")):
        a = result.signals[f"housing_{sensor}_accel_{d}_m_per_s2"]
        ax.plot(t[sel], a[sel], lw=0.6, color=color, label=d)
    ax.set_xlabel("Time (s)")
    ax.set_ylabel("Acceleration (m/s$^2$)")
    ax.legend()
    return fig


def mark_mesh_orders(ax, result, gears, window_s: float):
    """Dashed lines at each mesh's orders 1-3 (coupling.run.spectra), labelled."""
    for gear in gears:
        f_mesh = mesh_frequency(result, gear, window_s)
        if not np.isfinite(f_mesh):
            continue
        for n in ORDERS:
            ax.axvline(n * f_mesh, color="tab:red", ls="--", lw=0.6, alpha=0.7)
            ax.annotate(f"{n}x mesh ({n * f_mesh:.0f} Hz)" if n == 1 else f"{n}x",
                        (n * f_mesh, 1.0), xycoords=("data", "axes fraction"),
                        xytext=(3, -12), textcoords="offset points", fontsize=7,
                        color="tab:red")


def plot_housing_spectrum(result, sensor, window_s: float = 0.5, ax=None, gears=()):
    """Amplitude spectrum of the lateral housing acceleration over the last ``window_s`` s
    (Hann window; amplitudes of the sinusoids [m/s^2], log scale), the meshes' orders
    marked."""
    fig, ax = _axes(ax, f"Spectrum of the housing acceleration at {sensor} "
                        f"(last {window_s:g} s)")
    t = result.t
    sel = analysis_window(t, window_s)
    top = 0.0
    for d, color in (("y", "k"), ("z", "tab:blue")):
        a = result.signals[f"housing_{sensor}_accel_{d}_m_per_s2"][sel]
        f, amp = amplitude_spectrum(t[sel], a)
        # a log scale: the whine lines sit decades below the impacts' resonances
        ax.semilogy(f, np.maximum(amp, 1e-30), lw=0.7, color=color, label=d)
        top = max(top, float(amp.max()) if len(amp) else 0.0)
    dt = float(np.median(np.diff(t[sel]))) if sel.sum() > 2 else 1.0
    ax.set_xlim(0, min(10000.0, 0.5 / dt))
    if top > 0:
        ax.set_ylim(top * 1e-5, top * 3)
    mark_mesh_orders(ax, result, gears, window_s)
    ax.set_xlabel("Frequency (Hz)")
    ax.set_ylabel("Amplitude (m/s$^2$)")
    ax.legend()
    return fig


def plot_mesh_spectra(result, gear, window_s: float = 0.5):
    """The mesh force's and the dynamic transmission error's amplitude spectra over the
    last ``window_s`` s, with the mesh orders marked."""
    plt = _pyplot()
    signals = mesh_signals(result, gear)
    fig, axes = plt.subplots(len(signals), 1, figsize=(9, 3.2 * len(signals)), squeeze=False)
    t = result.t
    sel = analysis_window(t, window_s)
    dt = float(np.median(np.diff(t[sel]))) if sel.sum() > 2 else 1.0
    for ax, (label, (name, unit)) in zip(axes[:, 0], signals.items()):
        f, amp = amplitude_spectrum(t[sel], result.signals[name][sel])
        scale, shown = (1e6, "um") if unit == "m" else (1.0, unit)
        ax.semilogy(f, np.maximum(amp * scale, 1e-30), lw=0.7, color="k")
        ax.set_xlim(0, min(10000.0, 0.5 / dt))
        top = float(np.max(amp * scale)) if len(amp) else 1.0
        ax.set_ylim(max(top * 1e-6, 1e-30), top * 3)
        mark_mesh_orders(ax, result, [gear], window_s)
        ax.set_title(f"Spectrum of the {label} of {gear} (last {window_s:g} s)")
        ax.set_xlabel("Frequency (Hz)")
        ax.set_ylabel(f"Amplitude ({shown})")
        ax.grid(True, alpha=0.3)
    return fig


def write_plots(result, gears_B0: dict, out_dir: Path, zoom=None) -> list[Path]:
    """All the run's plots as PNG files in ``out_dir``; returns their paths."""
    plt = _pyplot()
    out_dir = Path(out_dir)
    saved = []

    def save(fig, name):
        path = out_dir / name
        fig.tight_layout()
        with written(path) as tmp:
            fig.savefig(tmp, format="png")
        plt.close(fig)
        saved.append(path)

    save(plot_speeds(result), "speeds.png")
    for gear, B0 in gears_B0.items():
        save(plot_relative_displacement(result, gear, B0), f"{gear}_S.png")
        save(plot_impact_force(result, gear), f"{gear}_impact_force.png")
        if zoom is not None:
            save(plot_relative_displacement(result, gear, B0, zoom), f"{gear}_S_zoom.png")
            save(plot_impact_force(result, gear, zoom), f"{gear}_impact_force_zoom.png")
            save(plot_signal(result, f"{gear}_pinion_accel_rad_per_s2",
                             "Rotational acceleration (rad/s$^2$)",
                             f"Rotational acceleration of the pinion ({gear})", zoom),
                 f"{gear}_pinion_acceleration_zoom.png")
    for name in result.signals:
        if name.startswith("housing_") and name.endswith("_accel_y_m_per_s2"):
            sensor = name[len("housing_"):-len("_accel_y_m_per_s2")]
            save(plot_housing_acceleration(result, sensor), f"housing_{sensor}_accel.png")
            if zoom is not None:
                save(plot_housing_acceleration(result, sensor, zoom),
                     f"housing_{sensor}_accel_zoom.png")
            save(plot_housing_spectrum(result, sensor, gears=list(gears_B0)),
                 f"housing_{sensor}_spectrum.png")
    for gear in gears_B0:
        if f"{gear}_dte_m" in result.signals:      # a mesh whose stiffness or error varies
            save(plot_mesh_spectra(result, gear), f"{gear}_spectra.png")
    for name in result.signals:
        if name.startswith("bearing_") and name.endswith("_axial_e_m"):
            save(plot_signal(result, name, "Axial displacement (um)",
                             f"Axial displacement at bearing {name[8:-10]}", zoom, 1e6),
                 f"{name[:-2]}.png")
    return saved

"""The plots of `gears compare`: S of both records with the +-B0 levels (and a zoom), the
housing accelerations and their amplitude spectra.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from coupling.run.plots import _axes, _pyplot      # one look for all the PNGs


ZOOM_S = 0.02                 # length of the zoomed S plot [s]: a few rattle periods


# ------------------------------------------------------------------ plots
def plot_S(t, S_sim, S_meas, bands, title, ax=None):
    """Both S(t) [mm] on the common time base with the contact levels ``bands``: a list of
    (centre [m], B0 [m], label, line style)."""
    fig, ax = _axes(ax, title)
    ax.plot(t, 1e3 * S_sim, lw=0.8, color="tab:blue", label="simulated")
    ax.plot(t, 1e3 * S_meas, lw=0.8, color="tab:orange", alpha=0.85, label="measured")
    for centre, B0, label, style in bands:
        ax.axhline(1e3 * (centre + B0), color="tab:red", ls=style, lw=0.9, label=label)
        ax.axhline(1e3 * (centre - B0), color="tab:red", ls=style, lw=0.9)
    ax.set_xlabel("Time (s)")
    ax.set_ylabel("S (mm)")
    # Below the axes: the S traces fill the band where a legend would go.
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)
    return fig


def plot_accel(t: dict, a: dict, title, ax=None):
    """Both accelerations [m/s^2] over time, each on its own samples."""
    fig, ax = _axes(ax, title)
    ax.plot(t["simulated"], a["simulated"], lw=0.5, color="tab:blue", label="simulated")
    ax.plot(t["measured"], a["measured"], lw=0.5, color="tab:orange", alpha=0.8,
            label="measured")
    ax.set_xlabel("Time (s)")
    ax.set_ylabel("Acceleration (m/s$^2$)")
    ax.legend(fontsize=7)
    return fig


def plot_accel_spectrum(spectra: dict, f_max: float, title, ax=None):
    """Amplitude spectra [m/s^2] of both accelerations, log scale, up to ``f_max`` [Hz]."""
    fig, ax = _axes(ax, title)
    for k, color in (("simulated", "tab:blue"), ("measured", "tab:orange")):
        f, amp = spectra[k]
        band = (f > 0) & (f <= f_max)
        ax.semilogy(f[band], np.maximum(amp[band], 1e-300), lw=0.6, color=color, label=k)
    ax.set_xlim(0, f_max)
    ax.set_xlabel("Frequency (Hz)")
    ax.set_ylabel("Amplitude (m/s$^2$)")
    ax.legend(fontsize=7)
    return fig


def _S_bands(B0, reference, mean_sim, mean_meas, c_meas):
    """The contact levels to draw around the plotted (maybe mean-removed) S."""
    if reference == "level":
        return [(0.0, B0, "$\\pm B_0$ (absolute level, both)", "--")]
    return [(-mean_sim, B0, "$\\pm B_0$ about the simulation's zero", "--"),
            (c_meas - mean_meas, B0, "$c \\pm B_0$, measured (c: midrange of S)", ":")]


def _write_plots(out: Path, gear, tc, S_sim, S_meas, B0, reference, c_meas, accel_plot,
                 accel_name) -> list[str]:
    plt = _pyplot()
    written = []

    def save(fig, name):
        fig.tight_layout()
        fig.savefig(out / name)
        plt.close(fig)
        written.append(name)

    if reference == "mean":
        mean_sim, mean_meas = float(S_sim.mean()), float(S_meas.mean())
        S_sim, S_meas = S_sim - mean_sim, S_meas - mean_meas
        note = "means removed"
    else:
        mean_sim = mean_meas = 0.0
        note = "absolute level"
    bands = _S_bands(B0, reference, mean_sim, mean_meas, c_meas)
    save(plot_S(tc, S_sim, S_meas, bands, f"Relative displacement S ({gear}, {note})"),
         "compare_S.png")
    zoom = tc >= tc[-1] - ZOOM_S
    save(plot_S(tc[zoom], S_sim[zoom], S_meas[zoom], bands,
                f"Relative displacement S ({gear}, {note}), last "
                f"{1e3 * (tc[-1] - tc[zoom][0]):.3g} ms"), "compare_S_zoom.png")
    if accel_plot is not None:
        save(plot_accel(accel_plot["t"], accel_plot["a"],
                        f"Acceleration: {accel_name} and the accelerometer"),
             "compare_accel.png")
        save(plot_accel_spectrum(accel_plot["spectra"], accel_plot["f_max"],
                                 "Amplitude spectra of the accelerations (Hann window)"),
             "compare_accel_spectrum.png")
    return written

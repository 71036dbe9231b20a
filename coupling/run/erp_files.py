"""The ERP's files (`gears erp`, and `gears run` for a housed run with stored states and a
meshed modes file): erp.png (spectrum, third-octave bands, level against speed), erp.csv
(lines), erp_bands.csv, erp_speed.csv, erp.h5 (all of it, with the surface and the
radiation matrix) and erp_density.xdmf (+ .h5: the ERP density per surface cell in each
band, ParaView's time = the band's centre frequency [Hz]). What is computed and how:
coupling/run/erp.py, docs/numerics.md "Equivalent radiated power".
"""
from __future__ import annotations

import contextlib
import csv
import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from coupling.errors import GearsInputError
from coupling.run import erp
from coupling.run.files import written

RPM = 60.0 / (2 * math.pi)
#: The analysis window of the spectrum: the last 0.5 s, as the housing spectra.
STEADY_WINDOW_S = 0.5
DENSITY = "erp_density"


@dataclass
class ErpRequest:
    """The air, the radiation efficiency, the spectrum's window [s] (None: the last 0.5 s)
    and the frequencies [Hz] whose third-octave bands the density file holds (None: all)."""

    rho_kg_per_m3: float = erp.RHO_AIR_KG_PER_M3
    c_m_per_s: float = erp.C_AIR_M_PER_S
    efficiency: erp.Efficiency = 1.0
    efficiency_text: str = "1"
    window_s: Optional[tuple] = None
    density_frequencies_Hz: Optional[list] = None


def has_erp(result, modes) -> bool:
    """Whether a run can have an ERP: modal coordinates in stored states and a modes file
    whose mesh has cells."""
    from coupling.run.paraview import modal_dofs

    states = getattr(result, "states", None) or {}
    return (modes is not None and len(getattr(modes, "cells", ())) > 0
            and len(states.get("time_s", ())) >= 16
            and len(modal_dofs(result.layout.get("dof_names", []))[0]) > 0)


def reference_speed(result):
    """(shaft name, its |speed| [rad/s] at the signals' times) of the first mesh's pinion
    shaft, or the first recorded speed; (None, None) without one."""
    meta = result.meta
    shaft = next((meta.get(f"{g}_pinion_shaft") for g in result.gear_names()
                  if meta.get(f"{g}_pinion_shaft")), None)
    names = [k for k in result.signals if k.startswith("speed_")]
    key = f"speed_{shaft}_rad_per_s" if shaft else (names[0] if names else None)
    if key not in result.signals:
        return None, None
    return key[len("speed_"):-len("_rad_per_s")], np.abs(result.signals[key])


def write_erp(result, modes, out_dir: Path, request: ErpRequest = ErpRequest()) -> list:
    """Every ERP file in ``out_dir``; returns their paths."""
    try:
        rad = erp.radiator(modes, request.rho_kg_per_m3, request.c_m_per_s,
                           request.efficiency)
    except ValueError as exc:
        raise GearsInputError(str(exc)) from None
    t, q = erp.run_modal_coordinates(result, modes.n_modes)
    if request.window_s is None:
        sel = erp.analysis_window(t, STEADY_WINDOW_S)
    else:
        t0, t1 = request.window_s
        sel = (t >= t0 - 1e-12) & (t <= t1 + 1e-12)
    if sel.sum() < 16:
        raise GearsInputError(f"ERP window: expected at least 16 stored states in it, found "
                              f"{int(sel.sum())} (state interval "
                              f"{float(np.median(np.diff(t))):g} s)")
    sp = erp.spectrum(rad, t[sel], q[sel])
    shaft, speed = reference_speed(result)
    speed_at_states = None if speed is None else np.interp(t, result.t, speed)
    levels = erp.level_against_speed(rad, t, q, speed_at_states)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = [_figure(out_dir, sp, levels, shaft, request),
             _lines_csv(out_dir, sp), _bands_csv(out_dir, sp),
             _speed_csv(out_dir, levels, shaft),
             _h5(out_dir, rad, sp, levels, shaft, request)]
    files += _density_xdmf(out_dir, modes, rad, sp, request.density_frequencies_Hz)
    return files


def _csv(path: Path, header, rows) -> Path:
    with written(path) as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(header)
            w.writerows(rows)
    return path


def _lines_csv(out_dir, sp) -> Path:
    e, tot = erp.to_db(sp.elastic_W), erp.to_db(sp.total_W)
    return _csv(out_dir / "erp.csv",
                ["frequency_Hz", "erp_elastic_W", "erp_total_W", "erp_elastic_dB_re_1e-12_W",
                 "erp_total_dB_re_1e-12_W"],
                ([f"{f:.6g}", f"{a:.6e}", f"{b:.6e}", f"{c:.3f}", f"{d:.3f}"]
                 for f, a, b, c, d in zip(sp.f_Hz, sp.elastic_W, sp.total_W, e, tot)))


def _bands_csv(out_dir, sp) -> Path:
    e, tot = erp.to_db(sp.band_elastic_W), erp.to_db(sp.band_total_W)
    return _csv(out_dir / "erp_bands.csv",
                ["band_nominal_Hz", "band_centre_Hz", "lower_Hz", "upper_Hz", "erp_elastic_W",
                 "erp_total_W", "erp_elastic_dB_re_1e-12_W", "erp_total_dB_re_1e-12_W"],
                ([f"{erp.nominal_centre(c):g}", f"{c:.6g}", f"{lo:.6g}", f"{hi:.6g}",
                  f"{a:.6e}", f"{b:.6e}", f"{x:.3f}", f"{y:.3f}"]
                 for c, lo, hi, a, b, x, y in
                 zip(sp.band_centres_Hz, sp.band_lower_Hz, sp.band_upper_Hz,
                     sp.band_elastic_W, sp.band_total_W, e, tot)))


def _speed_csv(out_dir, levels, shaft) -> Path:
    return _csv(out_dir / "erp_speed.csv",
                ["time_s", "speed_rad_per_s", "speed_rpm", "erp_elastic_W", "erp_total_W",
                 "erp_elastic_dB_re_1e-12_W", "erp_total_dB_re_1e-12_W", "shaft"],
                ([f"{t:.6g}", f"{w:.6g}", f"{w * RPM:.6g}", f"{e:.6e}", f"{tot:.6e}",
                  f"{float(erp.to_db(e)):.3f}", f"{float(erp.to_db(tot)):.3f}", shaft or ""]
                 for t, w, e, tot in levels))


def _h5(out_dir, rad, sp, levels, shaft, request) -> Path:
    import h5py

    path = out_dir / "erp.h5"
    with written(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs.update({"rho_kg_per_m3": rad.rho_kg_per_m3, "c_m_per_s": rad.c_m_per_s,
                            "radiation_efficiency": request.efficiency_text,
                            "n_rigid_modes": rad.n_rigid_modes,
                            "window_start_s": sp.window_s[0], "window_end_s": sp.window_s[1],
                            "sample_interval_s": sp.sample_interval_s,
                            "nyquist_Hz": sp.nyquist_Hz, "reference_shaft": shaft or "",
                            "dB_reference": "1e-12 W"})

            def put(name, data, unit):
                f.create_dataset(name, data=np.asarray(data)).attrs["unit"] = unit

            put("frequency_Hz", sp.f_Hz, "Hz")
            put("erp_elastic_W", sp.elastic_W, "W")
            put("erp_total_W", sp.total_W, "W")
            put("bands/centre_Hz", sp.band_centres_Hz, "Hz")
            put("bands/lower_Hz", sp.band_lower_Hz, "Hz")
            put("bands/upper_Hz", sp.band_upper_Hz, "Hz")
            put("bands/erp_elastic_W", sp.band_elastic_W, "W")
            put("bands/erp_total_W", sp.band_total_W, "W")
            put("bands/erp_density_elastic_W_per_m2", sp.band_density_W_per_m2, "W/m^2")
            put("speed/time_s", levels[:, 0], "s")
            put("speed/speed_rad_per_s", levels[:, 1], "rad/s")
            put("speed/erp_elastic_W", levels[:, 2], "W")
            put("speed/erp_total_W", levels[:, 3], "W")
            put("surface/triangles", rad.surface.cells, "point numbers of the modes file")
            put("surface/areas_m2", rad.surface.areas_m2, "m^2")
            put("surface/normals", rad.surface.normals, "1")
            put("radiation_matrix_m2", rad.R, "m^2 per (modal velocity)^2")
    return path


def _figure(out_dir, sp, levels, shaft, request) -> Path:
    from coupling.run.plots import _pyplot

    plt = _pyplot()
    fig = plt.figure(figsize=(11, 7.5))
    a1 = fig.add_subplot(2, 1, 1)
    a2, a3 = fig.add_subplot(2, 2, 3), fig.add_subplot(2, 2, 4)
    sel = sp.f_Hz > 0
    a1.plot(sp.f_Hz[sel], erp.to_db(sp.total_W[sel]), lw=0.6, color="0.6",
            label="total (rigid-body modes included)")
    a1.plot(sp.f_Hz[sel], erp.to_db(sp.elastic_W[sel]), lw=0.8, label="elastic modes")
    a1.set_xscale("log")
    a1.set_xlim(max(10.0, sp.f_Hz[1]), sp.nyquist_Hz)
    top = float(np.max(erp.to_db(sp.total_W[sel]))) if sel.any() else 0.0
    a1.set_ylim(top - 100, top + 5)
    a1.set_xlabel("Frequency (Hz)")
    a1.set_ylabel("ERP per line (dB re 1e-12 W)")
    a1.set_title(f"Equivalent radiated power of the housing, {sp.window_s[0]:.3g} to "
                 f"{sp.window_s[1]:.3g} s (rho c = {request.rho_kg_per_m3 * request.c_m_per_s:.4g}"
                 f" kg/(m^2 s), sigma = {request.efficiency_text}; df = "
                 f"{sp.f_Hz[1] - sp.f_Hz[0]:.3g} Hz, Nyquist "
                 f"{sp.nyquist_Hz:.4g} Hz)", fontsize=9)
    a1.grid(True, which="both", alpha=0.3)
    a1.legend(fontsize=8)
    x = np.arange(len(sp.band_centres_Hz))
    a2.bar(x - 0.2, erp.to_db(sp.band_elastic_W), 0.4, label="elastic")
    a2.bar(x + 0.2, erp.to_db(sp.band_total_W), 0.4, color="0.6", label="total")
    step = max(1, len(x) // 8)
    a2.set_xticks(x[::step])
    a2.set_xticklabels([f"{erp.nominal_centre(c):g}" for c in sp.band_centres_Hz[::step]],
                       fontsize=7)
    if len(x):
        lo = float(np.min(erp.to_db(sp.band_elastic_W)))
        a2.set_ylim(max(lo - 5, float(np.max(erp.to_db(sp.band_total_W))) - 120), None)
    a2.set_xlabel("Third-octave band centre (Hz)")
    a2.set_ylabel("ERP (dB re 1e-12 W)")
    a2.set_title("Third-octave bands", fontsize=9)
    a2.legend(fontsize=7)
    a2.grid(True, axis="y", alpha=0.3)
    have_speed = levels.size and np.all(np.isfinite(levels[:, 1]))
    xs = levels[:, 1] * RPM if have_speed else levels[:, 0]
    a3.plot(xs, erp.to_db(levels[:, 2]), ".-", lw=0.8, ms=3, label="elastic")
    a3.plot(xs, erp.to_db(levels[:, 3]), ".-", lw=0.8, ms=3, color="0.6", label="total")
    a3.set_xlabel(f"Speed of {shaft} (rpm)" if have_speed else "Time (s)")
    a3.set_ylabel("ERP, 0.05 s blocks (dB re 1e-12 W)")
    a3.set_title("Level against speed (lines from 20 Hz)", fontsize=9)
    a3.legend(fontsize=7)
    a3.grid(True, alpha=0.3)
    fig.tight_layout()
    path = out_dir / "erp.png"
    with written(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path


def surface_mesh(surface):
    """(points index (n,) into the modes file's points, triangles into that index) of a
    surface: only the points the surface uses."""
    used, inverse = np.unique(surface.cells, return_inverse=True)
    return used, inverse.reshape(surface.cells.shape)


def _density_xdmf(out_dir, modes, rad, sp, frequencies) -> list:
    """erp_density.xdmf: per chosen band (all bands, or those holding ``frequencies``), the
    elastic ERP density of each surface cell [W/m^2]; time value = band centre [Hz]."""
    import meshio

    bands = np.arange(len(sp.band_centres_Hz))
    if frequencies:
        bands = np.unique([b for f in frequencies for b in bands
                           if sp.band_lower_Hz[b] <= f < sp.band_upper_Hz[b]])
        if len(bands) == 0:
            raise GearsInputError(f"--density-at-hz: no third-octave band of the spectrum "
                                  f"({sp.band_lower_Hz[0]:.3g} to {sp.band_upper_Hz[-1]:.4g} Hz)"
                                  f" holds {', '.join(f'{f:g}' for f in frequencies)} Hz")
    used, tri = surface_mesh(rad.surface)
    part = Path(out_dir) / ".erp_density.part"
    shutil.rmtree(part, ignore_errors=True)
    part.mkdir()
    names = [f"{DENSITY}.xdmf", f"{DENSITY}.h5"]
    try:
        with contextlib.chdir(part), meshio.xdmf.TimeSeriesWriter(names[0]) as w:
            w.write_points_cells(np.asarray(modes.points, float)[used], [("triangle", tri)])
            for b in bands:
                w.write_data(float(sp.band_centres_Hz[b]), cell_data={
                    "erp_density_W_per_m2": [sp.band_density_W_per_m2[b]]})
        for name in names:
            os.replace(part / name, Path(out_dir) / name)
    finally:
        shutil.rmtree(part, ignore_errors=True)
    return [Path(out_dir) / n for n in names]

"""`gears study erp-mesh SCENE`: how the housing's modal ERP converges with its mesh size
(docs/numerics.md, "Equivalent radiated power").

For each mesh size the housing's modes are computed (FEniCSx, cached per size in the
output folder) and each elastic mode's radiation, rho c R_ii = rho c sum_cells A (phi_i.n)^2
[W per (m/s sqrt(kg))^2: the ERP of the mode at unit modal velocity, sigma = 1], is
tabulated with its frequency. Near-degenerate pairs (the grinder's 723/732 Hz and
923/924 Hz bending pairs) turn within the pair from one mesh to the next, so the table also
gives the trace of R over each pair of consecutive elastic modes, which does not depend on
that turn. Writes erp_mesh.csv and erp_mesh.md.
"""
from __future__ import annotations

import csv
import dataclasses
from pathlib import Path
from typing import Callable

import numpy as np

from coupling.run import erp
from coupling.run.files import written


def study_erp_mesh(scene, mesh_sizes, n_modes: int, out_dir: Path,
                   say: Callable[[str], None]) -> list[dict]:
    """One row per (mesh size, elastic mode): frequency [Hz], rho c R_ii, the pair's trace,
    the surface's cells and area."""
    from coupling.run.simulate import housing_modes

    rows = []
    for h in mesh_sizes:
        housing = dataclasses.replace(scene.housing, mesh_size_m=float(h), n_modes=int(n_modes))
        sized = dataclasses.replace(scene, housing=housing)
        say(f"gears study erp-mesh: modes at h = {h * 1e3:g} mm")
        modes = housing_modes(sized, Path(out_dir) / f"h{h * 1e3:g}mm", say=say)
        rad = erp.radiator(modes)
        radiation = rad.rho_c * np.diag(rad.R)
        first = int(modes.n_rigid_modes)
        for i in range(first, modes.n_modes):
            k = i - first
            pair = radiation[i] + radiation[i + 1 if k % 2 == 0 else i - 1] \
                if (k % 2 == 1 or i + 1 < modes.n_modes) else float("nan")
            rows.append({"mesh_size_m": float(h), "mode": i + 1,
                         "frequency_Hz": float(modes.frequencies_hz[i]),
                         "erp_per_unit_modal_velocity_W": float(radiation[i]),
                         "pair": f"{first + 2 * (k // 2) + 1}-{first + 2 * (k // 2) + 2}",
                         "pair_erp_W": float(pair), "surface_cells": rad.surface.n_cells,
                         "surface_area_m2": float(rad.surface.areas_m2.sum())})
    return rows


def write_erp_mesh(rows: list[dict], out_dir: Path) -> list[Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "erp_mesh.csv"
    with written(path) as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    md = out_dir / "erp_mesh.md"
    sizes = sorted({r["mesh_size_m"] for r in rows}, reverse=True)
    pairs = list(dict.fromkeys(r["pair"] for r in rows))
    lines = ["# Modal ERP against mesh size", "",
             "rho c sum A (phi.n)^2 of each pair of elastic modes [W at unit modal velocity, "
             "m/s sqrt(kg)], air at 20 C, sigma = 1; the change from the next coarser mesh "
             "in brackets.", "",
             "| h [mm] | surface cells | " + " | ".join(f"modes {p} [Hz; W]" for p in pairs)
             + " |", "|---" * (2 + len(pairs)) + "|"]
    last = {}
    for h in sizes:
        here = [r for r in rows if r["mesh_size_m"] == h]
        cells = here[0]["surface_cells"]
        cols = []
        for p in pairs:
            m = [r for r in here if r["pair"] == p]
            if not m:
                cols.append("")
                continue
            value = m[0]["pair_erp_W"]
            change = f" ({100 * (value / last[p] - 1):+.2f} %)" if p in last else ""
            cols.append(f"{m[0]['frequency_Hz']:.1f}; {value:.4g}{change}")
            last[p] = value
        lines.append(f"| {h * 1e3:g} | {cells} | " + " | ".join(cols) + " |")
    with written(md) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return [path, md]

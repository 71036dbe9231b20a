"""The response study's files (docs/periodic.md, "The study"): branches.csv (one row per
orbit), sweeps.csv (one row per sweep run), orbits.h5 (each orbit's start state, speed,
holding torque, multipliers and its S and tooth load over the period; each sweep run's
Poincaré section), branches.png and report.md."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from rotor.periodic.floquet import UNIT_CIRCLE_MARGIN

from .family import PARAMETERS
from .measures import measures

FIGURES = ("class", "peak_force_N", "rms_force_N", "contact_fraction", "S_max_over_B0",
           "S_min_over_B0", "impacts_per_period", "housing_accel_peak_m_per_s2")


def branch_rows(branches, gear_name: str) -> list[dict]:
    """One dict per orbit of every branch, with its measures (each orbit's own model: its
    backlash may be the parameter)."""
    rows = []
    for b_idx, br in enumerate(branches):
        for k, pt in enumerate(br.points):
            model = pt.orbit.problem.model
            gear = next(e for e in model.nonlinear if getattr(e, "name", None) == gear_name)
            fig, sig = measures(model, pt.orbit.run, gear.name, gear.B0)
            rows.append({"branch": b_idx, "seed": br.seed, "point": k, "p": pt.p,
                         "stable": pt.floquet.stable,
                         "max_multiplier": pt.floquet.max_modulus,
                         "bifurcation": pt.bifurcation or "", "omega_rad_per_s": pt.orbit.omega,
                         "holding_torque_Nm": pt.orbit.tau,
                         **{f: fig.get(f, "") for f in FIGURES},
                         "_S": sig[f"{gear.name}_S_m"], "_F": sig[f"{gear.name}_impact_force_N"],
                         "_t": pt.orbit.run.t, "_pt": pt})
    return rows


def write_outputs(out_dir: Path, scene, s, fam, pb, gear, branches, sweeps, wall_s) -> dict:
    rows = branch_rows(branches, gear.name)
    _write_csv(out_dir / "branches.csv", rows)
    _write_sweeps(out_dir / "sweeps.csv", sweeps)
    _write_h5(out_dir / "orbits.h5", rows, sweeps, s)
    summary = _summary(scene, s, fam, pb, rows, sweeps, wall_s)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    _plot(out_dir / "branches.png", rows, sweeps, s, scene)
    _plot_sections(out_dir / "sections.png", sweeps, s, scene)
    (out_dir / "report.md").write_text(_report(summary, rows, sweeps, s, scene))
    return summary


def _public(row) -> dict:
    return {k: v for k, v in row.items() if not k.startswith("_")}


def _write_csv(path, rows):
    fields = ["branch", "seed", "point", "p", "stable", "max_multiplier", "bifurcation",
              "omega_rad_per_s", "holding_torque_Nm", *FIGURES]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow(_public(r))


def _write_sweeps(path, sweeps):
    fields = ["direction", "p", "period_multiple", *FIGURES]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for sp in sweeps:
            w.writerow({"direction": sp.direction, "p": sp.p,
                        "period_multiple": sp.period_multiple,
                        **{k: sp.figures.get(k, "") for k in FIGURES}})


def _write_h5(path, rows, sweeps, s):
    import h5py
    with h5py.File(path, "w") as h:
        h.attrs["parameter"] = s.parameter
        h.attrs["unit"] = PARAMETERS[s.parameter]
        for r in rows:
            pt = r["_pt"]
            g = h.create_group(f"branch_{r['branch']}/orbit_{r['point']:04d}")
            g.attrs["p"] = r["p"]
            g.attrs["stable"] = bool(r["stable"])
            g.attrs["bifurcation"] = r["bifurcation"]
            g.attrs["omega_rad_per_s"] = pt.orbit.omega
            g.attrs["holding_torque_Nm"] = pt.orbit.tau
            g.attrs["class"] = r["class"]
            g["q0"], g["v0"] = pt.orbit.q0, pt.orbit.v0
            g["multipliers_re"] = pt.floquet.multipliers.real
            g["multipliers_im"] = pt.floquet.multipliers.imag
            g["time_s"], g["S_m"], g["tooth_load_N"] = r["_t"], r["_S"], r["_F"]
        for k, sp in enumerate(sweeps):
            g = h.create_group(f"sweeps/{sp.direction}_{k:03d}")
            g.attrs["p"] = sp.p
            g.attrs["period_multiple"] = sp.period_multiple
            g["section_S_m_dS_m_per_s"] = sp.section


def _summary(scene, s, fam, pb, rows, sweeps, wall_s) -> dict:
    bifs = [{"branch": r["branch"], "p": r["p"], "kind": r["bifurcation"]}
            for r in rows if r["bifurcation"]]
    return {"scene": scene.name, "parameter": s.parameter, "unit": PARAMETERS[s.parameter],
            "range": [s.p_min, s.p_max], "p_start": s.p_start,
            "mean_speed_mode": fam.mode, "mean_speed_rad_per_s": fam.speed,
            "orbit_period_s": pb.period, "steps_per_orbit": pb.steps,
            "branches": len({r["branch"] for r in rows}), "orbits": len(rows),
            "bifurcations": bifs, "sweep_runs": len(sweeps),
            "sweep_jumps": _jumps(sweeps), "wall_s": wall_s,
            "startups": [{"p": sp.p, "class": sp.figures["class"],
                          "peak_force_N": sp.figures["peak_force_N"],
                          "contact_fraction": sp.figures["contact_fraction"],
                          "housing_accel_peak_m_per_s2":
                              sp.figures.get("housing_accel_peak_m_per_s2"),
                          "branch": landing(rows, sp, s.p_max - s.p_min)}
                         for sp in sweeps if sp.direction == "start-up"],
            "unit_circle_margin": UNIT_CIRCLE_MARGIN}


def landing(rows, point, span: float) -> str:
    """Which branch a run's settled motion lies on: the branch whose orbit nearest in p
    (within 5 % of the range ``span``) has the same class and a peak load within 10 %,
    else 'none'."""
    best = None
    for b in sorted({r["branch"] for r in rows}):
        near = min((r for r in rows if r["branch"] == b), key=lambda r: abs(r["p"] - point.p))
        if abs(near["p"] - point.p) > 0.05 * span:
            continue
        f = point.figures
        if near["class"] == f["class"] and \
                abs(near["peak_force_N"] - f["peak_force_N"]) <= 0.1 * max(f["peak_force_N"], 1e-9):
            d = abs(near["peak_force_N"] - f["peak_force_N"])
            if best is None or d < best[0]:
                best = (d, b, near["stable"])
    if best is None:
        return "none"
    return f"branch {best[1]} ({'stable' if best[2] else 'unstable'} there)"


def _jumps(sweeps) -> list[dict]:
    """Where a sweep changed class or its peak force by more than 30 % between two values."""
    out = []
    for direction in ("up", "down"):
        pts = [sp for sp in sweeps if sp.direction == direction]
        if not pts:
            continue
        for a, b in zip(pts, pts[1:]):
            fa, fb = a.figures["peak_force_N"], b.figures["peak_force_N"]
            if a.figures["class"] != b.figures["class"] or \
                    abs(fb - fa) > 0.3 * max(fa, fb, 1e-12):
                out.append({"direction": direction, "between": [a.p, b.p],
                            "from": a.figures["class"], "to": b.figures["class"],
                            "peak_force_N": [fa, fb]})
    return out


def _plot(path, rows, sweeps, s, scene):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 1, figsize=(8, 8), sharex=True)
    unit = PARAMETERS[s.parameter]
    for ax, key, label in ((axes[0], "peak_force_N", "peak tooth load [N]"),
                           (axes[1], "S_max_over_B0", "max S / B0")):
        for b in sorted({r["branch"] for r in rows}):
            br = [r for r in rows if r["branch"] == b]
            p = np.array([r["p"] for r in br])
            y = np.array([r[key] for r in br], float)
            st = np.array([r["stable"] for r in br])
            color = f"C{b}"
            for k in range(len(br) - 1):
                ax.plot(p[k:k + 2], y[k:k + 2], "-" if st[k] and st[k + 1] else "--",
                        color=color, lw=1.6, label=f"branch {b} ({br[0]['seed']})" if k == 0 else None)
            for r in br:
                if r["bifurcation"]:
                    marker = {"fold": "o", "period-doubling": "s", "neimark-sacker": "D"}[r["bifurcation"]]
                    ax.plot(r["p"], r[key], marker, color="k", mfc="none", ms=8)
        for direction, marker, color in (("up", "^", "0.4"), ("down", "v", "0.4"),
                                         ("start-up", "*", "C3")):
            sp = [x for x in sweeps if x.direction == direction]
            if sp:
                ax.plot([x.p for x in sp], [x.figures[key] for x in sp], marker, color=color,
                        ms=7, ls="none", label=direction if direction == "start-up"
                        else f"sweep {direction}")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel(f"{s.parameter} [{unit}]")
    axes[0].set_title(f"{scene.name}: periodic orbits (solid stable, dashed unstable; "
                      "o fold, s period doubling, D Neimark-Sacker)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _plot_sections(path, sweeps, s, scene):
    """The Poincaré sections (S, S' once per orbit period) of the sweep runs whose samples
    do not repeat, one colour per parameter value."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    loose = [sp for sp in sweeps if not sp.periodic and len(sp.section)]
    fig, ax = plt.subplots(figsize=(7, 5))
    cmap = plt.get_cmap("viridis")
    span = (s.p_max - s.p_min) or 1.0
    for sp in loose:
        ax.plot(sp.section[:, 0] * 1e3, sp.section[:, 1], ".", ms=4,
                color=cmap((sp.p - s.p_min) / span), label=f"{sp.direction} {sp.p:.4g}")
    ax.set_xlabel("S [mm]")
    ax.set_ylabel("dS/dt [m/s]")
    ax.set_title(f"{scene.name}: Poincaré sections of the sweep runs that do not repeat "
                 f"({s.parameter} [{PARAMETERS[s.parameter]}])", fontsize=9)
    if loose and len(loose) <= 16:
        ax.legend(fontsize=7, ncol=2)
    if not loose:
        ax.text(0.5, 0.5, "every sweep run repeats", ha="center", transform=ax.transAxes)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _report(summary, rows, sweeps, s, scene) -> str:
    unit = summary["unit"]
    lines = [f"# Periodic response of {scene.name} in {s.parameter} [{unit}]", "",
             f"Range [{s.p_min:g}, {s.p_max:g}] {unit}, started at {s.p_start:g}; orbit period "
             f"{summary['orbit_period_s'] * 1e3:.4g} ms in {summary['steps_per_orbit']} Newmark "
             f"steps; mean speed {summary['mean_speed_mode']} at "
             f"{summary['mean_speed_rad_per_s']:.6g} rad/s; {summary['wall_s']:.0f} s in all.",
             "", "![branches](branches.png)", "",
             "Poincaré sections of the sweep runs that do not repeat: "
             "[sections.png](sections.png).", "", "## Branches", ""]
    for b in sorted({r["branch"] for r in rows}):
        br = [r for r in rows if r["branch"] == b]
        lines.append(f"- branch {b} (seed {br[0]['seed']}): {len(br)} orbits, p from "
                     f"{min(r['p'] for r in br):.6g} to {max(r['p'] for r in br):.6g}; classes "
                     f"{', '.join(sorted({r['class'] for r in br}))}; stable on "
                     f"{sum(bool(r['stable']) for r in br)} of them; peak tooth load "
                     f"{min(r['peak_force_N'] for r in br):.4g} to "
                     f"{max(r['peak_force_N'] for r in br):.4g} N")
    lines += ["", "## Bifurcations", ""]
    lines += [f"- branch {x['branch']}: {x['kind']} at p = {x['p']:.6g} {unit}"
              for x in summary["bifurcations"]] or ["- none detected"]
    lines += ["", "## Sweeps (brute force, mean speed free)", ""]
    lines += [f"- {j['direction']}: between {j['between'][0]:.6g} and {j['between'][1]:.6g} "
              f"{unit}, {j['from']} -> {j['to']}, peak load {j['peak_force_N'][0]:.4g} -> "
              f"{j['peak_force_N'][1]:.4g} N" for j in summary["sweep_jumps"]] or \
        ["- no jump"]
    housed = any("housing_accel_peak_m_per_s2" in x.figures for x in sweeps)
    acc_head, acc_rule = (" housing accel [m/s^2] |", "---|") if housed else ("", "")

    def acc(figures):
        a = figures.get("housing_accel_peak_m_per_s2")
        return (f" {a:.4g} |" if a is not None else " - |") if housed else ""
    if summary["startups"]:
        lines += ["", "## Start-ups from rest (which branch a run-up falls on)", "",
                  "| p | class | peak load [N] | contact fraction |" + acc_head + " lands on |",
                  "|---|---|---|---|" + acc_rule + "---|"]
        lines += [f"| {x.p:.6g} | {x.figures['class']} | {x.figures['peak_force_N']:.4g} | "
                  f"{x.figures['contact_fraction']:.3f} |{acc(x.figures)} {b['branch']} |"
                  for x, b in zip([sp for sp in sweeps if sp.direction == "start-up"],
                                  summary["startups"])]
    lines += ["", "| direction | p | periodic | class | peak load [N] | contact fraction |"
              + acc_head, "|---|---|---|---|---|---|" + acc_rule]
    lines += [f"| {x.direction} | {x.p:.6g} | {'x%d' % x.period_multiple if x.periodic else 'no'}"
              f" | {x.figures['class']} | {x.figures['peak_force_N']:.4g} | "
              f"{x.figures['contact_fraction']:.3f} |{acc(x.figures)}" for x in sweeps
              if x.direction != "start-up"]
    lines += ["", "## Orbits", "", "| branch | p | stable | max mu | class | peak load [N] | "
              "RMS load [N] | contact fraction | max S/B0 | housing accel [m/s^2] |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['branch']} | {r['p']:.6g} | {'yes' if r['stable'] else 'no'} | "
              f"{r['max_multiplier']:.4f} | {r['class']} | {r['peak_force_N']:.4g} | "
              f"{r['rms_force_N']:.4g} | {r['contact_fraction']:.3f} | {r['S_max_over_B0']:.3f} | "
              f"{_g4(r['housing_accel_peak_m_per_s2'])} |"
              for r in rows]
    return "\n".join(lines) + "\n"


def _g4(x) -> str:
    """A figure to 4 digits, '-' when there is none."""
    return "-" if x in ("", None) else f"{float(x):.4g}"

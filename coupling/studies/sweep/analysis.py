"""A sweep's analysis: each metric's distribution, its sensitivity to each parameter, and
DIR/report.md with its plots.

- distribution: count, mean, standard deviation and quantiles of the variants that ran
  (status 'ok'), a histogram per metric (``hist_METRIC.png``);
- Spearman's rank correlation of each metric with each parameter (any design): a
  monotonic trend, robust to the metric's scale;
- with ``--design sobol``, the first-order and total Sobol indices of each parameter, by
  Saltelli's estimator of S_i and Jansen's of S_Ti on the A, B and AB_i matrices (Saltelli
  et al. 2010, docs/numerics.md "Variance-based sensitivity"), with bootstrap 95 %
  intervals over the base rows;
- a scatter plot of each metric against each parameter (``scatter_METRIC.png``).
"""
from __future__ import annotations

import logging
import math
import re
from pathlib import Path
from typing import Optional

import numpy as np

log = logging.getLogger(__name__)

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


# -------------------------------------------------------------------- estimators
def sobol_indices(f_A, f_B, f_AB):
    """First-order and total Sobol indices from Saltelli's design.

    Parameters
    ----------
    f_A, f_B : array (N,)
        The model at the rows of the base matrices A and B.
    f_AB : array (d, N)
        The model at the rows of AB_i: A with its column i taken from B.

    Returns (S, ST), arrays (d,): S_i = mean(f_B (f_ABi - f_A)) / V (Saltelli et al. 2010,
    Table 2 (b)), S_Ti = mean((f_A - f_ABi)^2) / (2 V) (Jansen; Table 2 (f)), with V the
    variance of f over A and B together. f is first centred on its mean over A and B: the
    estimates' expectations are unchanged, their scatter at small N much smaller.
    """
    f_A, f_B, f_AB = (np.asarray(a, float) for a in (f_A, f_B, f_AB))
    mean = np.mean(np.concatenate([f_A, f_B]))
    f_A, f_B, f_AB = f_A - mean, f_B - mean, f_AB - mean
    V = np.var(np.concatenate([f_A, f_B]))
    if not V > 0:
        nan = np.full(f_AB.shape[0], np.nan)
        return nan, nan.copy()
    S = np.mean(f_B * (f_AB - f_A), axis=1) / V
    ST = 0.5 * np.mean((f_A - f_AB) ** 2, axis=1) / V
    return S, ST


def sobol_with_intervals(f_A, f_B, f_AB, resamples: int = 200, seed: int = 0):
    """(S, ST, S_low, S_high, ST_low, ST_high): the indices and bootstrap 95 % intervals
    (the base rows resampled with replacement)."""
    S, ST = sobol_indices(f_A, f_B, f_AB)
    rng = np.random.default_rng(seed)
    n = len(f_A)
    boot_S, boot_ST = [], []
    for _ in range(resamples):
        i = rng.integers(0, n, n)
        s, st = sobol_indices(np.asarray(f_A)[i], np.asarray(f_B)[i], np.asarray(f_AB)[:, i])
        boot_S.append(s)
        boot_ST.append(st)
    lo_S, hi_S = np.nanpercentile(boot_S, [2.5, 97.5], axis=0)
    lo_ST, hi_ST = np.nanpercentile(boot_ST, [2.5, 97.5], axis=0)
    return S, ST, lo_S, hi_S, lo_ST, hi_ST


def sobol_arrays(variants, rows_by_id: dict, metric: str, d: int):
    """f_A, f_B, f_AB of one metric from the variants' roles ('A3', 'B3', 'AB1:3'); None
    when a base row's variant is missing or failed (the estimator needs every row)."""
    n = sum(1 for v in variants for r in v.roles if r.startswith("A") and ":" not in r)
    f_A, f_B, f_AB = np.full(n, np.nan), np.full(n, np.nan), np.full((d, n), np.nan)
    for v in variants:
        row = rows_by_id.get(v.id)
        value = row.get(metric) if row is not None and row["status"] == "ok" else None
        for role in v.roles:
            if role.startswith("AB"):
                j, i = (int(x) for x in role[2:].split(":"))
                f_AB[j, i] = np.nan if value is None else value
            elif role[0] in "AB":
                (f_A if role[0] == "A" else f_B)[int(role[1:])] = \
                    np.nan if value is None else value
    if n == 0 or np.isnan(f_A).any() or np.isnan(f_B).any() or np.isnan(f_AB).any():
        return None
    return f_A, f_B, f_AB


def spearman(x, y) -> float:
    """Spearman's rank correlation of x and y (NaN when either is constant)."""
    from scipy.stats import spearmanr

    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    return float(spearmanr(x, y).correlation)


# ------------------------------------------------------------------------- report
def _file_name(metric: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", metric)


def _fmt(x) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.4g}"


def analyse(rows: list[dict], parameters: list[str], metrics: list[str],
            variants=None, sobol: bool = False) -> dict:
    """The figures of report.md as a dict (the tests read it)."""
    ok = [r for r in rows if r["status"] == "ok"]
    out = {"variants": len(rows), "ok": len(ok),
           "not_ok": [(r["id"], r["status"], r["message"]) for r in rows
                      if r["status"] != "ok"],
           "distribution": {}, "spearman": {}, "sobol": {}, "constant": []}
    for m in metrics:
        values = np.array([r[m] for r in ok if r.get(m) is not None], float)
        if len(values) == 0:
            continue
        if np.ptp(values) == 0:
            out["constant"].append(m)
        q = np.quantile(values, QUANTILES)
        out["distribution"][m] = {"n": len(values), "mean": float(values.mean()),
                                  "std": float(values.std(ddof=1)) if len(values) > 1 else 0.0,
                                  "min": float(values.min()), "max": float(values.max()),
                                  **{f"q{int(100 * p):02d}": float(v)
                                     for p, v in zip(QUANTILES, q)}}
        if m in out["constant"]:
            continue
        have = [r for r in ok if r.get(m) is not None]
        out["spearman"][m] = {p: spearman([r[p] for r in have], [r[m] for r in have])
                              for p in parameters}
        if sobol and variants is not None:
            by_id = {r["id"]: r for r in rows}
            arrays = sobol_arrays(variants, by_id, m, len(parameters))
            if arrays is not None:
                S, ST, lo, hi, lo_t, hi_t = sobol_with_intervals(*arrays)
                out["sobol"][m] = {p: {"S": float(S[j]), "ST": float(ST[j]),
                                       "S_95": [float(lo[j]), float(hi[j])],
                                       "ST_95": [float(lo_t[j]), float(hi_t[j])]}
                                   for j, p in enumerate(parameters)}
    return out


def plot_histogram(values, metric: str, ax=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(5, 3.4))
    ax.hist(values, bins=max(5, min(40, int(round(math.sqrt(len(values)))) * 2)),
            color="tab:blue", alpha=0.8)
    for p in (0.05, 0.5, 0.95):
        ax.axvline(np.quantile(values, p), color="k", lw=0.8, ls="--" if p != 0.5 else "-")
    ax.set_xlabel(metric)
    ax.set_ylabel("variants")
    ax.set_title("5 %, 50 %, 95 % quantiles dashed/solid", fontsize=8)
    return fig or ax.figure


def plot_scatter(rows, metric: str, parameters: list[str]):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(parameters)
    cols = min(n, 3)
    fig, axes = plt.subplots((n + cols - 1) // cols, cols, figsize=(4 * cols, 3.2 * (
        (n + cols - 1) // cols)), squeeze=False)
    have = [r for r in rows if r["status"] == "ok" and r.get(metric) is not None]
    for ax, p in zip(axes.flat, parameters):
        ax.plot([r[p] for r in have], [r[metric] for r in have], ".", ms=4)
        ax.set_xlabel(p, fontsize=8)
        ax.set_ylabel(metric, fontsize=8)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    return fig


def write_report(out: Path, rows: list[dict], parameters: list[str], metrics: list[str],
                 info: dict, variants=None, plots: bool = True,
                 wall_s: Optional[float] = None) -> list[Path]:
    """report.md (and its PNGs) in ``out``; returns the files written."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    sobol = info.get("design") == "sobol"
    a = analyse(rows, parameters, metrics, variants, sobol)
    files = []
    lines = [f"# Sweep of {info.get('scene', '?')}", "",
             f"Design: {info.get('design')}"
             + (f", {info['samples']} samples, seed {info.get('seed')}"
                if info.get("samples") else "")
             + f"; {a['variants']} variants in results.csv, {a['ok']} ran to the end"
             + (f"; wall time of the last call {wall_s:.1f} s" if wall_s else "") + ".", "",
             "| parameter | values |", "|---|---|"]
    for p in info.get("parameters", []):
        lines.append(f"| `{p['key']}` | {p['text'].split('=', 1)[1]} |")
    ok = [r for r in rows if r["status"] == "ok"]
    lines += ["", "## Distributions", "",
              "| metric | n | mean | std | min | 5 % | 25 % | 50 % | 75 % | 95 % | max |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for m, d in a["distribution"].items():
        lines.append(f"| {m} | {d['n']} | " + " | ".join(_fmt(d[k]) for k in (
            "mean", "std", "min", "q05", "q25", "q50", "q75", "q95", "max")) + " |")
    if a["constant"]:
        lines += ["", "Constant over the sweep: " + ", ".join(a["constant"]) + "."]
    lines += ["", "## Sensitivity: Spearman rank correlation", "",
              "| metric | " + " | ".join(f"`{p}`" for p in parameters) + " |",
              "|---|" + "---|" * len(parameters)]
    for m, row in a["spearman"].items():
        lines.append(f"| {m} | " + " | ".join(_fmt(row[p]) for p in parameters) + " |")
    if sobol:
        lines += ["", "## Sensitivity: Sobol indices", "",
                  "First-order S_i (Saltelli 2010) and total S_Ti (Jansen) with bootstrap "
                  "95 % intervals; docs/numerics.md \"Variance-based sensitivity\".", ""]
        if not a["sobol"]:
            lines.append("No indices: some rows of the A, B, AB matrices did not run.")
        for m, table in a["sobol"].items():
            lines += [f"**{m}**", "", "| parameter | S_i | 95 % | S_Ti | 95 % |",
                      "|---|---|---|---|---|"]
            for p, s in table.items():
                lines.append(f"| `{p}` | {s['S']:.3f} | {s['S_95'][0]:.3f} to "
                             f"{s['S_95'][1]:.3f} | {s['ST']:.3f} | {s['ST_95'][0]:.3f} to "
                             f"{s['ST_95'][1]:.3f} |")
            lines.append("")
    if a["not_ok"]:
        lines += ["", "## Variants that did not run to the end", "",
                  "| id | status | message |", "|---|---|---|"]
        lines += [f"| {i} | {s} | {msg.replace('|', '/')} |" for i, s, msg in a["not_ok"]]
    if plots and ok:
        lines += ["", "## Plots", ""]
        for m in [m for m in a["distribution"] if m not in a["constant"]]:
            values = [r[m] for r in ok if r.get(m) is not None]
            name = _file_name(m)
            fig = plot_histogram(values, m)
            fig.savefig(out / f"hist_{name}.png", dpi=90)
            plt.close(fig)
            files.append(out / f"hist_{name}.png")
            fig = plot_scatter(rows, m, parameters)
            fig.savefig(out / f"scatter_{name}.png", dpi=80)
            plt.close(fig)
            files.append(out / f"scatter_{name}.png")
            lines.append(f"![{m}](hist_{name}.png) "
                         f"![{m} against the parameters](scatter_{name}.png)")
    report = out / "report.md"
    tmp = out / "report.md.tmp"
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(report)
    return [report] + files

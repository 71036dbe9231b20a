"""Stiff and extreme cases, every scheme and coupling strategy (``gears study stability``).

Each case of ``stability_cases.CASES`` builds a small model from the built-in scenes (``gear-pair``,
``grinder-rigid``) or directly from rotor elements, pushed to one extreme: contact
stiffness up to 1e4 times the paper's, bearing k2 up to 1e10 N/m, zero backlash and a
backlash the teeth never close, grazing contact, zero damping over a long run, steps up to
omega_contact dt = 10, speeds up to 5 times nominal, extreme inertia ratios, and a sweep of
bearing stiffness over seat mass for the three rotor-housing couplings.

Every case runs with every scheme of ``rotor.integrators.SCHEMES`` (looked up at run time,
so new schemes join the study by registering there); a housed case also runs the
partitioned exchanges ('fixed-point', 'aitken', coupling.partitioned) beside the condensed
model. Each run goes through ``rotor.integrators.integrate`` in a worker process of its
own, killed after a wall-time guard, so no case can hang the study. Outcomes:

- ``ok``: reached t_end with every state (q, v, a) and the energy residual finite;
- ``failed-clearly``: stopped with an IntegrationError, StepFailure or GearsError whose
  message says when (a time t = ...) and why; the message is recorded;
- anything else is a defect: ``nan`` (a non-finite value without a clear stop),
  ``exception`` (any other exception, or a worker that died), ``timeout`` (the guard
  fired), ``unclear-failure`` (a GearsError or integrator error that does not say when),
  ``short`` (returned without reaching t_end), ``unstable`` (finished and finite, but the
  mechanical energy rose above the engine's own limit (rotor.integrators.base.ENERGY_GAIN_LIMIT
  times its budget, the initial energy plus all the work put in): energy the scheme made
  up and the engine did not stop, a silent blow-up; see stability_runs.Watch).

Results: ``stability.csv`` (one row per run) and ``stability.md`` (the table, what each
case probes, the defect count and the failure messages).
"""
from __future__ import annotations

import csv
import math
import os
import time
from pathlib import Path
from typing import Optional, Sequence

from coupling.errors import GearsInputError
from coupling.studies.stability_cases import CASES, Case
from coupling.studies.stability_runs import (CLEAR, COLUMNS, LOOSE_ENERGY, NOT_DEFECTS, OK, jobs_of,
                                            run_guarded)
from rotor.integrators import SCHEMES


# ------------------------------------------------------------------------- the study
def run_stability(out_dir, schemes=None, quick: bool = False, say=print,
                  cases: Optional[Sequence[Case]] = None, timeout_s: Optional[float] = None,
                  workers: Optional[int] = None) -> list[Path]:
    """Run every case with every scheme (``schemes``: names of rotor.integrators.SCHEMES,
    default all of them) and write DIR/stability.csv and DIR/stability.md.

    ``quick``: shorter runs (the tests); ``cases``: default :data:`CASES`; ``timeout_s``:
    the wall-time guard per run (default 600 s, quick 120 s); ``workers``: processes at a
    time (default the CPU count, at most 8). Returns the two paths.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    schemes = list(SCHEMES) if schemes is None else list(schemes)
    unknown = [s for s in schemes if s not in SCHEMES]
    if unknown:
        raise GearsInputError(f"schemes: expected names among {', '.join(SCHEMES)}, got "
                              f"{', '.join(unknown)}")
    cases = list(CASES if cases is None else cases)
    timeout_s = timeout_s or (120.0 if quick else 600.0)
    workers = workers or min(os.cpu_count() or 1, 8)
    jobs = jobs_of(cases, schemes)
    say(f"gears study stability: {len(cases)} cases, schemes {', '.join(schemes)}: "
        f"{len(jobs)} runs, {workers} at a time, {timeout_s:g} s guard each"
        + (" (quick)" if quick else ""))
    wall0 = time.perf_counter()
    rows = run_guarded(jobs, quick, timeout_s, workers, say)
    settings = {"quick": quick, "schemes": schemes, "timeout_s": timeout_s, "workers": workers,
                "wall_time_s": time.perf_counter() - wall0}
    csv_path, md_path = out_dir / "stability.csv", out_dir / "stability.md"
    write_csv(rows, csv_path)
    md_path.write_text(markdown(rows, cases, settings))
    say(summary_line(rows))
    return [csv_path, md_path]


def write_csv(rows: Sequence[dict], path: Path) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: _cell(r[k]) for k in COLUMNS})


def _cell(x):
    if isinstance(x, float):
        return repr(x) if not math.isfinite(x) else f"{x:.6g}"
    return x


def summary_line(rows: Sequence[dict]) -> str:
    counts: dict = {}
    for r in rows:
        counts[r["outcome"]] = counts.get(r["outcome"], 0) + 1
    defects = sum(n for o, n in counts.items() if o not in NOT_DEFECTS)
    kinds = ", ".join(f"{n} {o}" for o, n in sorted(counts.items()) if o not in NOT_DEFECTS)
    return (f"{len(rows)} runs: {counts.get(OK, 0)} ok, {counts.get(CLEAR, 0)} failed "
            f"clearly, {defects} defects" + (f" ({kinds})" if kinds else ""))


def _fmt(x, spec: str) -> str:
    return format(x, spec) if isinstance(x, (int, float)) and not isinstance(x, bool) else "-"


def markdown(rows: Sequence[dict], cases: Sequence[Case], settings: dict) -> str:
    s = settings
    runs = "quick (shortened) runs" if s["quick"] else "full runs"
    lines = ["# Stability study", "",
             f"Schemes: {', '.join(s['schemes'])}; {runs}; "
             f"each run in its own process, ended after {s['timeout_s']:g} s; "
             f"{s['workers']} at a time; {s['wall_time_s']:.0f} s in all.", "",
             f"**{summary_line(rows)}.** Outcomes: `ok` (t_end reached, all finite), "
             "`failed-clearly` (stopped with a message that says when and why); anything "
             "else is a defect.", "",
             "| case | scheme | coupling | outcome | energy residual | energy gain "
             "| iterations mean / max | halvings | factorizations | exchanges mean / max "
             "| steps | t reached / t_end [s] | omega_c dt | omega_max dt "
             "| max contact force [N] | state changes | wall [s] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        exchanges = (f"{_fmt(r['mean_interface_iterations'], '.2f')} / "
                     f"{r['max_interface_iterations']}" if r["mean_interface_iterations"] != ""
                     else "-")
        outcome = r["outcome"] if r["outcome"] in NOT_DEFECTS else f"**{r['outcome']}**"
        lines.append(
            f"| {r['case']} | {r['scheme']} | {r['coupling']} | {outcome} | "
            f"{_fmt(r['energy_residual'], '.2e')} | {_fmt(r['energy_gain'], '.2g')} | "
            f"{_fmt(r['mean_iterations'], '.2f')} / "
            f"{_fmt(r['max_iterations'], 'd')} | {_fmt(r['halvings'], 'd')} | "
            f"{_fmt(r['factorizations'], 'd')} | {exchanges} | {_fmt(r['steps'], 'd')} | "
            f"{_fmt(r['t_reached_s'], '.4g')} / {_fmt(r['t_end_s'], '.4g')} | "
            f"{_fmt(r['omega_contact_dt'], '.3g')} | {_fmt(r['omega_max_dt'], '.3g')} | "
            f"{_fmt(r['max_contact_force_N'], '.4g')} | {_fmt(r['state_changes'], 'd')} | "
            f"{_fmt(r['wall_time_s'], '.1f')} |")
    lines += ["", "The energy residual is the largest |E - E0 - W| over the run divided by "
              "the energy scale (positive work in, or the largest mechanical energy); the "
              "energy gain is the engine's own measure, the largest E / (|E0| + W_in) (at most 1 "
              "for any physical motion; above the engine's limit 2 a run is stopped, and one "
              "that finishes above it is `unstable`); "
              "iterations are Newton corrections per step (0: the prediction was accepted); "
              "exchanges are rotor-housing exchanges per step.", "", "## The cases", ""]
    notes = {}
    for r in rows:
        notes.setdefault(r["case"], r["note"])
    for c in cases:
        lines.append(f"- **{c.name}**: {c.probes}" + (f" ({notes[c.name]}.)"
                                                       if notes.get(c.name) else ""))
    failures = [r for r in rows if r["outcome"] != OK]
    lines += ["", "## Failures and defects", ""]
    if not failures:
        lines.append("None: every run reached its end.")
    for r in failures:
        lines.append(f"- {r['case']}, {r['scheme']}, {r['coupling']}: **{r['outcome']}**: "
                     f"{r['message']}" + (f" (scheme: {r['scheme_stats']})"
                                          if r["scheme_stats"] else ""))
    loose = [r for r in rows if r["outcome"] == OK and isinstance(r["energy_residual"], float)
             and r["energy_residual"] > LOOSE_ENERGY]
    if loose:
        lines += ["", f"## Finished, but the energy balance is off by more than "
                  f"{100 * LOOSE_ENERGY:g} %", "",
                  "Stable (no made-up energy beyond the limit), yet inaccurate: the step "
                  "does not resolve what the case excites.", ""]
        for r in loose:
            lines.append(f"- {r['case']}, {r['scheme']}, {r['coupling']}: energy residual "
                         f"{r['energy_residual']:.3g}, energy gain "
                         f"{_fmt(r['energy_gain'], '.2g')}")
    warned = [r for r in rows if r["warnings"]]
    if warned:
        lines += ["", "## Numerical warnings", ""]
        for r in warned:
            lines.append(f"- {r['case']}, {r['scheme']}, {r['coupling']}: {r['warnings']}")
    return "\n".join(lines) + "\n"

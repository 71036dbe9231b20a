"""Error against run time (``gears study accuracy``; docs/numerics.md, "Error against run time").

A ladder of problems with trustworthy references:

- ``clearance``: the one-DOF clearance oscillator (two inertias on a spur mesh with
  backlash, contact damping ratio 0.1), against its exact piecewise solution
  (coupling.studies.clearance_exact);
- ``gear-pair``: the built-in torsional gear pair through its first impacts;
- ``grinder``: the grinder rotor on grounded bearings (``grinder-rigid``) through its first
  impacts.

For the last two the reference is a very fine event-located Newmark run, confirmed by an
independent method (coupling.studies.ivp_reference: scipy's solve_ivp with events, tight
tolerance); the agreement of the two is part of the report. For each problem, scheme and
dt: the largest error of S over B0 (S without its pitch-error term, which jumps once per
revolution), the error of the peak impact force, the largest error
of the contact onset times, the energy-balance residual, the wall time (one warm-up run,
then the median of ``repeats``), iterations per step and factorizations. solve_ivp also
runs as a peer, with its tolerance as the parameter along its line.

Two engines run the schemes: ``native`` (the default; the compiled kernel,
coupling.studies.accuracy_native, its runs timed without the one-off plan) and ``python``
(rotor.integrators.integrate, timed with the model's build and the stepper, as before the
kernel ran every scheme). The native engine's steps cost about 1e3 times less, so its
ladder goes further down in dt where a problem asks (``native_halvings``), and the
solve_ivp peer runs at more tolerances (``native_rtols``) so that its curve covers the
same errors; coupling.studies.accuracy_peer sets newmark-events against it at equal wall
time.
"""
from __future__ import annotations

import csv
import dataclasses
import json
import math
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from coupling.run.steppers import make_stepper
from coupling.studies.clearance_exact import evaluate, exact_clearance
from coupling.studies.ivp_reference import integrate_ivp
from rotor.elements import Disk
from rotor.gear import GearImpact, GearPair
from rotor.integrators import SCHEMES, integrate
from rotor.model import assemble
from rotor.shaft import Shaft

# The clearance oscillator: the grinder's pair (module 1 mm, 14/35), torsion only.
R_P, R_G = 0.007, 0.0175            # pitch radii [m]
J_P, J_G = 6.9e-5, 1.98e-4          # armature side and spindle side [kg m^2]
K_MESH = 680000.0                   # paper's contact spring [N/m]
CLEARANCE_B0, CLEARANCE_V0, CLEARANCE_ZETA = 1e-4, 0.2, 0.1     # [m], [m/s], [-]


def mesh_omega() -> float:
    """Contact frequency sqrt(k (r_p^2/J_p + r_g^2/J_g)) [rad/s] of the clearance pair."""
    return math.sqrt(K_MESH * (R_P ** 2 / J_P + R_G ** 2 / J_G))


def clearance_pair(B0=CLEARANCE_B0, zeta=CLEARANCE_ZETA, speed_p=CLEARANCE_V0 / R_P):
    """Two inertias on a spur mesh, torsion only; ``zeta`` is the contact damping ratio."""
    m_eff = 1.0 / (R_P ** 2 / J_P + R_G ** 2 / J_G)
    c = 2.0 * zeta * mesh_omega() * m_eff
    shafts = [Shaft("p", 0.01, 0.01, 2e11, 8e10, rho=1e-3, torsion_elements=0,
                    initial_speed=speed_p),
              Shaft("g", 0.01, 0.01, 2e11, 8e10, rho=1e-3, start=(0.0, R_P + R_G, 0.0),
                    torsion_elements=0)]
    pair = GearPair("mesh", "spur", "p", 0.005, 14, "g", 0.005, 35, 0.001,
                    math.radians(20.0), K_MESH, B0, c)
    return assemble(shafts, [Disk("jp", "p", 0.005, 0.0, J_P), Disk("jg", "g", 0.005, 0.0, J_G),
                             pair], torsion_only=True)


@dataclass
class Trace:
    """What a run is judged on, sampled at its step times."""

    t: np.ndarray
    S: np.ndarray            # relative displacement without the pitch-error term [m]
    F: np.ndarray            # impact force magnitude (forward + reverse) [N]
    pen: np.ndarray          # (n_t, 2) penetration of each flank [m] (onsets: crossings of 0)


def _observe(model) -> tuple[Callable, dict]:
    gear = next(e for e in model.nonlinear if isinstance(e, GearImpact))
    rows = {"t": [], "S": [], "F": [], "pen": []}

    def on_step(s, info):
        sig = gear.signals(s.t, s.q, s.v, s.a)
        rows["t"].append(s.t)
        # S without its pitch-error term E: E jumps by e once per revolution (the paper's
        # sawtooth), and a pointwise comparison across the jump would measure only when
        # each run's samples fall on either side of it (e / B0 = 0.17 on the grinder).
        # The error of the rotations themselves is in what is left.
        rows["S"].append(sig[f"{gear.name}_S_m"] - gear.pitch_error(s.q))
        rows["F"].append(abs(sig[f"{gear.name}_impact_force_N"]))
        rows["pen"].append((sig[f"{gear.name}_S_m"] - sig[f"{gear.name}_backlash_forward_m"],
                            -sig[f"{gear.name}_S_m"] - sig[f"{gear.name}_backlash_reverse_m"]))
    return on_step, rows


def _trace(rows) -> Trace:
    return Trace(np.array(rows["t"]), np.array(rows["S"]), np.array(rows["F"]),
                 np.array(rows["pen"]).reshape(-1, 2))


def onsets(t, pen) -> np.ndarray:
    """Contact onset times [s]: upward zero crossings of either flank's penetration, by
    linear interpolation between samples."""
    out = []
    for k in range(pen.shape[1]):
        d = pen[:, k]
        i = np.where((d[:-1] <= 0) & (d[1:] > 0))[0]
        out += list(t[i] - d[i] * (t[i + 1] - t[i]) / (d[i + 1] - d[i]))
    return np.sort(np.array(out))


def ivp_trace(model, t_end, t_eval, method="DOP853", rtol=1e-12) -> tuple[Trace, float]:
    """The solve_ivp peer's trace on ``t_eval``, and its wall time [s]: the whole
    integrate_ivp call (its first-order system's setup and the segments), not the trace's
    evaluation of the gear's signals afterwards."""
    w0 = time.perf_counter()
    run = integrate_ivp(model, t_end, t_eval, method=method, rtol=rtol)
    wall = time.perf_counter() - w0
    return _ivp_observed(model, run), wall


def _ivp_observed(model, run) -> Trace:
    """The Trace of a solve_ivp run (the gear's signals evaluated at its output)."""
    on_step, rows = _observe(model)
    for t, q, v in zip(run.t, run.q, run.v):
        on_step(type("S", (), {"t": t, "q": q, "v": v, "a": np.zeros_like(q)}), None)
    return _trace(rows)


#: The native study's least total of timed runs [s]: a run shorter than a tenth of this
#: is repeated beyond ``repeats`` (at most MAX_REPEATS times), so that the median of a
#: sub-millisecond run does not rest on three samples on a shared machine.
MIN_TIMED_S = 0.2
MAX_REPEATS = 200


def timed_median(run, repeats: int, min_total_s: float = 0.0):
    """(the last result of ``run()``, the median wall time [s] of its timed calls): one
    warm-up call, then ``repeats`` timed ones, and more while they total less than
    ``min_total_s`` [s] (at most MAX_REPEATS); the warm-up's time alone when ``repeats``
    is 0."""
    walls = []
    while True:
        w0 = time.perf_counter()
        out = run()
        walls.append(time.perf_counter() - w0)
        timed = walls[1:]
        if len(timed) >= repeats and (repeats == 0 or sum(timed) >= min_total_s
                                      or len(timed) >= MAX_REPEATS):
            break
    return out, (statistics.median(timed) if timed else walls[0])


@dataclass
class Problem:
    name: str
    build: Callable                 # () -> model
    t_end: float                    # [s]
    dts: list                       # the dt ladder [s], each a power-of-two multiple of dt_ref
    B0: float                       # [m]
    exact: Optional[Callable] = None    # t -> (S, F, onsets) for the exact reference
    dt_ref: float = 0.0             # fine reference run's dt [s] (when not exact)
    note: str = ""
    native_halvings: int = 0        # halvings of dt the native engine adds below ``dts``
    native_rtols: tuple = ()        # solve_ivp tolerances the native study adds [-]

    def ladder(self, engine: str) -> list:
        """The dt ladder [s] an engine runs: ``dts``, and on the native engine
        ``native_halvings`` more halvings."""
        extra = self.native_halvings if engine == "native" else 0
        return list(self.dts) + [self.dts[-1] / 2 ** k for k in range(1, extra + 1)]


def _clearance_exact(model):
    omega, B0, V0, zeta = mesh_omega(), CLEARANCE_B0, CLEARANCE_V0, CLEARANCE_ZETA
    m_eff = 1.0 / (R_P ** 2 / J_P + R_G ** 2 / J_G)

    def exact(t_end):
        pieces, on = exact_clearance(0.0, V0, B0, omega, zeta, 1.01 * t_end)
        fine = np.linspace(0.0, t_end, 400001)
        S, V = evaluate(pieces, fine)
        x = np.abs(S) - B0
        F = np.where(x > 0, np.maximum(K_MESH * x + 2 * zeta * omega * m_eff * np.sign(S) * V,
                                       0.0), 0.0)
        return (lambda t: evaluate(pieces, t)[0]), float(F.max()), np.array(on)
    return exact


def problems(quick: bool = False) -> list[Problem]:
    from coupling.scene.build import build_rotor
    from coupling.scene.load import load_scene

    T = math.pi / mesh_omega()                        # contact duration [s]
    t_clear = 6 * (T + 2 * CLEARANCE_B0 / CLEARANCE_V0)
    n_clear = 4 if quick else 7
    # On the native engine the ladder goes 5 halvings further (to T / 10 / 2^11 = 0.12 us,
    # 171k steps in about 0.1 s), to the wall times solve_ivp needs (about 15-30 ms), and
    # solve_ivp runs from rtol 1e-3 to 1e-12, so that the two curves share wall times and
    # errors from 1e-3 B0 down (coupling.studies.accuracy_peer). The quick study keeps the
    # Python study's ladder and tolerances on either engine (the tests compare the two).
    out = [Problem("clearance", clearance_pair, t_clear,
                   [T / 10 / 2 ** k for k in range(n_clear)], CLEARANCE_B0,
                   exact=_clearance_exact(None),
                   note="exact piecewise solution; contact damping ratio 0.1",
                   native_halvings=0 if quick else 5,
                   native_rtols=() if quick else (1e-3, 1e-4, 1e-9, 1e-12))]
    gp = load_scene("gear-pair")
    out.append(Problem("gear-pair", lambda: build_rotor(gp), 0.01 if quick else 0.03,
                       [4e-5 / 2 ** k for k in range(3 if quick else 5)],
                       gp.gears[0].backlash_m, dt_ref=4e-5 / 2 ** (6 if quick else 9),
                       note="fine event-located Newmark, confirmed by solve_ivp",
                       # natively down to 6.25e-7 s (48k steps in about 20 ms), the wall
                       # times of solve_ivp's runs; the reference (7.8e-8 s) stays 8x finer
                       native_halvings=0 if quick else 2))
    if not quick:
        # The grinder rotor with its pitch errors as a smooth once-per-revolution sinusoid
        # of the same amplitude. The paper's sawtooth jumps at theta = 0, where the gear
        # sits at rest: its first contact falls on the jump, and which side of it the gear
        # lands on decides the rest of the run (solve_ivp at different tolerances and the
        # fixed-step schemes disagreed by 0.12 B0): an ill-conditioned reference.
        gr = load_scene("grinder-rigid")
        g = gr.gears[0]
        gr = dataclasses.replace(gr, gears=(dataclasses.replace(
            g, pitch_error=dataclasses.replace(g.pitch_error, kind="sinusoid")),))
        out.append(Problem("grinder", lambda: build_rotor(gr), 0.02,
                           [4e-5 / 2 ** k for k in range(5)], gr.gears[0].backlash_m,
                           dt_ref=4e-5 / 2 ** 7,
                           note="grinder-rigid with sinusoidal pitch errors; fine "
                                "event-located Newmark, confirmed by solve_ivp"))
    return out


@dataclass
class Row:
    scene: str
    scheme: str
    dt: float
    wall_s: float
    err_S_over_B0: float
    err_peak_force_rel: float
    err_onset_s: float
    energy_residual: float
    iterations_per_step: float
    factorizations: int
    steps: int
    status: str = "ok"
    extra: dict = field(default_factory=dict)
    engine: str = "python"          # which engine ran the scheme ('' for solve_ivp)
    prepare_s: float = math.nan     # the native plan's one-off build [s] (not in wall_s)


def _run(problem: Problem, scheme: str, dt: float):
    model = problem.build()
    stepper = make_stepper(model, scheme, rtol=1e-10)
    on_step, rows = _observe(model)
    stats = integrate(model, stepper, problem.t_end, dt, on_step=on_step)
    return _trace(rows), stats


def _errors(trace: Trace, ref_S, ref_peak, ref_onsets, B0, t_end):
    err_S = float(np.max(np.abs(trace.S - ref_S(trace.t))) / B0)
    err_F = abs(float(trace.F.max()) - ref_peak) / ref_peak
    on = onsets(trace.t, trace.pen)
    if len(on) and len(ref_onsets):
        # Each reference onset against the nearest computed one (a missed or spurious
        # contact shows as an error of the order of the time between contacts).
        err_on = float(max(np.min(np.abs(on - r)) for r in ref_onsets))
    else:
        err_on = float("nan") if len(ref_onsets) else 0.0
    return err_S, err_F, err_on


def run_once(problem: Problem, scheme: str, dt: float, engine: str):
    """(Trace, RunStats) of one run on ``engine`` ('native' or 'python')."""
    if engine == "native":
        from coupling.studies import accuracy_native

        return accuracy_native.run(problem, scheme, dt)
    return _run(problem, scheme, dt)


def _timed_run(problem: Problem, scheme: str, dt: float, repeats: int, engine: str):
    """(Trace, RunStats, wall [s], prepare [s] or nan): a warm-up, then the median of
    ``repeats``. Python: each run timed whole (the model's build, the stepper, the loop and
    the observation per step); native: the plan's run alone (accuracy_native)."""
    if engine == "native":
        from coupling.studies import accuracy_native

        return accuracy_native.timed_run(problem, scheme, dt, repeats)
    (trace, stats), wall = timed_median(lambda: _run(problem, scheme, dt), repeats)
    return trace, stats, wall, math.nan


def reference(problem: Problem, say=print, engine: str = "native") -> dict:
    """(S(t) callable, peak force, onsets) and the reference's own confirmation; the fine
    run of a problem without an exact solution is on ``engine``."""
    if problem.exact is not None:
        S_of, peak, on = problem.exact(problem.t_end)
        return {"S": S_of, "peak": peak, "onsets": on, "kind": "exact"}
    scheme = "newmark-events" if "newmark-events" in SCHEMES else "newmark"
    say(f"  {problem.name}: reference {scheme} at dt = {problem.dt_ref:.3g} s ({engine})")
    trace, stats = run_once(problem, scheme, problem.dt_ref, engine)

    def S_of(t):
        return np.interp(t, trace.t, trace.S)
    peak = float(trace.F.max())
    on = onsets(trace.t, trace.pen)
    # The independent confirmation: solve_ivp on the coarsest ladder grid.
    grid = trace.t[:: int(round(problem.dts[0] / problem.dt_ref))]
    ivp, wall = ivp_trace(problem.build(), problem.t_end, grid)
    conf = float(np.max(np.abs(ivp.S - S_of(ivp.t))) / problem.B0)
    conf_F = abs(float(ivp.F.max()) - peak) / peak
    say(f"  {problem.name}: solve_ivp (DOP853, rtol 1e-12, events) agrees with the reference "
        f"to {conf:.2e} B0 in S and {conf_F:.2e} in the peak force on its grid ({wall:.1f} s)")
    return {"S": S_of, "peak": peak, "onsets": on, "kind": scheme,
            "confirmation_err_S_over_B0": conf, "confirmation_err_peak_rel": conf_F,
            "reference_wall_s": stats.wall_time_s, "reference_engine": engine}


ENGINES = ("native", "python")
CSV_EXTRA = ("rhs_evaluations", "segments")     # solve_ivp's, from Row.extra


def ivp_rtols(problem: Problem, quick: bool, engine: str) -> list:
    """The solve_ivp peer's tolerances [-] on ``problem``: the Python study's, and on the
    native engine the problem's ``native_rtols`` too (quick: the two of the tests)."""
    base = (1e-6, 1e-8) if quick else (1e-5, 1e-6, 1e-7, 1e-8, 1e-10)
    extra = problem.native_rtols if engine == "native" else ()
    return sorted(set(base) | set(extra), reverse=True)


def study(schemes=None, quick: bool = False, repeats: int = 3, only=None, say=print,
          engine: str = "native") -> dict:
    """Run the ladder (the problems named in ``only``, default all) with the schemes on
    ``engine`` ('native', the compiled kernel, or 'python', the reference engine);
    returns {"rows": [Row], "references": {...}, "engine": engine}."""
    if engine not in ENGINES:
        raise ValueError(f"engine {engine!r}: expected one of {', '.join(ENGINES)}")
    schemes = list(schemes or SCHEMES)
    rows, refs = [], {}
    for p in problems(quick):
        if only and p.name not in only:
            continue
        say(f"gears study accuracy: {p.name} ({p.note}), t_end = {p.t_end:.4g} s, "
            f"{engine} engine")
        ref = reference(p, say, engine)
        refs[p.name] = {k: v for k, v in ref.items() if k not in ("S", "onsets")}
        refs[p.name]["onsets"] = len(ref["onsets"])
        for scheme in schemes:
            for dt in p.ladder(engine):
                try:
                    trace, stats, wall, prep = _timed_run(p, scheme, dt, repeats, engine)
                except Exception as exc:                   # noqa: BLE001 (reported)
                    rows.append(Row(p.name, scheme, dt, math.nan, math.nan, math.nan, math.nan,
                                    math.nan, math.nan, 0, 0, f"failed: {exc}",
                                    engine=engine))
                    continue
                e_S, e_F, e_on = _errors(trace, ref["S"], ref["peak"], ref["onsets"], p.B0,
                                         p.t_end)
                rows.append(Row(p.name, scheme, dt, wall, e_S, e_F, e_on, stats.energy_residual,
                                stats.mean_iterations, stats.factorizations, stats.steps,
                                engine=engine, prepare_s=prep))
                say(f"  {scheme:18s} dt = {dt:9.3g} s: S {e_S:9.2e} B0, peak {e_F:9.2e}, "
                    f"onsets {e_on:9.2e} s, energy {stats.energy_residual:8.1e}, "
                    f"{wall:9.2e} s")
        # The peer: solve_ivp along its tolerance, output on the Python ladder's finest grid
        # (the native ladder's finer ones would make it output, and the trace evaluate,
        # 32 times more samples for nothing: the errors are read at the samples).
        for rtol in ivp_rtols(p, quick, engine):
            grid = np.arange(0, int(round(p.t_end / p.dts[-1])) + 1) * p.dts[-1]
            model = p.build()
            run, wall = timed_median(
                lambda: integrate_ivp(model, p.t_end, grid, method="DOP853", rtol=rtol),
                repeats, MIN_TIMED_S if engine == "native" else 0.0)
            trace = _ivp_observed(model, run)
            e_S, e_F, e_on = _errors(trace, ref["S"], ref["peak"], ref["onsets"], p.B0, p.t_end)
            rows.append(Row(p.name, "solve_ivp-DOP853", rtol, wall, e_S, e_F, e_on, math.nan,
                            math.nan, 0, 0, "ok", {"parameter": "rtol",
                                                   "rhs_evaluations": run.rhs_evaluations,
                                                   "segments": run.segments}, engine=""))
            say(f"  {'solve_ivp-DOP853':18s} rtol = {rtol:7.0e}: S {e_S:9.2e} B0, peak "
                f"{e_F:9.2e}, {wall:9.2e} s")
    return {"rows": rows, "references": refs, "engine": engine}


# ------------------------------------------------------------------------------ report
CSV_COLUMNS = ("scene", "scheme", "dt", "wall_s", "err_S_over_B0", "err_peak_force_rel",
               "err_onset_s", "energy_residual", "iterations_per_step", "factorizations",
               "steps", "status", "engine", "prepare_s")


def slope(rows, key="err_S_over_B0") -> float:
    """Least-squares slope of log(error) against log(dt)."""
    pts = [(r.dt, getattr(r, key)) for r in rows if getattr(r, key) > 0 and r.status == "ok"]
    if len(pts) < 2:
        return math.nan
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def error_at_wall(rows, wall: float, key="err_S_over_B0") -> float:
    """A scheme's error at a given wall time, interpolated log-log along its dt ladder."""
    pts = sorted((r.wall_s, getattr(r, key)) for r in rows
                 if r.status == "ok" and getattr(r, key) > 0)
    if not pts:
        return math.nan
    w, e = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.exp(np.interp(math.log(wall), w, e)))


def write_report(result: dict, out_dir: Path) -> list[Path]:
    """Write the study's ``result`` (:func:`study`) into ``out_dir``: results.csv,
    references.json, comparison.json (newmark-events against solve_ivp at equal wall time
    on the clearance oscillator, coupling.studies.accuracy_peer), report.md and the plots
    work_precision.png (error against wall time [s]) and convergence.png (error against
    dt [s]); returns the paths of the report, the table and the plots."""
    from coupling.studies.accuracy_peer import compare

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = result["rows"]
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS + CSV_EXTRA)
        for r in rows:
            w.writerow([getattr(r, c) for c in CSV_COLUMNS]
                       + [r.extra.get(c, "") for c in CSV_EXTRA])
    (out / "references.json").write_text(json.dumps(result["references"], indent=2) + "\n")
    peer = compare(rows)
    (out / "comparison.json").write_text(json.dumps(peer, indent=2) + "\n")
    scenes = list(dict.fromkeys(r.scene for r in rows))
    schemes = list(dict.fromkeys(r.scheme for r in rows))
    lines = ["# Error against run time", "",
             "Errors: max |S - S_ref| / B0 over the run; |peak impact force - reference| / "
             "reference; the largest error of a contact onset time [s]; the energy-balance "
             "residual (largest over the run, relative). Wall time: median of repeated runs "
             "after a warm-up, this machine; " + _timed(result.get("engine", "python"), rows),
             ""]
    for scene in scenes:
        lines += _scene_section(scene, result["references"].get(scene, {}), rows, schemes,
                                peer if peer.get("scene") == scene else {})
    (out / "report.md").write_text("\n".join(lines) + "\n")
    _plot_errors(plt, out, rows, scenes, schemes)
    return [out / "report.md", out / "results.csv", out / "work_precision.png",
            out / "convergence.png"]


def _timed(engine: str, rows) -> str:
    """What report.md's wall times measure, for the engine that ran the schemes."""
    ivp = ("solve_ivp: its whole integrate_ivp call (setup and segments), not the "
           "evaluation of its trace afterwards.")
    if engine != "native":
        return ("Python engine: each run whole (the model's build, the stepper, the loop and "
                "the observation of the gear's signals every step); " + ivp)
    prep = [r.prepare_s for r in rows if r.prepare_s == r.prepare_s]
    return ("native engine (the compiled kernel): the plan's run alone (Plan.run: the kernel's "
            "loop, its output buffers and the call), every step recorded; the plan (the model's "
            "build and rotor.native.prepare), a one-off per problem, scheme and dt, is not timed"
            + (f" (it took {min(prep) * 1e3:.2g} to {max(prep) * 1e3:.2g} ms)" if prep else "")
            + "; " + ivp)


def _scene_section(scene: str, ref: dict, rows, schemes, peer: dict) -> list[str]:
    """report.md's section of one problem: its reference, every run's errors, the
    observed orders, the errors at equal wall time (against plain Newmark; and against
    solve_ivp when ``peer``, accuracy_peer.compare's result, is this problem's) and the
    recommended settings."""
    from coupling.studies.accuracy_peer import report_lines

    lines = [f"## {scene}", "", f"Reference: {ref.get('kind', '?')}"
             + (f" ({ref['reference_engine']} engine)" if "reference_engine" in ref else "")
             + (f", confirmed by solve_ivp (DOP853, rtol 1e-12, events) to "
                f"{ref['confirmation_err_S_over_B0']:.2e} B0 in S and "
                f"{ref['confirmation_err_peak_rel']:.2e} in the peak force"
                if "confirmation_err_S_over_B0" in ref else "") + f"; {ref.get('onsets', 0)} "
             "contact onsets.", "",
             "| scheme | dt or rtol | wall [s] | S err / B0 | peak force err | onset err [s] "
             "| energy residual | it/step | factorizations |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r.scene == scene:
            lines.append(f"| {r.scheme} | {r.dt:.3g} | {r.wall_s:.3g} | {r.err_S_over_B0:.2e} "
                         f"| {r.err_peak_force_rel:.2e} | {r.err_onset_s:.2e} | "
                         f"{r.energy_residual:.1e} | {r.iterations_per_step:.2f} | "
                         f"{r.factorizations} |")
    lines += ["", "Observed order (slope of the S error against dt): " + ", ".join(
        f"{s} {slope([r for r in rows if r.scene == scene and r.scheme == s]):.2f}"
        for s in schemes if not s.startswith("solve_ivp")), ""]
    lines += _equal_wall_table(scene, rows, schemes)
    lines += report_lines(peer)
    lines += ["Recommended settings (the fastest run that reaches each accuracy):", ""]
    for target, key, what in ((1e-2, "err_S_over_B0", "S within 1 % of B0"),
                              (1e-3, "err_S_over_B0", "S within 0.1 % of B0"),
                              (1e-2, "err_peak_force_rel", "peak force within 1 %")):
        ok = [r for r in rows if r.scene == scene and r.status == "ok"
              and getattr(r, key) <= target]
        if ok:
            r = min(ok, key=lambda r: r.wall_s)
            lines.append(f"- {what}: {r.scheme} at {'rtol' if r.scheme.startswith('solve') else 'dt'}"
                         f" = {r.dt:.3g} ({r.wall_s:.3g} s)")
        else:
            lines.append(f"- {what}: none of the runs")
    lines.append("")
    return lines


def _equal_wall_table(scene: str, rows, schemes) -> list[str]:
    """The table of each scheme's S error at plain Newmark's wall times [s], as ratios
    Newmark / scheme; no lines when the problem has no plain Newmark run."""
    base = sorted((r for r in rows if r.scene == scene and r.scheme == "newmark"
                   and r.status == "ok"), key=lambda r: r.wall_s)
    if not base:
        return []
    lines = ["At equal wall time: each scheme's S error interpolated (log-log along its "
             "dt ladder) at the wall times of plain Newmark's runs, as a ratio "
             "Newmark / scheme (> 1: more accurate than Newmark for the same time; "
             "blank outside the scheme's range of wall times):", "",
             "| Newmark dt | wall [s] | Newmark S err | " + " | ".join(
                 s for s in schemes if s != "newmark") + " |",
             "|---|---|---|" + "---|" * (len(schemes) - 1)]
    for r in base:
        cells = []
        for s in schemes:
            if s == "newmark":
                continue
            rs = [x for x in rows if x.scene == scene and x.scheme == s and x.status == "ok"]
            walls = [x.wall_s for x in rs]
            inside = rs and min(walls) <= r.wall_s <= max(walls)
            e = error_at_wall(rs, r.wall_s) if inside else math.nan
            cells.append(f"{r.err_S_over_B0 / e:.3g}" if e == e and e > 0 else "")
        lines.append(f"| {r.dt:.3g} | {r.wall_s:.3g} | {r.err_S_over_B0:.2e} | "
                     + " | ".join(cells) + " |")
    lines.append("")
    return lines


def _plot_errors(plt, out: Path, rows, scenes, schemes) -> None:
    """work_precision.png (S error against wall time [s]) and convergence.png (against
    dt [s], with slopes 1 and 2), one panel per problem."""
    fig, axes = plt.subplots(1, len(scenes), figsize=(5 * len(scenes), 4.2), squeeze=False)
    fig2, axes2 = plt.subplots(1, len(scenes), figsize=(5 * len(scenes), 4.2), squeeze=False)
    for ax, ax2, scene in zip(axes[0], axes2[0], scenes):
        for s in schemes:
            rs = [r for r in rows if r.scene == scene and r.scheme == s and r.status == "ok"
                  and r.err_S_over_B0 > 0]
            if not rs:
                continue
            style = "s--" if s.startswith("solve_ivp") else "o-"
            ax.loglog([r.wall_s for r in rs], [r.err_S_over_B0 for r in rs], style, label=s)
            if not s.startswith("solve_ivp"):
                ax2.loglog([r.dt for r in rs], [r.err_S_over_B0 for r in rs], "o-", label=s)
        dts = [r.dt for r in rows if r.scene == scene and not r.scheme.startswith("solve")]
        if dts:
            d = np.array([min(dts), max(dts)])
            top = max(r.err_S_over_B0 for r in rows if r.scene == scene and r.err_S_over_B0 > 0)
            for order, ls in ((1, ":"), (2, "-.")):
                ax2.loglog(d, top * (d / d[1]) ** order, "k" + ls, lw=0.8, label=f"slope {order}")
        for a, xl in ((ax, "wall time [s]"), (ax2, "dt [s]")):
            a.set_title(scene)
            a.set_xlabel(xl)
            a.set_ylabel("max |S - S_ref| / B0")
            a.grid(True, which="both", alpha=0.3)
            a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "work_precision.png", dpi=120)
    fig2.tight_layout()
    fig2.savefig(out / "convergence.png", dpi=120)
    plt.close(fig)
    plt.close(fig2)

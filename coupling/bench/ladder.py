"""The benchmark's accuracy ladder: the native Newmark at dt = 40 ... 2.5 us on the accuracy
study's grinder problem against a tight solve_ivp reference, and solve_ivp along its
tolerance at the same accuracy (parts 1 and 2 of coupling.bench.suite).
"""
from __future__ import annotations

import math
import statistics

import numpy as np

from coupling.bench.common import _median_run
from rotor import native


# ------------------------------------------------------------- 1, 2: accuracy ladder
def _native_trace(model, t_end, dt, rtol=1e-10):
    """The accuracy study's Trace of a native run (every step), and the run's loop wall."""
    from rotor.gear import GearImpact

    from coupling.studies.accuracy import Trace

    gear = next(e for e in model.nonlinear if isinstance(e, GearImpact))
    plan = native.prepare(model, probes=[("S_rot_m", gear.w_S, "displacement")], rtol=rtol,
                          dt=dt)
    rec, stats = plan.run(t_end, dt, sample_interval=0.0)
    c, g = rec.columns, gear.name
    pen = np.column_stack([c[f"{g}_S_m"] - c[f"{g}_backlash_forward_m"],
                           -c[f"{g}_S_m"] - c[f"{g}_backlash_reverse_m"]])
    trace = Trace(c["time_s"], c["S_rot_m"], np.abs(c[f"{g}_impact_force_N"]), pen)
    return trace, stats


def accuracy(quick: bool, repeats: int, say) -> dict:
    from coupling.studies.accuracy import _errors, ivp_trace, onsets, problems

    p = next(x for x in problems(quick=False) if x.name == "grinder")
    t_end = 0.005 if quick else p.t_end
    dts = p.dts[:3] if quick else p.dts
    dt_ref = p.dt_ref * (8 if quick else 1)
    fine = np.arange(int(round(t_end / dt_ref)) + 1) * dt_ref
    say(f"  accuracy: {p.name} ({p.note}), {t_end * 1e3:g} ms; reference solve_ivp "
        f"DOP853 rtol 1e-10")
    ref, ref_wall = ivp_trace(p.build(), t_end, fine, rtol=1e-8 if quick else 1e-10)
    ref_S = lambda t: np.interp(t, ref.t, ref.S)      # noqa: E731
    ref_peak, ref_on = float(ref.F.max()), onsets(ref.t, ref.pen)
    fine_trace, _ = _native_trace(p.build(), t_end, dt_ref)
    conf = _errors(fine_trace, ref_S, ref_peak, ref_on, p.B0, t_end)
    rows = []
    for dt in dts:
        model = p.build()
        wall, (trace, stats) = _median_run(lambda: _timed_trace(model, t_end, dt), repeats)
        e_S, e_F, e_on = _errors(trace, ref_S, ref_peak, ref_on, p.B0, t_end)
        rows.append({"dt_s": dt, "wall_s": wall, "err_S_over_B0": e_S, "err_peak_force_rel": e_F,
                     "err_onset_s": e_on, "iterations_per_step": stats.mean_iterations,
                     "steps": stats.steps})
        say(f"    native dt = {dt:8.3g} s: S {e_S:8.2e} B0, peak force {e_F:8.2e}, "
            f"{wall * 1e3:7.2f} ms")
    ok = [r for r in rows if r["err_peak_force_rel"] <= 1e-2]
    rec = max(ok, key=lambda r: r["dt_s"]) if ok else min(rows, key=lambda r: r["dt_s"])
    ivp_rows = []
    grid = np.arange(int(round(t_end / rec["dt_s"])) + 1) * rec["dt_s"]
    for rtol in ((1e-5,) if quick else (1e-3, 1e-4, 1e-5, 1e-6)):
        walls, trace = [], None
        for _ in range(1):                           # stable: one run each
            trace, wall = ivp_trace(p.build(), t_end, grid, rtol=rtol)
            walls.append(wall)
        e_S, e_F, e_on = _errors(trace, ref_S, ref_peak, ref_on, p.B0, t_end)
        ivp_rows.append({"rtol": rtol, "wall_s": statistics.median(walls), "err_S_over_B0": e_S,
                         "err_peak_force_rel": e_F, "err_onset_s": e_on})
        say(f"    solve_ivp DOP853 rtol = {rtol:7.0e}: S {e_S:8.2e} B0, peak force "
            f"{e_F:8.2e}, {statistics.median(walls):7.2f} s")
    target = max(1e-2, rec["err_peak_force_rel"])
    ivp_ok = [r for r in ivp_rows if r["err_peak_force_rel"] <= target]
    ivp_best = min(ivp_ok or ivp_rows, key=lambda r: r["wall_s"])
    # A stricter measure: the native wall time at the S error of solve_ivp's loosest run,
    # interpolated log-log along the native dt ladder (solve_ivp's cost hardly depends on
    # its tolerance: the contact stiffness limits its explicit steps).
    loose = max(ivp_rows, key=lambda r: r["err_S_over_B0"])
    pts = sorted((r["err_S_over_B0"], r["wall_s"]) for r in rows if r["err_S_over_B0"] > 0)
    e, w = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    inside = pts[0][0] <= loose["err_S_over_B0"] <= pts[-1][0]
    native_wall_at_S = float(np.exp(np.interp(math.log(loose["err_S_over_B0"]), e, w))) \
        if inside else math.nan
    return {"problem": p.name, "note": p.note, "t_end_s": t_end, "reference": {
                "method": "solve_ivp DOP853 with events", "rtol": 1e-8 if quick else 1e-10,
                "wall_s": ref_wall, "fine_native_dt_s": dt_ref,
                "fine_native_err_S_over_B0": conf[0], "fine_native_err_peak_rel": conf[1]},
            "native": rows, "recommended_dt_s": rec["dt_s"], "recommended": rec,
            "solve_ivp": ivp_rows, "solve_ivp_at_same_accuracy": ivp_best,
            "speedup_vs_solve_ivp": ivp_best["wall_s"] / rec["wall_s"],
            "at_equal_S_error": {"err_S_over_B0": loose["err_S_over_B0"],
                                 "solve_ivp_rtol": loose["rtol"],
                                 "solve_ivp_wall_s": loose["wall_s"],
                                 "native_wall_s": native_wall_at_S,
                                 "speedup": loose["wall_s"] / native_wall_at_S}}


def _timed_trace(model, t_end, dt):
    trace, stats = _native_trace(model, t_end, dt)
    return stats.wall_time_s, (trace, stats)

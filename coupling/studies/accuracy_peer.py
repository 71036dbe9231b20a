"""A scheme against the solve_ivp peer at equal wall time (``gears study accuracy``,
report.md's "Against solve_ivp at equal wall time"; issue 19's target on the clearance
oscillator: native newmark-events at least 3 times more accurate than solve_ivp (DOP853
with events) for the same wall time, at errors from 1e-3 B0 down).

Each method's S error [B0] is interpolated log-log along its own curve of error against
wall time [s] (coupling.studies.accuracy.error_at_wall: the scheme's dt ladder, the peer's
tolerances), at every wall time of either method's runs that lies where both curves are
defined. The ratio is peer / scheme (> 1: the scheme is more accurate for the same time).
"From 1e-3 B0 down" reads as the wall times at which the scheme's error is at most 1e-3
B0. Outside the shared wall times there is no ratio: below the peer's cheapest run only the
scheme has an answer, and the report says what it reaches there; the other view, the
wall time each method needs for the peer's errors, is given beside it.
"""
from __future__ import annotations

import math

import numpy as np

from coupling.studies.accuracy import error_at_wall

PEER = "solve_ivp-DOP853"
LONG_RUN_STEPS = 10_000     # runs long enough for a cost per step


def _curve(rows, scene: str, scheme: str) -> list:
    return sorted((r for r in rows if r.scene == scene and r.scheme == scheme
                   and r.status == "ok" and r.err_S_over_B0 > 0), key=lambda r: r.wall_s)


def wall_at_error(rows, err: float) -> float:
    """The wall time [s] a scheme needs for the S error ``err`` [B0], interpolated log-log
    along its dt ladder (nan outside its range of errors); the error is taken as falling
    along the ladder, so the points are sorted by error."""
    pts = sorted((r.err_S_over_B0, r.wall_s) for r in rows)
    if not pts or not pts[0][0] <= err <= pts[-1][0]:
        return math.nan
    e, w = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.exp(np.interp(math.log(err), e, w)))


def compare(rows, scene: str = "clearance", scheme: str = "newmark-events",
            target: float = 3.0, below: float = 1e-3) -> dict:
    """``scheme`` against solve_ivp on ``scene`` at equal wall time: the points (wall [s],
    each error [B0], the ratio peer / scheme), whether every point at which the scheme's
    error is at most ``below`` [B0] has a ratio of at least ``target``, and the wall times
    at the peer's errors. Empty when either method has no run on the scene."""
    mine, peer = _curve(rows, scene, scheme), _curve(rows, scene, PEER)
    if not mine or not peer:
        return {}
    lo = max(mine[0].wall_s, peer[0].wall_s)
    hi = min(mine[-1].wall_s, peer[-1].wall_s)
    walls = sorted({r.wall_s for r in mine + peer if lo <= r.wall_s <= hi})
    points = []
    for w in walls:
        e_mine, e_peer = error_at_wall(mine, w), error_at_wall(peer, w)
        points.append({"wall_s": w, "err_scheme": e_mine, "err_peer": e_peer,
                       "ratio": e_peer / e_mine, "in_range": e_mine <= below})
    judged = [p for p in points if p["in_range"]]
    # What the scheme reaches before the peer's cheapest run ends (no ratio there).
    before = [r for r in mine if r.wall_s < peer[0].wall_s]
    at_peer_errors = [{"rtol": r.dt, "err_peer": r.err_S_over_B0, "wall_peer_s": r.wall_s,
                       "wall_scheme_s": wall_at_error(mine, r.err_S_over_B0)}
                      for r in sorted(peer, key=lambda r: -r.dt)]
    failing = [p for p in judged if p["ratio"] < target]
    return {"scene": scene, "scheme": scheme, "peer": PEER, "target": target, "below": below,
            "shared_wall_s": [lo, hi] if lo <= hi else [],
            "points": points, "judged": len(judged),
            "min_ratio": min((p["ratio"] for p in judged), default=math.nan),
            "max_ratio": max((p["ratio"] for p in judged), default=math.nan),
            "meets_target": bool(judged) and not failing,
            # the first judged wall time at which the ratio is below the target, and the
            # judged ones before it (all at or above it)
            "fails_from": failing[0] if failing else None,
            "holds_to": max((p for p in judged if not failing
                             or p["wall_s"] < failing[0]["wall_s"]),
                            key=lambda p: p["wall_s"], default=None),
            "peer_wall_s": [peer[0].wall_s, peer[-1].wall_s],
            "peer_err": [min(r.err_S_over_B0 for r in peer), max(r.err_S_over_B0 for r in peer)],
            "peer_rhs_evaluations": [r.extra.get("rhs_evaluations") for r in peer],
            "peer_segments": max((r.extra.get("segments", 0) for r in peer), default=0),
            "peer_us_per_evaluation": [1e6 * r.wall_s / r.extra["rhs_evaluations"]
                                       for r in peer if r.extra.get("rhs_evaluations")],
            # per step on the long runs only, where the call's fixed cost (about 0.2 ms
            # natively: buffers, the initial acceleration) is a few percent
            "scheme_us_per_step": [1e6 * r.wall_s / r.steps for r in mine
                                   if r.steps >= LONG_RUN_STEPS],
            "scheme_before_peer": [{"dt": r.dt, "wall_s": r.wall_s, "err": r.err_S_over_B0}
                                   for r in before],
            "at_peer_errors": at_peer_errors}


def report_lines(c: dict) -> list[str]:
    """report.md's section of :func:`compare`'s result (nothing when it is empty)."""
    if not c:
        return []
    lines = [f"### {c['scheme']} against solve_ivp at equal wall time", "",
             f"S error of each, interpolated log-log along its own curve of error against "
             f"wall time, at the wall times of either's runs where both are defined "
             f"({_range(c['shared_wall_s'])}); ratio = solve_ivp / {c['scheme']} (> 1: "
             f"{c['scheme']} more accurate for the same time). The target: at least "
             f"{c['target']:g} wherever {c['scheme']}'s error is at most {c['below']:g} B0.", "",
             f"| wall [s] | {c['scheme']} S err / B0 | solve_ivp S err / B0 | ratio | judged |",
             "|---|---|---|---|---|"]
    for p in c["points"]:
        lines.append(f"| {p['wall_s']:.3g} | {p['err_scheme']:.2e} | {p['err_peer']:.2e} | "
                     f"{p['ratio']:.3g} | {'yes' if p['in_range'] else 'no'} |")
    lines.append("")
    if c["judged"]:
        verdict = "met" if c["meets_target"] else "NOT met"
        lines.append(f"Target {verdict}: over the {c['judged']} judged wall times the ratio "
                     f"runs from {c['min_ratio']:.3g} to {c['max_ratio']:.3g}.")
        lines[-1] += _where_it_fails(c)
    else:
        lines.append("No shared wall time at which the scheme's error is within the range: "
                     "no ratio to judge.")
    lines.append("")
    if c["scheme_before_peer"]:
        r = c["scheme_before_peer"][-1]
        lines.append(f"Below solve_ivp's cheapest run ({c['peer_wall_s'][0]:.3g} s) there is "
                     f"no ratio: solve_ivp has no run that fast, while {c['scheme']} reaches "
                     f"{r['err']:.2e} B0 in {r['wall_s']:.3g} s (dt = {r['dt']:.3g} s).")
        lines.append("")
    lines += ["At solve_ivp's errors: the wall time each needs (the scheme's interpolated "
              "log-log along its dt ladder; blank outside its range of errors):", "",
              f"| rtol | S err / B0 | solve_ivp wall [s] | {c['scheme']} wall [s] | "
              "time ratio |", "|---|---|---|---|---|"]
    for a in c["at_peer_errors"]:
        ok = a["wall_scheme_s"] == a["wall_scheme_s"]
        lines.append(f"| {a['rtol']:.0e} | {a['err_peer']:.2e} | {a['wall_peer_s']:.3g} | "
                     + (f"{a['wall_scheme_s']:.3g} | {a['wall_peer_s'] / a['wall_scheme_s']:.3g}"
                        if ok else " | ") + " |")
    lines += ["", _why(c), ""]
    return lines


def _where_it_fails(c: dict) -> str:
    """Where along the shared wall times the ratio drops below the target ('' if never)."""
    h, f = c["holds_to"], c["fails_from"]
    if f is None:
        return ""
    text = f" It is at least {c['target']:g} "
    if h is not None:
        text += (f"up to {h['wall_s']:.3g} s ({c['scheme']} at {h['err_scheme']:.2e} B0, "
                 f"solve_ivp at {h['err_peer']:.2e} B0) and ")
    text += (f"below it from {f['wall_s']:.3g} s on ({c['scheme']} at {f['err_scheme']:.2e} "
             f"B0, solve_ivp at {f['err_peer']:.2e} B0, ratio {f['ratio']:.3g}: ")
    if f["ratio"] < 1:
        return text + "solve_ivp the more accurate for the same time)."
    return text + f"{c['scheme']} still the more accurate, by less)."


def _why(c: dict) -> str:
    """Why the two curves cross, in the measured numbers of :func:`compare`'s result."""
    text = (f"Why: solve_ivp's cost hardly depends on its tolerance: its runs take "
            f"{c['peer_wall_s'][0]:.3g} to {c['peer_wall_s'][1]:.3g} s for errors from "
            f"{c['peer_err'][1]:.2e} down to {c['peer_err'][0]:.2e} B0.")
    evals = [e for e in c.get("peer_rhs_evaluations", []) if e]
    per_eval = c.get("peer_us_per_evaluation", [])
    if evals and per_eval:
        text += (f" Between switches the problem is linear and smooth, and the switches are "
                 f"located as events ({c['peer_segments']} smooth pieces): the 8th-order "
                 f"DOP853 covers the whole run in {min(evals)} to {max(evals)} right-hand-side "
                 f"evaluations (loosest to tightest tolerance), each a Python call of "
                 f"{min(per_eval):.0f} to {max(per_eval):.0f} us.")
    per_step = c.get("scheme_us_per_step", [])
    if per_step:
        text += (f" {c['scheme']} is second order: its error falls as dt^2 while its cost "
                 f"grows as 1/dt, at {min(per_step):.2f} to {max(per_step):.2f} us per step "
                 f"natively (its runs of 10k steps or more), so below the errors it reaches in solve_ivp's time, each "
                 f"tenfold in accuracy costs it about 3.2 times the wall time, and solve_ivp "
                 f"almost none.")
    return text


def _range(r) -> str:
    return f"{r[0]:.3g} to {r[1]:.3g} s" if r else "none"

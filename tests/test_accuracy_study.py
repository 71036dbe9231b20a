"""The accuracy study's parts: the independent solve_ivp reference, the error measures, and
a small version of `gears study accuracy` end to end."""
from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from coupling.studies.accuracy import (CLEARANCE_B0, CLEARANCE_V0, Row, clearance_pair,
                                     error_at_wall, mesh_omega, onsets, slope, study,
                                     write_report)
from coupling.studies.clearance_exact import evaluate, exact_clearance
from coupling.studies.ivp_reference import integrate_ivp
from rotor.gear import GearImpact


@pytest.mark.parametrize("zeta", [0.0, 0.1])
@pytest.mark.parametrize("method", ["DOP853", "Radau"])
def test_solve_ivp_reference_matches_the_exact_clearance_solution(method, zeta):
    """Reference: the exact piecewise solution (coupling.studies.clearance_exact). solve_ivp with
    the regimes held between events and the switches as terminal events, rtol 1e-10:
    S within 1e-7 of B0 over six contacts (observed 2e-10 .. 3e-9), and every contact onset
    found (the same number of segments as switches + 1)."""
    model = clearance_pair(zeta=zeta)
    T = math.pi / mesh_omega()
    t_end = 6 * (T + 2 * CLEARANCE_B0 / CLEARANCE_V0)
    t = np.linspace(0.0, t_end, 1501)
    run = integrate_ivp(model, t_end, t, method=method, rtol=1e-10)
    gear = next(e for e in model.nonlinear if isinstance(e, GearImpact))
    pieces, on = exact_clearance(0.0, CLEARANCE_V0, CLEARANCE_B0, mesh_omega(), zeta,
                                 1.01 * t_end)
    S_exact, _ = evaluate(pieces, run.t)
    err = np.max(np.abs(run.q @ gear.w_S - S_exact)) / CLEARANCE_B0
    print(f"{method}, zeta {zeta}: {err:.3g} B0, {run.segments} segments, {len(on)} onsets")
    assert np.array_equal(run.t, t)
    assert err < 1e-7
    assert run.segments == 2 * len(on) + 1 - (1 if pieces[-1][2] != "free" else 0)


def test_solve_ivp_reference_refuses_massless_dofs():
    model = clearance_pair()
    model.M[0, 0] = 0.0
    with pytest.raises(ValueError, match="massless"):
        integrate_ivp(model, 1e-3, [0.0, 1e-3])


def test_onsets_interpolate_the_penetration_crossing():
    """A penetration d(t) = t - 0.3 sampled at 0.1 s: the onset is at 0.3 exactly
    (linear interpolation), for either flank."""
    t = np.arange(0.0, 1.0, 0.1)
    pen = np.column_stack([t - 0.3, -np.ones_like(t)])
    assert onsets(t, pen) == pytest.approx([0.3], abs=1e-15)
    assert onsets(t, pen[:, ::-1]) == pytest.approx([0.3], abs=1e-15)


def test_slope_and_error_at_equal_wall_time():
    """Closed forms: errors c dt^2 give slope 2; a scheme 30x more accurate at the same
    wall times reads 30x smaller at any wall time in its range."""
    rows = [Row("x", "a", dt, 1e-3 / dt, 5 * dt ** 2, 0, 0, 0, 1, 1, 1) for dt in (1e-3, 5e-4, 2.5e-4)]
    assert slope(rows) == pytest.approx(2.0, abs=1e-12)
    better = [Row("x", "b", r.dt, r.wall_s, r.err_S_over_B0 / 30, 0, 0, 0, 1, 1, 1) for r in rows]
    assert error_at_wall(rows, 2.0) / error_at_wall(better, 2.0) == pytest.approx(30.0)


def test_quick_accuracy_study_writes_its_report(tmp_path):
    """A small version of `gears study accuracy`: the clearance oscillator and the gear
    pair, Newmark and Bathe, 3-4 dt each and the solve_ivp peer. The report, the plots and
    the CSV (with the columns the issue names) are written; on the clearance oscillator the
    errors fall as dt falls (slope > 0.8 for each scheme; exact reference).

    On the gear pair the quick study's fine reference (event-located Newmark at
    dt_ref = 6.25e-7 s over 10 ms, two contacts) is confirmed by solve_ivp (DOP853, rtol
    1e-12, events) within 1.3e-7 B0: measured 1.19e-7, the margin 10 % (both runs are
    deterministic; it leaves room for round-off of another machine, not for a change of
    the schemes). The README's 8e-9 B0 is the full study's reference (dt_ref = 7.8e-8 s,
    8x finer, over 30 ms and six contacts; measured 8.31e-9 B0 in 145 s, too long for the
    suite). The quick figure is consistent with it for a second-order scheme: 8x the step
    would give 64 x 8.3e-9 = 5.3e-7 over the 30 ms; the first 10 ms, with two of the six
    contacts, show 1.19e-7."""
    result = study(schemes=["newmark", "bathe"], quick=True, repeats=0, say=lambda m: None)
    files = write_report(result, tmp_path)
    assert all(f.exists() and f.stat().st_size > 0 for f in files)
    with open(tmp_path / "results.csv") as f:
        table = list(csv.DictReader(f))
    for column in ("scene", "scheme", "dt", "wall_s", "err_S_over_B0", "err_peak_force_rel",
                   "energy_residual"):
        assert column in table[0]
    assert {r["scheme"] for r in table} == {"newmark", "bathe", "solve_ivp-DOP853"}
    rows = result["rows"]
    for scheme in ("newmark", "bathe"):
        assert slope([r for r in rows if r.scene == "clearance" and r.scheme == scheme]) > 0.8
    confirmation = result["references"]["gear-pair"]["confirmation_err_S_over_B0"]
    print(f"gear pair, quick reference against solve_ivp: {confirmation:.3g} B0")
    assert confirmation < 1.3e-7, confirmation
    report = (tmp_path / "report.md").read_text()
    assert "Recommended settings" in report and "Observed order" in report


GRINDER_WINDOW = 0.005      # [s]: the start-up from rest and the first contact (4.06 ms)


def test_grinder_fine_reference_is_confirmed_by_solve_ivp_through_the_first_contact():
    """The accuracy study's grinder reference exactly as `gears study accuracy` builds it
    (grinder-rigid with the sinusoidal pitch errors, event-located Newmark at
    dt_ref = 4e-5 / 2^7 = 3.125e-7 s) and its confirmation by the independent solve_ivp
    (coupling/studies/ivp_reference.py: DOP853, rtol 1e-12, contact switches as events; on the
    40 us grid of the coarsest dt), over the shortest window that holds a contact: the
    first 5 ms, the first onset at 4.06 ms, W_t up to 126 N. Agreement within 3e-7 B0
    (measured 2.60e-7; the margin 15 %, both deterministic), and the peak force within
    1e-5 (measured 8.3e-7). Over the full 20 ms and four contacts the README's 7e-6 B0
    (measured 7.24e-6; 157 s, too long for the suite): the error grows with each contact,
    and through the first one the error is 28x below that claim."""
    import dataclasses

    from coupling.studies.accuracy import problems, reference

    grinder = next(p for p in problems(quick=False) if p.name == "grinder")
    assert grinder.dt_ref == pytest.approx(3.125e-7, rel=1e-12)
    ref = reference(dataclasses.replace(grinder, t_end=GRINDER_WINDOW), say=print)
    assert len(ref["onsets"]) == 1 and ref["peak"] > 100.0, (ref["onsets"], ref["peak"])
    assert ref["confirmation_err_S_over_B0"] < 3e-7, ref["confirmation_err_S_over_B0"]
    assert ref["confirmation_err_peak_rel"] < 1e-5, ref["confirmation_err_peak_rel"]


@pytest.mark.parametrize("scheme", ["newmark", "newmark-events", "generalized-alpha", "bathe"])
def test_native_study_traces_are_the_python_engines_on_the_quick_problems(scheme):
    """The native engine's study runs are the reference engine's (README, "The compiled
    engine": the engines agree to round-off): on the quick study's problems (the clearance
    oscillator, dt = T/10 ... T/80; the gear pair, dt = 40 ... 10 us), the traces the study
    judges (S without its pitch-error term, the impact force, both flanks' penetrations, at
    the same step times) within 1e-9 of each signal's peak (measured at most 1.6e-11, on
    Bathe), the same steps and factorizations, the energy residual within 1e-5 of itself
    (measured at most 8e-7, newmark-events on the grinder) or 1e-14 (its round-off floor
    on the undamped gear pair: measured 3.903e-13 against 3.895e-13) and the iterations
    within 5 % (the same but on Bathe, where round-off decides a few convergence tests:
    877 against 863 on the clearance oscillator). Neither quick problem has pitch errors,
    so the full study's grinder (its sinusoidal pitch errors in S) runs too, at its
    coarsest dt (40 us) through its first contact (5 ms; traces within 1.2e-14)."""
    import dataclasses

    from coupling.studies.accuracy import problems, run_once

    quick = problems(quick=True)
    grinder = next(p for p in problems(quick=False) if p.name == "grinder")
    cases = [(p, dt) for p in quick for dt in p.dts]
    cases.append((dataclasses.replace(grinder, t_end=GRINDER_WINDOW), grinder.dts[0]))
    for p, dt in cases:
        py, s_py = run_once(p, scheme, dt, "python")
        nat, s_nat = run_once(p, scheme, dt, "native")
        assert np.array_equal(nat.t, py.t), (p.name, dt)
        for name in ("S", "F", "pen"):
            a, b = getattr(py, name), getattr(nat, name)
            peak = np.max(np.abs(a))
            assert np.max(np.abs(b - a)) <= 1e-9 * peak, (p.name, dt, name)
        assert s_nat.steps == s_py.steps and s_nat.factorizations == s_py.factorizations
        assert s_nat.energy_residual == pytest.approx(s_py.energy_residual, rel=1e-5,
                                                      abs=1e-14)
        assert abs(s_nat.iterations - s_py.iterations) <= 0.05 * s_py.iterations


def test_scheme_against_solve_ivp_at_equal_wall_time_closed_forms():
    """coupling.studies.accuracy_peer.compare on closed forms: a scheme with error
    1e-6 (w / 0.01 s)^-2 and a peer 100x less accurate at every wall time from 0.01 to
    0.04 s read a ratio of 100 at each shared wall time (the power laws are straight in
    log-log, so the interpolation is exact): the target met. A peer 100x *more* accurate
    from 0.02 s on fails it there, and the report says from where."""
    from coupling.studies.accuracy_peer import compare, report_lines

    walls = [0.005, 0.01, 0.02, 0.04]
    mine = [Row("c", "newmark-events", 1e-6 * w, w, 1e-6 * (w / 0.01) ** -2, 0, 0, 0, 1, 1,
                20000) for w in walls]

    def peer(factor):
        return [Row("c", "solve_ivp-DOP853", 1e-6, w, factor(w) * 1e-6 * (w / 0.01) ** -2, 0, 0,
                    0, 0, 0, 0, "ok", {"rhs_evaluations": 500, "segments": 10})
                for w in walls[1:]]
    c = compare(mine + peer(lambda w: 100.0), scene="c")
    assert c["shared_wall_s"] == [0.01, 0.04] and c["judged"] == 3
    assert all(p["ratio"] == pytest.approx(100.0) for p in c["points"])
    assert c["meets_target"]
    c = compare(mine + peer(lambda w: 100.0 if w < 0.015 else 0.01), scene="c")
    assert not c["meets_target"] and c["fails_from"]["wall_s"] == 0.02
    assert c["holds_to"]["wall_s"] == 0.01
    assert "below it from 0.02 s on" in "\n".join(report_lines(c))

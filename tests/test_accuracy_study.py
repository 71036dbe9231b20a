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

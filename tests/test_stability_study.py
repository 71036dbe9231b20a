"""The stability study (coupling.studies.stability): its outcomes, its files, and the physics
it can check cheaply.

The quick study runs once per module, with Newmark only (about 10-20 s). Test-only cases
(an element whose energy turns NaN, one whose force turns NaN, one that sleeps) check that
each kind of failure is classified as it should be.
"""
from __future__ import annotations

import csv
import dataclasses
import math
import time

import numpy as np
import pytest

from coupling.studies import stability as st
from coupling.studies import stability_cases as stc
from coupling.studies import stability_runs as stj
from rotor.elements import Nonlinear

QUICK_NEWMARK_FINDINGS: dict = {
    # Engine findings go here, reported rather than hidden, until the engine stops them or
    # says so. The first study found two (Newmark making up energy on stiff switching:
    # grinder-contact-k-x1e4, bearing-k2-1e10); rotor.integrators.base now stops such a
    # run as numerically unstable, so they are failed-clearly (checked below).
}


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("stability")
    lines = []
    wall = time.perf_counter()
    files = st.run_stability(out, schemes=["newmark"], quick=True, say=lines.append)
    wall = time.perf_counter() - wall
    with open(out / "stability.csv", newline="") as f:
        reader = csv.DictReader(f)
        header, rows = reader.fieldnames, list(reader)
    return {"files": files, "header": header, "rows": rows, "wall": wall, "lines": lines,
            "md": (out / "stability.md").read_text()}


def row_of(rows, case, coupling="-", scheme="newmark"):
    return next(r for r in rows if r["case"] == case and r["coupling"] == coupling
                and r["scheme"] == scheme)


# ----------------------------------------------------------------- the study and its files
def test_quick_study_writes_csv_and_markdown_with_every_column(quick):
    out = [p.name for p in quick["files"]]
    assert out == ["stability.csv", "stability.md"]
    for column in ("case", "scheme", "outcome", "energy_residual", "max_iterations"):
        assert column in quick["header"]
    assert tuple(quick["header"]) == stj.COLUMNS
    # every case ran; housed cases with all three couplings
    cases = {r["case"] for r in quick["rows"]}
    assert cases == {c.name for c in stc.CASES}
    for c in stc.CASES:
        couplings = {r["coupling"] for r in quick["rows"] if r["case"] == c.name}
        assert couplings == (set(stj.COUPLINGS) if c.housed else {"-"})
    md = quick["md"]
    assert "| case | scheme | coupling | outcome |" in md
    assert "defects" in md and "## The cases" in md
    for c in stc.CASES:
        assert f"**{c.name}**" in md
    assert len(quick["lines"]) >= len(quick["rows"])       # a progress line per run
    print(f"quick study: {len(quick['rows'])} runs in {quick['wall']:.1f} s")


def test_quick_study_newmark_has_no_defect_beyond_the_reported_findings(quick):
    """Outcome ok or failed-clearly for every Newmark run (with every coupling), except the
    engine findings listed in QUICK_NEWMARK_FINDINGS, which must still show as defects
    (not as ok: the study must not lose them)."""
    defects = {(r["case"], r["coupling"]): r["outcome"] for r in quick["rows"]
               if r["scheme"] == "newmark" and r["outcome"] not in stj.NOT_DEFECTS}
    for key, outcome in defects.items():
        print(key, outcome, row_of(quick["rows"], *key)["message"])
    assert defects == QUICK_NEWMARK_FINDINGS
    for case in ("grinder-contact-k-x1e4", "bearing-k2-1e10"):
        row = row_of(quick["rows"], case)
        assert row["outcome"] == "failed-clearly", (case, row["outcome"])
        assert "numerically unstable at t = " in row["message"], row["message"]


def test_diverging_fixed_point_exchange_is_reported_as_failed_clearly(quick):
    """k_b = 1e9 N/m on a 1 g seat at dt = 10 us, no halving: the plain exchange grows the
    seat-motion error about 20 times per exchange (coupling.partitioned); the row says
    failed-clearly with the engine's message, while Aitken and condensed finish."""
    rows = quick["rows"]
    fp = row_of(rows, "housing-kb-1e9", "fixed-point")
    assert fp["outcome"] == "failed-clearly"
    for words in ("t = ", "interface did not converge", "diverges", "'aitken' or 'condensed'"):
        assert words in fp["message"]
    assert "housing-kb-1e9, newmark, fixed-point: **failed-clearly**" in quick["md"]
    for coupling in ("condensed", "aitken"):
        assert row_of(rows, "housing-kb-1e9", coupling)["outcome"] == "ok"
    # below k_b beta dt^2 / m_seat = 1 the same exchange converges
    assert row_of(rows, "housing-kb-1e7", "fixed-point")["outcome"] == "ok"


def test_never_touching_backlash_has_no_contact_and_exact_energy(quick):
    """B0 = 1 m, undamped and undriven: free rotation at constant speed, which average
    acceleration integrates exactly (a = 0, K = 0). No contact force, no state change,
    energy residual at round-off (below 1e-12)."""
    r = row_of(quick["rows"], "backlash-never-touches")
    assert r["outcome"] == "ok"
    assert float(r["max_contact_force_N"]) == 0.0
    assert int(r["state_changes"]) == 0
    assert float(r["energy_residual"]) < 1e-12


# ----------------------------------------------------------------- energy of the long run
def _rattle(dt=None, t_end=None):
    def build(quick):
        s = stc.undamped_long_run(True)
        return dataclasses.replace(s, dt=dt or s.dt, t_end=t_end or s.t_end)
    return stc.Case("rattle", "test", build)


def test_undamped_rattle_energy_residual_is_bounded_and_second_order():
    """docs/numerics.md: undamped contact under average acceleration keeps the energy residual
    bounded and O(dt^2). Why: within one contact regime the scheme conserves energy
    exactly (linear forces); at a switch inside a step, its trapezoidal work on the kinked
    force is off by k |x0| x1 / 2 <= k (V dt)^2 / 8 (x0, x1 the penetrations at the step's
    ends), so relative to the rattle's energy M_eff V^2 / 2 by at most (omega dt)^2 / 4;
    the entry's error and the exit's have opposite signs, so they do not pile up. Checked:
    below (omega dt)^2 / 4 at dt = 10 and 20 us, a ratio of 3 to 6 between them (4 for
    O(dt^2); measured 4.4), and the same residual over 4 times as many impacts (0.05 and
    0.2 s at 20 us, to 10 %)."""
    rows = {dt: stj.run_one(stj.Job(_rattle(dt), "newmark", "-"), quick=True)
            for dt in (1e-5, 2e-5)}
    longer = stj.run_one(stj.Job(_rattle(2e-5, 0.2), "newmark", "-"), quick=True)
    model = stc.undamped_long_run(True).model
    omega = stc.mesh_omega(model)
    for dt, r in rows.items():
        assert r["outcome"] == "ok"
        assert r["state_changes"] >= 16                     # eight impacts or more
        print(dt, r["energy_residual"], (omega * dt) ** 2 / 4)
        assert r["energy_residual"] < (omega * dt) ** 2 / 4
    ratio = rows[2e-5]["energy_residual"] / rows[1e-5]["energy_residual"]
    assert 3.0 < ratio < 6.0, ratio
    assert longer["state_changes"] > 3 * rows[2e-5]["state_changes"]
    assert longer["energy_residual"] == pytest.approx(rows[2e-5]["energy_residual"], rel=0.1)


# ------------------------------------------------------ outcomes of engineered failures
class _LateNaN(Nonlinear):
    """Test-only element: nothing until the pinion has turned 0.1 rad, then NaN, in its
    potential (``force=False``) or in its force (``force=True``)."""

    def __init__(self, row, force):
        self.row, self.force, self.name = row, force, "late-nan"

    def late(self, q):
        return abs(self.row @ q) > 0.1

    def evaluate(self, t, q, v, f_c, f_n):
        if self.force and self.late(q):
            f_n += math.nan * self.row
        return None

    def potential(self, q):
        return math.nan if (not self.force and self.late(q)) else 0.0


class _Sleepy(Nonlinear):
    """Test-only element: 50 ms per evaluation, a run that would take minutes."""

    name = "sleepy"

    def evaluate(self, t, q, v, f_c, f_n):
        time.sleep(0.05)
        return None


def _with_element(name, make):
    def build(quick):
        s = stc.never_touching(quick)           # the pinion turns 0.1 rad after 1 ms
        row = s.model.layout.torsion_row("pinion-shaft", 0.005)
        s.model.nonlinear.append(make(row))
        return s
    return stc.Case(name, "test-only", build)


def _raises(quick):
    raise ValueError("a bug in a case builder")


def test_engineered_failures_are_classified(tmp_path):
    """A NaN energy with finite states is stopped by the engine's audit ("non-finite
    energy at t = ..."), failed-clearly; a NaN force is caught by Newmark's residual check and halvings and
    ends as failed-clearly, saying when; an unexpected exception is 'exception' with its
    type; a run slower than the guard (2 s here; the sleepy element would take minutes)
    is ended: its worker process is gone when the study returns, and its row, the progress
    line and stability.md say 'timeout' and that the guard ended it, with no made-up
    figures (no steps, no energy residual)."""
    import multiprocessing

    cases = [_with_element("nan-energy", lambda row: _LateNaN(row, force=False)),
             _with_element("nan-force", lambda row: _LateNaN(row, force=True)),
             stc.Case("builder-bug", "test-only", _raises),
             _with_element("sleepy", lambda row: _Sleepy())]
    lines = []
    st.run_stability(tmp_path, schemes=["newmark"], quick=True, say=lines.append,
                     cases=cases, timeout_s=2.0, workers=2)
    with open(tmp_path / "stability.csv", newline="") as f:
        rows = {r["case"]: r for r in csv.DictReader(f)}
    print("\n".join(lines))
    assert rows["nan-energy"]["outcome"] == "failed-clearly"
    assert "non-finite energy at t = " in rows["nan-energy"]["message"]
    assert rows["nan-force"]["outcome"] == "failed-clearly"
    assert "non-finite" in rows["nan-force"]["message"] and "t = " in rows["nan-force"]["message"]
    assert rows["builder-bug"]["outcome"] == "exception"
    assert "ValueError: a bug in a case builder" in rows["builder-bug"]["message"]
    sleepy = rows["sleepy"]
    assert sleepy["outcome"] == "timeout"
    assert "no result after 2 s of wall time: the run was ended" in sleepy["message"]
    assert sleepy["steps"] == "" and sleepy["energy_residual"] == ""
    assert multiprocessing.active_children() == []         # no worker left running
    said = next(line for line in lines if line.startswith("sleepy"))
    assert "timeout" in said and "the run was ended" in said
    md = (tmp_path / "stability.md").read_text()
    assert "2 defects (1 exception, 1 timeout)" in md and "2 failed clearly" in md
    assert "ended after 2 s" in md


def test_a_nan_energy_stops_the_run_clearly():
    """Regression for a study finding: the audit kept its largest |residual| with max(),
    which drops a NaN (max(x, nan) is x), so a run whose energy turned NaN mid-run reported
    a finite energy_residual and status ok. The engine now stops it, saying when."""
    from rotor.integrators import IntegrationError, NewmarkStepper, integrate

    case = _with_element("nan-energy", lambda row: _LateNaN(row, force=False))
    s = case.build(True)
    with pytest.raises(IntegrationError, match="non-finite energy at t = "):
        integrate(s.model, NewmarkStepper(s.model), s.t_end, s.dt, s.q0, s.v0)


def test_says_when_needs_a_time():
    assert stj.says_when("no convergence in 30 iterations at t = 0.0123 s (dt = 1e-05 s)")
    assert stj.says_when("non-finite state at t = 1e-05 s")
    assert not stj.says_when("no convergence")

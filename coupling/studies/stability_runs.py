"""One run of the stability study: a case with one scheme (and coupling), in a worker process
of its own under a wall-time guard, classified by its outcome (see coupling.studies.stability).
"""
from __future__ import annotations

import math
import multiprocessing
import re
import time
import traceback
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from coupling.errors import GearsError, GearsInputError
from coupling.partitioned import RELAXATIONS
from coupling.run.steppers import make_stepper
from coupling.studies.stability_cases import Case, mesh_omega
from rotor.gear import GearImpact
from rotor.integrators import IntegrationError, StepFailure, integrate
from rotor.integrators.base import ENERGY_GAIN_LIMIT, EnergyAudit

CLEAR, OK = "failed-clearly", "ok"
NOT_DEFECTS = (OK, CLEAR)


LOOSE_ENERGY = 1e-2                 # an ok run above this energy residual is listed apart
COUPLINGS = ("condensed",) + RELAXATIONS          # for a housed case
GROUNDED = "-"                                    # the coupling column of a case without housing

COLUMNS = ("case", "scheme", "coupling", "outcome", "energy_residual", "energy_gain",
           "max_iterations", "mean_iterations", "steps", "halvings", "factorizations",
           "mean_interface_iterations", "max_interface_iterations", "wall_time_s", "t_end_s",
           "t_reached_s", "dt_s", "omega_contact_dt", "omega_max_dt", "max_contact_force_N",
           "state_changes", "scheme_stats", "warnings", "note", "message")


# ---------------------------------------------------------------------------- a run
@dataclass(frozen=True)
class Job:
    case: Case
    scheme: str
    coupling: str


def jobs_of(cases: Sequence[Case], schemes: Sequence[str]) -> list[Job]:
    """Every (case, scheme) and, for a housed case, every coupling: 'condensed' with each
    scheme, the partitioned exchanges (Newmark's own) once when 'newmark' is selected."""
    jobs = []
    for case in cases:
        for scheme in schemes:
            jobs.append(Job(case, scheme, "condensed" if case.housed else GROUNDED))
        if case.housed and "newmark" in schemes:
            jobs += [Job(case, "newmark", relaxation) for relaxation in RELAXATIONS]
    return jobs


def make_job_stepper(job: Job, model):
    """The job's stepper, with the scene keys' default settings (coupling.run.steppers)."""
    return make_stepper(model, job.scheme, job.coupling)
_TIME = re.compile(r"\bt\s*=\s*[-+]?(\d|\.\d)")


def says_when(message: str) -> bool:
    """A run-time failure message is clear when it states the time it stopped at."""
    return bool(_TIME.search(message))


def omega_max(model) -> float:
    """Largest natural frequency [rad/s] of the linear part with every gear's forward
    flank closed and every bilinear bearing beyond its knee (their rank-one tangents)."""
    import scipy.linalg

    K = model.K.copy()
    for e in model.nonlinear:
        if isinstance(e, GearImpact):
            K += e.k * np.outer(e.force_rows[0], e.pen_rows[0])
        elif hasattr(e, "dk") and hasattr(e, "wa"):          # bilinear axial bearing
            K += e.dk * np.outer(e.wa, e.wa)
    lam = scipy.linalg.eigvals(K, model.M)
    lam = np.abs(lam[np.isfinite(lam)])
    return float(math.sqrt(lam.max())) if lam.size else 0.0


class Watch:
    """The on_step callback of a run: finiteness of q, v, a and of the contact forces, the
    largest contact force, the number of discrete-state changes, and the energy gain.

    Energy gain: the mechanical energy E = T + V of a passive model can never exceed its
    budget |E0| + W_in (the initial energy plus the positive work put in; damping only takes
    energy out). ``gain`` is the largest E / (|E0| + W_in) over the run, the engine's own
    measure (rotor.integrators.base.EnergyAudit.gain): at most 1 for any physical motion;
    above ENERGY_GAIN_LIMIT the engine stops the run as unstable, so a run that finishes
    above it is a defect of the engine's audit.
    """

    def __init__(self, model):
        self.model = model
        self.gears = [e for e in model.nonlinear if isinstance(e, GearImpact)]
        self.finite, self.max_force, self.changes = True, 0.0, 0
        self.audit, self.last, self.largest = None, None, 0.0

    def __call__(self, s, info):
        if not (np.all(np.isfinite(s.q)) and np.all(np.isfinite(s.v))
                and np.all(np.isfinite(s.a))):
            self.finite = False
        for g in self.gears:
            f = sum(x[0] for x in g.contact_forces(s.q, s.v))
            if not math.isfinite(f):
                self.finite = False
            self.max_force = max(self.max_force, f)
        if self.last is None:
            self.audit = EnergyAudit(self.model, s)
            if not math.isfinite(self.audit.E0):
                self.finite = False
        else:
            if s.states != self.last.states:
                self.changes += 1
            a = self.audit
            # the work the stepper booked piece by piece (located switches), if any
            a.update(self.last, s, getattr(info, "work", None))
            gain = a.gain()
            if not math.isfinite(gain):     # kept: max() would swallow a NaN
                self.finite, self.largest = False, math.nan
            elif math.isfinite(self.largest):
                self.largest = max(self.largest, gain)
        self.last = s

    @property
    def gain(self) -> float:
        return self.largest


def run_one(job: Job, quick: bool) -> dict:
    """Build and integrate one job in this process; classify the outcome (module
    docstring). Never raises."""
    row = {c: "" for c in COLUMNS}
    row.update(case=job.case.name, scheme=job.scheme, coupling=job.coupling)
    wall0 = time.perf_counter()
    stats, outcome, message, watch = None, None, "", None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            setup = job.case.build(quick)
            model = setup.model
            row.update(t_end_s=setup.t_end, dt_s=setup.dt, note=setup.note)
            gears = any(isinstance(e, GearImpact) for e in model.nonlinear)
            row["omega_contact_dt"] = mesh_omega(model) * setup.dt if gears else ""
            row["omega_max_dt"] = omega_max(model) * setup.dt
            stepper = make_job_stepper(job, model)
            watch = Watch(model)
            stats = integrate(model, stepper, setup.t_end, setup.dt, setup.q0, setup.v0,
                              max_halvings=setup.max_halvings, on_step=watch)
        except (IntegrationError, StepFailure, GearsError) as exc:
            stats = getattr(exc, "stats", None)
            message = str(exc) or type(exc).__name__
            clear = isinstance(exc, GearsInputError) or says_when(message)
            outcome = CLEAR if clear else "unclear-failure"
            if not clear:
                message = f"{type(exc).__name__}: {message}"
        except Exception as exc:                     # anything else is a defect
            outcome = "exception"
            tb = traceback.extract_tb(exc.__traceback__)[-1]
            message = (f"{type(exc).__name__}: {exc} (at {Path(tb.filename).name}:"
                       f"{tb.lineno})")
        numeric = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    finite = watch is None or watch.finite
    if stats is not None:
        extra = stats.extra
        row.update(energy_residual=stats.energy_residual, max_iterations=stats.max_iterations,
                   mean_iterations=stats.mean_iterations, steps=stats.steps,
                   halvings=stats.halvings, factorizations=stats.factorizations,
                   t_reached_s=stats.t_end,
                   mean_interface_iterations=extra.get("mean_interface_iterations_per_step", ""),
                   max_interface_iterations=extra.get("max_interface_iterations_per_step", ""),
                   scheme_stats=" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                                         for k, v in extra.items()
                                         if "interface_iterations" not in k))
        finite = finite and math.isfinite(stats.energy_residual)
    if watch is not None:
        row.update(max_contact_force_N=watch.max_force, state_changes=watch.changes,
                   energy_gain=watch.gain)
        finite = finite and math.isfinite(watch.gain)
    row["warnings"] = f"{len(numeric)}: {numeric[0]}" if numeric else ""
    if outcome is None:
        t_end = float(row["t_end_s"])
        if not finite:
            outcome = "nan"
            message = ("non-finite values (state, contact force or energy) at the end of a "
                       "run that did not stop")
        elif stats.t_end < t_end - 1e-9 * max(t_end, 1.0):
            outcome = "short"
            message = f"returned at t = {stats.t_end:.6g} s without reaching {t_end:.6g} s"
        elif watch.gain > ENERGY_GAIN_LIMIT:
            outcome = "unstable"
            message = (f"finished with finite states, but the mechanical energy rose to "
                       f"{watch.gain:.3g} times the energy budget |E0| + W_in (initial "
                       f"energy plus all work put in), above the engine's limit "
                       f"{ENERGY_GAIN_LIMIT:g}: energy made up by the scheme, with no stop "
                       f"from the engine")
        else:
            outcome = OK
    row.update(outcome=outcome, message=message, wall_time_s=time.perf_counter() - wall0)
    return row


def _worker(job: Job, quick: bool, conn) -> None:
    try:
        conn.send(run_one(job, quick))
    finally:
        conn.close()


def _context():
    methods = multiprocessing.get_all_start_methods()
    # fork: the worker shares the parent's cases (test-made ones too) without pickling.
    return multiprocessing.get_context("fork" if "fork" in methods else None)


def run_guarded(jobs: Sequence[Job], quick: bool, timeout_s: float, workers: int,
                say: Callable[[str], None] = print) -> list[dict]:
    """Run each job in a process of its own, at most ``workers`` at a time; a process that
    outlives ``timeout_s`` [s] of wall time is ended (terminate, then kill) and its row
    says ``timeout``. Rows come back in the order of ``jobs``."""
    ctx = _context()
    rows: list = [None] * len(jobs)
    pending = list(enumerate(jobs))
    running: list = []                 # (index, process, connection, start)

    def finish(i, row):
        rows[i] = row
        say(progress_line(row))

    while pending or running:
        while pending and len(running) < max(workers, 1):
            i, job = pending.pop(0)
            parent, child = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=_worker, args=(job, quick, child), daemon=True)
            proc.start()
            child.close()
            running.append((i, proc, parent, time.perf_counter()))
        still = []
        for i, proc, conn, start in running:
            job, elapsed = jobs[i], time.perf_counter() - start
            row = None
            if conn.poll():
                try:
                    row = conn.recv()
                except EOFError:
                    row = None
                proc.join(5.0)
                if row is None:
                    row = _lost(job, f"the worker ended without a result (exit code "
                                     f"{proc.exitcode})", elapsed)
            elif not proc.is_alive():
                row = _lost(job, f"the worker died (exit code {proc.exitcode})", elapsed)
            elif elapsed > timeout_s:
                proc.terminate()
                proc.join(2.0)
                if proc.is_alive():
                    proc.kill()
                    proc.join(2.0)
                row = _lost(job, f"no result after {timeout_s:g} s of wall time: the run "
                                 "was ended", elapsed, outcome="timeout")
            if row is None:
                still.append((i, proc, conn, start))
            else:
                conn.close()
                finish(i, row)
        running = still
        if running:
            time.sleep(0.02)
    return rows


def _lost(job: Job, message: str, elapsed: float, outcome: str = "exception") -> dict:
    row = {c: "" for c in COLUMNS}
    row.update(case=job.case.name, scheme=job.scheme, coupling=job.coupling, outcome=outcome,
               message=message, wall_time_s=elapsed)
    return row


def progress_line(row: dict) -> str:
    res = row["energy_residual"]
    res = f"{res:.2e}" if isinstance(res, float) else "-"
    it = (f"{row['mean_iterations']:.2f}/{row['max_iterations']}"
          if isinstance(row["mean_iterations"], float) else "-")
    line = (f"{row['case']:26s} {row['scheme']:18s} {row['coupling']:11s} "
            f"{row['outcome']:15s} residual {res:>9s}  iterations {it:>9s}  "
            f"{row['wall_time_s']:6.1f} s")
    if row["outcome"] != OK and row["message"]:
        line += f"\n    {row['message'][:300]}"
    return line

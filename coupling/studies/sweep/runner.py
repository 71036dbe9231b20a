"""Running a sweep's variants on dask.distributed, each finished one appended to
``results.csv`` as it arrives.

- a task per variant: it builds the variant's scene, runs it on the native engine and
  returns its summary's metrics only (the Result's arrays stay on the worker and are
  dropped there);
- the cluster: a local one (one single-threaded worker process per core) or the one at
  ``scheduler`` (``tcp://HOST:PORT``, started with ``dask scheduler`` and ``dask worker``);
- nothing is lost: a variant that fails is recorded with its message (status 'failed'
  for a run that stopped, 'invalid' for a value its key refuses, 'error' for anything
  else) and the others go on; a worker that dies has its tasks run elsewhere (dask's
  ``retries``); each row is written and flushed as its variant finishes;
- resume: a variant whose id is in results.csv already is not run again.
"""
from __future__ import annotations

import asyncio
import csv
import dataclasses
import io
import json
import logging
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

from coupling.errors import GearsInputError
from coupling.scene.spec import Scene
from coupling.studies.sweep.design import Parameter, Variant, with_values

log = logging.getLogger(__name__)

RESULTS, DESIGN = "results.csv", "design.json"
CONNECT_TIMEOUT_S = 30          # how long a --scheduler may take to answer
FIXED = ("id", "status", "message")


# ------------------------------------------------------------------- one variant
def numeric_metrics(summary: dict) -> dict[str, float]:
    """The numeric entries of a run's summary (bools and nested tables left out)."""
    return {k: v for k, v in summary.items()
            if isinstance(v, (int, float)) and not isinstance(v, bool)}


def run_variant(scene: Scene, values: dict, metrics: Optional[tuple] = None,
                label: str = "") -> dict:
    """Build and run one variant; returns {'status', 'message', **metrics}. Never raises
    for the variant's own failure: a bad value, a run that stops or an error is a row."""
    from coupling.errors import GearsRunError, SceneError
    from coupling.run.results import summarize
    from coupling.run.simulate import simulate

    try:
        case = with_values(scene, values, label)
    except SceneError as exc:
        return {"status": "invalid", "message": str(exc)}
    # The sweep keeps only the summary: no stored states, no ParaView frames.
    case = dataclasses.replace(case, output=dataclasses.replace(
        case.output, state_interval_s=0.0, paraview=False, plots=False, pickups=None))
    try:
        result, stats = simulate(case, say=lambda m: None, engine="native")
        out = {"status": "ok", "message": ""}
    except GearsRunError as exc:
        if exc.partial is None:
            return {"status": "failed", "message": str(exc)}
        result, stats = exc.partial
        out = {"status": "failed", "message": str(exc)}
    except Exception as exc:                           # noqa: BLE001 - one row, not the sweep
        return {"status": "error", "message": f"{type(exc).__name__}: {exc}"}
    found = numeric_metrics(summarize(result, stats))
    out.update({k: v for k, v in found.items() if metrics is None or k in metrics})
    if result.meta.get("engine") != "native":
        out["message"] = (out["message"] + "; " if out["message"] else "") + \
            f"ran on the {result.meta.get('engine')} engine"
    return out


def default_metrics(scene: Scene) -> list[str]:
    """All numeric summary keys of this scene: those of a run of a few steps."""
    sv = scene.solver
    short = dataclasses.replace(scene, solver=dataclasses.replace(
        sv, t_end_s=min(sv.t_end_s, 20 * sv.dt_s)))
    row = run_variant(short, {})
    if row["status"] != "ok":
        raise GearsInputError(f"{scene.source}: the scene does not run ({row['message']})")
    return [k for k in row if k not in FIXED]


# ------------------------------------------------------------------ results.csv
class ResultsFile:
    """``results.csv``: one row per finished variant, appended and flushed at once."""

    def __init__(self, path: Path, parameters: list[str], metrics: list[str]):
        self.path = Path(path)
        self.columns = list(FIXED) + list(parameters) + list(metrics)
        self.parameters, self.metrics = list(parameters), list(metrics)
        self.done: dict[str, dict] = {}
        if self.path.exists() and self.path.stat().st_size > 0:
            self._read_existing()

    def create(self) -> None:
        """Write the header of a new file (and its folder)."""
        if not (self.path.exists() and self.path.stat().st_size > 0):
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.write_text(self._line(self.columns))

    def _read_existing(self):
        text = self.path.read_text()
        if not text.endswith("\n"):
            # a row cut short by a crash: drop it (its variant runs again)
            text = text[:text.rfind("\n") + 1]
            self.path.write_text(text)
        rows = list(csv.reader(io.StringIO(text)))
        header = rows[0] if rows else []
        if header[:3] != list(FIXED) or header[3:3 + len(self.parameters)] != self.parameters:
            raise GearsInputError(f"{self.path}: holds a sweep over "
                                  f"{', '.join(header[3:]) or 'nothing'}, not over "
                                  f"{', '.join(self.parameters)}: give another -o folder")
        self.columns = header
        self.metrics = header[3 + len(self.parameters):]
        for r in rows[1:]:
            if len(r) == len(header):
                self.done[r[0]] = dict(zip(header, r))

    @staticmethod
    def _line(cells) -> str:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(cells)
        return buf.getvalue()

    def append(self, variant: Variant, row: dict) -> None:
        cells = [variant.id, row["status"], row.get("message", "")]
        cells += [repr(float(variant.values[p])) for p in self.parameters]
        cells += [_cell(row.get(m)) for m in self.metrics]
        # one write of the whole line, flushed and synced: a kill leaves whole rows
        with open(self.path, "a") as f:
            f.write(self._line(cells))
            f.flush()
            os.fsync(f.fileno())
        self.done[variant.id] = dict(zip(self.columns, cells))


def _cell(value) -> str:
    if value is None:
        return ""
    return repr(float(value)) if isinstance(value, float) else str(value)


def read_results(path: Path) -> list[dict]:
    """results.csv's rows, numbers as floats (empty cells None)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out = []
    for r in rows:
        row = {}
        for k, v in r.items():
            if k in FIXED:
                row[k] = v
            else:
                row[k] = float(v) if v not in ("", None) else None
        out.append(row)
    return out


# ----------------------------------------------------------------------- progress
class Progress:
    """The progress line: done of total, failures, variants per minute, time left."""

    def __init__(self, total: int, skipped: int, say: Callable[[str], None], every_s=1.0):
        self.total, self.skipped, self.say, self.every_s = total, skipped, say, every_s
        self.start = time.perf_counter()
        self.done = self.failed = 0
        self._last = -math.inf

    def add(self, ok: bool, final: bool = False) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        now = time.perf_counter()
        if final or now - self._last >= self.every_s or self.done == self.total:
            self._last = now
            self.say(self.line())

    def rate_per_min(self) -> float:
        elapsed = time.perf_counter() - self.start
        return 60.0 * self.done / elapsed if elapsed > 0 else float("nan")

    def line(self) -> str:
        rate = self.rate_per_min()
        left = (self.total - self.done) / rate * 60.0 if rate > 0 else float("nan")
        skipped = f" ({self.skipped} done before)" if self.skipped else ""
        failed = f", {self.failed} failed" if self.failed else ""
        return (f"  {self.done}/{self.total} variants{skipped}{failed}, {rate:.1f}/min, "
                f"{time.perf_counter() - self.start:.0f} s elapsed, ~{_duration(left)} left")


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.1f} min"


# ------------------------------------------------------------------------ cluster
def _worker_setup():
    """Run on each worker before its first variant: import the project and load the
    native kernel once (a worker that cannot fails here, before any variant)."""
    import coupling.run.simulate  # noqa: F401
    from rotor import native

    native.load()
    return os.getpid()


def open_client(scheduler: Optional[str], workers: int = 0):
    """A dask.distributed Client: of the cluster at ``scheduler``, else of a local cluster
    of ``workers`` single-threaded processes (0: one per core). Returns (client, cluster
    or None)."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout=CONNECT_TIMEOUT_S), None
        except (OSError, TimeoutError) as exc:
            raise GearsInputError(f"--scheduler {scheduler}: expected a running dask "
                                  f"scheduler at that address ({exc})") from None
    if not log.isEnabledFor(logging.DEBUG):
        logging.getLogger("distributed").setLevel(logging.WARNING)
    n = workers or os.cpu_count() or 1
    # OpenBLAS threads would compete with the other workers' processes.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR,
                           scheduler_kwargs={"dashboard": False})
    return Client(cluster), cluster


@dataclass
class SweepRun:
    """What a call of :func:`run_sweep` did."""

    total: int
    skipped: int
    ran: int
    failed: int
    lost: list
    wall_s: float
    rate_per_min: float
    workers: int


def run_sweep(scene: Scene, variants: list[Variant], parameters: list[Parameter], out: Path,
              metrics: Optional[list[str]] = None, scheduler: Optional[str] = None,
              workers: int = 0, retries: int = 2, max_variants: Optional[int] = None,
              say: Callable[[str], None] = print, on_result: Optional[Callable] = None,
              should_stop: Callable[[], bool] = lambda: False,
              design_info: Optional[dict] = None) -> SweepRun:
    """Run the variants not in ``out``/results.csv yet on dask, appending each result as
    it comes. ``max_variants``: run at most that many this time (the rest on a re-run).
    ``on_result(variant, row)`` is called after each row is written (tests use it);
    ``should_stop()`` is polled (a signal): then the tasks left are cancelled."""
    from distributed import wait

    out = Path(out)
    names = [p.name for p in parameters]
    path = out / RESULTS
    if metrics is None and path.exists():
        metrics = []            # taken from the existing header
    results = ResultsFile(path, names, metrics if metrics is not None
                          else default_metrics(scene))
    if not results.metrics:
        results = ResultsFile(path, names, default_metrics(scene))
    todo = [v for v in variants if v.id not in results.done]
    skipped = len(variants) - len(todo)
    if max_variants is not None:
        todo = todo[:max_variants]
    t0 = time.perf_counter()
    if not todo:
        if design_info is not None:
            (out / DESIGN).write_text(json.dumps(design_info, indent=2) + "\n")
        say(f"gears sweep: all {len(variants)} variants are in {path} already")
        return SweepRun(len(variants), skipped, 0, 0, [], 0.0, float("nan"), 0)
    client, cluster = open_client(scheduler, workers)
    # the folder is made once the cluster is reached: a wrong --scheduler leaves nothing
    results.create()
    if design_info is not None:
        (out / DESIGN).write_text(json.dumps(design_info, indent=2) + "\n")
    lost = []
    try:
        n_workers = len(client.scheduler_info()["workers"])
        where = scheduler or "a local cluster"
        say(f"gears sweep: {len(todo)} variants to run ({skipped} done before) on {where} "
            f"of {n_workers} workers; results in {path}")
        client.run(_worker_setup)
        # the rate counts from here: the cluster's start is not the variants' cost
        progress = Progress(len(todo), skipped, say)
        # The scene travels with each task (a few kB): no scattered copy that the loss of
        # the workers holding it would take with it.
        wanted = tuple(results.metrics)
        futures = {}
        for v in todo:
            f = client.submit(run_variant, scene, v.values, wanted, f"variant {v.id}",
                              key=f"gears-variant-{v.id}", pure=False, retries=retries)
            futures[f] = v
        pending = set(futures)
        while pending:
            if should_stop():
                client.cancel(list(pending))
                say(f"gears sweep: stopped; {len(pending)} variants not run (a re-run "
                    "of the same command runs them)")
                break
            try:
                done, pending = wait(pending, timeout=0.5, return_when="FIRST_COMPLETED")
            except (TimeoutError, asyncio.TimeoutError):
                continue                       # nothing finished yet: poll should_stop
            for f in done:
                v = futures[f]
                try:
                    row = f.result()
                except Exception as exc:               # noqa: BLE001 - the worker's death
                    # not written: a re-run tries it again
                    lost.append((v.id, f"{type(exc).__name__}: {exc}"))
                    say(f"  variant {v.id} lost ({type(exc).__name__}: {exc}); a re-run "
                        "tries it again")
                    f.release()
                    continue
                f.release()
                results.append(v, row)
                if row["status"] != "ok":
                    say(f"  variant {v.id} {row['status']}: {row['message']}")
                progress.add(row["status"] == "ok")
                if on_result is not None:
                    on_result(v, row)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return SweepRun(len(variants), skipped, progress.done, progress.failed, lost,
                    time.perf_counter() - t0, progress.rate_per_min(), n_workers)

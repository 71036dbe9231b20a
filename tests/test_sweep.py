"""`gears sweep`: the design (--vary parsing, grid, Latin hypercube, Sobol), the Sobol
estimators against the Ishigami function's exact indices, results.csv with resume, and a
sweep on a real dask cluster on loopback (a `dask scheduler` process and two `dask
worker` processes) that loses a worker mid-sweep and still gives every variant's metrics
exactly as serial runs do."""
from __future__ import annotations

import csv
import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from coupling.cli.main import main
from coupling.errors import GearsInputError
from coupling.scene.load import builtin_scenes, load_scene
from coupling.studies.sweep.analysis import sobol_arrays, sobol_indices
from coupling.studies.sweep.design import make_design, parse_vary, variant_id, with_values
from coupling.studies.sweep.runner import read_results, run_sweep, run_variant
from rotor import native

ROOT = Path(__file__).resolve().parents[1]
needs_native = pytest.mark.skipif(not native.available()[0], reason="native kernel not built")


def short_gear_pair(tmp_path, t_end=0.05) -> Path:
    """gear-pair with a shorter run, as a scene file."""
    text = builtin_scenes()["gear-pair"].read_text().replace("t_end_s = 0.5",
                                                             f"t_end_s = {t_end}")
    path = tmp_path / "short-pair.toml"
    path.write_text(text)
    return path


# -------------------------------------------------------------------------- design
def test_vary_parses_lists_ranges_distributions_and_paths_by_index_or_name():
    scene = load_scene("grinder-rigid")
    p = parse_vary("gears[0].backlash_m=0.2e-3,0.3e-3", scene)
    assert p.keys == ("gears[0].backlash_m",) and p.values == (0.2e-3, 0.3e-3)
    assert parse_vary("motor.stall_torque_Nm=0.6:1.0:5", scene).values == pytest.approx(
        [0.6, 0.7, 0.8, 0.9, 1.0])
    p = parse_vary("bearings[armature-front].radial_stiffness_N_per_m=lognormal(16.5,0.2)",
                   scene)
    assert p.kind == "lognormal" and p.from_unit(0.5) == pytest.approx(math.exp(16.5))
    v = with_values(scene, {"bearings[armature-front].radial_stiffness_N_per_m": 3e7,
                            "gears[bevel].pitch_error.pinion_m+gears[bevel].pitch_error."
                            "gear_m": 70e-6})
    assert v.bearings[1].radial_stiffness_N_per_m == 3e7 and v.bearings[0] == scene.bearings[0]
    assert v.gears[0].pitch_error.pinion_m == v.gears[0].pitch_error.gear_m == 70e-6
    assert with_values(scene, {}) == scene


@pytest.mark.parametrize("text, words", [
    ("gears[0].backlash=1", "gears[0].backlash: expected a key of that table"),
    ("gears[2].backlash_m=1", "expected an index from 0 to 0"),
    ("bearings[front].radial_stiffness_N_per_m=1", "expected the name of an entry"),
    ("gears[0].pitch_error=1", "is a table or list"),
    ("motor.stall_torque_Nm=0.6:1.0", "expected a range start:stop:count"),
    ("motor.stall_torque_Nm=beta(1,2)", "expected a distribution among uniform"),
    ("motor.stall_torque_Nm=normal(1,0)", "sigma > 0"),
    ("motor.stall_torque_Nm=1,x", "expected a number, got 'x'"),
    ("motor.stall_torque_Nm", "expected KEY=VALUES"),
])
def test_vary_errors_name_the_key_and_what_was_expected(text, words):
    with pytest.raises(GearsInputError, match=None) as info:
        parse_vary(text, load_scene("grinder-rigid"))
    assert words in str(info.value) and text.split("=")[0] in str(info.value)


def test_designs_grid_lhs_sobol_and_their_stable_ids():
    a = parse_vary("x=1,2,3")
    b = parse_vary("y=uniform(0,1)")
    grid = make_design([a, parse_vary("y=10,20")], "grid")
    assert [v.values for v in grid][:2] == [{"x": 1, "y": 10}, {"x": 1, "y": 20}]
    assert len(grid) == 6 and grid[0].id == variant_id({"y": 10.0, "x": 1.0})
    with pytest.raises(GearsInputError, match="lhs or sobol"):
        make_design([a, b], "grid")
    lhs = make_design([b], "lhs", samples=10, seed=3)
    strata = sorted(int(v.values["y"] * 10) for v in lhs)
    assert strata == list(range(10))                     # one point in each tenth
    assert [v.id for v in make_design([b], "lhs", samples=10, seed=3)] == [v.id for v in lhs]
    sob = make_design([a, b], "sobol", samples=8)
    roles = Counter(r[:2] if r.startswith("AB") else r[0] for v in sob for r in v.roles)
    assert roles == {"A": 8, "B": 8, "AB": 16}            # (d + 2) N rows


def test_sobol_estimators_match_the_ishigami_function_indices():
    """Ishigami f = sin x1 + 7 sin^2 x2 + 0.1 x3^4 sin x1, x_i ~ U(-pi, pi): exact
    S = (0.3139, 0.4424, 0), S_T = (0.5576, 0.4424, 0.2437) (Saltelli et al. 2010, 3.1);
    through the design's own variants and roles, N = 4096: within 0.02."""
    ps = [parse_vary(f"x{i}=uniform({-math.pi},{math.pi})") for i in (1, 2, 3)]
    variants = make_design(ps, "sobol", samples=4096, seed=1)

    def ishigami(v):
        x1, x2, x3 = v["x1"], v["x2"], v["x3"]
        return math.sin(x1) + 7 * math.sin(x2) ** 2 + 0.1 * x3 ** 4 * math.sin(x1)
    rows = {v.id: {"id": v.id, "status": "ok", "f": ishigami(v.values)} for v in variants}
    S, ST = sobol_indices(*sobol_arrays(variants, rows, "f", 3))
    assert S == pytest.approx([0.3139, 0.4424, 0.0], abs=0.02)
    assert ST == pytest.approx([0.5576, 0.4424, 0.2437], abs=0.02)


# ----------------------------------------------------------------- resume, failures
@needs_native
def test_an_interrupted_sweep_resumed_runs_each_variant_exactly_once(tmp_path, capsys):
    scene = short_gear_pair(tmp_path)
    out = tmp_path / "sweep"
    argv = ["sweep", str(scene), "-o", str(out), "--workers", "2", "--no-plots",
            "--vary", "gears[0].backlash_m=0.2e-3:0.4e-3:3",
            "--vary", "motor.stall_torque_Nm=0.6,0.8,-1",      # -1: refused, one row each
            "--metrics", "peak_impact_force_N,max_abs_S_m"]
    assert main(argv + ["--max-variants", "4"]) == 1           # 5 left to run
    assert "5 variants not run yet" in capsys.readouterr().err
    assert len(read_results(out / "results.csv")) == 4
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "5 variants to run (4 done before)" in err and "invalid" in err
    rows = read_results(out / "results.csv")
    assert sorted(Counter(r["id"] for r in rows).values()) == [1] * 9
    bad = [r for r in rows if r["motor.stall_torque_Nm"] == -1]
    assert len(bad) == 3 and all(r["status"] == "invalid" and "motor.stall_torque_Nm: "
                                 "expected a value greater than 0.0" in r["message"]
                                 for r in bad)
    assert main(argv) == 0                                     # nothing left: no run
    assert "all 9 variants are in" in capsys.readouterr().err
    report = (out / "report.md").read_text()
    assert "Spearman" in report and "invalid" in report


# ----------------------------------------------------------- a real cluster on loopback
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_port(port, proc, timeout=30.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise RuntimeError(f"process exited with {proc.returncode}")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.1)
    raise TimeoutError(f"nothing listens on port {port}")


@pytest.fixture
def loopback_cluster(tmp_path):
    """A `dask scheduler` and two single-threaded `dask worker` processes (no nanny, so
    that killing one is the worker's death), all stopped at the end, also on failure."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    procs = []

    def start(module, *args):
        log = open(tmp_path / f"{module.rsplit('.', 1)[1]}-{len(procs)}.log", "w")
        p = subprocess.Popen([sys.executable, "-m", module, *args], env=env, stdout=log,
                             stderr=subprocess.STDOUT, cwd=tmp_path)
        procs.append(p)
        return p
    try:
        port = _free_port()
        scheduler = start("distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port",
                          str(port), "--no-dashboard")
        _wait_for_port(port, scheduler)
        workers = {}
        for i in range(2):
            workers[f"worker-{i}"] = start(
                "distributed.cli.dask_worker", f"tcp://127.0.0.1:{port}", "--host",
                "127.0.0.1", "--worker-port", str(_free_port()), "--nthreads", "1",
                "--no-nanny", "--no-dashboard", "--name", f"worker-{i}")
        from distributed import Client

        with Client(f"tcp://127.0.0.1:{port}", timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        yield f"tcp://127.0.0.1:{port}", workers
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@needs_native
def test_a_sweep_on_a_loopback_cluster_survives_a_dead_worker_with_serial_metrics(
        tmp_path, loopback_cluster):
    """10 gear-pair variants on two workers; the worker still busy when the first result
    arrives is killed (SIGKILL). Every variant finishes, each once, and its metrics equal a
    serial run's in this process exactly (the wall time aside)."""
    address, workers = loopback_cluster
    from distributed import Client

    scene = load_scene(str(short_gear_pair(tmp_path, t_end=1.0)))
    ps = [parse_vary("gears[0].backlash_m=0.2e-3:0.4e-3:5", scene),
          parse_vary("motor.stall_torque_Nm=0.7,0.9", scene)]
    variants = make_design(ps, "grid")
    killed = []

    def kill_a_busy_worker(variant, row):
        if killed:
            return
        busy = [(w, keys) for w, keys in watcher.processing().items() if keys]
        victim, keys = busy[0]               # a worker with a variant under way
        name = watcher.scheduler_info()["workers"][victim]["name"]
        workers[name].kill()
        workers[name].wait()
        killed.append((name, keys))

    out = tmp_path / "sweep"
    with Client(address, timeout=10) as watcher:
        run = run_sweep(scene, variants, ps, out, metrics=None, scheduler=address,
                        retries=3, say=lambda m: None, on_result=kill_a_busy_worker)
    assert killed and run.lost == [] and run.ran == 10
    rows = {r["id"]: r for r in read_results(out / "results.csv")}
    assert len(rows) == 10 and sorted(Counter(
        r["id"] for r in read_results(out / "results.csv")).values()) == [1] * 10
    for v in variants:
        serial = run_variant(scene, v.values)
        got = rows[v.id]
        assert got["status"] == serial["status"] == "ok"
        for k, value in serial.items():
            if k not in ("status", "message", "wall_time_s"):
                assert got[k] == value, (v.id, k)


@needs_native
def test_ctrl_c_stops_a_sweep_with_its_rows_whole_and_a_rerun_finishes_it(tmp_path):
    """SIGINT to `gears sweep` once rows appear: exit 130, every row written is whole, and
    the same command then runs only the rest (each variant once in all)."""
    scene = short_gear_pair(tmp_path, t_end=2.0)
    out = tmp_path / "sweep"
    argv = [sys.executable, "-m", "coupling.cli", "sweep", str(scene), "-o", str(out),
            "--workers", "2", "--no-plots", "--metrics", "peak_impact_force_N",
            "--vary", "gears[0].backlash_m=0.2e-3:0.4e-3:10",
            "--vary", "motor.stall_torque_Nm=0.7,0.9"]
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen(argv, env=env, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and proc.poll() is None:
            if (out / "results.csv").exists() and len(
                    (out / "results.csv").read_text().splitlines()) >= 2:
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    first = read_results(out / "results.csv")
    assert 1 <= len(first) < 20 and all(r["status"] == "ok" for r in first)
    assert "not run" in err
    again = subprocess.run(argv, env=env, capture_output=True, text=True, cwd=tmp_path,
                           timeout=120)
    assert again.returncode == 0, again.stderr
    assert f"{20 - len(first)} variants to run ({len(first)} done before)" in again.stderr
    rows = read_results(out / "results.csv")
    assert sorted(Counter(r["id"] for r in rows).values()) == [1] * 20


def test_a_run_that_stops_is_a_failed_row_with_its_message_and_figures():
    row = run_variant(load_scene("gear-pair"), {"solver.max_iterations": 1,
                                                "solver.max_halvings": 0,
                                                "solver.t_end_s": 0.01})
    assert row["status"] == "failed" and "did not converge" in row["message"]
    assert row["steps"] == 0 and "peak_impact_force_N" in row


def test_progress_line_gives_the_rate_and_the_time_left():
    from coupling.studies.sweep.runner import Progress

    lines = []
    p = Progress(10, 4, lines.append, every_s=0.0)
    p.start -= 30.0                          # 30 s ago
    p.add(True)
    p.add(False)
    # 2 variants in 30 s: 4 per minute, 8 left: 2 minutes
    assert "2/10 variants (4 done before), 1 failed, 4.0/min" in lines[-1]
    assert "~2.0 min left" in lines[-1]


def test_sweep_help_documents_the_syntax(capsys):
    assert main(["sweep", "--help"]) == 0
    out = capsys.readouterr().out
    for words in ("usage: gears sweep", "--vary", "start:stop:count", "uniform(a,b)",
                  "--design", "--scheduler", "results.csv", "report.md"):
        assert words in out


@pytest.mark.parametrize("extra, words", [
    (["--vary", "gears[0].backlash=1,2"], "gears[0].backlash: expected a key"),
    (["--vary", "gears[0].backlash_m=uniform(1e-4,2e-4)"], "--design grid: expected lists"),
    (["--vary", "gears[0].backlash_m=1e-4,2e-4", "--metrics", "peak_force"],
     "--metrics: expected summary keys"),
    (["--vary", "gears[0].backlash_m=uniform(1e-4,2e-4)", "--design", "lhs"],
     "expected --samples N"),
    ([], "expected at least one --vary"),
])
def test_sweep_with_bad_input_exits_2_before_running(extra, words, tmp_path, capsys):
    assert main(["sweep", "gear-pair", "-o", str(tmp_path / "s"), *extra]) == 2
    assert words in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


def test_a_scheduler_that_does_not_answer_exits_2_and_leaves_no_folder(tmp_path, capsys,
                                                                        monkeypatch):
    import dask

    port = _free_port()                        # nothing listens there
    out = tmp_path / "s"
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        monkeypatch.setattr("coupling.studies.sweep.runner.CONNECT_TIMEOUT_S", 2)
        code = main(["sweep", "gear-pair", "-o", str(out), "--scheduler",
                     f"tcp://127.0.0.1:{port}", "--vary", "gears[0].backlash_m=1e-4,2e-4"])
    assert code == 2 and "expected a running dask scheduler" in capsys.readouterr().err
    assert not out.exists()

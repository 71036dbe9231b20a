"""A stopped run keeps its results (coupling/interrupts.py, coupling/run/files.py):

- SIGINT and SIGTERM sent to a real `gears run` subprocess mid-run, native and Python
  engines: exit 130 / 143, result.h5 with the samples up to the stop, summary.json with
  "status": "interrupted", the time reached and the signal, and an earlier run's files in
  the folder replaced as a set (its "ok" summary.json gone, the user's own files kept);
- the time loop stops after the step in progress and attaches what it computed;
- a file is written whole under its final name or not at all.
"""
from __future__ import annotations

import dataclasses
import json
import signal
import subprocess
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from coupling.run.files import claim_folder, written
from coupling.scene.load import load_scene, resolve_scene_path
from rotor import native, stop
from rotor.integrators.base import integrate
from rotor.integrators.newmark import NewmarkStepper

REPO = Path(__file__).resolve().parents[1]
ENGINES = ["python"] + (["native"] if native.available()[0] else [])


def long_scene(tmp_path) -> Path:
    """grinder-rigid run for 40 s: far longer than the test waits."""
    text = resolve_scene_path("grinder-rigid").read_text()
    path = tmp_path / "long.toml"
    path.write_text(text.replace("t_end_s = 2.0", "t_end_s = 40.0", 1))
    return path


def started_run(scene: Path, out: Path, engine: str) -> subprocess.Popen:
    """`./gears run` in a subprocess, returned once its time loop reports progress."""
    p = subprocess.Popen([str(REPO / "gears"), "run", str(scene), "-o", str(out), "--engine",
                          engine, "--no-plots"], cwd=REPO, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    for line in p.stderr:
        if line.lstrip().startswith("t = ") or time.monotonic() > deadline:
            break
    return p


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_mid_run_writes_the_results_so_far(tmp_path, engine, sig, code):
    out = tmp_path / "out"
    out.mkdir()
    # An earlier, finished run's files in the folder, and a file of the user's.
    (out / "summary.json").write_text(json.dumps(
        {"status": "ok", "t_end_s": 2.0, "files": ["result.h5", "old_plot.png",
                                                    "summary.json"]}))
    (out / "old_plot.png").write_bytes(b"earlier run")
    (out / "notes.txt").write_text("mine")
    p = started_run(long_scene(tmp_path), out, engine)
    p.send_signal(sig)
    err = p.stderr.read()
    assert p.wait(timeout=120) == code, err
    assert "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert summary["interrupted_by"].startswith(signal.Signals(sig).name)
    assert 0.0 < summary["t_end_s"] < 40.0
    assert summary["message"].startswith("interrupted at t = ")
    with h5py.File(out / "result.h5") as f:
        t = f["time_s"][()]
        assert f.attrs["status"] == "interrupted"
        assert np.all(np.isfinite(f["bevel_S_m"][()]))
    interval = load_scene("grinder-rigid").output.sample_interval_s
    assert summary["t_end_s"] - interval * 1.001 <= t[-1] <= summary["t_end_s"] + 1e-12
    assert summary["steps"] == pytest.approx(summary["t_end_s"] / 1e-5, abs=1)
    assert not (out / "old_plot.png").exists()
    assert (out / "notes.txt").read_text() == "mine"
    assert {"result.h5", "summary.json"} <= set(summary["files"])
    assert "old_plot.png" not in summary["files"]
    assert all((out / name).is_file() for name in summary["files"])
    assert not list(out.glob(".*.part"))


def test_the_python_loop_stops_after_the_step_in_progress():
    """A stop request between steps raises Interrupted with the statistics of the steps
    done; clearing it lets the next run go on."""
    scene = load_scene("gear-pair")
    from coupling.scene.build import build_rotor
    model = build_rotor(scene)
    done = []

    def on_step(s, info):
        done.append(s.t)
        if len(done) == 6:
            stop.request("test", None)
    try:
        with pytest.raises(stop.Interrupted) as caught:
            integrate(model, NewmarkStepper(model), 0.01, 1e-5, on_step=on_step)
    finally:
        stop.clear()
    assert caught.value.stats.steps == 5 and caught.value.stats.status == "interrupted"
    assert caught.value.t == pytest.approx(5e-5)
    assert integrate(model, NewmarkStepper(model), 1e-4, 1e-5).steps == 10


def test_a_file_is_written_whole_or_not_at_all(tmp_path):
    path = tmp_path / "result.json"
    path.write_text("earlier")
    with pytest.raises(RuntimeError):
        with written(path) as tmp:
            tmp.write_text("half")
            raise RuntimeError("crash while writing")
    assert path.read_text() == "earlier"
    assert list(tmp_path.iterdir()) == [path]
    with written(path) as tmp:
        tmp.write_text("whole")
    assert path.read_text() == "whole"


def test_claiming_a_folder_removes_only_the_earlier_runs_files(tmp_path):
    """The files an earlier summary.json lists, by name in this folder only (a listed
    '../x' cannot reach outside it), and summary.json then says 'running'."""
    (tmp_path / "sub").mkdir()
    outside = tmp_path / "outside.txt"
    outside.write_text("keep")
    for name in ("result.h5", "speeds.png", "mine.csv"):
        (tmp_path / "sub" / name).write_text("x")
    (tmp_path / "sub" / "summary.json").write_text(json.dumps(
        {"status": "ok", "files": ["speeds.png", "../outside.txt"]}))
    removed = claim_folder(tmp_path / "sub", "gear-pair")
    assert sorted(removed) == ["result.h5", "speeds.png", "summary.json"]
    assert outside.read_text() == "keep" and (tmp_path / "sub" / "mine.csv").exists()
    assert json.loads((tmp_path / "sub" / "summary.json").read_text())["status"] == "running"

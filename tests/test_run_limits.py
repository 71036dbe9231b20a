"""A run's limits, checked before it starts (coupling/run/limits.py, docs/limits.md): its
steps, its recording in memory and its ParaView files on disk; the figures counted by hand
and against what the engines record and the export writes."""
from __future__ import annotations

import dataclasses
import re
import subprocess
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
import pytest

from coupling.cli.main import main
from coupling.errors import GearsInputError, SceneWarning
from coupling.run import limits
from coupling.run.limits import check_run_limits, run_size
from coupling.run.results import Recorder
from coupling.run.simulate import probes_of, run_scene, simulate
from coupling.scene.build import build_rotor
from coupling.scene.load import builtin_scenes, load_scene
from rotor import native

REPO = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
GEAR_PAIR = builtin_scenes()["gear-pair"].read_text(encoding="utf-8")
GIB = 2 ** 30
SAMPLE_KEYS = ("output.sample_interval_s", "output.state_interval_s", "solver.t_end_s",
               "solver.dt_s")
PARAVIEW_KEYS = ("output.paraview_frame_interval_s", "output.paraview_window_s",
                 "output.zoom_window_s", "output.paraview")


def gear_pair(tmp_path, t_end: float, dt: float, extra: str = "") -> Path:
    """The built-in gear pair at ``t_end`` [s] and ``dt`` [s], ``extra`` lines appended to
    its [output] table, as a scene file."""
    text = GEAR_PAIR
    for old, new in (("dt_s = 1.0e-5\n", f"dt_s = {dt!r}\n"),
                     ("t_end_s = 0.5\n", f"t_end_s = {t_end!r}\n"),
                     ("[output]\n", f"[output]\n{extra}")):
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path = tmp_path / f"gear-pair-{t_end:g}-{dt:g}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def sized(path):
    scene = load_scene(str(path))
    return scene, build_rotor(scene)


# ------------------------------------------------------------------ the cases
def test_gears_check_refuses_1000_s_at_1e_8_naming_the_keys_without_traceback(tmp_path):
    path = gear_pair(tmp_path, 1000.0, 1e-8)
    done = subprocess.run([str(REPO / "gears"), "check", str(path)], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 2, done.stderr
    assert "run: 100000000000 steps; recording 10.2 TiB (14 signals x 100000000001 " \
           "samples" in done.stdout
    err = done.stderr
    assert err.startswith(f"gears: error: {path}: the run takes 100000000000 time steps")
    assert "more than 1,000,000,000" in err and "10.2 TiB" in err
    for key in SAMPLE_KEYS:
        assert key in err
    assert "output.paraview" not in err              # the ParaView files are small
    assert "Traceback" not in err and "MemoryError" not in err


def test_a_2_s_run_at_1e_7_is_refused_with_little_memory_and_warned_of_with_more(tmp_path):
    scene, model = sized(gear_pair(tmp_path, 2.0, 1e-7))
    with pytest.raises(GearsInputError) as refused:
        check_run_limits(scene, model, engine="native", available_bytes=2 * GIB,
                         free_disk_bytes=100 * GIB)
    text = str(refused.value)
    assert "14 signals x 20000001 samples and 20002 states of 2 DOF: 2.09 GiB" in text
    assert "more than 50% of the 2 GiB of memory given as available" in text
    assert all(key in text for key in SAMPLE_KEYS)
    assert "output.paraview" not in text and "time steps" not in text
    # Between 1 GiB and the limit (half of 16 GiB): run, with a warning naming the keys.
    with pytest.warns(SceneWarning) as caught:
        size = check_run_limits(scene, model, engine="native", available_bytes=16 * GIB,
                                free_disk_bytes=100 * GIB)
    assert len(caught) == 1
    note = str(caught[0].message)
    assert "2.09 GiB (the limit is 8 GiB)" in note and all(k in note for k in SAMPLE_KEYS)
    assert size.recording_bytes == 8 * (14 * 20000001 + 3 * 20002)
    # The Python engine's lists of floats take 5 times as much: refused at 16 GiB.
    with pytest.raises(GearsInputError, match=r"10\.4 GiB in memory with the python engine"):
        check_run_limits(scene, model, engine="python", available_bytes=16 * GIB,
                         free_disk_bytes=100 * GIB)


def test_gears_check_warns_of_a_large_recording_and_exits_0(tmp_path, capsys):
    path = gear_pair(tmp_path, 2.0, 1e-7)
    available, _ = limits.available_memory()
    if not 4.5 * GIB < available * limits.MEMORY_FRACTION:
        pytest.skip("this machine has too little memory for the warning's case")
    assert main(["check", str(path)]) == 0
    out, err = capsys.readouterr()
    assert "run: 20000000 steps; recording 2.09 GiB" in out
    assert err.startswith(f"gears: warning: {path}: the run records 14 signals")
    assert "Traceback" not in err


def test_the_step_limit_alone_names_only_t_end_and_dt(tmp_path):
    # 2e9 steps with almost nothing recorded: only the step count is wrong.
    path = gear_pair(tmp_path, 20.0, 1e-8, "sample_interval_s = 1.0\nstate_interval_s = 0.0\n"
                                           "paraview = false\n")
    scene, model = sized(path)
    with pytest.raises(GearsInputError) as refused:
        check_run_limits(scene, model, available_bytes=16 * GIB)
    text = str(refused.value)
    assert text == (f"{path}: the run takes 2000000000 time steps (solver.t_end_s = 20 s at "
                    "solver.dt_s = 1e-08 s), more than 1,000,000,000: shorten "
                    "solver.t_end_s or lengthen solver.dt_s")
    size = run_size(scene, model)
    assert (size.samples, size.state_samples, size.paraview_frames) == (22, 0, 0)
    # One step under the limit passes.
    ok = dataclasses.replace(scene, solver=dataclasses.replace(scene.solver, t_end_s=10.0))
    assert check_run_limits(ok, model, available_bytes=16 * GIB).steps == limits.MAX_STEPS


def test_paraview_files_over_the_free_disk_are_refused_naming_their_keys(tmp_path):
    # Frames every 1e-7 s over the whole 2 s run: 2e7 frames of 10 shaft points.
    path = gear_pair(tmp_path, 2.0, 1e-5, "sample_interval_s = 1e-3\n"
                                          "paraview_frame_interval_s = 1e-7\n")
    scene, model = sized(path)
    scene = dataclasses.replace(scene, output=dataclasses.replace(scene.output,
                                                                  zoom_window_s=None))
    size = run_size(scene, model)
    assert size.paraview_frames == 20000001
    assert size.paraview_bytes == 20000001 * (10 * 24 + 720) + 10 * 24 + 8 * 16
    with pytest.raises(GearsInputError) as refused:
        check_run_limits(scene, model, available_bytes=16 * GIB, free_disk_bytes=20 * GIB)
    text = str(refused.value)
    assert "the ParaView files take 17.9 GiB (20000001 frames of 10 shaft points)" in text
    assert "more than 50% of the 20 GiB of free disk" in text
    assert all(key in text for key in PARAVIEW_KEYS)
    assert "output.sample_interval_s" not in text
    with pytest.warns(SceneWarning, match="the ParaView files take 17.9 GiB"):
        check_run_limits(scene, model, available_bytes=16 * GIB, free_disk_bytes=100 * GIB)
    # ... and not written, not counted.
    assert run_size(scene, model, paraview=False).paraview_bytes == 0


# ------------------------------------------------------------------ the figures by hand
def test_the_jeffcott_rotors_figures_by_hand():
    scene = load_scene("jeffcott")
    size = run_size(scene, build_rotor(scene))
    # 9 beam nodes x 5 + 3 torsion nodes; time, 1 speed, 2 bearings x 4, 2 probes,
    # iterations; 0.5 s at 1e-4 s: 5000 steps, a sample every step and a state every
    # 1e-4 s (the initial state and 5000 more).
    assert (size.dofs, size.signals, size.steps) == (48, 13, 5000)
    assert (size.samples, size.state_samples) == (5001, 5001)
    assert size.recording_bytes == 8 * (13 * 5001 + 49 * 5001) == 2480496
    assert size.memory_bytes == size.recording_bytes                  # the native engine
    # No zoom window: frames every 2e-4 s over the whole run, 9 shaft points, 8 lines.
    assert (size.paraview_frames, size.shaft_points, size.housing_points) == (2501, 9, 0)
    assert size.paraview_bytes == 2501 * (9 * 24 + 720) + 9 * 24 + 8 * 16
    python = run_size(scene, build_rotor(scene), engine="python")
    assert python.memory_bytes == 40 * 13 * 5001 + (16 * 48 + 160) * 5001


def test_the_gear_pairs_figures_by_hand():
    scene = load_scene("gear-pair")
    size = run_size(scene, build_rotor(scene))
    # Time, 2 speeds, the mesh's 8 signals, the fan's torque, the motor's, iterations.
    assert (size.dofs, size.signals, size.steps, size.samples) == (2, 14, 50000, 50001)
    # States every 1e-4 s at dt = 1e-5: the bound max_samples sets aside is one more
    # than the 5001 a run stores.
    assert size.state_samples == 5002
    assert size.recording_bytes == 8 * (14 * 50001 + 3 * 5002)
    # The zoom window [0.40, 0.48] s every 2e-4 s: 401 frames of 2 x 5 nodes.
    assert (size.paraview_frames, size.shaft_points) == (401, 10)


@pytest.mark.parametrize("engine", ["python", "native"])
def test_the_counts_are_what_each_engine_records(engine):
    if engine == "native" and not native.available()[0]:
        pytest.skip(native.available()[1])
    scene = load_scene("jeffcott")
    scene = dataclasses.replace(scene, solver=dataclasses.replace(scene.solver, t_end_s=0.01),
                                output=dataclasses.replace(scene.output,
                                                           state_interval_s=3e-4))
    size = run_size(scene, build_rotor(scene), engine)
    result, _ = simulate(scene, engine=engine, say=lambda m: None)
    assert result.meta["engine"] == engine
    assert len(result.signals) == size.signals
    assert all(len(x) == size.samples == 101 for x in result.signals.values())
    # States every 3 steps from t = 0: 34; the bound sets aside one more.
    assert result.states["q"].shape == (size.state_samples - 1, size.dofs) == (34, 48)
    # A t_end that is no multiple of dt: 10 steps of 1e-4 s and a last one of 5e-5 s.
    short = dataclasses.replace(scene, solver=dataclasses.replace(scene.solver,
                                                                  t_end_s=1.05e-3))
    size = run_size(short, build_rotor(short), engine)
    result, stats = simulate(short, engine=engine, say=lambda m: None)
    assert size.steps == stats.steps == 11 and size.samples == len(result.t) == 12


def test_the_python_engines_figure_is_what_its_recorder_holds():
    scene = load_scene("jeffcott")
    model = build_rotor(scene)
    calls = 20000
    recorder = Recorder(model, 0.0, probes_of(scene, model), state_interval=2e-6)
    state = type("State", (), {})()
    state.q, state.v, state.a = (np.zeros(model.n) for _ in range(3))
    info = type("Info", (), {"iterations": 2})()
    tracemalloc.start()
    try:
        for k in range(calls):
            state.t = k * 1e-6
            recorder(state, info)
        recorder.result()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    estimate = limits.engine_memory("python", model.n, 13, calls, calls // 2)
    assert 0.95 * peak < estimate < 1.15 * peak, (estimate, peak)


def test_paraview_bytes_against_the_files_the_export_writes(tmp_path):
    pytest.importorskip("meshio")
    scene = load_scene("jeffcott")
    scene = dataclasses.replace(scene, solver=dataclasses.replace(scene.solver, t_end_s=0.02))
    engine = "native" if native.available()[0] else "python"
    size = run_size(scene, build_rotor(scene), engine)
    run = run_scene(scene, tmp_path, plots=False, say=lambda m: None, engine=engine)
    written = sum(p.stat().st_size for p in run.files if p.name.startswith("run_shafts"))
    assert size.paraview_frames == 101
    assert 0.9 * written < size.paraview_bytes < 1.1 * written, (size.paraview_bytes, written)


def test_a_housed_scene_is_counted_before_its_modes_and_with_them(tmp_path):
    from housing.modes_file import read_modes

    scene = load_scene("grinder")
    pinned = read_modes(HERE / "data" / "grinder_modes_h6mm.h5")     # points, no cells
    before = run_size(scene, build_rotor(scene))
    housed = build_rotor(scene, pinned)
    # 30 modes and 4 seats x 3 static corrections; 3 accelerations of the one sensor.
    assert (before.dofs, before.signals) == (116, 34)
    assert (housed.n, run_size(scene, housed, modes=pinned).signals) == (116, 34)
    # A modes file without cells gives no housing files (coupling/run/paraview.py).
    assert before.housing_points is None
    assert run_size(scene, housed, modes=pinned).housing_points == 0
    meshed = dataclasses.replace(pinned, cells=np.zeros((1000, 4), np.int64))
    with_mesh = run_size(scene, housed, modes=meshed)
    frames = with_mesh.paraview_frames
    assert (frames, with_mesh.housing_points) == (401, 607)
    # total and elastic displacements; the degenerate cells have no surface (its headers)
    assert with_mesh.paraview_bytes - before.paraview_bytes == (
        frames * (24 * 607 + 720) + 24 * 607 + 8 * 4000 + frames * 720)
    # `gears check` reads the mesh from the modes file where `gears run` caches it.
    cache = tmp_path / "results" / "grinder"
    cache.mkdir(parents=True)
    (cache / "housing-modes.h5").write_bytes((HERE / "data" / "grinder_modes_h6mm.h5")
                                             .read_bytes())
    from coupling.cli.check import cached_modes, size_text

    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(tmp_path)
        found = cached_modes(scene)
    assert found is not None and len(found.points) == 607
    assert "401 frames of 14 shaft points and 607 housing points" in size_text(with_mesh)
    assert "known once its modes are computed" in size_text(before)


def test_every_builtin_scene_passes_on_a_modest_machine(capsys):
    for name in sorted(builtin_scenes()):
        scene = load_scene(name)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            for engine in ("python", "native"):
                check_run_limits(scene, build_rotor(scene), engine,
                                 available_bytes=limits.FALLBACK_MEMORY_BYTES,
                                 free_disk_bytes=limits.FALLBACK_MEMORY_BYTES)
        assert main(["check", name]) == 0
        out, err = capsys.readouterr()
        assert re.search(r"^run: \d+ steps; recording .*\nParaView files: .*\nlimits: "
                         r"1,000,000,000 steps; ", out, re.M), out
        assert err == "", err


# ------------------------------------------------------------------ the machine
def test_available_memory_from_meminfo_within_a_cgroup_limit_or_a_fallback(tmp_path):
    meminfo = tmp_path / "meminfo"
    meminfo.write_text("MemTotal:       24683524 kB\nMemFree:  1000 kB\n"
                       "MemAvailable:   8388608 kB\n")
    none = tmp_path / "no-cgroup"
    assert limits.available_memory(meminfo, none) == (8 * GIB, "MemAvailable")
    cgroup = tmp_path / "cgroup"
    cgroup.mkdir()
    (cgroup / "memory.max").write_text("max\n")
    assert limits.available_memory(meminfo, cgroup) == (8 * GIB, "MemAvailable")
    (cgroup / "memory.max").write_text(f"{4 * GIB}\n")
    (cgroup / "memory.current").write_text(f"{GIB}\n")
    assert limits.available_memory(meminfo, cgroup) == (3 * GIB,
                                                        "the container's memory limit")
    # No MemAvailable: the free pages (Linux), else the assumed figure.
    found, source = limits.available_memory(tmp_path / "no-meminfo", none)
    assert found > 0 and source in ("free memory", "assumed, the machine does not say")


def test_sizes_in_words():
    assert [limits.nbytes(x) for x in (512, 1536, 2.09 * GIB, 8 * (14 * (10 ** 11 + 1)))] == [
        "512 B", "1.5 KiB", "2.09 GiB", "10.2 TiB"]


def test_a_refused_run_leaves_its_output_folder_as_it_was(tmp_path):
    """`gears run` on the issue's 1000 s at 1e-8 s: refused (GearsInputError, exit 2)
    before any work and before the folder is claimed, so an earlier run's files stay."""
    from coupling.scene.load import load_scene as load

    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text('{"status": "ok"}')
    (out / "result.h5").write_bytes(b"earlier")
    with pytest.raises(GearsInputError, match="solver.dt_s"):
        run_scene(load(str(gear_pair(tmp_path, 1000.0, 1e-8))), out)
    assert (out / "summary.json").read_text() == '{"status": "ok"}'
    assert (out / "result.h5").read_bytes() == b"earlier"

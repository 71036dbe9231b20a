"""The ParaView files of a run: the housing's deformation rebuilt from the stored modal
coordinates, the shafts as lines, frames on the grid the user asked for.

The housed run is the grinder scene on a synthetic housing (tests.test_coupled: a 1 kg
rigid block with one elastic mode at 20 kHz), given a small tetrahedral mesh whose mode
shapes are made up: the export is a linear superposition, so any shapes check it.
"""
from __future__ import annotations

import dataclasses
import shutil
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest

from .isolation import run_pvbatch
from .test_coupled import grinder_housing
from coupling.cli.main import main
from coupling.errors import GearsInputError
from coupling.run.paraview import export_run, frame_times, window_within
from coupling.run.results import Result, read_h5, write_h5
from coupling.run.simulate import run_scene, simulate
from coupling.scene.build import build_rotor
from coupling.scene.load import load_scene
from housing.modes_file import write_modes

HERE = Path(__file__).resolve().parent
T_END = 0.02              # 20 ms: through the first gear impacts, so the housing moves
STATE_DT = 1e-4


def box_mesh(lo=(-0.02, -0.05, -0.08), hi=(0.22, 0.05, 0.04), n=(6, 2, 3)):
    """A box of tetrahedra (six per hexahedron) around the grinder's housing [m]."""
    axes = [np.linspace(a, b, k + 1) for a, b, k in zip(lo, hi, n)]
    points = np.array([[x, y, z] for z in axes[2] for y in axes[1] for x in axes[0]])
    idx = lambda i, j, k: i + (n[0] + 1) * (j + (n[1] + 1) * k)  # noqa: E731
    cells = []
    for i in range(n[0]):
        for j in range(n[1]):
            for k in range(n[2]):
                c = [idx(i + a, j + b, k + d) for d in (0, 1) for b in (0, 1) for a in (0, 1)]
                for t in ((0, 1, 3, 7), (0, 1, 5, 7), (0, 2, 3, 7), (0, 2, 6, 7),
                          (0, 4, 5, 7), (0, 4, 6, 7)):
                    cells.append([c[v] for v in t])
    return points, np.array(cells, np.int64)


def housed_scene_and_modes():
    scene, modes = grinder_housing(1.0)
    points, cells = box_mesh()
    shapes = np.random.default_rng(3).standard_normal((modes.n_modes, len(points), 3))
    modes = dataclasses.replace(modes, points=points, cells=cells, cell_type="tetra",
                                mode_shapes=shapes)
    # Only the modes: no static correction DOFs, no stator reaction (which reads the mesh).
    housing = dataclasses.replace(scene.housing, residual_flexibility=False,
                                  motor_reaction=False)
    output = dataclasses.replace(scene.output, sample_interval_s=0.0, zoom_window_s=None,
                                 state_interval_s=STATE_DT)
    scene = dataclasses.replace(scene, housing=housing, output=output,
                                solver=dataclasses.replace(scene.solver, t_end_s=T_END))
    return scene, modes


@pytest.fixture(scope="module")
def housed():
    scene, modes = housed_scene_and_modes()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result, stats = simulate(scene, modes=modes)
    assert stats.status == "ok"
    return scene, modes, result


def read_series(path):
    """(points, cells, times, [displacement_m per frame]) of an XDMF time series."""
    import meshio

    with meshio.xdmf.TimeSeriesReader(str(path)) as reader:
        points, cells = reader.read_points_cells()
        times, fields = [], []
        for k in range(reader.num_steps):
            t, point_data, _ = reader.read_data(k)
            times.append(t)
            fields.append(point_data["displacement_m"])
    return points, cells, np.array(times), fields


def q_interp(result, t):
    """q(t), each DOF linearly interpolated between the stored states (np.interp)."""
    ts, q = result.states["time_s"], result.states["q"]
    return np.array([np.interp(t, ts, q[:, j]) for j in range(q.shape[1])])


# ------------------------------------------------------------------- stored states
def test_states_are_the_whole_q_at_the_state_interval(housed):
    """Reference: the recorded signals. The states sit every 0.1 ms from t = 0 to 20 ms,
    and at those times the armature's axial probe (a row of q) read off the stored q equals
    the recorded signal (to 1e-12 of its peak): the stored vector is the run's q."""
    scene, modes, result = housed
    ts, q = result.states["time_s"], result.states["q"]
    np.testing.assert_allclose(ts, np.arange(201) * STATE_DT, rtol=0, atol=1e-15)
    model = build_rotor(scene, modes)
    assert q.shape == (201, model.n) and result.layout["dof_names"] == model.dof_names
    p = scene.output.probes[0]
    row = model.layout.local_dof_row(p.shaft, p.position_m, p.dof)
    signal = result.signals[p.name]
    at = np.searchsorted(result.t, ts)
    np.testing.assert_allclose(result.t[at], ts, rtol=0, atol=1e-15)
    np.testing.assert_allclose(q @ row, signal[at], rtol=0, atol=1e-12 * np.abs(signal).max())
    assert np.abs(signal).max() > 0


def test_result_file_round_trips_states_and_shafts(housed, tmp_path):
    """write_h5 / read_h5: the states, DOF names and shaft descriptions come back exactly
    and plain h5py finds them; a file written without states (as older ones) still loads."""
    _, _, result = housed
    write_h5(result, tmp_path / "result.h5")
    back = read_h5(tmp_path / "result.h5")
    np.testing.assert_array_equal(back.states["q"], result.states["q"])
    np.testing.assert_array_equal(back.states["time_s"], result.states["time_s"])
    assert back.layout["dof_names"] == result.layout["dof_names"]
    for name, shaft in result.layout["shafts"].items():
        for key in ("points_m", "translation_dofs", "frame"):
            np.testing.assert_array_equal(back.layout["shafts"][name][key], shaft[key])
    assert set(back.signals) == set(result.signals)
    with h5py.File(tmp_path / "result.h5") as f:
        assert f["state/q"].shape == result.states["q"].shape
        assert list(f["state/q"].attrs["dof_names"])[-1] == "housing.q6"
        assert f["shafts/spindle/points_m"].shape[1] == 3
    old = Result({k: result.signals[k] for k in ("time_s", "bevel_S_m")}, {"scene": "x"})
    write_h5(old, tmp_path / "old.h5")
    loaded = read_h5(tmp_path / "old.h5")
    assert loaded.states == {} and loaded.layout == {} and set(loaded.signals) == {
        "time_s", "bevel_S_m"}


# ------------------------------------------------------------------------ the export
def test_housing_frames_are_the_modal_superposition_on_the_requested_grid(housed, tmp_path):
    """Reference: closed form, u(x, t) = sum_i q_i(t) phi_i(x) with q(t) linear between
    the stored states. Frames every 0.15 ms over [0.2, 17.3] ms, so most fall between two
    stored states: the time values are exactly the grid 0.2 ms + k 0.15 ms, and the
    displacement at mesh points 0, 37 and the last equals the superposition to 1e-12
    (relative to its largest value) plus the float32 rounding of the stored frames (2^-24
    of each value). The housing does move (by more than 1e-9 m)."""
    _, modes, result = housed
    files = export_run(result, modes, tmp_path, 1.5e-4, (2e-4, 1.73e-2))
    assert [f.name for f in files] == ["run_housing.xdmf", "run_housing.h5",
                                       "run_shafts.xdmf", "run_shafts.h5",
                                       "run_housing_surface.xdmf", "run_housing_surface.h5"]
    points, cells, times, fields = read_series(tmp_path / "run_housing.xdmf")
    grid = 2e-4 + 1.5e-4 * np.arange(115)
    assert times.tolist() == grid.tolist()
    assert times[-1] <= 1.73e-2 < times[-1] + 1.5e-4
    np.testing.assert_array_equal(points, modes.points)
    np.testing.assert_array_equal(cells[0].data, modes.cells)
    names = result.layout["dof_names"]
    modal = [names.index(f"housing.q{i}") for i in range(modes.n_modes)]
    largest = 0.0
    for t, u in zip(times, fields):
        q = q_interp(result, t)
        for p in (0, 37, len(modes.points) - 1):
            expected = sum(q[modal[i]] * modes.mode_shapes[i, p] for i in range(modes.n_modes))
            scale = np.abs(expected).max()
            largest = max(largest, scale)
            np.testing.assert_allclose(u[p], expected, rtol=2.0 ** -24, atol=1e-12 * scale)
    assert fields[0].dtype == np.float32
    assert largest > 1e-9


def test_shaft_lines_move_with_their_translation_dofs(housed, tmp_path):
    """Reference: the layout's translation rows (independent of the export's description).
    The shafts file has one polyline per shaft through its beam nodes (global positions,
    the spindle pointing down -z), and each node's displacement in global x, y, z equals
    translation_row @ q at the frame's time, to 1e-12 of the largest."""
    scene, modes, result = housed
    export_run(result, modes, tmp_path, 1e-3)
    points, cells, times, fields = read_series(tmp_path / "run_shafts.xdmf")
    np.testing.assert_allclose(times, np.arange(21) * 1e-3, rtol=0, atol=1e-15)
    lay = build_rotor(scene, modes).layout
    nodes = [(name, s) for name in lay.shafts for s in lay.dofs[name].beam_x]
    expected_points = np.array([lay.shafts[name].point(s) for name, s in nodes])
    np.testing.assert_allclose(points, expected_points, rtol=0, atol=1e-15)
    assert cells[0].type == "line"
    assert len(cells[0].data) == len(nodes) - len(lay.shafts)     # one polyline per shaft
    for a, b in cells[0].data:
        assert nodes[a][0] == nodes[b][0] and b == a + 1
    assert lay.shafts["spindle"].axis.tolist() == [0.0, 0.0, -1.0]
    largest = 0.0
    for t, u in zip(times, fields):
        q = q_interp(result, t)
        expected = np.array([[lay.translation_row(name, s, e) @ q for e in np.eye(3)]
                             for name, s in nodes])
        largest = max(largest, np.abs(expected).max())
        np.testing.assert_allclose(u, expected, rtol=0, atol=1e-12 * np.abs(expected).max())
    assert largest > 1e-9


def test_export_ignores_housing_dofs_that_are_not_modal_coordinates(housed, tmp_path):
    """Residual-flexibility DOFs (housing.res.<seat>.u, ...) are no modes: appended to the
    states with large values, they change nothing in the housing's deformation."""
    _, modes, result = housed
    export_run(result, modes, tmp_path / "plain", 2e-3)
    extra = ["housing.res.armature-rear.u", "housing.res.armature-rear.v"]
    q = result.states["q"]
    wider = dataclasses.replace(
        result, states={"time_s": result.states["time_s"],
                        "q": np.hstack([q, np.full((len(q), 2), 1.0)])},
        layout={**result.layout, "dof_names": result.layout["dof_names"] + extra})
    export_run(wider, modes, tmp_path / "wider", 2e-3)
    plain = read_series(tmp_path / "plain" / "run_housing.xdmf")[3]
    with_res = read_series(tmp_path / "wider" / "run_housing.xdmf")[3]
    for a, b in zip(plain, with_res):
        np.testing.assert_array_equal(a, b)


def test_rotor_only_run_writes_only_the_shafts(tmp_path):
    """gear-pair (torsion only), 5 ms through run_scene: the files listed are result.h5,
    summary.json and run_shafts.xdmf/.h5, no housing file; the frames cover the whole
    run (its zoom window 0.40 to 0.48 s lies beyond it) every 0.2 ms; the shafts' lateral
    DOFs do not exist, so their displacement is zero."""
    scene = load_scene("gear-pair")
    scene = dataclasses.replace(scene, solver=dataclasses.replace(scene.solver, t_end_s=0.005))
    messages = []
    out = run_scene(scene, tmp_path, plots=False, say=messages.append)
    assert [f.name for f in out.files] == ["result.h5", "summary.json", "run_shafts.xdmf",
                                           "run_shafts.h5"]
    assert not (tmp_path / "run_housing.xdmf").exists()
    assert any("outside the run" in m for m in messages), messages
    points, cells, times, fields = read_series(tmp_path / "run_shafts.xdmf")
    np.testing.assert_allclose(times, frame_times(0.0, 0.005, 2e-4), rtol=0, atol=0)
    assert len(times) == 26 and len(points) == sum(
        len(s["points_m"]) for s in out.result.layout["shafts"].values())
    assert all(not np.any(u) for u in fields)


def test_window_is_cut_to_the_run_or_dropped_for_it():
    """run_scene's window: inside the run as asked, cut to the run when it overhangs,
    the whole run when nothing of it is in the run, and None for none."""
    t = np.arange(11) * 1e-3
    assert window_within((2e-3, 5e-3), t) == ((2e-3, 5e-3), "")
    cut, note = window_within((5e-3, 0.5), t)
    assert cut == (5e-3, 1e-2) and "cut" in note
    assert window_within((1.4, 1.48), t)[0] is None
    assert window_within(None, t) == (None, "")


def test_bad_exports_give_clean_errors(housed, tmp_path):
    """No stored states, a window outside the run or backwards, a zero frame interval, a
    housed run without its modes, or with another modes file: each a GearsInputError that
    says what was expected."""
    _, modes, result = housed
    bare = dataclasses.replace(result, states={})
    with pytest.raises(GearsInputError, match="no stored states.*state_interval_s"):
        export_run(bare, modes, tmp_path, 2e-4)
    with pytest.raises(GearsInputError, match=r"inside the run's stored states, \[0, 0.02\]"):
        export_run(result, modes, tmp_path, 2e-4, (0.01, 0.05))
    with pytest.raises(GearsInputError, match="start <= end"):
        export_run(result, modes, tmp_path, 2e-4, (0.01, 0.005))
    with pytest.raises(GearsInputError, match="positive time"):
        export_run(result, modes, tmp_path, 0.0)
    with pytest.raises(GearsInputError, match="expected its modes file"):
        export_run(result, None, tmp_path, 2e-4)
    fewer = dataclasses.replace(modes, frequencies_hz=modes.frequencies_hz[:6],
                                mode_shapes=modes.mode_shapes[:6])
    with pytest.raises(GearsInputError, match="has 6 modes but the run 7"):
        export_run(result, fewer, tmp_path, 2e-4)


# ------------------------------------------------------------------------------ CLI
def test_cli_exports_a_run_from_its_folder_and_its_modes_file(housed, tmp_path, capsys):
    """`gears export run DIR --frame-interval-s 5e-4 --window-s 0.005 0.01` reads
    DIR/result.h5 and the modes file it names (relative to DIR here): 11 frames, the
    housing as the superposition of the modes file's (float32-stored) shapes, in float32
    (rounded to 2^-24 relative, tolerance 2^-24 + 1e-12 of the largest). A missing
    result, a run without a modes_file, a missing modes file and a window outside the run
    exit with 2 and say which."""
    from housing.modes_file import read_modes

    _, modes, result = housed
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    write_modes(run_dir / "housing-modes.h5", modes)
    named = dataclasses.replace(result, meta={**result.meta, "modes_file": "housing-modes.h5"})
    write_h5(named, run_dir / "result.h5")
    assert main(["export", "run", str(run_dir), "-o", str(tmp_path / "pv"),
                 "--frame-interval-s", "5e-4", "--window-s", "0.005", "0.01"]) == 0
    assert "run_housing.xdmf, run_shafts.xdmf" in capsys.readouterr().err
    _, _, times, fields = read_series(tmp_path / "pv" / "run_housing.xdmf")
    assert times.tolist() == (0.005 + 5e-4 * np.arange(11)).tolist()
    stored = read_modes(run_dir / "housing-modes.h5")
    q = q_interp(result, times[-1])
    modal = [result.layout["dof_names"].index(f"housing.q{i}") for i in range(modes.n_modes)]
    expected = np.tensordot(q[modal], stored.mode_shapes, axes=(0, 0))
    # Frames are float32 (run_export: like the shapes): each value rounded to 2^-24 of
    # itself, and nothing else lost.
    assert fields[-1].dtype == np.float32
    np.testing.assert_allclose(fields[-1], expected, rtol=2.0 ** -24,
                               atol=1e-12 * np.abs(expected).max())

    assert main(["export", "run", str(tmp_path / "nothing")]) == 2
    assert "expected a run's output folder with result.h5" in capsys.readouterr().err
    assert main(["export", "run", str(run_dir), "--window-s", "0.01", "0.5"]) == 2
    assert "inside the run's stored states" in capsys.readouterr().err
    (run_dir / "housing-modes.h5").unlink()
    assert main(["export", "run", str(run_dir)]) == 2
    assert "the run's modes file housing-modes.h5 is missing" in capsys.readouterr().err
    write_h5(result, run_dir / "result.h5")            # no modes_file attribute
    assert main(["export", "run", str(run_dir)]) == 2
    assert "modes_file: expected the path" in capsys.readouterr().err


# ------------------------------------------------------------------------- ParaView
def test_run_housing_opens_in_paraview_and_warps_at_the_last_frame(housed, tmp_path):
    """ParaView (pvbatch under xvfb-run) opens run_housing.xdmf: its time values are the
    frame times [s]; at the last frame (20 ms) the range of |displacement_m| is that of
    the superposition (1e-6), and warping by it renders a picture."""
    for tool in ("pvbatch", "xvfb-run"):
        if shutil.which(tool) is None:
            pytest.fail(f"{tool} is missing: ./gears test installs ParaView and xvfb "
                        "(Debian: apt-get install paraview python3-paraview xvfb xauth)")
    _, modes, result = housed
    export_run(result, modes, tmp_path, 2e-3)
    png = tmp_path / "last.png"
    done = run_pvbatch(str(HERE / "paraview_shot.py"), str(tmp_path / "run_housing.xdmf"),
                           repr(T_END), str(png), "displacement_m")
    out = dict(line.split(" ", 1) for line in done.stdout.splitlines() if " " in line)
    assert "magnitude_range" in out, done.stdout + done.stderr[-2000:]
    np.testing.assert_allclose([float(t) for t in out["times"].split()],
                               np.arange(11) * 2e-3, rtol=1e-12, atol=1e-15)
    names = result.layout["dof_names"]
    q = result.states["q"][-1]
    u = np.tensordot(q[[names.index(f"housing.q{i}") for i in range(modes.n_modes)]],
                     modes.mode_shapes, axes=(0, 0))
    hi = float(out["magnitude_range"].split()[1])
    assert hi == pytest.approx(np.linalg.norm(u, axis=1).max(), rel=1e-6)
    import matplotlib.image as mpimg

    assert png.is_file(), done.stderr[-2000:]
    image = mpimg.imread(png)
    assert image.shape[:2] == (480, 640)
    assert image[..., :3].std() > 0.02          # not a blank frame

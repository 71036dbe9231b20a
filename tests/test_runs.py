"""Whole runs: outputs, failure handling, and leaving FEniCSx out of rotor-only scenes."""
from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from .isolation import run_without_fenicsx
from coupling.errors import GearsRunError
from coupling.run.simulate import run_scene
from coupling.scene.load import load_scene, resolve_scene_path

def short(scene_name, t_end, **solver):
    """A built-in scene cut to t_end [s], with solver settings replaced."""
    import dataclasses

    scene = load_scene(scene_name)
    sv = dataclasses.replace(scene.solver, t_end_s=t_end, **solver)
    return dataclasses.replace(scene, solver=sv)


def test_rotor_only_scene_runs_with_fenicsx_unimportable(tmp_path):
    """A scene without housing must not need dolfinx, petsc4py, slepc4py or gmsh: they are
    made unimportable (a meta-path blocker) and the gear-pair run still completes, and the
    grinder-rigid model still builds and steps."""
    done = run_without_fenicsx(f"""
        import dataclasses
        from coupling.scene.load import load_scene
        from coupling.run.simulate import run_scene, simulate
        s = load_scene('gear-pair')
        s = dataclasses.replace(s, solver=dataclasses.replace(s.solver, t_end_s=0.01))
        out = run_scene(s, {str(tmp_path)!r})
        g = load_scene('grinder-rigid')
        simulate(g, t_end=2e-4)
        print('steps', out.summary['steps'])
    """)
    assert done.returncode == 0, done.stderr
    assert "steps 1000" in done.stdout


def test_run_writes_result_summary_and_plots(tmp_path):
    """grinder-rigid for 20 ms: result.h5 has the issue's signals with units, summary.json
    the key figures, and the PNG plots exist; the energy residual is small (< 1e-3 of the
    input work) for the undamped-contact grinder."""
    out = run_scene(short("grinder-rigid", 0.02), tmp_path)
    with h5py.File(tmp_path / "result.h5") as f:
        for name in ("time_s", "bevel_S_m", "bevel_backlash_forward_m", "bevel_impact_force_N",
                     "bevel_damping_force_N", "bevel_contact_state", "speed_armature_rad_per_s",
                     "bevel_pinion_accel_rad_per_s2", "bearing_armature-rear_axial_N",
                     "bearing_armature-rear_axial_e_m", "armature_axial_displacement_m",
                     "iterations"):
            assert name in f, name
        assert f["bevel_impact_force_N"].attrs["unit"] == "N"
        assert np.all(np.isfinite(f["bevel_S_m"][()]))
    summary = json.loads((tmp_path / "summary.json").read_text())
    for key in ("peak_impact_force_N", "steady_impact_force_N", "contact_time_fraction",
                "steps", "mean_iterations_per_step", "energy_residual", "wall_time_s"):
        assert key in summary
    assert summary["steps"] == 2000
    assert abs(summary["energy_residual"]) < 1e-3
    assert (tmp_path / "bevel_S.png").stat().st_size > 1000
    assert out.summary["status"] == "ok"


def test_failing_run_stops_clearly_and_keeps_results(tmp_path):
    """A step that cannot converge (one iteration allowed, no halving) stops the run with
    a message naming the time, and result.h5 and summary.json keep what was computed."""
    scene = short("grinder-rigid", 0.05, max_iterations=1, max_halvings=0, rtol=1e-12)
    with pytest.raises(GearsRunError) as info:
        run_scene(scene, tmp_path)
    assert "stopped at t =" in str(info.value) and "did not converge" in str(info.value)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "failed" and "did not converge" in summary["message"]
    with h5py.File(tmp_path / "result.h5") as f:
        t = f["time_s"][()]
        assert len(t) >= 1 and np.all(np.isfinite(f["bevel_S_m"][()]))


def test_a_run_stopped_before_its_steady_window_reports_no_steady_figures(tmp_path):
    """Issue 18: a run that failed after a few ms reported its start-up peak as
    steady_impact_force_N (the 0.5 s steady window is longer than the run). It now reports
    none, and says why; the peak is still the whole run's."""
    scene = short("grinder-rigid", 0.05, max_iterations=1, max_halvings=0, rtol=1e-12)
    with pytest.raises(GearsRunError):
        run_scene(scene, tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["t_end_s"] < summary["steady_window_s"]
    assert summary["steady_impact_force_N"] is None
    assert summary["steady_contact_time_fraction"] is None
    assert "no steady figures" in summary["steady_note"]
    with h5py.File(tmp_path / "result.h5") as f:
        force = np.abs(f["bevel_impact_force_N"][()])
    assert summary["peak_impact_force_N"] == pytest.approx(force.max(), rel=1e-12)


def test_builtin_scenes_are_addressable_by_name_and_path():
    """`gears run grinder` style: built-in names resolve to the shipped files."""
    path = resolve_scene_path("gear-pair")
    assert path.name == "gear-pair.toml"
    assert load_scene(str(path)).name == load_scene("gear-pair").name == "gear-pair"


def test_grinder_no_load_speed_is_where_the_model_torques_balance():
    """docs/grinder.md: the no-load speed settles near 1255 rad/s. Reference: the root of
    T_s (1 - w/w0) = brush + fan + windage reflected through 14/35, from the scene's values.
    The model itself, turning rigidly at that speed with the motor's mean torque
    (pulsation off), must have zero net drive torque (1e-9 of the motor torque)."""
    import dataclasses

    from scipy.optimize import brentq

    from coupling.scene.build import build_rotor

    scene = load_scene("grinder-rigid")
    mo = scene.motor
    losses = {l.name: l.coefficient for l in scene.losses}
    ratio = scene.gears[0].pinion.teeth / scene.gears[0].gear.teeth

    def balance(w):
        return (mo.stall_torque_Nm * (1 - w / mo.no_load_speed_rad_per_s) - losses["brush"] * w
                - losses["fan"] * w * w - losses["grindstone-windage"] * ratio ** 2 * w)
    w = brentq(balance, 1.0, mo.no_load_speed_rad_per_s, xtol=1e-12)
    assert w == pytest.approx(1255.0, rel=0.005)

    model = build_rotor(dataclasses.replace(
        scene, motor=dataclasses.replace(mo, pulsating=False)))
    lay = model.layout
    v = np.zeros(model.n)
    v[lay.shaft_torsion_indices("armature")] = w
    v[lay.shaft_torsion_indices("spindle")] = w * ratio
    f_c, f_n, _ = model.forces(0.0, np.zeros(model.n), v)
    drive = f_n - model.C @ v
    # Net torque in the meshing sense: armature torques plus spindle torques referred back.
    net = drive[lay.shaft_torsion_indices("armature")].sum() \
        + ratio * drive[lay.shaft_torsion_indices("spindle")].sum()
    motor_torque = mo.stall_torque_Nm * (1 - w / mo.no_load_speed_rad_per_s)
    assert abs(net) < 1e-9 * motor_torque


def test_probe_between_beam_nodes_gets_its_own_node(tmp_path):
    """A probe at a station where nothing else attaches still records (the mesh gets a
    node there)."""
    import dataclasses

    scene = short("grinder-rigid", 1e-3)
    probe = dataclasses.replace(scene.output.probes[0], name="at_140mm_m", position_m=0.140)
    scene = dataclasses.replace(scene, output=dataclasses.replace(scene.output, probes=(probe,)))
    out = run_scene(scene, tmp_path, plots=False)
    assert "at_140mm_m" in out.result.signals


@pytest.mark.parametrize("name", ["time_s", "", ".", "bevel_S_m", "speed_x"])
def test_probe_names_that_would_clash_are_rejected(name):
    import dataclasses

    from coupling.scene.build import build_rotor
    from coupling.errors import SceneError

    scene = load_scene("grinder-rigid")
    probe = dataclasses.replace(scene.output.probes[0], name=name)
    scene = dataclasses.replace(scene, output=dataclasses.replace(scene.output, probes=(probe,)))
    with pytest.raises(SceneError, match=r"output\.probes\[0\]\.name"):
        build_rotor(scene)


def test_output_folder_that_is_a_file_is_a_clean_input_error(tmp_path):
    from coupling.errors import GearsInputError

    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(GearsInputError, match="folder GEARS can write to"):
        run_scene(short("gear-pair", 1e-3), blocker)


@pytest.mark.parametrize("scheme, extra", [("generalized-alpha", "rho_inf = 0.8\n"),
                                           ("bathe", "")])
def test_each_scheme_is_selectable_in_the_scene(scheme, extra, tmp_path):
    """solver.scheme picks the stepper: the gear-pair scene, 20 ms through its first
    impacts, runs with each scheme and agrees with Newmark on S to 2 % of B0 at dt = 10 us
    (all are second order; reference: the Newmark run, whose own error is measured in
    test_schemes and test_gear_impact)."""
    import dataclasses

    from coupling.run.simulate import simulate
    from coupling.scene.load import parse_scene

    text = resolve_scene_path("gear-pair").read_text()
    text = text.replace("[solver]\n", f"[solver]\nscheme = \"{scheme}\"\n{extra}")
    scene = parse_scene(text, "gear-pair-scheme.toml")
    assert scene.solver.scheme == scheme
    short = dataclasses.replace(scene.solver, t_end_s=0.02)
    other, stats = simulate(dataclasses.replace(scene, solver=short))
    ref, _ = simulate(dataclasses.replace(scene, solver=dataclasses.replace(short, scheme="newmark")))
    B0 = scene.gears[0].backlash_m
    assert np.max(np.abs(ref.signals["mesh_impact_force_N"])) > 1.0        # impacts
    assert np.max(np.abs(other.signals["mesh_S_m"] - ref.signals["mesh_S_m"])) < 0.02 * B0

"""The `gears` command line, through coupling.cli.main.main(argv) -> exit code."""
from __future__ import annotations

import re
import sys

import pytest

from coupling.cli.main import main
from coupling.scene.load import builtin_scenes

GEAR_PAIR = builtin_scenes()["gear-pair"].read_text(encoding="utf-8")
SUBCOMMANDS = {
    "check": ["Validate a scene and print its model", "--keys", "scene"],
    "run": ["Run a scene's transient", "result.h5", "--output", "--no-plots"],
    "demo": ["grinder start-up", "--output"],
    "test": ["Run the whole test suite", "pytest"],
    "scenes": ["List the scenes shipped with GEARS"],
    "study": ["gears study modes SCENE", "calibrate SCENE", "--counts",
              "--stall-torques", "--loss"],
}
FENICSX = ("dolfinx", "petsc4py", "slepc4py", "ufl", "basix", "ffcx", "gmsh")


def scene_file(tmp_path, text, name="scene.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# ------------------------------------------------------------------------------ help
@pytest.mark.parametrize("argv", [["--help"], ["-h"]])
def test_main_help_exits_0_and_lists_every_command(argv, capsys):
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: gears")
    assert "contact-impact dynamics of geared rotor systems" in out
    for command in SUBCOMMANDS:
        assert command in out
    assert "--verbose" in out


@pytest.mark.parametrize("command", sorted(SUBCOMMANDS))
def test_subcommand_help_exits_0_and_documents_the_command(command, capsys):
    assert main([command, "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: gears {command}")
    for words in SUBCOMMANDS[command]:
        assert words in out


def test_no_command_prints_help_and_exits_2(capsys):
    assert main([]) == 2
    assert "usage: gears" in capsys.readouterr().out


# ----------------------------------------------------------------------------- check
def test_check_gear_pair_prints_dof_counts_and_what_is_left_out(capsys):
    before = {m for m in sys.modules if m.split(".")[0] in FENICSX}
    assert main(["check", "gear-pair"]) == 0
    out, err = capsys.readouterr()
    assert out.startswith("scene 'gear-pair' (")
    assert "model: torsion only; 2 DOF" in out
    assert "shaft pinion-shaft: rigid in torsion (1 DOF)" in out
    assert "shaft gear-shaft: rigid in torsion (1 DOF)" in out
    assert "gear mesh mesh (spur): 14/35 teeth" in out
    assert "(50000 steps)" in out
    left_out = out.split("left out:", 1)[1]
    assert "no housing" in left_out
    assert "nothing of FEniCSx is imported" in left_out
    assert "torsion only" in left_out
    assert err == ""                                  # no warnings for the paper's values
    after = {m for m in sys.modules if m.split(".")[0] in FENICSX}
    assert after == before                            # and indeed nothing was imported


def test_check_of_a_scene_file_counts_beam_and_torsion_dofs(tmp_path, capsys):
    text = re.sub(r"(?m)^torsion_elements = 0$", "torsion_elements = 2\nbeam_elements = 3",
                  GEAR_PAIR.replace('model = "torsion"\n', ""))
    path = scene_file(tmp_path, text)
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    # 4 beam nodes (stations 0, 0.005, 0.01 refined to 3 elements) x 5 + 3 torsion nodes
    assert "model: axial, lateral, bending and torsion; 46 DOF" in out
    assert "shaft pinion-shaft: 3 beam elements (20 DOF), 2 torsion elements (3 DOF)" in out
    assert "torsion only" not in out.split("left out:", 1)[1]


def test_check_with_verbose_flag_still_works(capsys):
    assert main(["-v", "check", "gear-pair"]) == 0
    assert "2 DOF" in capsys.readouterr().out


def test_check_bad_scene_exits_2_naming_file_and_key_without_traceback(tmp_path, capsys):
    path = scene_file(tmp_path, GEAR_PAIR.replace("mass_kg = 0.355", "mass_kg = -0.355"))
    assert main(["check", str(path)]) == 2
    out, err = capsys.readouterr()
    assert err.startswith(f"gears: error: {path}: disks[0].mass_kg: expected a value at least")
    assert "-0.355" in err
    assert "Traceback" not in err
    assert out == ""


def test_check_unknown_key_exits_2_with_a_suggestion(tmp_path, capsys):
    path = scene_file(tmp_path, GEAR_PAIR.replace("backlash_m = ", "backlash_mm = "))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"gears: error: {path}: gears[0].backlash_mm:" in err
    assert "did you mean 'backlash_m'" in err


def test_check_invalid_toml_exits_2_naming_the_file(tmp_path, capsys):
    path = scene_file(tmp_path, GEAR_PAIR.replace("[solver]", "[solver"))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"gears: error: {path}: expected valid TOML")
    assert "Traceback" not in err


def test_check_gears_whose_pitch_circles_do_not_touch_exits_2(tmp_path, capsys):
    # Valid scene data, but the rotor builder finds that the mesh cannot be placed.
    path = scene_file(tmp_path, GEAR_PAIR.replace("start_m = [0.0, 0.0245, 0.0]",
                                                  "start_m = [0.0, 0.0300, 0.0]"))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"gears: error: {path}: gears[0]: expected members placed as a spur")
    assert "pitch circles touch" in err
    assert "Traceback" not in err


def test_check_unknown_scene_name_exits_2_listing_builtin_scenes(capsys):
    assert main(["check", "no-such-scene"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gears: error: no-such-scene: expected a scene file or a built-in")
    assert "gear-pair" in err


def test_check_missing_file_exits_2(tmp_path, capsys):
    assert main(["check", str(tmp_path / "missing.toml")]) == 2
    assert "missing.toml" in capsys.readouterr().err


def test_check_without_a_scene_exits_2_and_says_what_to_give(capsys):
    assert main(["check"]) == 2
    assert "gears: error: gears check: give a scene" in capsys.readouterr().err


def test_check_warns_of_a_unit_mistake_on_stderr_and_exits_0(tmp_path, capsys):
    path = scene_file(tmp_path, GEAR_PAIR.replace("backlash_m = 0.29e-3", "backlash_m = 0.29"))
    assert main(["check", str(path)]) == 0
    out, err = capsys.readouterr()
    assert err.startswith(f"gears: warning: {path}: gears[0].backlash_m = 0.29 m")
    assert "another unit" in err
    assert "B0 = 0.29 m" in out


def test_run_of_a_bad_scene_exits_2_before_running(tmp_path, capsys):
    path = scene_file(tmp_path, GEAR_PAIR.replace('type = "spur"', 'type = "worm"'))
    assert main(["run", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert f"gears: error: {path}: gears[0].type: expected one of 'spur', 'helical', " \
        "'bevel'" in err
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------ bad command lines
@pytest.mark.parametrize("argv, words", [
    (["frobnicate"], "invalid choice: 'frobnicate'"),
    (["--bogus"], "unrecognized arguments: --bogus"),
    (["check", "gear-pair", "--bogus"], "unrecognized arguments: --bogus"),
    (["run"], "the following arguments are required: scene"),
    (["check", "a", "b"], "unrecognized arguments: b"),
], ids=["unknown-command", "unknown-main-option", "unknown-check-option", "run-without-scene",
        "check-with-two-scenes"])
def test_bad_command_line_exits_2_with_a_usage_message(argv, words, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "usage: gears" in err
    assert words in err


# ------------------------------------------------------------------------ check --keys
def keys_listing(capsys):
    assert main(["check", "--keys"]) == 0
    rows = {}
    for line in capsys.readouterr().out.splitlines():
        path, rest = line.split(" ", 1)
        rows[path] = rest.strip()
    return rows


def test_check_keys_lists_keys_with_units_and_docs(capsys):
    rows = keys_listing(capsys)
    assert rows["gears[].backlash_m"].startswith("a number in m ")
    assert "initial backlash" in rows["gears[].backlash_m"]
    assert rows["shafts[].diameter_m"].startswith("a number in m ")
    assert rows["gears[].contact_stiffness_N_per_m"].startswith("a number in N/m ")
    assert rows["disks[].Ip_kg_m2"].startswith("a number in kg m^2 ")
    assert rows["motor.stall_torque_Nm"].startswith("a number in N m ")
    assert rows["gears[].pinion.teeth"].startswith("a whole number ")
    assert rows["gears[].pitch_error.kind"].startswith("one of 'none', 'paper', 'sinusoid'")
    assert rows["shafts[].start_m"].startswith("a list of 3 numbers in m ")
    assert rows["housing.seats[].radius_m"].startswith("a number in m ")
    assert rows["output.probes[].dof"].startswith("one of 'u', 'v', 'w'")
    assert rows["scene.model"].startswith("one of 'full', 'torsion'")


def test_check_keys_lists_every_key_of_the_gear_pair_scene_and_not_source(capsys):
    import tomllib

    rows = keys_listing(capsys)
    assert "source" not in rows

    def paths(node, prefix=""):
        for k, v in node.items():
            path = f"{prefix}.{k}" if prefix else k
            yield path
            if isinstance(v, dict):
                yield from paths(v, path)
            elif isinstance(v, list) and v and isinstance(v[0], dict):
                for item in v:
                    yield from paths(item, path + "[]")

    missing = set(paths(tomllib.loads(GEAR_PAIR))) - set(rows)
    assert not missing


def test_check_keys_documents_the_unit_that_each_key_name_ends_with(capsys):
    units = {"_m": "m", "_s": "s", "_Pa": "Pa", "_kg": "kg", "_Hz": "Hz", "_Nm": "N m",
             "_rad": "rad", "_deg": "deg", "_N_per_m": "N/m", "_rad_per_s": "rad/s",
             "_m_per_s": "m/s",
             "_kg_m2": "kg m^2", "_kg_m": "kg m", "_kg_per_m3": "kg/m^3", "_N_s_per_m": "N s/m",
             "_Nm_s_per_rad": "N m s/rad", "_Nm_s2_per_rad2": "N m s^2/rad^2"}
    rows = keys_listing(capsys)
    checked = 0
    for path, rest in rows.items():
        suffixes = [s for s in units if path.endswith(s)]
        if suffixes:
            unit = units[max(suffixes, key=len)]
            assert f" in {unit} " in rest, (path, rest)
            checked += 1
    assert checked > 50


# ----------------------------------------------------------------------------- scenes
def test_scenes_lists_builtin_scenes_with_descriptions(capsys):
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    assert len(out.splitlines()) == len(builtin_scenes())
    line = next(line for line in out.splitlines() if line.startswith("gear-pair "))
    assert "Two inertias on a spur mesh with backlash" in line


# ------------------------------------------------------------------------------ study
@pytest.mark.parametrize("argv, words", [
    (["study", "modes", "gear-pair"], "housing: expected a [housing] section"),
    (["study", "modes", "grinder", "--counts", "12,x"], "--counts: expected comma-separated"),
    (["study", "modes", "grinder", "--counts", "0,12"], "positive integers"),
    (["study", "calibrate", "grinder", "--stall-torques", ""], "--stall-torques: expected"),
], ids=["no-housing", "not-a-number", "zero-modes", "no-torques"])
def test_study_with_bad_input_exits_2_before_computing(argv, words, tmp_path, capsys):
    assert main(argv + ["-o", str(tmp_path / "out")]) == 2
    assert words in capsys.readouterr().err
    assert not (tmp_path / "out").exists()

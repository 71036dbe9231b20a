"""The scene loader: built-in scenes, one clean SceneError per kind of bad input, unit
warnings, frozen results, and property-based checks that no input crashes the loader or
`gears check`."""
from __future__ import annotations

import copy
import dataclasses
import datetime
import math
import os
import re
import tomllib
import warnings

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from coupling.cli.main import main
from coupling.errors import SceneError, SceneWarning
from coupling.scene.load import builtin_scenes, load_scene, parse_scene
from coupling.scene.spec import GearSpec, Scene, ShaftSpec

FILE = "bad-scene.toml"
GEAR_PAIR = builtin_scenes()["gear-pair"].read_text(encoding="utf-8")


# ------------------------------------------------------------------- a tiny TOML writer
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+\Z")


def toml_string(text: str) -> str:
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_key(name: str) -> str:
    return name if _BARE_KEY.match(name) else toml_string(name)


def toml_value(value) -> str:
    """An inline TOML literal of a Python value (as tomllib would return it)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        # Python refuses str() of ints beyond 4300 digits; TOML's hex form has no such limit.
        return hex(value) if value > 10 ** 4000 else str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, (datetime.datetime, datetime.date, datetime.time)):
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(v)}"
                               for k, v in value.items()) + "}"
    raise TypeError(value)


def toml_dumps(doc: dict) -> str:
    """A whole document: one ``key = inline value`` line per top-level key."""
    return "".join(f"{toml_key(k)} = {toml_value(v)}\n" for k, v in doc.items())


def gear_pair() -> dict:
    return tomllib.loads(GEAR_PAIR)


def edited(edit) -> str:
    """The gear-pair scene, edited in its parsed form, as TOML text."""
    doc = gear_pair()
    edit(doc)
    return toml_dumps(doc)


def test_toml_writer_round_trips_the_gear_pair_scene():
    assert tomllib.loads(toml_dumps(gear_pair())) == gear_pair()
    assert parse_scene(toml_dumps(gear_pair())) == dataclasses.replace(
        parse_scene(GEAR_PAIR), source="<string>")


# --------------------------------------------------------------------- built-in scenes
@pytest.mark.parametrize("name", sorted(builtin_scenes()))
def test_every_builtin_scene_loads_without_warnings(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scene = load_scene(name)
    assert isinstance(scene, Scene)
    assert scene.shafts and scene.name
    assert scene.source == str(builtin_scenes()[name])


def test_builtin_scene_list_contains_gear_pair():
    assert "gear-pair" in builtin_scenes()
    assert builtin_scenes()["gear-pair"].is_file()


def test_gear_pair_values_are_loaded_as_written():
    scene = load_scene("gear-pair")
    assert scene.name == "gear-pair"
    assert scene.scene.model == "torsion"
    assert [s.name for s in scene.shafts] == ["pinion-shaft", "gear-shaft"]
    assert scene.shafts[1].start_m == (0.0, 0.0245, 0.0)
    assert scene.shafts[0].torsion_elements == 0
    gear = scene.gears[0]
    assert (gear.type, gear.pinion.teeth, gear.gear.teeth) == ("spur", 14, 35)
    assert gear.backlash_m == pytest.approx(0.29e-3)
    assert gear.contact_stiffness_N_per_m == 680000.0
    assert gear.pitch_error.kind == "none"          # a default
    assert [loss.coefficient for loss in scene.losses] == [7.5e-8, 1.0e-5, 2.0e-6]
    assert scene.motor.stall_torque_Nm == 0.8
    assert scene.output.zoom_window_s == (0.40, 0.48)
    assert scene.solver.dt_s == 1.0e-5 and scene.solver.t_end_s == 0.5


def test_load_scene_by_name_and_by_path_give_the_same_scene():
    path = builtin_scenes()["gear-pair"]
    assert load_scene("gear-pair") == load_scene(str(path))


def test_load_scene_of_a_file_names_that_file_in_errors(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(edited(lambda d: d["disks"][0].update(mass_kg=-1.0)), encoding="utf-8")
    with pytest.raises(SceneError) as info:
        load_scene(str(path))
    assert info.value.file == str(path)
    assert info.value.key == "disks[0].mass_kg"
    assert str(path) in str(info.value)


def test_unknown_scene_name_lists_the_builtin_scenes():
    with pytest.raises(SceneError) as info:
        load_scene("no-such-scene")
    assert info.value.file == "no-such-scene"
    assert "gear-pair" in str(info.value)


def test_missing_scene_file_is_a_scene_error(tmp_path):
    with pytest.raises(SceneError) as info:
        load_scene(str(tmp_path / "absent.toml"))
    assert "absent.toml" in str(info.value)


def test_scene_file_that_is_not_utf8_is_a_scene_error(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(GEAR_PAIR.replace("Two inertias", "Zw\xf6lf").encode("latin-1"))
    with pytest.raises(SceneError) as info:
        load_scene(str(path))
    assert info.value.file == str(path)
    assert "UTF-8" in str(info.value)


# ------------------------------------------------------------------ one error per input
def _set(path, value):
    """An edit that sets doc[path...] = value (path: keys and list indices)."""
    def edit(doc):
        node = doc
        for part in path[:-1]:
            node = node[part]
        node[path[-1]] = value
    return edit


def _delete(path):
    def edit(doc):
        node = doc
        for part in path[:-1]:
            node = node[part]
        del node[path[-1]]
    return edit


def _rename(path, new):
    def edit(doc):
        node = doc
        for part in path[:-1]:
            node = node[part]
        node[new] = node.pop(path[-1])
    return edit


def _both(*edits):
    def edit(doc):
        for e in edits:
            e(doc)
    return edit


BEARING = dict(name="front", shaft="gear-shaft", position_m=0.002,
               radial_stiffness_N_per_m=1e8)
HOUSING = dict(cad="builtin:grinder", seats=[dict(name="front-seat", center_m=[0.0, 0.0, 0.0],
                                                  radius_m=0.01, width_m=0.01)])

# (id, edit, key, words the message must contain)
BAD = [
    # unknown keys, with the nearest valid key proposed
    ("unknown-key-backlash_mm", _rename(("gears", 0, "backlash_m"), "backlash_mm"),
     "gears[0].backlash_mm", ["did you mean 'backlash_m'"]),
    ("unknown-key-in-member", _rename(("gears", 0, "pinion", "teeth"), "teath"),
     "gears[0].pinion.teath", ["did you mean 'teeth'", "valid keys here"]),
    ("unknown-section", _rename(("solver",), "solvr"),
     "solvr", ["did you mean 'solver'"]),
    ("unknown-key-without-near-match", _set(("shafts", 0, "colour"), "red"),
     "shafts[0].colour", ["a known key", "length_m"]),
    ("source-is-reserved", _set(("source",), "x"), "source", ["set by the loader"]),
    # wrong types
    ("string-for-number", _set(("shafts", 1, "diameter_m"), "10 mm"),
     "shafts[1].diameter_m", ["a number in m", "'10 mm'"]),
    ("float-for-int", _set(("gears", 0, "pinion", "teeth"), 14.0),
     "gears[0].pinion.teeth", ["a whole number", "14.0"]),
    ("bool-for-number", _set(("disks", 0, "mass_kg"), True),
     "disks[0].mass_kg", ["a number in kg", "got true"]),
    ("bool-for-int", _set(("gears", 0, "gear", "teeth"), False),
     "gears[0].gear.teeth", ["a whole number"]),
    ("number-for-bool", _set(("motor", "pulsating"), 1),
     "motor.pulsating", ["true or false"]),
    ("number-for-string", _set(("disks", 1, "shaft"), 2), "disks[1].shaft", ["a string"]),
    ("date-for-number", _set(("solver", "dt_s"), datetime.date(2024, 1, 1)),
     "solver.dt_s", ["a number in s"]),
    ("vector-of-two", _set(("shafts", 1, "start_m"), [0.0, 0.0245]),
     "shafts[1].start_m", ["a list of 3 numbers"]),
    ("vector-with-a-string", _set(("shafts", 1, "start_m"), [0.0, "0.0245", 0.0]),
     "shafts[1].start_m[1]", ["a number"]),
    ("table-for-list-of-tables", _set(("shafts",), {"name": "s"}),
     "shafts", ["a list of a table (ShaftSpec)"]),
    ("number-for-table", _set(("gears", 0, "pinion"), 14),
     "gears[0].pinion", ["a table of GearMemberSpec keys"]),
    ("list-item-not-a-table", _set(("disks",), [1]), "disks[0]", ["a table of DiskSpec"]),
    ("string-in-number-list", _set(("output", "zoom_window_s"), [0.4, "end"]),
     "output.zoom_window_s[1]", ["a number"]),
    ("nan", _set(("gears", 0, "contact_stiffness_N_per_m"), math.nan),
     "gears[0].contact_stiffness_N_per_m", ["a finite number"]),
    ("infinity", _set(("solver", "t_end_s"), math.inf), "solver.t_end_s", ["a finite number"]),
    ("integer-beyond-64-bit", _set(("shafts", 0, "length_m"), 10 ** 30),
     "shafts[0].length_m", ["64-bit"]),
    ("huge-integer-for-int", _set(("gears", 0, "pinion", "teeth"), 16 ** 3000),
     "gears[0].pinion.teeth", ["64-bit"]),
    ("huge-integer-for-string", _set(("scene", "name"), 2 ** 20000),
     "scene.name", ["64-bit"]),
    # missing values
    ("missing-backlash", _delete(("gears", 0, "backlash_m")),
     "gears[0].backlash_m", ["required", "a number in m"]),
    ("missing-member-teeth", _delete(("gears", 0, "gear", "teeth")),
     "gears[0].gear.teeth", ["required", "a whole number"]),
    ("missing-solver", _delete(("solver",)), "solver", ["required"]),
    ("missing-shaft-name", _delete(("shafts", 1, "name")), "shafts[1].name", ["required"]),
    ("no-shafts", _both(_delete(("shafts",)), _delete(("disks",)), _delete(("gears",)),
                        _delete(("losses",)), _delete(("motor",))),
     "shafts", ["at least one [[shafts]]"]),
    ("loss-without-its-coefficient", _delete(("losses", 1, "damping_Nm_s_per_rad")),
     "losses[1].damping_Nm_s_per_rad", ["a linear loss"]),
    ("linear-law-half-given", _delete(("motor", "no_load_speed_rad_per_s")),
     "motor.no_load_speed_rad_per_s", ["needs both"]),
    # physically impossible values
    ("negative-mass", _set(("disks", 0, "mass_kg"), -0.355),
     "disks[0].mass_kg", ["at least 0.0 kg", "-0.355"]),
    ("negative-inertia", _set(("disks", 1, "Ip_kg_m2"), -1e-4),
     "disks[1].Ip_kg_m2", ["at least 0.0"]),
    ("zero-contact-stiffness", _set(("gears", 0, "contact_stiffness_N_per_m"), 0.0),
     "gears[0].contact_stiffness_N_per_m", ["greater than 0.0 N/m"]),
    ("zero-shaft-length", _set(("shafts", 0, "length_m"), 0),
     "shafts[0].length_m", ["greater than 0.0 m"]),
    ("negative-diameter", _set(("shafts", 1, "diameter_m"), -0.01),
     "shafts[1].diameter_m", ["greater than 0.0 m"]),
    ("negative-backlash", _set(("gears", 0, "backlash_m"), -1e-4),
     "gears[0].backlash_m", ["at least 0.0"]),
    ("poisson-ratio-half", _set(("shafts", 0, "poisson_ratio"), 0.5),
     "shafts[0].poisson_ratio", ["less than 0.5"]),
    ("too-few-teeth", _set(("gears", 0, "pinion", "teeth"), 3),
     "gears[0].pinion.teeth", ["at least 4"]),
    ("inner-diameter-equals-outer", _set(("shafts", 1, "inner_diameter_m"), 0.010),
     "shafts[1].inner_diameter_m", ["a bore smaller than diameter_m"]),
    ("inner-diameter-above-outer", _set(("shafts", 0, "inner_diameter_m"), 0.02),
     "shafts[0].inner_diameter_m", ["a bore smaller than diameter_m"]),
    ("zero-direction", _set(("shafts", 0, "direction"), [0, 0, 0]),
     "shafts[0].direction", ["a non-zero vector"]),
    ("direction-too-short-to-normalise", _set(("shafts", 1, "direction"), [1e-200, 0.0, 0.0]),
     "shafts[1].direction", ["a non-zero vector of moderate length"]),
    ("direction-too-long-to-normalise", _set(("shafts", 1, "direction"), [1e300, 1e300, 0.0]),
     "shafts[1].direction", ["a non-zero vector of moderate length"]),
    ("absurd-diameter", _set(("shafts", 0, "diameter_m"), 1e100),
     "shafts[0].diameter_m", ["at most 100.0 m"]),
    ("step-longer-than-run", _set(("solver", "dt_s"), 1.0),
     "solver.dt_s", ["no longer than t_end_s"]),
    ("step-too-small-for-the-run", _set(("solver", "dt_s"), 5e-324),
     "solver.dt_s", ["steps"]),
    ("zoom-window-reversed", _set(("output", "zoom_window_s"), [0.48, 0.40]),
     "output.zoom_window_s", ["end > start"]),
    ("zoom-window-of-three", _set(("output", "zoom_window_s"), [0.1, 0.2, 0.3]),
     "output.zoom_window_s", ["[start, end]"]),
    ("decreasing-motor-table",
     _both(_delete(("motor", "stall_torque_Nm")), _delete(("motor", "no_load_speed_rad_per_s")),
           _set(("motor", "speed_table_rad_per_s"), [0.0, 100.0, 50.0]),
           _set(("motor", "torque_table_Nm"), [1.0, 0.5, 0.2])),
     "motor.speed_table_rad_per_s", ["strictly increasing"]),
    ("motor-with-both-laws", _both(_set(("motor", "speed_table_rad_per_s"), [0.0, 1.0]),
                                   _set(("motor", "torque_table_Nm"), [1.0, 0.0])),
     "motor.stall_torque_Nm", ["not both or neither"]),
    ("pitch-table-of-wrong-length",
     _set(("gears", 0, "pitch_error"), dict(kind="table", pinion_table_m=[1e-6] * 13)),
     "gears[0].pitch_error.pinion_table_m", ["14 values"]),
    ("loss-with-the-other-coefficient", _set(("losses", 0, "damping_Nm_s_per_rad"), 1e-5),
     "losses[0].damping_Nm_s_per_rad", ["no such key for a quadratic loss"]),
    ("bilinear-bearing-without-knee",
     _set(("bearings",), [dict(BEARING, axial_k1_N_per_m=1e6, axial_k2_N_per_m=1e7)]),
     "bearings[0].axial_knee_m", ["a knee displacement"]),
    # bad choices
    ("bad-gear-type", _set(("gears", 0, "type"), "worm"),       # not modelled
     "gears[0].type", ["one of 'spur', 'helical', 'bevel'", "'worm'"]),
    ("misspelt-model", _set(("scene", "model"), "torsoin"),
     "scene.model", ["did you mean 'torsion'"]),
    ("bad-loss-kind", _set(("losses", 0, "kind"), "cubic"),
     "losses[0].kind", ["one of 'linear', 'quadratic'"]),
    ("bad-pitch-error-kind", _set(("gears", 0, "pitch_error"), dict(kind="random")),
     "gears[0].pitch_error.kind", ["'sinusoid'"]),
    # references
    ("disk-on-unknown-shaft", _set(("disks", 1, "shaft"), "gear_shaft"),
     "disks[1].shaft", ["the name of a shaft", "gear-shaft, pinion-shaft", "'gear_shaft'"]),
    ("gear-member-on-unknown-shaft", _set(("gears", 0, "gear", "shaft"), "spindle"),
     "gears[0].gear.shaft", ["the name of a shaft"]),
    ("motor-on-unknown-shaft", _set(("motor", "shaft"), "rotor"),
     "motor.shaft", ["the name of a shaft"]),
    ("loss-on-unknown-shaft", _set(("losses", 2, "shaft"), "x"),
     "losses[2].shaft", ["the name of a shaft"]),
    ("pinion-and-gear-on-one-shaft", _set(("gears", 0, "gear", "shaft"), "pinion-shaft"),
     "gears[0].gear.shaft", ["a shaft other than the pinion's"]),
    ("probe-on-unknown-shaft",
     _set(("output", "probes"), [dict(name="p", shaft="none", position_m=0.0, dof="u")]),
     "output.probes[0].shaft", ["the name of a shaft"]),
    # stations beyond the shaft
    ("disk-beyond-shaft-end", _set(("disks", 0, "position_m"), 0.0101),
     "disks[0].position_m", ["a station on shaft 'pinion-shaft' (0 to 0.01 m)"]),
    ("pinion-beyond-shaft-end", _set(("gears", 0, "pinion", "position_m"), 0.5),
     "gears[0].pinion.position_m", ["a station on shaft 'pinion-shaft'"]),
    ("motor-beyond-shaft-end", _set(("motor", "position_m"), 1.0),
     "motor.position_m", ["a station on shaft"]),
    ("negative-station", _set(("losses", 0, "position_m"), -0.001),
     "losses[0].position_m", ["at least 0.0 m"]),
    # duplicate names
    ("duplicate-shaft-name", _set(("shafts", 1, "name"), "pinion-shaft"),
     "shafts[1].name", ["a name not used by another shaft"]),
    ("duplicate-disk-name", _set(("disks", 1, "name"), "armature"),
     "disks[1].name", ["a name not used by other disks"]),
    ("duplicate-loss-name", _set(("losses", 2, "name"), "fan"),
     "losses[2].name", ["a name not used by other losses"]),
    ("duplicate-gear-name", lambda d: d["gears"].append(copy.deepcopy(d["gears"][0])),
     "gears[1].name", ["a name not used by other gears"]),
    ("duplicate-probe-name",
     _set(("output", "probes"), [dict(name="p", shaft="gear-shaft", position_m=0.0, dof="u"),
                                 dict(name="p", shaft="gear-shaft", position_m=0.01, dof="v")]),
     "output.probes[1].name", ["a name not used by other probes"]),
    # bearing seats and housing
    ("bearing-seat-without-housing",
     _set(("bearings",), [dict(BEARING, seat="front-seat")]),
     "bearings[0].seat", ["'ground' (the scene has no [housing])", "'front-seat'"]),
    ("bearing-seat-not-in-housing",
     _both(_set(("scene", "model"), "full"), _set(("housing",), HOUSING),
           _set(("bearings",), [dict(BEARING, seat="rear-seat")])),
     "bearings[0].seat", ["a housing seat: front-seat"]),
    ("housing-in-torsion-scene", _set(("housing",), HOUSING),
     "housing", ["no housing in a torsion-only scene"]),
    ("duplicate-seat-name",
     _both(_set(("scene", "model"), "full"),
           _set(("housing",), dict(HOUSING, seats=HOUSING["seats"] * 2))),
     "housing.seats[1].name", ["a name not used by other seats"]),
]


@pytest.mark.filterwarnings("ignore::coupling.errors.SceneWarning")
@pytest.mark.parametrize("edit, key, words", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_scene_gives_scene_error_naming_file_and_key(edit, key, words):
    text = edited(edit)
    with pytest.raises(SceneError) as info:
        parse_scene(text, FILE)
    error = info.value
    message = str(error)
    assert error.file == FILE
    assert error.key == key
    assert message.startswith(f"{FILE}: {key}: expected ")
    for word in words:
        assert word in message


def test_scene_error_message_shows_the_value_found():
    with pytest.raises(SceneError) as info:
        parse_scene(edited(_set(("shafts", 1, "diameter_m"), "10 mm")), FILE)
    assert info.value.got == "10 mm"
    assert info.value.expected == "a number in m"


TOML_SYNTAX = [
    ("unclosed-table-header", GEAR_PAIR.replace("[solver]", "[solver", 1)),
    ("duplicate-key", GEAR_PAIR.replace("dt_s = 1.0e-5", "dt_s = 1.0e-5\ndt_s = 2.0e-5", 1)),
    ("missing-value", GEAR_PAIR.replace("t_end_s = 0.5", "t_end_s =", 1)),
    ("unterminated-string", GEAR_PAIR.replace('name = "mesh"', 'name = "mesh', 1)),
    ("integer-beyond-the-digit-limit", GEAR_PAIR.replace("teeth = 14", "teeth = 1" + "0" * 5000)),
    ("arrays-nested-too-deeply", GEAR_PAIR + "deep = " + "[" * 5000 + "]" * 5000 + "\n"),
    ("inline-tables-nested-too-deeply", GEAR_PAIR + "deep = " + "{a = " * 3000 + "1" +
     "}" * 3000 + "\n"),
]


@pytest.mark.parametrize("text", [t[1] for t in TOML_SYNTAX], ids=[t[0] for t in TOML_SYNTAX])
def test_invalid_toml_gives_scene_error_naming_the_file(text):
    with pytest.raises(SceneError) as info:
        parse_scene(text, FILE)
    assert info.value.file == FILE
    assert info.value.key == ""
    assert str(info.value).startswith(f"{FILE}: expected valid TOML")


def test_first_out_of_range_integer_in_the_file_is_reported():
    text = edited(_both(_set(("shafts", 0, "beam_elements"), 2 ** 64),
                        _set(("solver", "max_iterations"), 2 ** 64)))
    with pytest.raises(SceneError) as info:
        parse_scene(text, FILE)
    assert info.value.key == "shafts[0].beam_elements"
    assert "65 bits" in str(info.value)


def test_integers_at_the_64_bit_limits_are_read_and_checked_against_bounds():
    with pytest.raises(SceneError) as info:
        parse_scene(edited(_set(("gears", 0, "pinion", "teeth"), 2 ** 63 - 1)), FILE)
    assert "at most 10000" in str(info.value)
    with pytest.raises(SceneError) as info:
        parse_scene(edited(_set(("gears", 0, "pinion", "teeth"), -2 ** 63)), FILE)
    assert "at least 4" in str(info.value)


def test_invalid_toml_error_gives_the_line():
    with pytest.raises(SceneError) as info:
        parse_scene("[scene]\nname = \n", FILE)
    assert "line 2" in str(info.value)


def test_a_valid_bearing_and_housing_seat_are_accepted():
    scene = parse_scene(edited(_both(
        _set(("scene", "model"), "full"), _set(("housing",), HOUSING),
        _set(("bearings",), [dict(BEARING, seat="front-seat"), dict(BEARING, name="rear")]))),
        FILE)
    assert [b.seat for b in scene.bearings] == ["front-seat", "ground"]
    assert scene.housing.seats[0].name == "front-seat"


def test_station_at_the_shaft_end_is_accepted():
    scene = parse_scene(edited(_set(("disks", 0, "position_m"), 0.010)), FILE)
    assert scene.disks[0].position_m == 0.010


# -------------------------------------------------------------------------- warnings
def test_backlash_given_in_millimetres_warns_of_a_unit_mistake():
    text = GEAR_PAIR.replace("backlash_m = 0.29e-3", "backlash_m = 0.29", 1)
    assert text != GEAR_PAIR
    with pytest.warns(SceneWarning) as record:
        scene = parse_scene(text, FILE)
    assert scene.gears[0].backlash_m == 0.29       # a warning, not an error
    messages = [str(w.message) for w in record if issubclass(w.category, SceneWarning)]
    assert len(messages) == 1
    message = messages[0]
    assert FILE in message
    assert "gears[0].backlash_m" in message
    assert "0.29" in message
    assert "another unit" in message


def test_plausible_values_give_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error", SceneWarning)
        parse_scene(GEAR_PAIR.replace("backlash_m = 0.29e-3", "backlash_m = 1.5e-3", 1))


def test_zero_backlash_gives_no_unit_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error", SceneWarning)
        scene = parse_scene(edited(_set(("gears", 0, "backlash_m"), 0.0)))
    assert scene.gears[0].backlash_m == 0.0


# ------------------------------------------------------------------------ frozen data
def test_loaded_scene_is_frozen():
    scene = load_scene("gear-pair")
    with pytest.raises(dataclasses.FrozenInstanceError):
        scene.solver.dt_s = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        scene.shafts[0].length_m = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        scene.gears[0].pinion.teeth = 15
    with pytest.raises(dataclasses.FrozenInstanceError):
        scene.source = "elsewhere"
    with pytest.raises(TypeError):                # lists of sections are tuples
        scene.shafts[0] = scene.shafts[1]
    assert isinstance(scene.shafts, tuple) and isinstance(scene.output.zoom_window_s, tuple)
    assert isinstance(scene.shafts[0].start_m, tuple)
    assert isinstance(scene.shafts[0], ShaftSpec) and isinstance(scene.gears[0], GearSpec)


def test_loaded_scene_holds_no_mutable_containers():
    assert hash(load_scene("gear-pair")) == hash(load_scene("gear-pair"))


# ------------------------------------------------------------- property-based checks
EXAMPLES = int(os.environ.get("GEARS_FUZZ_EXAMPLES", "300"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
BUILTIN_TEXTS = [p.read_text(encoding="utf-8") for _, p in sorted(builtin_scenes().items())]

# Names that make a random value valid more often than random text would.
WORDS = ["ground", "pinion-shaft", "gear-shaft", "spur", "bevel", "full", "torsion", "none",
         "paper", "sinusoid", "table", "linear", "quadratic", "newmark", "u", "theta_x",
         "mesh", "armature", "front-seat", "builtin:grinder", "solid", "condensed"]
KEYS = ["name", "shaft", "position_m", "teeth", "kind", "mass_kg", "length_m", "seat",
        "x", "source", ""]

scalars = st.one_of(
    st.text(max_size=12).map(toml_string),
    st.sampled_from(WORDS).map(toml_string),
    st.integers().map(str),
    st.integers(-3, 3000).map(str),
    st.sampled_from(["9223372036854775807", "-9223372036854775808", "9223372036854775808",
                     "0x" + "f" * 3000, "1" + "0" * 5000, "0o777", "0b101", "1_000", "+0"]),
    st.floats().map(toml_value),
    st.floats(min_value=-1.0, max_value=1.0).map(toml_value),
    st.sampled_from(["5e-324", "1e308", "-1e308", "1e-300", "-0.0", "nan", "+inf", "-inf",
                     "2.5e-324", "1e-9", "1e9", "1e30"]),
    st.booleans().map(toml_value),
    st.datetimes(timezones=st.none() | st.just(datetime.timezone.utc)).map(toml_value),
    st.dates().map(toml_value),
    st.times().map(toml_value),
)
toml_literals = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4).map(lambda xs: "[" + ", ".join(xs) + "]"),
        st.dictionaries(st.sampled_from(KEYS) | st.text(max_size=5), inner, max_size=3).map(
            lambda d: "{" + ", ".join(f"{toml_key(k)} = {v}" for k, v in d.items()) + "}")),
    max_leaves=8)

_ASSIGNMENT = re.compile(r"(?:^|(?<=[{,]))[ \t]*(?:[A-Za-z0-9_-]+|\"[^\"\n]*\")[ \t]*=[ \t]*",
                         re.M)
_NUMBER = re.compile(r"(?<![\w.])[-+]?\d[\d_]*(?:\.\d+)?(?:[eE][-+]?\d+)?(?![\w.:-])")


def _value_end(text: str, i: int) -> int:
    """End of the TOML value that starts at text[i] (a simple scanner, good enough here)."""
    if i >= len(text):
        return i
    if text[i] == '"':
        j = i + 1
        while j < len(text) and text[j] not in '"\n':
            j += 2 if text[j] == "\\" else 1
        return min(j + 1, len(text))
    if text[i] in "[{":
        depth, j = 0, i
        while j < len(text):
            c = text[j]
            if c == '"':
                j = _value_end(text, j)
                continue
            if c == "#":
                j = text.find("\n", j)
                if j < 0:
                    return len(text)
                continue
            depth += c in "[{"
            depth -= c in "]}"
            j += 1
            if depth == 0:
                return j
        return j
    j = i
    while j < len(text) and text[j] not in ",}\n#":
        j += 1
    return len(text[:j].rstrip()) if text[:j].rstrip() else j


def value_spans(text: str) -> list[tuple[int, int]]:
    spans = [(m.end(), _value_end(text, m.end())) for m in _ASSIGNMENT.finditer(text)]
    spans += [m.span() for m in _NUMBER.finditer(text)]
    return [(a, b) for a, b in spans if b > a]


@st.composite
def mutated_scenes(draw):
    """A built-in scene's text after one to three random edits."""
    text = draw(st.sampled_from(BUILTIN_TEXTS))
    for _ in range(draw(st.integers(1, 3))):
        lines = text.splitlines(keepends=True)
        op = draw(st.sampled_from(["replace", "replace", "replace", "scale", "delete",
                                   "duplicate", "truncate"]))
        if op in ("delete", "duplicate") and lines:
            i = draw(st.integers(0, len(lines) - 1))
            lines[i:i + 1] = [] if op == "delete" else [lines[i], lines[i]]
            text = "".join(lines)
        elif op == "truncate":
            text = text[:draw(st.integers(0, len(text)))]
        elif op == "scale":
            numbers = [m for m in _NUMBER.finditer(text)]
            if numbers:
                m = draw(st.sampled_from(numbers))
                try:
                    value = float(m.group().replace("_", ""))
                except ValueError:
                    continue
                factor = draw(st.sampled_from([0.0, -1.0, 1e-300, 1e-9, 1e-3, 0.5, 0.999999,
                                               1.000001, 2.0, 1e3, 1e9, 1e300]))
                new = value * factor
                if re.fullmatch(r"[-+]?[\d_]+", m.group()) and math.isfinite(new):
                    new = int(new)                      # an integer stays an integer
                text = text[:m.start()] + toml_value(new) + text[m.end():]
        else:
            spans = value_spans(text)
            if spans:
                a, b = draw(st.sampled_from(spans))
                text = text[:a] + draw(toml_literals) + text[b:]
    return text


random_texts = st.one_of(
    st.text(),
    st.binary().map(lambda b: b.decode("latin-1")),
    st.text(alphabet='[]{}="\'.,#\n\t abcdeflnrstu_0123456789-+:TZ'),
    st.lists(st.tuples(st.sampled_from(KEYS + ["scene", "shafts", "solver", "[scene]",
                                               "[[shafts]]", "[solver]", "gears"]),
                       toml_literals), max_size=6).map(
        lambda kv: "".join(f"{k} = {v}\n" if not k.startswith("[") else f"{k}\n"
                           for k, v in kv)),
)


def _parse_cleanly(text):
    try:
        scene = parse_scene(text, FILE)
    except SceneError as exc:
        assert exc.file == FILE
        assert str(exc).startswith(FILE)
        return None
    assert isinstance(scene, Scene) and scene.source == FILE
    return scene


@pytest.mark.filterwarnings("ignore::coupling.errors.SceneWarning")
@FUZZ
@given(random_texts)
def test_random_text_gives_a_scene_or_a_scene_error(text):
    _parse_cleanly(text)


@pytest.mark.filterwarnings("ignore::coupling.errors.SceneWarning")
@FUZZ
@given(mutated_scenes())
def test_mutated_builtin_scene_gives_a_scene_or_a_scene_error(text):
    _parse_cleanly(text)


def test_mutation_strategy_finds_values_to_replace():
    spans = value_spans(GEAR_PAIR)
    found = {GEAR_PAIR[a:b] for a, b in spans}
    assert {'"gear-pair"', "0.29e-3", "[0.40, 0.48]", "14", "0.005", '"torsion"',
            '{ shaft = "pinion-shaft", position_m = 0.005, teeth = 14 }'} <= found


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


@pytest.mark.filterwarnings("ignore::coupling.errors.SceneWarning")
@FUZZ
@given(text=mutated_scenes())
def test_gears_check_of_a_mutated_scene_exits_0_or_2_without_a_traceback(text, fuzz_dir,
                                                                         capsys):
    path = fuzz_dir / "mutated.toml"
    path.write_text(text, encoding="utf-8")
    code = main(["check", str(path)])
    out, err = capsys.readouterr()
    assert code in (0, 2)
    assert "Traceback" not in err
    if code == 2:
        assert f"gears: error: {path}" in err
    else:
        assert "left out:" in out


def full_model_scene() -> dict:
    """The gear pair as a full (lateral, bending, axial) model with bilinear bearings, a
    pitch-error table, probes and hollow, flexible shafts: every part of the rotor builder."""
    doc = gear_pair()
    doc["scene"]["model"] = "full"
    for shaft in doc["shafts"]:
        shaft.update(torsion_elements=2, beam_elements=3, inner_diameter_m=0.002,
                     gyroscopic=True, stiffness_damping_s=1e-6, initial_speed_rad_per_s=10.0)
    doc["disks"][1].update(Id_kg_m2=1e-5, unbalance_kg_m=1e-6)
    doc["bearings"] = [dict(BEARING, shaft=shaft, name=f"b{i}{j}", position_m=x,
                            axial_k1_N_per_m=1e6, axial_k2_N_per_m=1e8, axial_knee_m=1e-5,
                            radial_damping_N_s_per_m=10.0)
                       for i, shaft in enumerate(["pinion-shaft", "gear-shaft"])
                       for j, x in enumerate([0.001, 0.009])]
    doc["gears"][0]["pitch_error"] = dict(kind="table", pinion_table_m=[1e-6] * 14)
    doc["output"]["probes"] = [dict(name="v", shaft="gear-shaft", position_m=0.0071, dof="v")]
    return doc


def numeric_leaves(node, path=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from numeric_leaves(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from numeric_leaves(v, path + (i,))
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        yield path, node


FULL = full_model_scene()
FULL_LEAVES = list(numeric_leaves(FULL))
odd_numbers = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False),
    st.floats(min_value=-2.0, max_value=2.0),
    st.integers(-10, 3000),
    st.sampled_from([0, 0.0, -0.0, 5e-324, 1e-300, 1e-12, 1e-6, 1e6, 1e12, 1e300, 1.7e308]))


@st.composite
def odd_full_scenes(draw):
    doc = copy.deepcopy(FULL)
    for path, old in draw(st.lists(st.sampled_from(FULL_LEAVES), min_size=1, max_size=4)):
        new = draw(odd_numbers | st.sampled_from([0.5, 0.999, 1.001, 2.0, 1e3]).map(
            lambda f, old=old: type(old)(old * f)))
        _set(path, new)(doc)
    return toml_dumps(doc)


def test_full_model_scene_is_valid_and_builds(fuzz_dir):
    path = fuzz_dir / "full.toml"
    path.write_text(toml_dumps(FULL), encoding="utf-8")
    assert main(["check", str(path)]) == 0


@pytest.mark.filterwarnings("ignore::coupling.errors.SceneWarning")
@FUZZ
@given(text=odd_full_scenes())
def test_gears_check_of_odd_numbers_in_a_full_model_exits_0_or_2(text, fuzz_dir, capsys):
    path = fuzz_dir / "odd.toml"
    path.write_text(text, encoding="utf-8")
    code = main(["check", str(path)])
    out, err = capsys.readouterr()
    assert code in (0, 2), err
    assert "Traceback" not in err
    assert ("left out:" in out) if code == 0 else (f"gears: error: {path}" in err)

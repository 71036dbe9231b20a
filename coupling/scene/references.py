"""The checks of a scene that span several of its tables: unique names, shafts, bearings,
seats and sensors that exist, stations on their shafts, output windows inside the run, a
pickups' gear that exists (called by :class:`coupling.scene.spec.Scene` as it is built).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from coupling.errors import SceneError

if TYPE_CHECKING:              # the specs call these checks as they are built
    from coupling.scene.spec import Scene


def _check_references(scene: Scene, file: str) -> None:
    """Cross-checks: unique names, existing shafts and seats, stations on their shafts."""
    shafts = _shafts_by_name(scene, file)
    _check_names_and_stations(scene, file, shafts)
    _check_windows(scene, file)
    _check_pickups(scene, file)
    _check_housing(scene, file)


def _shafts_by_name(scene: Scene, file: str) -> dict:
    """The scene's shafts by name: at least one, no name twice."""
    shafts = {}
    for i, s in enumerate(scene.shafts):
        if s.name in shafts:
            raise SceneError(file, f"shafts[{i}].name", "a name not used by another shaft",
                             s.name)
        shafts[s.name] = s
    if not shafts:
        raise SceneError(file, "shafts", "at least one [[shafts]] table")
    return shafts


def _on_shaft(file: str, shafts: dict, where: str, shaft: str, position: float) -> None:
    """``shaft`` is one of ``shafts`` and ``position`` [m] a station on it."""
    if shaft not in shafts:
        raise SceneError(file, f"{where}.shaft", "the name of a shaft: " +
                         ", ".join(sorted(shafts)), shaft)
    length = shafts[shaft].length_m
    if position > length * (1 + 1e-12):
        raise SceneError(file, f"{where}.position_m",
                         f"a station on shaft '{shaft}' (0 to {length} m)", position)


def _check_unique(file: str, where: str, items, what: str) -> None:
    """No two of ``items`` (at ``where``[i]) share a name."""
    names = set()
    for i, item in enumerate(items):
        if item.name in names:
            raise SceneError(file, f"{where}[{i}].name", f"a name not used by other {what}",
                             item.name)
        names.add(item.name)


def _check_names_and_stations(scene: Scene, file: str, shafts: dict) -> None:
    """Unique names in each group; every element on an existing shaft, at a station
    within its length; every bearing on the ground or on a housing seat."""
    for group in ("disks", "bearings", "losses"):
        names = set()
        for i, item in enumerate(getattr(scene, group)):
            where = f"{group}[{i}]"
            if item.name in names:
                raise SceneError(file, f"{where}.name", f"a name not used by other {group}",
                                 item.name)
            names.add(item.name)
            _on_shaft(file, shafts, where, item.shaft, item.position_m)
    housing = scene.housing
    _check_unique(file, "gears", scene.gears, "gears")
    _check_unique(file, "output.probes", scene.output.probes, "probes")
    _check_unique(file, "housing.seats", housing.seats if housing else (), "seats")
    _check_unique(file, "housing.sensors", housing.sensors if housing else (), "sensors")
    seats = {seat.name for seat in (housing.seats if housing else ())}
    for i, b in enumerate(scene.bearings):
        if b.seat != "ground" and b.seat not in seats:
            expected = ("'ground' (the scene has no [housing])" if housing is None else
                        "'ground' or a housing seat: " + ", ".join(sorted(seats)))
            raise SceneError(file, f"bearings[{i}].seat", expected, b.seat)
    for i, g in enumerate(scene.gears):
        _on_shaft(file, shafts, f"gears[{i}].pinion", g.pinion.shaft, g.pinion.position_m)
        _on_shaft(file, shafts, f"gears[{i}].gear", g.gear.shaft, g.gear.position_m)
    if scene.motor is not None:
        _on_shaft(file, shafts, "motor", scene.motor.shaft, scene.motor.position_m)
    for i, p in enumerate(scene.output.probes):
        _on_shaft(file, shafts, f"output.probes[{i}]", p.shaft, p.position_m)


def _check_windows(scene: Scene, file: str) -> None:
    """The zoom and ParaView windows [s], when given, are [start, end] with end > start."""
    for name in ("zoom_window_s", "paraview_window_s"):
        window = getattr(scene.output, name)
        if window is not None and (len(window) != 2 or window[1] <= window[0]):
            raise SceneError(file, f"output.{name}", "[start, end] with end > start",
                             list(window))


def _check_pickups(scene: Scene, file: str) -> None:
    """Synthetic pickups face an existing gear mesh, write a .csv or .wav file name (no
    folder) and take their accelerometer from an existing housing sensor."""
    pk = scene.output.pickups
    if pk is None:
        return
    gears = [g.name for g in scene.gears]
    if pk.gear not in gears:
        raise SceneError(file, "output.pickups.gear", "the name of a gear mesh: " +
                         (", ".join(gears) or "(the scene has none)"), pk.gear)
    if not pk.file.lower().endswith((".csv", ".wav")) or "/" in pk.file:
        raise SceneError(file, "output.pickups.file", "a file name ending in .csv or .wav",
                         pk.file)
    sensors = [x.name for x in scene.housing.sensors] if scene.housing else []
    if pk.accelerometer and pk.accelerometer not in sensors:
        raise SceneError(file, "output.pickups.accelerometer", "the name of a housing "
                         "sensor: " + (", ".join(sensors) or "(the scene has none)"),
                         pk.accelerometer)


def _check_housing(scene: Scene, file: str) -> None:
    """The housing's coupling runs the scene's scheme, its motor reaction has a motor and
    a stator, and a torsion-only scene has no housing."""
    h = scene.housing
    if h is not None and h.coupling in ("fixed-point", "aitken") and scene.solver.scheme != "newmark":
        raise SceneError(file, "housing.coupling", f"'condensed' with solver.scheme = "
                         f"{scene.solver.scheme!r} (the fixed-point and Aitken exchanges run "
                         "Newmark's scheme only)", h.coupling)
    if h is not None and h.motor_reaction:
        if scene.motor is None:
            raise SceneError(file, "housing.motor_reaction", "false in a scene without a "
                             "[motor] (there is no motor torque to react)", True)
        if h.stator not in {m.name for m in h.added_masses}:
            raise SceneError(file, "housing.stator", "the name of one of housing.added_masses "
                             "(the motor reaction acts where the stator is)", h.stator)
    if scene.housing is not None and scene.scene.model == "torsion":
        raise SceneError(file, "housing", "no housing in a torsion-only scene "
                         "(bearings carry no torque)")

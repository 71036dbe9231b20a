"""The built-in grinder housing of docs/grinder.md, built in gmsh and written as a real STEP
file by housing.step_writer (this module imports no gmsh: it is handed the model).

Geometry (assumed, of the kind in the paper's Fig. 8), x along the armature, z up the
spindle, metres in the tables below (the solid is built in millimetres, STEP's unit):

- motor housing, glass-fibre polyamide: tube of 64 mm outer diameter, 2.5 mm wall, from
  x = -0.005 to 0.115, closed at the rear by a 3 mm end cap with a boss holding the rear
  armature bearing seat (bore 22 mm, x = 0.001..0.009);
- gear head, die-cast aluminium: box shell with a 3 mm wall, x = 0.115..0.195,
  y = -0.036..0.036, z = -0.040..0.036; a boss with the front armature seat (bore 22 mm,
  x = 0.121..0.129), a column hanging from the top wall with the blind upper (needle) spindle
  seat (bore 12 mm, opening downwards), and a boss on the bottom wall with the lower spindle
  seat (bore 28 mm, opening downwards). The spindle axis is x = 0.1675, y = 0.

The STEP's two solids are named 'motor-housing' and 'gear-head' (its product names), so the
materials find their volumes by name. The tables below are in scene-key form: a scene's
[[housing.seats]] etc. take them as they are, and housing.request.from_housing_spec reads
them.

The same housing as a mid-surface model, for the shell formulation
(:func:`midsurface_parts`): every wall is replaced by its mid-surface,
and its faces are named 'motor-housing' (2.5 mm, polyamide) and 'gear-head' (3 mm,
aluminium) in the STEP's product names (:data:`SHELL_MATERIALS` gives the thicknesses):

- motor housing: the tube's mid-surface (radius 30.75 mm) from the end cap's mid-plane
  x = -0.0035 to the interface x = 0.115; the end cap (disk at x = -0.0035); the rear boss
  as a cylinder of radius 13 mm (the middle of its 11..15 mm wall) from the end cap to
  x = 0.009, carrying the rear armature seat;
- gear head: the box's mid-surfaces, x = 0.115..0.1935, y = -0.0345..0.0345,
  z = -0.0385..0.0345 (its rear wall on the interface plane, so that the tube meets it
  there: the tube and the rear wall's two parts meet along that circle); the front boss,
  radius 12.5 mm, x = 0.115..0.130, through the rear wall; the spindle column, radius
  7.5 mm, from z = -0.004 up to the top wall, closed at z = 0.008 (the blind bore's end) by
  a disk; the lower boss, radius 16 mm, from the bottom wall (open inside it) to
  z = -0.020.

The bosses keep the thickness of their part; the seats lie on the bosses' mid-surface
cylinders (the shell's seat search takes the coaxial cylinder nearest the bore). All faces
are fragmented together, so the junctions (two, and in several places three surfaces along
one line) are conforming.
"""
from __future__ import annotations

VOLUMES = ("motor-housing", "gear-head")
#: x of the interface between the two parts [m]
INTERFACE_X = 0.115

MATERIALS = (
    {"volume": "motor-housing", "youngs_modulus_Pa": 8.0e9, "poisson_ratio": 0.35,
     "density_kg_per_m3": 1450.0},         # glass-fibre polyamide (docs/grinder.md)
    {"volume": "gear-head", "youngs_modulus_Pa": 71.0e9, "poisson_ratio": 0.33,
     "density_kg_per_m3": 2700.0},         # die-cast aluminium (docs/grinder.md)
)

ADDED_MASSES = (
    # field coils and laminations, carried by the motor housing between x = 0.035 and 0.085
    {"name": "stator", "mass_kg": 0.35, "volume": "motor-housing",
     "box_min_m": (0.035, -1.0, -1.0), "box_max_m": (0.085, 1.0, 1.0)},
)

#: Wall thickness [m] of each physical surface of the mid-surface model.
MIDSURFACE_THICKNESS = {"motor-housing": 0.0025, "gear-head": 0.003}
#: MATERIALS with their shell thicknesses, for the shell formulation.
SHELL_MATERIALS = tuple(dict(m, thickness_m=MIDSURFACE_THICKNESS[m["volume"]])
                        for m in MATERIALS)

SEATS = (   # named like the bearings of the grinder scenes
    {"name": "armature-rear", "center_m": (0.005, 0.0, 0.0), "axis": (1.0, 0.0, 0.0),
     "radius_m": 0.011, "width_m": 0.008},
    {"name": "armature-front", "center_m": (0.125, 0.0, 0.0), "axis": (1.0, 0.0, 0.0),
     "radius_m": 0.011, "width_m": 0.008},
    {"name": "spindle-upper", "center_m": (0.1675, 0.0, 0.002), "axis": (0.0, 0.0, 1.0),
     "radius_m": 0.006, "width_m": 0.010},
    {"name": "spindle-lower", "center_m": (0.1675, 0.0, -0.025), "axis": (0.0, 0.0, 1.0),
     "radius_m": 0.014, "width_m": 0.010},
)

SENSORS = (
    # on the outer surface over the fan (paper); the tube's outer radius is 0.032 m
    {"name": "accelerometer", "position_m": (0.100, 0.0, 0.032)},
)


def solid_parts(model) -> dict:
    """Build the grinder housing's two solids in the gmsh ``model`` it is given (gmsh's
    ``gmsh.model``; millimetres, STEP's unit) and return {volume tag: part name}.
    housing.step_writer writes them as a STEP file."""
    motor, gear_head = _build_solids(model.occ)
    model.occ.synchronize()
    return {t: VOLUMES[0] if t == motor else VOLUMES[1] for _, t in model.getEntities(3)}


def midsurface_parts(model) -> dict:
    """Build the grinder housing's mid-surface model (module docstring) in the gmsh
    ``model`` (millimetres, faces only) and return {face tag: part name}."""
    names = _build_midsurfaces(model)
    model.occ.synchronize()
    return names


def _build_solids(occ):
    """The two solids (OCC tags), built in millimetres."""
    r_out, r_in = 32.0, 29.5
    tube = occ.addCylinder(-5, 0, 0, 120, 0, 0, r_out)
    hollow = occ.addCylinder(-2, 0, 0, 117, 0, 0, r_in)           # leaves a 3 mm end cap
    boss_rear = occ.addCylinder(-2, 0, 0, 11, 0, 0, 15.0)
    bore_rear = occ.addCylinder(1, 0, 0, 8, 0, 0, 11.0)            # rear seat, x 1..9
    shell, _ = occ.cut([(3, tube)], [(3, hollow)])
    motor, _ = occ.fuse(shell, [(3, boss_rear)])
    motor, _ = occ.cut(motor, [(3, bore_rear)])

    box = occ.addBox(115, -36, -40, 80, 72, 76)
    cavity = occ.addBox(118, -33, -37, 74, 66, 70)                 # 3 mm wall
    head, _ = occ.cut([(3, box)], [(3, cavity)])
    boss_front = occ.addCylinder(118, 0, 0, 12, 0, 0, 14.0)
    # the column overlaps the top wall by 0.05 mm and the lower boss the bottom wall, so
    # that the fuse gives one solid
    column = occ.addCylinder(167.5, 0, -4, 0, 0, 37.05, 9.0)
    boss_low = occ.addCylinder(167.5, 0, -37.05, 0, 0, 17.05, 18.0)
    head, _ = occ.fuse(head, [(3, boss_front), (3, column), (3, boss_low)])
    bore_front = occ.addCylinder(114, 0, 0, 17, 0, 0, 11.0)        # through, seat x 121..129
    bore_up = occ.addCylinder(167.5, 0, -4.1, 0, 0, 12.1, 6.0)     # blind, z -4..8
    bore_low = occ.addCylinder(167.5, 0, -41, 0, 0, 21, 14.0)      # through the bottom wall
    head, _ = occ.cut(head, [(3, bore_front), (3, bore_up), (3, bore_low)])
    if len(motor) != 1 or len(head) != 1:
        raise RuntimeError(f"grinder housing: expected one solid per part, got {motor}, {head}")
    return motor[0][1], head[0][1]


def _build_midsurfaces(model) -> dict:
    """The mid-surface faces (OCC tags, fragmented together) -> part name; millimetres."""
    import math

    occ = model.occ

    def along_x(x0, x1, r):            # cylinder about the x axis
        c = occ.addCircle(0, 0, 0, r)
        occ.rotate([(1, c)], 0, 0, 0, 0, 1, 0, math.pi / 2)
        occ.translate([(1, c)], x0, 0, 0)
        return [t for d, t in occ.extrude([(1, c)], x1 - x0, 0, 0) if d == 2]

    def disk_x(x0, r):
        d = occ.addDisk(0, 0, 0, r, r)
        occ.rotate([(2, d)], 0, 0, 0, 0, 1, 0, math.pi / 2)
        occ.translate([(2, d)], x0, 0, 0)
        return [d]

    def along_z(z0, z1, r):            # cylinder about the spindle axis
        c = occ.addCircle(SPINDLE_X_MM, 0, z0, r)
        return [t for d, t in occ.extrude([(1, c)], 0, 0, z1 - z0) if d == 2]

    motor = along_x(-3.5, 115, 30.75) + disk_x(-3.5, 30.75) + along_x(-3.5, 9, 13.0)
    box = occ.addBox(115, -34.5, -38.5, 78.5, 69, 73)
    occ.synchronize()
    walls = [t for _, t in model.getBoundary([(3, box)], oriented=False)]
    occ.remove([(3, box)])
    head = (walls + along_x(115, 130, 12.5) + along_z(-4, 34.5, 7.5)
            + [occ.addDisk(SPINDLE_X_MM, 0, 8, 7.5, 7.5)] + along_z(-38.5, -20, 16.0))
    faces = [(2, t) for t in motor + head]
    _, children = occ.fragment(faces[:1], faces[1:])
    occ.synchronize()
    part = {}
    for (_, t), kids in zip(faces, children):
        for d, k in kids:
            if d == 2:
                part.setdefault(k, VOLUMES[0] if t in motor else VOLUMES[1])
    # the rear wall inside the front boss and the bottom wall inside the lower boss are
    # bores: open
    holes = []
    for k in part:
        c, area = occ.getCenterOfMass(2, k), occ.getMass(2, k)
        if (abs(c[0] - 115) < 1e-6 and math.hypot(c[1], c[2]) < 1e-6
                and abs(area - math.pi * 12.5 ** 2) < 1e-3) or \
                (abs(c[2] + 38.5) < 1e-6 and math.hypot(c[0] - SPINDLE_X_MM, c[1]) < 1e-6
                 and abs(area - math.pi * 16.0 ** 2) < 1e-3):
            holes.append(k)
    if len(holes) != 2:
        raise RuntimeError(f"grinder mid-surface: expected two bores, found {holes}")
    occ.remove([(2, k) for k in holes], recursive=True)
    occ.synchronize()
    return {t: part[t] for _, t in model.getEntities(2)}


SPINDLE_X_MM = 167.5

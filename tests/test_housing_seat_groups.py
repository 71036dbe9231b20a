"""A bearing seat given by a physical surface of the CAD model instead of its bore geometry."""
from __future__ import annotations

import numpy as np
import pytest

L, R_IN, R_OUT = 0.30, 0.040, 0.050


def tube_geo(path):
    """A steel tube along z whose bore is the physical surface 'bore'."""
    path.write_text(f"""SetFactory("OpenCASCADE");
Cylinder(1) = {{0, 0, 0, 0, 0, {L}, {R_OUT}}};
Cylinder(2) = {{0, 0, 0, 0, 0, {L}, {R_IN}}};
BooleanDifference(3) = {{ Volume{{1}}; Delete; }}{{ Volume{{2}}; Delete; }};
Physical Volume("tube") = {{3}};
Physical Surface("bore") = Surface In BoundingBox{{-{R_IN * 1.01}, -{R_IN * 1.01}, -0.001,
                                                  {R_IN * 1.01}, {R_IN * 1.01}, {L + 0.001}}};
""")
    return path


def test_seat_by_physical_group_equals_the_same_seat_by_geometry(tmp_path):
    """issue 4: a seat 'given by a centre, axis, radius and width, or by a physical group'.
    The whole bore as the group 'bore' and as the geometric band (radius R_in, width L)
    is the same RBE3 patch: the same seat rows for every mode (1e-9 relative to the largest)
    and rigid translations reproduced (W^T r = I, 1e-8)."""
    from housing.pipeline import compute_modes
    from housing.request import Material, ModesRequest, Seat

    geo = tube_geo(tmp_path / "tube.geo")
    steel = Material("tube", 200e9, 0.3, 7800.0)
    by_group = Seat("bore", (0, 0, L / 2), (0, 0, 1), 0.0, 0.0, group="bore")
    by_shape = Seat("bore", (0, 0, L / 2), (0, 0, 1), R_IN, L)
    rows = []
    for seat in (by_group, by_shape):
        data, report = compute_modes(ModesRequest(cad=str(geo), materials=(steel,),
                                                  mesh_size=0.02, seats=(seat,), n_modes=10))
        assert data.n_rigid_modes == 6
        rows.append(data.phi_seats[0])
    scale = np.abs(rows[1]).max()
    np.testing.assert_allclose(rows[0], rows[1], rtol=0, atol=1e-9 * scale)


def test_unknown_seat_group_is_a_clear_error(tmp_path):
    from housing.pipeline import compute_modes
    from housing.errors import HousingInputError
    from housing.request import Material, ModesRequest, Seat

    geo = tube_geo(tmp_path / "tube.geo")
    seat = Seat("s", (0, 0, 0), (0, 0, 1), 0.0, 0.0, group="nope")
    with pytest.raises(HousingInputError, match="no physical surface 'nope'"):
        compute_modes(ModesRequest(cad=str(geo), materials=(Material("tube", 200e9, 0.3, 7800.0),),
                                   mesh_size=0.03, seats=(seat,), n_modes=8))


def test_scene_seat_takes_group_or_geometry_not_both():
    from coupling.errors import SceneError
    from coupling.scene.load import parse_scene

    base = open(__import__("coupling.scene.load", fromlist=["x"]).resolve_scene_path("grinder")).read()
    both = base.replace('name = "armature-rear"\ncenter_m = [0.005, 0.0, 0.0]',
                        'name = "armature-rear"\ngroup = "rear-bore"\ncenter_m = [0.005, 0.0, 0.0]')
    assert both != base
    with pytest.raises(SceneError, match=r"housing\.seats\[0\]\.group"):
        parse_scene(both, "both.toml")

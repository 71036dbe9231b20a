"""The CAD formats that gears modes reads: the same steel block from BREP and STEP files."""
from __future__ import annotations

import numpy as np
import pytest


def write_block(path):
    """A 0.4 x 0.05 x 0.02 m box written by gmsh's OpenCASCADE kernel (STEP in mm)."""
    from housing.gmsh_session import gmsh_session

    import gmsh
    with gmsh_session():
        gmsh.model.add("block")
        if path.suffix == ".step":
            gmsh.option.setString("Geometry.OCCTargetUnit", "MM")
            gmsh.model.occ.addBox(0, 0, 0, 400.0, 50.0, 20.0)
        else:
            gmsh.model.occ.addBox(0, 0, 0, 0.4, 0.05, 0.02)
        gmsh.model.occ.synchronize()
        gmsh.write(str(path))
    return path


def test_block_from_brep_and_step_has_the_same_modes(tmp_path):
    """BREP (in m) and STEP (in mm, converted on import) of one block give the same modes to
    1e-5 (the meshes differ only through the unit conversion's round-off), six rigid-body modes,
    and a first elastic mode near the free-free beam value: bending across the 20 mm
    thickness, omega = 4.730^2 sqrt(E I / (rho A L^4)) (docs/validation.md), within 2% and below
    it (shear and rotary inertia lower it by about 1% at L/t = 20)."""
    from housing.pipeline import compute_modes
    from housing.request import Material, ModesRequest

    steel = Material("*", 200e9, 0.3, 7800.0)
    freqs = []
    for suffix in (".brep", ".step"):
        cad = write_block(tmp_path / f"block{suffix}")
        data, report = compute_modes(ModesRequest(cad=str(cad), materials=(steel,),
                                                  mesh_size=0.01, n_modes=8))
        assert data.n_rigid_modes == 6
        np.testing.assert_allclose(data.total_mass_kg, 7800.0 * 0.4 * 0.05 * 0.02, rtol=1e-9)
        freqs.append(data.frequencies_hz)
    np.testing.assert_allclose(freqs[0][6:], freqs[1][6:], rtol=1e-5)
    E, rho, L, t = 200e9, 7800.0, 0.4, 0.02
    beam = 4.730 ** 2 * np.sqrt(E * t ** 2 / 12 / (rho * L ** 4)) / (2 * np.pi)
    assert freqs[0][6] == pytest.approx(beam, rel=0.02)
    assert freqs[0][6] < beam

"""Housing modes through the whole CAD -> gmsh -> dolfinx -> SLEPc pipeline, against
published and closed-form references (docs/validation.md unless a docstring says
otherwise). Each test names its reference and its tolerance.

The plate and bar geometries are gmsh .geo scripts written by the tests (so they also go
through the .geo path); the grinder housing is the built-in STEP file of meshes/.
"""
from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from .isolation import run_mpi
from housing.errors import HousingInputError, HousingNotImplementedError
from housing.request import (Material, ModesRequest, Support, from_housing_spec,
                             request_provenance)
from housing.step_writer import write_named_step
from meshes import grinder_housing as grinder

REPO = Path(__file__).resolve().parents[1]

STEEL = Material("*", 200e9, 0.3, 8000.0)          # the NAFEMS plates' material
GRINDER_H = 0.010                                  # coarse test mesh of the grinder [m]
# Measured on that mesh (gmsh 4.8.4, dolfinx 0.5.2): cells and DOF, modes 7-14 [Hz].
GRINDER_MESH = (10235, 61017)
GRINDER_MODES_7_14_HZ = (732.897, 740.651, 981.004, 982.395, 1593.59, 1651.16, 1691.85,
                         1697.57)


def write(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text))
    return path


def compute(req):
    from housing.pipeline import compute_modes

    return compute_modes(req)


def vertical_fraction(data) -> np.ndarray:
    """Per mode, the share of z in the squared vertex displacements (1: bending of a plate)."""
    s = data.mode_shapes
    return (s[:, :, 2] ** 2).sum(axis=1) / (s ** 2).sum(axis=(1, 2))


# ----------------------------------------------------------------------------- NAFEMS FV52
FV52 = np.array([45.897, 109.44, 109.44, 167.89, 193.59, 206.19, 206.19])   # modes 4..10 [Hz]
FV52_BENDING = FV52[[0, 1, 2, 3, 5, 6]]   # (1,1), (1,2), (2,1), (2,2), (1,3), (3,1)


def fv52_plate(tmp_path) -> Path:
    """10 m x 10 m x 1 m; the bottom edges, the side faces normal to x and those normal to y
    as physical groups."""
    return write(tmp_path / "fv52.geo", """\
        SetFactory("OpenCASCADE");
        Box(1) = {0, 0, 0, 10, 10, 1};
        Physical Volume("plate") = {1};
        Physical Curve("bottom-edges") = Curve In BoundingBox{-0.01, -0.01, -0.01,
                                                              10.01, 10.01, 0.01};
        Physical Surface("x-faces") = {1, 2};     // OCC's box faces: x = 0, x = 10,
        Physical Surface("y-faces") = {3, 4};     // y = 0, y = 10, z = 0, z = 1
        """)


def test_fv52_thick_plate_edge_support_as_specified(tmp_path):
    """NAFEMS FV52 exactly as specified: u_z = 0 on the four bottom edges, nothing else.

    - Three rigid-body modes (x, y translation, rotation about z), then modes 4..10.
    - At NAFEMS's coarse resolution (h = 2 m, one tetrahedron through the thickness; NAFEMS
      meshes it with 4 x 4 x 1 20-node bricks) modes 5..10 are within 1 % of the reference.
    - Mode 4 comes out 2.5 % low (tolerance 3 %). That is the specification, not the
      elements: the reference bending frequencies are thick-plate (Mindlin) values for a
      simply supported plate, and a line support on the bottom edges of a 3D solid is not
      that support (the section turns about the bottom edge). Quadratic bricks give 0.976
      (OptiStruct's FV52 verification, 4x4x1 HEXA20) and quadratic tetrahedra 0.972
      (Fusion's). A line support in 3D elasticity is also singular: refining the mesh keeps
      lowering the bending frequencies (checked here: at h = 1 m they are 2-4 % low), so
      the benchmark holds for its coarse mesh only. test_fv52_bending_modes_hard_simple_support
      checks the bending references against a support that does converge.
    """
    geo = fv52_plate(tmp_path)
    f = {}
    for h in (2.0, 1.0):
        req = ModesRequest(cad=str(geo), materials=(STEEL,), mesh_size=h, n_modes=10,
                           supports=(Support("bottom-edges", "z"),))
        data, report = compute(req)
        assert data.n_rigid_modes == 3
        assert report["n_constrained_dofs"] > 0
        f[h] = data.frequencies_hz[3:]
    err = f[2.0] / FV52 - 1
    assert abs(err[0]) < 0.03, err
    assert np.all(np.abs(err[1:]) < 0.01), err
    assert abs(f[1.0][4] / FV52[4] - 1) < 0.001        # mode 8, in-plane: support-free
    bending = [0, 1, 2, 3, 5, 6]
    assert np.all(f[1.0][bending] < f[2.0][bending])    # the singular support softens


def test_fv52_bending_modes_hard_simple_support(tmp_path):
    """FV52's bending references, (1,1) 45.897 Hz ... (1,3) 206.19 Hz, are thick-plate
    values for a hard simple support: w = 0 and no tangential displacement over the side
    faces (3D elasticity lies a few tenths of a percent above them). With that support the
    P2 solid converges from above as h shrinks (1.0, 0.7, 0.5 m), and at h = 0.5 m each of
    the six bending modes is within 1 % of FV52. Modes are picked by their vertical share
    (> 0.5): the in-plane modes of this support are not FV52's."""
    geo = fv52_plate(tmp_path)
    supports = (Support("x-faces", "yz"), Support("y-faces", "xz"))
    errors = []
    for h in (1.0, 0.7, 0.5):
        req = ModesRequest(cad=str(geo), materials=(STEEL,), mesh_size=h, n_modes=10,
                           supports=supports)
        data, _ = compute(req)
        assert data.n_rigid_modes == 0
        bending = data.frequencies_hz[vertical_fraction(data) > 0.5][:6]
        errors.append(bending / FV52_BENDING - 1)
    errors = np.array(errors)
    assert np.all(errors > -0.002), errors             # upper bounds (up to 3D vs Mindlin)
    assert np.all(np.diff(errors, axis=0) < 0), errors  # converging with h
    assert np.all(np.abs(errors[-1]) < 0.01), errors


# ----------------------------------------------------------------------------- cantilever
BAR = dict(L=0.5, b=0.010, t=0.005, E=200e9, nu=0.3, rho=7800.0)   # b along y, t along z
BETA_L = np.array([1.8751, 4.6941, 7.8548])                       # clamped-free


def euler_bernoulli_bar():
    """(frequency [Hz], 'y' or 'z') of the clamped-free bar's bending modes, sorted."""
    L, b, t, E, rho = BAR["L"], BAR["b"], BAR["t"], BAR["E"], BAR["rho"]
    A = b * t
    out = []
    for direction, I in (("z", b * t ** 3 / 12), ("y", t * b ** 3 / 12)):
        for bl in BETA_L:
            out.append((bl ** 2 * math.sqrt(E * I / (rho * A * L ** 4)) / (2 * math.pi),
                        direction))
    return sorted(out)


def bar_geo(tmp_path) -> Path:
    L, b, t = BAR["L"], BAR["b"], BAR["t"]
    return write(tmp_path / "bar.geo", f"""\
        SetFactory("OpenCASCADE");
        Box(1) = {{0, 0, 0, {L}, {b}, {t}}};
        Physical Volume("bar") = {{1}};
        Physical Surface("root") = Surface In BoundingBox{{-1e-6, -1e-6, -1e-6,
                                                           1e-6, {b + 1e-6}, {t + 1e-6}}};
        """)


def bar_request(geo, h, **kw):
    mat = Material("*", BAR["E"], BAR["nu"], BAR["rho"])
    return ModesRequest(cad=str(geo), materials=(mat,), mesh_size=h, clamped="root", **kw)


def test_cantilever_bar_bending_matches_euler_bernoulli(tmp_path):
    """Solid cantilever, 0.5 m x 10 mm x 5 mm (L/b = 50), clamped face at x = 0, against
    Euler-Bernoulli clamped-free beta_n L (docs/validation.md): the first five bending modes
    (1st-3rd in z, 1st-2nd in y) within 1 % at h = 2.5 mm.

    Mesh convergence at h = 10, 5, 2.5 mm: the P2 frequencies fall with h (upper bounds),
    the changes between meshes shrink, and the error of the two fundamental modes against
    Euler-Bernoulli shrinks. (The higher modes approach the Timoshenko value, up to 0.15 %
    below Euler-Bernoulli at L/b = 50, and the fully clamped face stiffens by about 0.1 %,
    so their error against Euler-Bernoulli need not fall monotonically.)"""
    geo = bar_geo(tmp_path)
    ref = euler_bernoulli_bar()[:5]
    f_ref = np.array([f for f, _ in ref])
    runs = []
    for h in (0.010, 0.005, 0.0025):
        data, _ = compute(bar_request(geo, h, n_modes=5))
        assert data.n_rigid_modes == 0
        vz = vertical_fraction(data)
        assert [("z" if v > 0.5 else "y") for v in vz] == [d for _, d in ref]
        runs.append(data.frequencies_hz)
    runs = np.array(runs)
    err = runs / f_ref - 1
    assert np.all(np.abs(err[-1]) < 0.01), err
    assert np.all(np.diff(runs, axis=0) < 0), runs
    steps = np.abs(np.diff(runs, axis=0))
    assert np.all(steps[1] < steps[0]), steps
    fundamental = np.abs(err[:, :2])
    assert np.all(np.diff(fundamental, axis=0) < 0), err


def test_f_max_keeps_every_mode_below_it(tmp_path):
    """f_max = 150 Hz on the cantilever: exactly the bending modes below 150 Hz by
    Euler-Bernoulli (1st z, 1st y, 2nd z). f_max = 12 kHz needs more modes than the solver's
    first batch (24): it asks again, and keeps the same modes as a 50-mode solve has below
    12 kHz (1e-9)."""
    geo = bar_geo(tmp_path)
    data, report = compute(bar_request(geo, 0.005, f_max_hz=150.0))
    expected = [f for f, _ in euler_bernoulli_bar() if f < 150.0]
    assert data.n_modes == len(expected) == 3
    assert np.all(np.abs(data.frequencies_hz / expected - 1) < 0.01)
    many, report = compute(bar_request(geo, 0.010, f_max_hz=12000.0))
    assert report["eigen"]["solves"] >= 2 and many.n_modes > 24
    ref, _ = compute(bar_request(geo, 0.010, n_modes=50))
    below = ref.frequencies_hz[ref.frequencies_hz <= 12000.0]
    np.testing.assert_allclose(many.frequencies_hz, below, rtol=1e-9)


def test_sensor_rows_on_and_off_the_mesh(tmp_path):
    """Sensor rows on the cantilever (h = 10 mm): a sensor at the tip's corner vertex reads
    that vertex's mode shapes (1e-12); one 0.4 mm off the tip face is moved to the same
    vertex and reads the same; one 0.1 m away is an error naming it, before any solve."""
    from housing.request import Sensor

    geo = bar_geo(tmp_path)
    corner = (BAR["L"], BAR["b"], BAR["t"])
    off = (BAR["L"] + 4e-4, BAR["b"], BAR["t"])
    data, report = compute(bar_request(geo, 0.010, n_modes=3,
                                       sensors=(Sensor("corner", corner), Sensor("off", off))))
    vertex = int(np.argmin(np.linalg.norm(data.points - corner, axis=1)))
    np.testing.assert_allclose(data.points[vertex], corner, atol=1e-12)
    np.testing.assert_allclose(data.phi_sensors[0], data.mode_shapes[:, vertex, :].T,
                               atol=1e-12 * np.abs(data.mode_shapes).max())
    np.testing.assert_allclose(data.phi_sensors[1], data.phi_sensors[0], rtol=0, atol=1e-12)
    assert report["sensors"]["moved_to_vertex_m"] == pytest.approx([0.0, 4e-4], abs=1e-9)
    with pytest.raises(HousingInputError, match="far"):
        compute(bar_request(geo, 0.010, n_modes=3, sensors=(Sensor("far", (0.6, 0, 0)),)))


def test_assembled_matrices_give_the_same_modes_with_scipy(tmp_path):
    """assemble_matrices (for the eigensolver benchmark): scipy's eigsh in shift-invert
    mode on the returned CSR K, M (clamped DOFs removed) finds SLEPc's frequencies.

    Tolerance, per mode: the a-posteriori bound of the symmetric-definite pencil, some
    eigenvalue lies within ||K x - lam M x||_(M^-1) / ||x||_M of scipy's lam, plus SLEPc's
    own convergence tolerance (1e-10). The residual is at the round-off floor of K x on
    this 6,345-DOF mesh (about 2e-6 of lam for mode 1, 2e-8 for mode 5: the low modes of
    a fine mesh are where cancellation costs digits), so a fixed 1e-8 was decided by the
    CPU's BLAS kernels (observed 1.5e-8 on mode 1 with OpenBLAS's Sandybridge kernels)."""
    import scipy.sparse.linalg as sla

    from housing.pipeline import assemble_matrices

    req = bar_request(bar_geo(tmp_path), 0.010, n_modes=5)
    K, M, info = assemble_matrices(req)
    assert K.shape == M.shape == (info["n_dofs"],) * 2
    assert abs(K - K.T).max() <= 1e-12 * abs(K).max()
    lam, X = sla.eigsh(K, k=5, M=M, sigma=-(2 * np.pi * 10) ** 2, which="LM")
    order = np.argsort(lam)
    lam, X = lam[order], X[:, order]
    M_lu = sla.splu(M.tocsc())
    bound = []
    for lam_i, x in zip(lam, X.T):
        r = K @ x - lam_i * (M @ x)
        bound.append(np.sqrt(r @ M_lu.solve(r) / (x @ (M @ x))) / lam_i)
    bound = np.array(bound) + 1e-10
    assert bound.max() < 1e-5                  # scipy's pairs did converge
    data, _ = compute(req)
    lam_slepc = (2 * np.pi * np.asarray(data.frequencies_hz[:5])) ** 2
    assert np.all(np.abs(lam / lam_slepc - 1) <= bound), (lam / lam_slepc - 1, bound)


# ----------------------------------------------------------------------------- grinder
@pytest.fixture(scope="module")
def grinder_step(tmp_path_factory) -> Path:
    return write_named_step(tmp_path_factory.mktemp("cad") / "grinder.step", grinder.solid_parts, 3,
                            "grinder-housing")


def grinder_request(step, h=GRINDER_H, n_modes=20):
    return from_housing_spec({
        "materials": grinder.MATERIALS, "added_masses": grinder.ADDED_MASSES,
        "seats": grinder.SEATS, "sensors": grinder.SENSORS, "mesh_size_m": h,
        "n_modes": n_modes}, step)


@pytest.fixture(scope="module")
def grinder_modes(grinder_step):
    return compute(grinder_request(grinder_step))


def test_grinder_step_is_deterministic_and_names_its_parts(grinder_step, tmp_path):
    """The built-in STEP is the same file on every write, and its two solids come back
    from OpenCASCADE as 'motor-housing' (x < 0.115 m) and 'gear-head'."""
    again = write_named_step(tmp_path / "again.step", grinder.solid_parts, 3, "grinder-housing")
    assert again.read_bytes() == grinder_step.read_bytes()
    from housing.cad_import import load_geometry
    from housing.gmsh_session import gmsh_session

    with gmsh_session() as gmsh:
        gmsh.model.add("check")
        load_geometry(grinder_step)
        names = {gmsh.model.getPhysicalName(3, p): gmsh.model.getEntitiesForPhysicalGroup(3, p)
                 for _, p in gmsh.model.getPhysicalGroups(3)}
        x = {n: gmsh.model.occ.getCenterOfMass(3, t[0])[0] for n, t in names.items()}
        gmsh.model.remove()
    assert set(names) == set(grinder.VOLUMES)
    assert x["motor-housing"] < grinder.INTERFACE_X < x["gear-head"]


def test_grinder_housing_free_free_modes(grinder_modes):
    """The grinder housing from its STEP file, free-free, h = 10 mm (docs/fenicsx.md):
    - six rigid-body modes near zero, whose effective masses sum to the total mass within
      0.1 % in x, y and z;
    - the total mass is the integral of rho plus the 0.35 kg stator (to 1e-12), and the
      integral of rho is the parts' CAD volumes times their densities within 1 % (the
      mesh's chords cut the curved surfaces);
    - the elastic frequencies are positive and sorted, and modes 7-14 are the figures
      measured on this mesh (README: h = 10 mm, gmsh 4.8.4, dolfinx 0.5.2, 10235 P2
      tetrahedra, 61017 DOF): 732.897, 740.651, 981.004, 982.395, 1593.59, 1651.16,
      1691.85, 1697.57 Hz, within 1e-4 relative (repeated runs, in the same process and
      in another one, gave identical frequencies; the margin is for other CPUs' BLAS and
      MUMPS round-off; it catches a 1 % change). A different mesh (another gmsh) fails
      on its cell count first: measure again then, do not widen the tolerance."""
    data, report = grinder_modes
    json.dumps(report)                                  # the report is plain data
    rb = report["rigid_body"]
    assert data.n_rigid_modes == rb["n_rigid"] == 6
    assert np.all(np.array(rb["effective_mass_rel_error"]) < 1e-3)
    np.testing.assert_allclose(rb["effective_mass_sums_kg"], data.total_mass_kg, rtol=1e-3)
    assert data.total_mass_kg == pytest.approx(report["structural_mass_kg"] + 0.35, abs=1e-12)
    volumes = report["mesh"]["volume_m3"]
    cad_mass = _grinder_cad_mass()
    assert report["structural_mass_kg"] == pytest.approx(cad_mass, rel=0.01)
    assert volumes > 0
    f = data.frequencies_hz
    assert np.all(f[:6] == 0.0)
    raw = np.abs(report["eigen"]["frequencies_hz_raw"][:6])
    assert np.all(raw < 0.01 * f[6])
    assert np.all(f[6:] > 0) and np.all(np.diff(f[6:]) >= 0)
    assert (report["n_cells"], report["n_dofs"]) == GRINDER_MESH, (
        f"the h = 10 mm mesh is not the measured one ({report['n_cells']} cells, "
        f"{report['n_dofs']} DOF, gmsh {data.provenance['gmsh_version']}): measure again")
    np.testing.assert_allclose(f[6:14], GRINDER_MODES_7_14_HZ, rtol=1e-4)
    assert report["eigen"]["residual_max"] < 1e-6
    np.testing.assert_allclose(data.modal_masses_kg, 1.0, rtol=1e-10)
    assert data.mode_shapes.shape == (20, len(data.points), 3)
    assert data.cells.shape[1] == 4 and data.cell_type == "tetra"


def _grinder_cad_mass() -> float:
    """Mass of the CAD solids [kg]: OCC's exact volumes times the densities."""
    from housing.gmsh_session import gmsh_session

    rho = {m["volume"]: m["density_kg_per_m3"] for m in grinder.MATERIALS}
    with gmsh_session() as gmsh:
        gmsh.model.add("mass")
        motor, head = grinder._build_solids(gmsh.model.occ)
        gmsh.model.occ.synchronize()
        mass = (rho["motor-housing"] * gmsh.model.occ.getMass(3, motor)
                + rho["gear-head"] * gmsh.model.occ.getMass(3, head)) * 1e-9   # mm^3 -> m^3
        gmsh.model.remove()
    return mass


def test_grinder_seats_and_residual_flexibility(grinder_modes):
    """RBE3-style seats on the grinder housing:
    - a rigid translation reads exactly 1 at every seat, W^T r = I, to 1e-10;
    - each seat patch's area is within 3 % of 2 pi r w (the faceted bore);
    - the rigid-body modes' seat rows carry a rigid translation: with the participation
      factors q = Phi_r^T M r, Phi_b,r q = I at every seat (1e-8);
    - the static seat flexibility obeys reciprocity (symmetric before symmetrisation) and
      the residual flexibility is positive definite;
    - the accelerometer row exists and its rigid-body part is nonzero."""
    data, report = grinder_modes
    seats = report["seats"]
    assert seats["WTr_max_deviation"] < 1e-10
    for s, area in zip(grinder.SEATS, seats["areas_m2"]):
        assert area == pytest.approx(2 * math.pi * s["radius_m"] * s["width_m"], rel=0.03)
    q = np.array(report["rigid_body"]["participation_factors"])         # (6, 3)
    for j in range(len(grinder.SEATS)):
        np.testing.assert_allclose(data.phi_seats[j, :, :6] @ q, np.eye(3), atol=1e-8)
    G = data.residual_flexibility_m_per_N
    assert G.shape == (12, 12)
    # Maxwell's reciprocity on the static seat flexibility as computed, before it is
    # symmetrised (the code only refuses above 1e-8; measured about 1e-15):
    assert report["seats"]["static_asymmetry"] < 1e-10
    assert np.linalg.eigvalsh(G).min() > 0
    assert data.phi_sensors.shape == (1, 3, 20)
    assert np.abs(data.phi_sensors[0, :, :6]).max() > 0


# ----------------------------------------------------------------------------- units, errors
def test_step_in_millimetres_reimports_in_metres(tmp_path):
    """A STEP written in millimetres (OCC's unit) holding a 200 x 100 x 50 mm box comes back
    with a bounding box of 0.2 x 0.1 x 0.05 m (1e-9 m)."""
    from housing.cad_import import load_geometry
    from housing.gmsh_session import gmsh_session

    path = tmp_path / "box_mm.step"
    with gmsh_session() as gmsh:
        gmsh.model.add("mm")
        gmsh.option.setString("Geometry.OCCTargetUnit", "MM")   # the model's unit, for OCC
        gmsh.model.occ.addBox(0, 0, 0, 200, 100, 50)
        gmsh.model.occ.synchronize()
        gmsh.write(str(path))
        gmsh.model.remove()
        gmsh.model.add("back")
        info = load_geometry(path)
        gmsh.model.remove()
    assert "MILLI" in path.read_text()
    np.testing.assert_allclose(info["bbox"], [0, 0, 0, 0.2, 0.1, 0.05], atol=1e-6)


@pytest.mark.parametrize("kind", ["geo", "step"])
def test_absurd_cad_extent_is_a_clear_error(tmp_path, kind):
    """A model 500 m across (a .geo written in millimetres, read as metres) or 2 km across
    (a STEP) is refused before meshing, naming the file and the extent."""
    from housing.cad_import import CadError
    from housing.gmsh_session import gmsh_session

    if kind == "geo":
        path = write(tmp_path / "mm.geo", """\
            SetFactory("OpenCASCADE");
            Box(1) = {0, 0, 0, 500, 100, 50};
            """)
        extent = "500 m"
    else:
        path = tmp_path / "huge.step"
        with gmsh_session() as gmsh:
            gmsh.model.add("huge")
            gmsh.option.setString("Geometry.OCCTargetUnit", "MM")
            gmsh.model.occ.addBox(0, 0, 0, 2e6, 1e5, 1e5)    # mm
            gmsh.model.occ.synchronize()
            gmsh.write(str(path))
            gmsh.model.remove()
        extent = "2000 m"
    req = ModesRequest(cad=str(path), materials=(STEEL,), mesh_size=0.01, n_modes=10)
    with pytest.raises(CadError) as err:
        compute(req)
    message = str(err.value)
    assert str(path) in message and extent in message and "unit" in message
    if kind == "geo":
        assert "millimetres it is 0.5 m" in message


def test_unknown_volume_and_missing_seat_are_clear_errors(grinder_step):
    """A material for a volume the STEP does not have, and a seat whose bore is not in the
    CAD, fail before any solve with messages naming what is there."""
    req = grinder_request(grinder_step, h=0.02, n_modes=10)
    bad = dataclasses.replace(req, materials=req.materials + (
        Material("handle", 1e9, 0.3, 1000.0),))
    with pytest.raises(HousingInputError, match="motor-housing"):
        compute(bad)
    seat = dict(grinder.SEATS[0], radius_m=0.0105)
    spec = {"materials": grinder.MATERIALS, "seats": (seat,), "mesh_size_m": 0.02,
            "n_modes": 10}
    with pytest.raises(HousingInputError, match="armature-rear"):
        compute(from_housing_spec(spec, grinder_step))


def test_shell_formulation_on_a_solid_step_is_a_clear_error(grinder_step):
    """formulation 'shell' needs a mid-surface model: the solid STEP is refused before any
    meshing, the message naming the solids and the way out (tests/test_housing_shell.py
    covers the shell itself)."""
    thick = Material("*", 200e9, 0.3, 8000.0, 0.003)
    req = ModesRequest(cad=str(grinder_step), materials=(thick,), mesh_size=0.01, n_modes=10,
                       formulation="shell")
    with pytest.raises(HousingInputError, match="mid-surface model"):
        compute(req)
    assert issubclass(HousingNotImplementedError, NotImplementedError)


def test_provenance_ignores_the_step_header_and_needs_no_fenicsx(grinder_step, tmp_path):
    """request_provenance is JSON-able, the same for a STEP whose HEADER (time stamp) alone
    differs, different when the DATA or a mesh setting differ, and computed without
    importing FEniCSx or gmsh (in a subprocess that blocks them)."""
    text = grinder_step.read_text()
    other = tmp_path / "other.step"
    other.write_text(text.replace("2000-01-01T00:00:00", "2031-05-05T10:11:12"))
    req = grinder_request(grinder_step)
    prov = request_provenance(req)
    json.dumps(prov)
    assert prov == request_provenance(grinder_request(other))
    assert prov != request_provenance(grinder_request(grinder_step, h=0.008))
    changed = tmp_path / "changed.step"
    changed.write_text(text.replace("#1 =", "#1  =", 1))
    assert request_provenance(grinder_request(changed))["cad_sha256"] != prov["cad_sha256"]
    assert prov["dolfinx_version"].startswith("0.") and prov["gmsh_version"][0].isdigit()
    script = textwrap.dedent(f"""
        import sys
        class Block:
            def find_spec(self, name, path=None, target=None):
                if name.split('.')[0] in ('dolfinx', 'petsc4py', 'slepc4py', 'gmsh', 'ufl'):
                    raise ImportError('blocked: ' + name)
        sys.meta_path.insert(0, Block())
        from housing.request import ModesRequest, Material, request_provenance
        r = ModesRequest(cad={str(grinder_step)!r}, materials=(Material('*', 1e9, 0.3, 1e3),),
                         mesh_size=0.01)
        print(request_provenance(r)['cad_sha256'])
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          cwd=REPO)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == prov["cad_sha256"]


# ----------------------------------------------------------------------------- MPI
def test_two_processes_give_the_same_frequencies(grinder_step, grinder_modes, tmp_path):
    """`mpirun -n 2` on the grinder housing (h = 10 mm): the elastic frequencies equal the
    one-process ones to 1e-6 relative, the gathered mesh is the same, and the seat rows'
    rigid-body part and the residual flexibility agree to 1e-6."""
    out = tmp_path / "np2.npz"
    script = write(tmp_path / "np2.py", f"""\
        import numpy as np
        from mpi4py import MPI
        from housing.pipeline import compute_modes
        from housing.request import from_housing_spec
        from meshes import grinder_housing as g
        req = from_housing_spec({{"materials": g.MATERIALS, "added_masses": g.ADDED_MASSES,
                                 "seats": g.SEATS, "sensors": g.SENSORS,
                                 "mesh_size_m": {GRINDER_H}, "n_modes": 20}}, {str(grinder_step)!r})
        data, report = compute_modes(req)
        if MPI.COMM_WORLD.rank == 0:
            np.savez({str(out)!r}, f=data.frequencies_hz, points=data.points,
                     cells=data.cells, G=data.residual_flexibility_m_per_N,
                     n=report["n_processes"])
        """)
    done = run_mpi([sys.executable, script], cwd=REPO)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "INFO" not in done.stderr                # FEniCSx's JIT chatter is kept out
    two = np.load(out)
    one, _ = grinder_modes
    assert int(two["n"]) == 2
    np.testing.assert_allclose(two["f"][6:], one.frequencies_hz[6:], rtol=1e-6)
    np.testing.assert_array_equal(two["points"], one.points)
    np.testing.assert_array_equal(two["cells"], one.cells)
    G1 = one.residual_flexibility_m_per_N
    np.testing.assert_allclose(two["G"], G1, rtol=0, atol=1e-6 * np.abs(G1).max())


# ------------------------------------------------------ grinder modes in the coupled model
def test_dropped_modes_join_the_residual_flexibility_as_computed(grinder_step, grinder_modes):
    """Reference: the housing's own static solve. Keeping 12 of the 20 grinder modes with
    coupling.modal_housing.select_modes (G_res += dropped phi phi^T / w^2) must give the
    residual flexibility that the pipeline computes, by inertia relief, for a 12-mode set:
    within 1e-6 of its largest entry (both are the same static flexibility minus the same
    kept modes; they differ by the eigensolver's tolerance)."""
    from coupling.modal_housing import select_modes

    data20, _ = grinder_modes
    data12, _ = compute(grinder_request(grinder_step, n_modes=12))
    np.testing.assert_allclose(data20.frequencies_hz[6:12], data12.frequencies_hz[6:12],
                               rtol=1e-8)
    G = select_modes(data20, n_modes=12).residual_flexibility_m_per_N
    G12 = data12.residual_flexibility_m_per_N
    scale = np.abs(G12).max()
    print(f"largest difference {np.abs(G - G12).max() / scale:.3g} of max |G_res|")
    assert np.abs(G - G12).max() < 1e-6 * scale


def test_stator_row_turns_with_a_rigid_rotation_of_the_housing(grinder_modes):
    """Closed form: a rigid rotation of the whole housing about the armature axis (x) by
    1 rad, built from the six rigid-body modes (least squares on the mesh points), turns
    the stator region by 1 rad (1e-6), and a rigid translation does not turn it."""
    from coupling.modal_housing import stator_rotation_row

    data, _ = grinder_modes
    box = grinder.ADDED_MASSES[0]
    psi = stator_rotation_row(data, box["box_min_m"], box["box_max_m"], (0, 0, 0), (1, 0, 0))
    X = data.points
    shapes = data.mode_shapes[:6].reshape(6, -1).T                 # (3 N, 6)
    for field, expected in ((np.cross((1.0, 0, 0), X), 1.0),
                            (np.tile((0.0, 1.0, 0.0), (len(X), 1)), 0.0)):
        c = np.linalg.lstsq(shapes, field.ravel(), rcond=None)[0]
        assert np.abs(shapes @ c - field.ravel()).max() < 1e-8 * np.abs(field).max()
        assert psi[:6] @ c == pytest.approx(expected, abs=1e-6)


def test_coupled_grinder_keeps_its_energy_balance(grinder_modes):
    """Reference: the energy balance T + V - W = E0 (docs/numerics.md, "Energy audit"), with the
    housing's modal energy and its residual-flexibility springs in T + V and the motor
    reaction's work in W. The grinder scene on these modes (10 mm mesh, 20 modes, residual
    flexibility, motor reaction, suspension), 60 ms from switch-on through the first
    impacts: the largest residual stays below 2e-3 of the energy scale (the grounded rotor
    shows 4.8e-4 over its 2 s run; contact and the axial knee are not located inside the
    step, so this is the level of that error, not round-off)."""
    from coupling.run.simulate import simulate
    from coupling.scene.load import load_scene

    data, _ = grinder_modes
    scene = load_scene("grinder")
    scene = dataclasses.replace(scene, solver=dataclasses.replace(scene.solver, t_end_s=0.06),
                                output=dataclasses.replace(scene.output, state_interval_s=0.0))
    result, stats = simulate(scene, modes=data)
    assert stats.status == "ok"
    from coupling.scene.build import build_rotor

    assert any(".res" in n for n in build_rotor(scene, data).dof_names)
    assert np.max(result.signals["bevel_impact_force_N"]) > 10.0
    print(f"energy residual {stats.energy_residual:.3g} of {stats.energy_scale_J:.3g} J")
    assert stats.energy_residual < 2e-3

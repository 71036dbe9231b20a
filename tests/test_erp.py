"""Equivalent radiated power of the housing (coupling/run/erp.py; docs/numerics.md,
"Equivalent radiated power"; docs/validation.md, "Equivalent radiated power").

References: a rigid-body translation v e of a closed surface radiates
ERP = rho c v^2 sum_i A_i (n_i . e)^2; for a box that is the two faces normal to e,
2 A_face rho c v^2 for e along an axis, and 2 rho c v^2 (A_yz e_x^2 + A_xz e_y^2 +
A_xy e_z^2) for any unit e. Parseval for the spectra: a sinusoid on a bin carries
rho c A V^2 / 2 in its lines.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from .test_run_export import box_mesh
from coupling.run import erp
from housing.modes_file import ModesData

RHO_C = erp.RHO_AIR_KG_PER_M3 * erp.C_AIR_M_PER_S
LO, HI = np.array([-0.02, -0.05, -0.08]), np.array([0.22, 0.05, 0.04])
SIZE = HI - LO
FACE_AREAS = np.array([SIZE[1] * SIZE[2], SIZE[0] * SIZE[2], SIZE[0] * SIZE[1]])


def box_surface(n=(3, 2, 4)):
    """Points and triangles of the closed surface of the box [LO, HI], each face cut into
    n_a x n_b squares of two triangles, orientation mixed on purpose (|v_n|^2 does not
    care; outer_surface keeps triangles as they are)."""
    points, tris, index = [], [], {}

    def pid(p):
        key = tuple(np.round(p, 12))
        if key not in index:
            index[key] = len(points)
            points.append(p)
        return index[key]

    for axis in range(3):
        a, b = [k for k in range(3) if k != axis]
        for side in (LO[axis], HI[axis]):
            ua, ub = np.linspace(LO[a], HI[a], n[a] + 1), np.linspace(LO[b], HI[b], n[b] + 1)
            for i in range(n[a]):
                for j in range(n[b]):
                    corner = []
                    for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        p = np.zeros(3)
                        p[axis], p[a], p[b] = side, ua[i + di], ub[j + dj]
                        corner.append(pid(p))
                    tris += [[corner[0], corner[1], corner[2]], [corner[0], corner[3], corner[2]]]
    return np.array(points), np.array(tris, np.int64)


def modes_of(points, cells, cell_type, shapes, n_rigid):
    n = len(shapes)
    return ModesData(
        frequencies_hz=np.zeros(n), modal_masses_kg=np.ones(n), damping_ratios=np.zeros(n),
        seat_names=(), phi_seats=np.zeros((0, 3, n)),
        residual_flexibility_m_per_N=np.zeros((0, 0)), sensor_names=(),
        phi_sensors=np.zeros((0, 3, n)), points=points, cells=cells, cell_type=cell_type,
        mode_shapes=np.asarray(shapes, float), n_rigid_modes=n_rigid, total_mass_kg=1.0)


def translations(points):
    """Three rigid translation 'mode shapes' (unit x, y, z at every point) [m / sqrt(kg)]."""
    return np.stack([np.broadcast_to(e, points.shape) for e in np.eye(3)])


def box_closed_form(e, v):
    e = np.asarray(e, float) / np.linalg.norm(e)
    return 2 * RHO_C * v ** 2 * float(FACE_AREAS @ e ** 2)


@pytest.mark.parametrize("kind", ["triangle", "tetra"])
def test_rigid_translation_of_a_box_radiates_two_faces(kind):
    """A rigid translation v e of a free-free box (its rigid 'modes' = unit translations):
    ERP = 2 A_face rho c v^2 along each axis and 2 rho c v^2 sum_k A_k e_k^2 obliquely, for a
    shell box (all cells surface) and a solid box of tetrahedra (boundary faces extracted),
    within 1e-6 relative (measured at round-off)."""
    if kind == "triangle":
        points, cells = box_surface()
    else:
        points, cells = box_mesh(tuple(LO), tuple(HI), (6, 2, 3))
    rad = erp.radiator(modes_of(points, cells, kind, translations(points), 3))
    assert rad.surface.areas_m2.sum() == pytest.approx(2 * FACE_AREAS.sum(), rel=1e-12)
    v = 0.013                                                     # m/s
    for axis in range(3):
        qdot = v * np.eye(3)[axis]
        assert rad.power(qdot) == pytest.approx(2 * FACE_AREAS[axis] * RHO_C * v ** 2,
                                                rel=1e-6)
    e = np.array([0.3, -0.5, 0.81])
    qdot = v * e / np.linalg.norm(e)
    assert rad.power(qdot) == pytest.approx(box_closed_form(e, v), rel=1e-6)
    assert rad.power(qdot, "elastic") == 0.0                     # all three are rigid


def test_solid_box_faces_point_outward_and_close():
    """Boundary faces of a tetrahedral box: the outward normals close (sum A n = 0) and
    the divergence theorem gives the volume (sum A (n . x) / 3 = V) within 1e-12."""
    points, cells = box_mesh(tuple(LO), tuple(HI), (6, 2, 3))
    s = erp.outer_surface(points, cells, "tetra")
    assert len(s.cells) == 2 * 2 * (6 * 2 + 6 * 3 + 2 * 3)
    np.testing.assert_allclose(s.areas_m2 @ s.normals, 0.0, atol=1e-15)
    volume = float(np.sum(s.areas_m2 * np.einsum("ij,ij->i", s.normals, s.centroids_m)) / 3)
    assert volume == pytest.approx(float(np.prod(SIZE)), rel=1e-12)
    assert np.all(np.einsum("ij,ij->i", s.normals, s.centroids_m - 0.5 * (LO + HI)) > 0)


def test_sinusoidal_translation_spectrum_adds_up_to_the_mean_power():
    """q(t) = X sin(2 pi f0 t) of a rigid x translation, f0 on a bin: its lines add up to
    rho c 2 A_x (2 pi f0 X)^2 / 2 (Parseval with Hann's energy correction) times
    1 + (df / f0)^2 / 3, the Hann side lines' own (f0 +- df)^2 in i omega Q (weights 1, 1/4,
    1/4), within 1e-6; the third-octave band that holds f0 has it all, its cells' density
    integrates back to it, and an efficiency table scales it."""
    points, cells = box_surface()
    rad = erp.radiator(modes_of(points, cells, "triangle", translations(points), 0))
    dt, n, f0, X = 1e-4, 2000, 525.0, 2e-6                 # 0.2 s: df = 5 Hz, 525 on a bin
    t = dt * np.arange(n)
    q = np.zeros((n, 3))
    q[:, 0] = X * np.sin(2 * math.pi * f0 * t)
    expected = RHO_C * 2 * FACE_AREAS[0] * (2 * math.pi * f0 * X) ** 2 / 2
    expected *= 1 + (1 / (n * dt) / f0) ** 2 / 3
    sp = erp.spectrum(rad, t, q)
    assert sp.total_W.sum() == pytest.approx(expected, rel=1e-6)
    assert sp.nyquist_Hz == pytest.approx(5000.0)
    band = int(np.argmin(np.abs(sp.band_centres_Hz - 500.0)))
    assert sp.band_total_W[band] == pytest.approx(expected, rel=1e-6)
    assert sp.band_elastic_W[band] == pytest.approx(expected, rel=1e-6)     # no rigid modes
    # the band's density per cell integrates back to its power
    assert float(sp.band_density_W_per_m2[band] @ rad.surface.areas_m2) == \
        pytest.approx(expected, rel=1e-6)
    half = dataclasses.replace(rad, efficiency=erp.efficiency_table([0, 1e4], [0.5, 0.5]))
    assert erp.spectrum(half, t, q).total_W.sum() == pytest.approx(expected / 2, rel=1e-6)


def test_third_octave_bands_are_the_standard_centres():
    """Base-10 third-octave centres (IEC 61260-1: 10^(n/10) kHz, nominal 20, 25, 31.5, ...,
    5000 Hz) within 1 % of the nominal values, edges at 10^(+-1/20)."""
    c, lo, hi = erp.third_octave_bands(20.0, 5000.0)
    nominal = [20, 25, 31.5, 40, 50, 63, 80, 100, 125, 160, 200, 250, 315, 400, 500, 630, 800,
               1000, 1250, 1600, 2000, 2500, 3150, 4000, 5000]
    np.testing.assert_allclose(c, nominal, rtol=0.01)
    np.testing.assert_allclose(hi[:-1], lo[1:], rtol=1e-12)


# ---------------------------------------------------------------------- the grinder
def independent_projection_sum(points, cells, e):
    """sum_i A_i (n_i . e)^2 over the boundary faces of a tetrahedral mesh, found with a
    dictionary of sorted faces (not numpy's unique) and computed as (projected area)^2 / A
    (A_i (n_i.e)^2 = (A_i |n_i.e|)^2 / A_i; the projection onto the plane normal to e by the
    shoelace formula, the area by Heron's formula): no normal is formed."""
    count = {}
    for tet in np.asarray(cells).tolist():
        for face in ((tet[0], tet[1], tet[2]), (tet[0], tet[1], tet[3]),
                     (tet[0], tet[2], tet[3]), (tet[1], tet[2], tet[3])):
            key = tuple(sorted(face))
            count[key] = count.get(key, 0) + 1
    e = np.asarray(e, float) / np.linalg.norm(e)
    u = np.cross(e, [1.0, 0, 0] if abs(e[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    w = np.cross(e, u)
    total = 0.0
    for key, n in count.items():
        if n != 1:
            continue
        p = np.asarray(points, float)[list(key)]
        la, lb, lc = (np.linalg.norm(p[1] - p[0]), np.linalg.norm(p[2] - p[1]),
                      np.linalg.norm(p[0] - p[2]))
        s = 0.5 * (la + lb + lc)
        area = math.sqrt(max(s * (s - la) * (s - lb) * (s - lc), 0.0))
        x, y = p @ u, p @ w
        projected = 0.5 * abs(x[0] * (y[1] - y[2]) + x[1] * (y[2] - y[0]) + x[2] * (y[0] - y[1]))
        if area > 0:
            total += projected ** 2 / area
    return total


@pytest.fixture(scope="module")
def grinder_modes(tmp_path_factory):
    """The built-in grinder housing's free-free modes on a coarse 20 mm mesh, 8 modes
    (about 5 s): six rigid-body modes from SLEPc, mixtures of translations and rotations."""
    pytest.importorskip("dolfinx")
    from housing.pipeline import compute_modes
    from housing.request import from_housing_spec
    from housing.step_writer import write_named_step
    from meshes import grinder_housing as grinder

    step = write_named_step(tmp_path_factory.mktemp("cad") / "grinder.step",
                            grinder.solid_parts, 3, "grinder-housing")
    req = from_housing_spec({"materials": grinder.MATERIALS,
                             "added_masses": grinder.ADDED_MASSES, "seats": grinder.SEATS,
                             "sensors": grinder.SENSORS, "mesh_size_m": 0.02, "n_modes": 8},
                            step)
    return compute_modes(req)[0]


def test_grinder_rigid_translation_from_its_rigid_modes_matches_the_surface_integral(
        grinder_modes):
    """A rigid translation v e of the free-free grinder housing, built from its six
    computed rigid-body modes (least squares, residual below 1e-6 of e): the modal ERP
    rho c Qdot^T R Qdot equals rho c v^2 sum_i A_i (n_i . e)^2 computed independently
    (another face search, projected areas, no normals) within 1e-6 (the modes are
    SLEPc's to about 1e-8); its elastic part is zero; the boundary closes (sum A n = 0
    within 1e-12 m^2) and encloses the tetrahedra's volume (divergence theorem, 1e-9)."""
    m = grinder_modes
    assert m.cell_type == "tetra" and m.n_rigid_modes == 6
    rad = erp.radiator(m)
    s = rad.surface
    np.testing.assert_allclose(s.areas_m2 @ s.normals, 0.0, atol=1e-12)
    X = np.asarray(m.points, float)[np.asarray(m.cells)]
    tets = np.abs(np.einsum("ij,ij->i", np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]),
                            X[:, 3] - X[:, 0])).sum() / 6
    divergence = float(np.sum(s.areas_m2 * np.einsum("ij,ij->i", s.normals, s.centroids_m)) / 3)
    assert divergence == pytest.approx(tets, rel=1e-9)
    rigid = np.asarray(m.mode_shapes[:6], float).reshape(6, -1).T        # (3N, 6)
    v = 0.02                                                              # m/s
    for e in (np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), np.array([0.6, -0.48, 0.64])):
        target = np.broadcast_to(e, (len(m.points), 3)).ravel()
        c, *_ = np.linalg.lstsq(rigid, target, rcond=None)
        assert np.linalg.norm(rigid @ c - target) < 1e-6 * np.linalg.norm(target)
        qdot = np.zeros(m.n_modes)
        qdot[:6] = v * c
        expected = RHO_C * v ** 2 * independent_projection_sum(m.points, m.cells, e)
        assert rad.power(qdot) == pytest.approx(expected, rel=1e-6)
        assert rad.power(qdot, "elastic") == 0.0


# --------------------------------------------------------------------- run, ParaView
def test_paraview_surface_fields_are_the_elastic_part_and_its_erp_density(tmp_path):
    """run_housing.xdmf carries elastic_displacement_m = sum over the elastic modes of
    q_i phi_i beside the total; run_housing_surface.xdmf, at a stored state t_k, carries
    the normal velocities Phi_n (q_k+1 - q_k-1) / (2 ds) (all modes and elastic) and
    erp_density_W_per_m2 = rho c v_n,elastic^2, within float32 rounding (2^-23 relative
    of the largest)."""
    import meshio

    from .test_run_export import housed_scene_and_modes
    from coupling.run.paraview import export_run
    from coupling.run.simulate import simulate

    scene, modes = housed_scene_and_modes()
    result, _ = simulate(scene, modes=modes)
    k = 120
    t_k = float(result.states["time_s"][k])
    export_run(result, modes, tmp_path, 1e-4, (t_k, t_k))
    names = result.layout["dof_names"]
    rows = [names.index(f"housing.q{i}") for i in range(modes.n_modes)]
    q = result.states["q"][:, rows]
    elastic = np.arange(modes.n_modes) >= modes.n_rigid_modes
    assert modes.n_rigid_modes > 0 and elastic.any()
    with meshio.xdmf.TimeSeriesReader(str(tmp_path / "run_housing.xdmf")) as r:
        r.read_points_cells()
        _, point_data, _ = r.read_data(0)
    u_el = np.tensordot(q[k, elastic], modes.mode_shapes[elastic], axes=(0, 0))
    top = np.abs(u_el).max()
    np.testing.assert_allclose(point_data["elastic_displacement_m"], u_el, rtol=0,
                               atol=2.0 ** -23 * top)
    rad = erp.radiator(modes)
    v = (q[k + 1] - q[k - 1]) / (2 * STATE_DT_OF(result))
    vn_total, vn_el = rad.phi_n @ v, rad.phi_n[:, elastic] @ v[elastic]
    with meshio.xdmf.TimeSeriesReader(str(tmp_path / "run_housing_surface.xdmf")) as r:
        points, cells = r.read_points_cells()
        _, point_data, cell_data = r.read_data(0)
    assert len(cells[0].data) == rad.surface.n_cells
    for name, expected in (("normal_velocity_m_per_s", vn_total),
                           ("elastic_normal_velocity_m_per_s", vn_el),
                           ("erp_density_W_per_m2", RHO_C * vn_el ** 2)):
        got = np.asarray(cell_data[name][0], float).ravel()
        np.testing.assert_allclose(got, expected, rtol=0,
                                   atol=2.0 ** -23 * np.abs(expected).max(), err_msg=name)


def STATE_DT_OF(result):
    return float(np.median(np.diff(result.states["time_s"])))


def test_gears_erp_writes_its_files_with_units_and_refuses_bad_input(tmp_path, capsys):
    """`gears erp RUN -o DIR` on a housed run: erp.png, erp.csv, erp_bands.csv,
    erp_speed.csv, erp.h5, erp_density.xdmf; the bands hold their lines' sum (1e-9), each
    band's density integrates over the surface to its elastic power (1e-6), and
    --radiation-efficiency 0.5 halves every line (1e-12). A folder without result.h5, a
    negative rho and a missing efficiency file exit 2."""
    import csv

    import h5py

    from .test_run_export import housed_scene_and_modes
    from coupling.cli.main import main
    from coupling.run.results import write_h5
    from coupling.run.simulate import simulate
    from housing.modes_file import write_modes

    scene, modes = housed_scene_and_modes()
    result, _ = simulate(scene, modes=modes)
    run = tmp_path / "run"
    run.mkdir()
    write_modes(run / "housing-modes.h5", modes)
    write_h5(dataclasses.replace(result, meta={**result.meta, "modes_file": "housing-modes.h5"}),
             run / "result.h5")
    assert main(["erp", str(run), "-o", str(tmp_path / "a")]) == 0
    assert main(["erp", str(run), "-o", str(tmp_path / "b"), "--radiation-efficiency",
                 "0.5", "--density-at-hz", "1000"]) == 0
    a, b = tmp_path / "a", tmp_path / "b"
    for name in ("erp.png", "erp.csv", "erp_bands.csv", "erp_speed.csv", "erp.h5",
                 "erp_density.xdmf", "erp_density.h5"):
        assert (a / name).is_file(), name
    rows = list(csv.DictReader(open(a / "erp.csv")))
    assert "erp_elastic_dB_re_1e-12_W" in rows[0]
    with h5py.File(a / "erp.h5") as f, h5py.File(b / "erp.h5") as g:
        fq, lines = f["frequency_Hz"][()], f["erp_elastic_W"][()]
        lo, hi = f["bands/lower_Hz"][()], f["bands/upper_Hz"][()]
        bands = f["bands/erp_elastic_W"][()]
        for j in range(len(bands)):
            assert bands[j] == pytest.approx(lines[(fq >= lo[j]) & (fq < hi[j])].sum(),
                                             rel=1e-9, abs=1e-30)
        area = f["surface/areas_m2"][()]
        dens = f["bands/erp_density_elastic_W_per_m2"][()]
        np.testing.assert_allclose(dens @ area, bands, rtol=1e-6, atol=1e-30)
        np.testing.assert_allclose(g["erp_total_W"][()], 0.5 * f["erp_total_W"][()],
                                   rtol=1e-12, atol=1e-300)
        assert f.attrs["nyquist_Hz"] == pytest.approx(0.5 / 1e-4)
    capsys.readouterr()
    assert main(["erp", str(tmp_path / "nothing")]) == 2
    assert main(["erp", str(run), "--rho", "-1"]) == 2
    assert main(["erp", str(run), "--radiation-efficiency", str(tmp_path / "no.csv")]) == 2
    assert "no such file" in capsys.readouterr().err

"""The rotor coupled to a modal housing, condensed (monolithic) strategy.

Every housing here is synthetic (a ModesData built in the test: no FEniCSx, no modes file):
a rigid block's six rigid-body modes, plus elastic modes given by hand.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg

from coupling.modal_housing import housing_block, housing_energy
from coupling.run.simulate import simulate
from coupling.scene.load import load_scene
from housing.modes_file import ModesData
from rotor.elements import Bearing, Disk
from rotor.integrators import NewmarkStepper, integrate
from rotor.model import assemble
from rotor.shaft import Shaft


def block_modes(mass, seats: dict, sensors: dict = None, radius=0.1, center=(0.08, 0, 0),
                elastic=(), damping=0.0) -> ModesData:
    """Mass-normalised modes of a rigid block of ``mass`` [kg] and gyration radius
    ``radius`` [m] about ``center``: three translations and three rotations (w = 0),
    then ``elastic`` modes, each (frequency [Hz], {point name: (3,) shape [m/sqrt(kg)]})."""
    sensors = sensors or {}
    # A ring of mesh points about the x axis where the grinder's stator is (x = 0.035 to
    # 0.085 m), for the motor reaction's stator rotation row.
    ring = {f"ring{j}": (0.06, 0.03 * np.cos(a), 0.03 * np.sin(a))
            for j, a in enumerate(np.linspace(0, 2 * np.pi, 8, endpoint=False))}
    points = {**seats, **sensors, **ring}
    c = np.asarray(center, float)
    inertia = mass * radius ** 2
    n = 6 + len(elastic)
    shape = {p: np.zeros((3, n)) for p in points}
    for p, x in points.items():
        r = np.asarray(x, float) - c
        for k in range(3):
            e = np.eye(3)[k]
            shape[p][:, k] = e / np.sqrt(mass)
            shape[p][:, 3 + k] = np.cross(e, r) / np.sqrt(inertia)
        for j, (_, phi) in enumerate(elastic):
            shape[p][:, 6 + j] = phi.get(p, np.zeros(3))
    freqs = np.array([0.0] * 6 + [f for f, _ in elastic])
    seat_names, sensor_names = tuple(seats), tuple(sensors)
    return ModesData(
        frequencies_hz=freqs, modal_masses_kg=np.ones(n), damping_ratios=np.full(n, damping),
        seat_names=seat_names, phi_seats=np.array([shape[s] for s in seat_names]),
        residual_flexibility_m_per_N=np.zeros((3 * len(seats), 3 * len(seats))),
        sensor_names=sensor_names,
        phi_sensors=np.array([shape[s] for s in sensor_names]).reshape(len(sensors), 3, n),
        points=np.array([ring[p] for p in ring]), cells=np.zeros((0, 4), int),
        cell_type="tetra", mode_shapes=np.array([shape[p].T for p in ring]).transpose(1, 0, 2),
        n_rigid_modes=6, total_mass_kg=mass)


def grinder_housing(mass, elastic_hz=2.0e4, radius=0.1):
    """The grinder scene's seats and sensor on a rigid block of ``mass`` [kg], plus one very
    stiff elastic mode moving every seat laterally."""
    scene = load_scene("grinder")
    seats = {s.name: s.center_m for s in scene.housing.seats}
    sensors = {s.name: s.position_m for s in scene.housing.sensors}
    shape = {name: np.array([0.0, 1.0, 0.5]) / np.sqrt(mass) for name in seats}
    shape.update({name: np.array([0.0, 0.5, 1.0]) / np.sqrt(mass) for name in sensors})
    return scene, block_modes(mass, seats, sensors, radius, elastic=[(elastic_hz, shape)])


def short(scene, t_end):
    return dataclasses.replace(scene, solver=dataclasses.replace(scene.solver, t_end_s=t_end),
                               output=dataclasses.replace(scene.output, sample_interval_s=0.0))


# ------------------------------------------------------------------ 1. rigid housing
def test_heavy_rigid_housing_matches_grounded_bearings():
    """Reference: the grinder-rigid run (grounded bearings), 30 ms from rest, through the
    first impacts. A block of mass m_h moves its seats by about (m_rotor / m_h) times the
    rotor's motion, so the differences scale like 1 / m_h: checked at 1e6 and 1e7 kg.
    Bound: at m_h = 1e6 kg the gear's S and the bearing forces differ by less than 1e-4 of
    their peaks (observed 5.2e-6), and by 10x less at 1e7 kg (observed 5.2e-7)."""
    t_end = 0.03
    grounded, _ = simulate(short(load_scene("grinder-rigid"), t_end))
    diffs = []
    for mass in (1e6, 1e7):
        scene, modes = grinder_housing(mass)
        coupled, stats = simulate(short(scene, t_end), modes=modes)
        assert stats.status == "ok"
        assert np.array_equal(coupled.t, grounded.t)
        keys = ["bevel_S_m", "bevel_impact_force_N"] + [
            k for k in grounded.signals if k.startswith("bearing_") and k.endswith("_N")]
        worst = 0.0
        for k in keys:
            ref = grounded.signals[k]
            peak = np.max(np.abs(ref))
            if peak == 0.0:                       # no such force (a needle's axial)
                assert not np.any(coupled.signals[k]), k
                continue
            worst = max(worst, np.max(np.abs(coupled.signals[k] - ref)) / peak)
        diffs.append(worst)
        print(f"m_h = {mass:g} kg: largest difference / peak = {worst:.3g}")
        assert np.max(np.abs(grounded.signals["bevel_impact_force_N"])) > 10.0  # impacts
        for d in "xyz":
            assert f"housing_accelerometer_accel_{d}_m_per_s2" in coupled.signals
    assert diffs[0] < 1e-4, diffs
    assert diffs[1] < 0.3 * diffs[0], diffs          # ~1 / m_h


# ------------------------------------------------------------- 2. two-DOF closed form
def _disk_on_housing(m_r, k_b, k_1, m_h, k_h, direction):
    """A disk of mass m_r at the end of a massless shaft, on one bearing (radial k_b,
    axial k_1) to a housing of one elastic mode: mass m_h moving along ``direction``
    with stiffness k_h. Returns the assembled model."""
    shaft = Shaft("s", length=0.1, d_outer=0.01, E=2e11, G=8e10, rho=0.0, beam_elements=1)
    w_h = np.sqrt(k_h / m_h)
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    modes = ModesData(
        frequencies_hz=np.array([w_h / (2 * np.pi)]), modal_masses_kg=np.ones(1),
        damping_ratios=np.zeros(1), seat_names=("seat",),
        phi_seats=(d / np.sqrt(m_h)).reshape(1, 3, 1),
        residual_flexibility_m_per_N=np.zeros((3, 3)),
        sensor_names=(), phi_sensors=np.zeros((0, 3, 1)), points=np.zeros((0, 3)),
        cells=np.zeros((0, 4), int), cell_type="tetra", mode_shapes=np.zeros((1, 0, 3)),
        n_rigid_modes=0, total_mass_kg=m_h)
    elements = [Disk("d", "s", 0.0, m_r, Ip=1e-4, Id=1e-4),
                Bearing("b", "s", 0.0, k_r=k_b, k1=k_1, seat="seat")]
    return assemble([shaft], elements, block=housing_block(modes))


def test_disk_on_one_mode_housing_has_the_two_dof_frequencies():
    """Reference: closed form. Along the housing mode's direction d (lateral), disk m_r and
    housing m_h joined by k_b, housing on k_h:
        m_r m_h L^2 - (m_r (k_b + k_h) + m_h k_b) L + k_b k_h = 0,   L = w^2;
    across d, the disk alone on k_b (L = k_b / m_r); axially, on k_1 (L = k_1 / m_r). The
    massless shaft's end follows rigidly and adds nothing. Tolerance: 1e-9 relative."""
    m_r, k_b, k_1, m_h, k_h = 0.3, 1.0e7, 2.0e6, 1.5, 4.0e7
    model = _disk_on_housing(m_r, k_b, k_1, m_h, k_h, direction=(0.0, 0.6, 0.8))
    assert model.dof_names[-1] == "housing.q0"
    a, b, c = m_r * m_h, -(m_r * (k_b + k_h) + m_h * k_b), k_b * k_h
    disc = np.sqrt(b * b - 4 * a * c)
    expected = np.sort([(-b - disc) / (2 * a), (-b + disc) / (2 * a), k_b / m_r, k_1 / m_r])
    lam = scipy.linalg.eigvals(model.K, model.M)
    lam = np.real(lam[np.isfinite(lam)])
    scale = np.max(expected)
    physical = np.sort(lam[(lam > 1e-6 * scale) & (lam < 1e3 * scale)])
    assert len(physical) == 4, physical
    np.testing.assert_allclose(physical, expected, rtol=1e-9)


# --------------------------------------------- 3. action = reaction, and energy balance
def _free_rotor(damping=0.0, knee=True):
    """Two disks on a shaft in two bearings (the rear one with the bilinear axial law,
    knee at 2 um, unless ``knee`` is False) seated in a 2 kg block with two elastic modes."""
    shaft = Shaft("a", length=0.15, d_outer=0.01, E=2.06e11, G=7.9e10, rho=7850.0,
                  beam_elements=4)
    seats = {"rear": (0.0, 0.0, 0.0), "front": (0.15, 0.0, 0.0)}
    elastic = [(900.0, {"rear": np.array([0.1, 0.4, -0.2]), "front": np.array([0.0, -0.3, 0.5])}),
               (2500.0, {"rear": np.array([0.3, 0.0, 0.6]), "front": np.array([0.2, 0.5, 0.1])})]
    modes = block_modes(2.0, seats, radius=0.05, center=(0.07, 0.0, 0.02), elastic=elastic,
                        damping=damping)
    bearings = [Bearing("rear", "a", 0.0, k_r=1e7, k1=2e5, k2=2e7 if knee else None,
                        a=2e-6 if knee else None, seat="rear"),
                Bearing("front", "a", 0.15, k_r=1.5e7, k1=1.5e7, seat="front")]
    elements = [Disk("core", "a", 0.06, 0.3, 6e-5, 9e-5), Disk("end", "a", 0.12, 0.05, 1e-5, 1e-5),
                *bearings]
    return assemble([shaft], elements, block=housing_block(modes)), bearings, modes


def test_bearing_forces_on_seat_and_shaft_are_equal_and_opposite():
    """Reference: Newton's third law, through virtual work. At a random state, in both
    branches of the bilinear axial law, the force each bearing puts on its seat (solved
    from the modal forces Phi^T F) equals minus the force on the shaft; and a common
    translation of shaft point and seat does no work. Tolerance: 1e-10 of the force."""
    model, bearings, modes = _free_rotor(damping=0.0)
    lay = model.layout
    rng = np.random.default_rng(6)
    hq = lay.extra_indices
    seat_index = {s: i for i, s in enumerate(modes.seat_names)}
    for scale in (1e-7, 1e-4):         # inside and beyond the knee (a = 2 um)
        q, v = scale * rng.standard_normal(lay.n), 1e-3 * rng.standard_normal(lay.n)
        for b in bearings:
            K, C = np.zeros((lay.n, lay.n)), np.zeros((lay.n, lay.n))
            b.add_linear(lay, np.zeros_like(K), C, K)
            f = -(K @ q) - C @ v
            nl = b.nonlinear(lay)
            if nl is not None:
                f_n = np.zeros(lay.n)
                nl.evaluate(0.0, q, v, f, f_n)
                f += f_n
            node = lay.beam_node("a", b.s)
            frame = lay.shafts["a"].frame
            f_shaft = frame.T @ f[[lay.beam_dof("a", node, k) for k in range(3)]]
            phi = modes.phi_seats[seat_index[b.seat]]                  # (3, n_modes)
            f_seat = np.linalg.lstsq(phi.T, f[hq], rcond=None)[0]
            assert np.allclose(phi.T @ f_seat, f[hq], rtol=0, atol=1e-10 * np.abs(f).max())
            assert np.linalg.norm(f_shaft) > 0
            np.testing.assert_allclose(f_seat, -f_shaft, rtol=0,
                                       atol=1e-10 * np.linalg.norm(f_shaft))
            # A common virtual translation of shaft point and seat: no work.
            delta = rng.standard_normal(3)
            dq = np.zeros(lay.n)
            for k in range(3):
                dq[lay.beam_dof("a", node, k)] = frame[k] @ delta
            dq[hq] = np.linalg.lstsq(phi, delta, rcond=None)[0]
            assert abs(f @ dq) < 1e-10 * np.abs(f).max() * np.abs(dq).max()


@pytest.mark.parametrize("knee", [False, True], ids=["linear", "bilinear"])
def test_undamped_coupled_free_vibration_keeps_its_energy(knee):
    """Reference: energy conservation. Undamped rotor and housing (2 kg block, two elastic
    modes), started with lateral and axial shaft velocities, 20 ms at dt = 2 us.
    Bounds on |E - E0 - W| / E, E including the housing's modal energy:
    - linear bearings: 1e-10 (average acceleration conserves a linear system's energy;
      observed ~7e-12);
    - with the rear bearing's bilinear axial law, crossed many times: 2e-3 (observed
      5.2e-4, halving with dt: the knee is not located inside the step; the same rotor
      on grounded bearings gives 2.7e-4).
    The housing takes up part of the energy, and the housing's rows of the equation of
    motion are in balance at every accepted step (1e-9 of their force terms; the Newmark
    convergence test does not look at them, see the report)."""
    model, bearings, modes = _free_rotor(damping=0.0, knee=knee)
    assert not model.C.any()
    lay = model.layout
    q0, v0 = np.zeros(lay.n), np.zeros(lay.n)
    v0 += (0.05 * lay.translation_row("a", 0.06, (0, 1, 0))
           + 0.02 * lay.translation_row("a", 0.12, (0, 0, 1))
           + 0.05 * lay.translation_row("a", 0.06, (1, 0, 0)))
    hq = lay.extra_indices
    share, worst, over = [0.0], [0.0], [0.0]
    wa = bearings[0].rows(lay)[0]

    def check(s, info):
        over[0] = max(over[0], abs(wa @ s.q) / 2e-6)
        E = 0.5 * s.v @ (model.M @ s.v) + model.potential(s.q)
        share[0] = max(share[0], housing_energy(modes, model, s.q, s.v) / E)
        f_c, f_n, _ = model.forces(s.t, s.q, s.v)
        terms = [model.M @ s.a, model.K @ s.q, f_c]
        r = f_c + f_n - terms[0] - terms[1]
        scale = max(np.abs(x[hq]).max() for x in terms)
        if scale > 0:
            worst[0] = max(worst[0], np.abs(r[hq]).max() / scale)

    stats = integrate(model, NewmarkStepper(model, rtol=1e-10), 0.02, 2e-6, q0, v0,
                      on_step=check)
    assert stats.status == "ok"
    print(f"energy residual {stats.energy_residual:.3g}, housing share up to {share[0]:.3g}, "
          f"housing rows {worst[0]:.3g}, |e_axial| / 2 um up to {over[0]:.3g}")
    assert over[0] > 1.5               # the rear bearing's axial e goes beyond 2 um
    assert stats.energy_residual < (2e-3 if knee else 1e-10), stats.energy_residual
    assert 1e-3 < share[0] < 1.0, share[0]
    assert worst[0] < 1e-9, worst[0]


# ------------------------------------------------------- 4. the run with a modes file
def test_housed_scene_runs_from_its_cached_modes_without_fenicsx(tmp_path):
    """`run_scene` on the grinder scene, 5 ms, with a current modes file next to the output
    (a synthetic one carrying the scene's provenance): FEniCSx and gmsh stay unimported,
    the sensor accelerations, the summary's housing figure and the housing plots (time
    history, zoom, spectrum) are written. With another
    damping ratio the file is stale: the run says why and asks for FEniCSx."""
    import json

    from coupling.housing_source import modes_request
    from coupling.run.simulate import MODES_FILE
    from housing.modes_file import write_modes
    from housing.request import request_provenance

    from .isolation import run_without_fenicsx

    scene, modes = grinder_housing(1e6)
    provenance = json.loads(json.dumps(request_provenance(modes_request(scene, tmp_path)),
                                       sort_keys=True))   # also writes the built-in STEP
    write_modes(tmp_path / MODES_FILE, dataclasses.replace(modes, provenance=provenance))
    done = run_without_fenicsx(f"""
        import dataclasses, warnings
        import h5py
        from coupling.scene.load import load_scene
        from coupling.run.simulate import run_scene
        from coupling.errors import GearsInputError
        warnings.simplefilter("ignore")
        s = load_scene('grinder')
        s = dataclasses.replace(s, solver=dataclasses.replace(s.solver, t_end_s=0.005))
        out = run_scene(s, {str(tmp_path)!r}, plots=True)
        print('steps', out.summary['steps'], 'accel', out.summary['max_housing_accel_mps2'])
        print('plots', sorted(p.name for p in out.files if p.name.startswith('housing_')))
        with h5py.File(out.files[0]) as f:
            print('signal', 'housing_accelerometer_accel_y_m_per_s2' in f, f.attrs['coupling'])
        h = dataclasses.replace(s.housing, modal_damping_ratio=0.05)
        try:
            run_scene(dataclasses.replace(s, housing=h), {str(tmp_path)!r}, plots=False)
        except GearsInputError as exc:
            print('refused:', exc)
    """)
    assert done.returncode == 0, done.stderr
    assert "steps 500 accel" in done.stdout
    assert "signal True condensed" in done.stdout
    assert ("plots ['housing_accelerometer_accel.png', 'housing_accelerometer_accel_zoom.png', "
            "'housing_accelerometer_spectrum.png']") in done.stdout
    assert "it was made with other damping_ratio" in done.stderr
    assert "refused: the housing modes need FEniCSx" in done.stdout

"""What the benchmark's parts share: timing by the median of repeated runs, a scene cut to a
short window, and a synthetic housing for the quick form and the scaling runs.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np


def _median_run(fn, repeats: int):
    """fn() -> (value, extra) timed ``repeats`` times after one warm-up; the median value and
    the extra of the median run."""
    fn()
    out = sorted((fn() for _ in range(max(1, repeats))), key=lambda x: x[0])
    return out[len(out) // 2]


def _short(scene, t_end, dt=None, **output):
    solver = dataclasses.replace(scene.solver, t_end_s=t_end, **({"dt_s": dt} if dt else {}))
    return dataclasses.replace(scene, solver=solver,
                               output=dataclasses.replace(scene.output, **output))


# ----------------------------------------------------------------- synthetic housings
def synthetic_housing(scene, n_modes: int, mass: float = 0.75, seed: int = 0):
    """A ModesData for ``scene``'s seats and sensors: a rigid block of ``mass`` [kg] (six
    rigid-body modes) and n_modes - 6 elastic modes from 700 Hz up, with random seat and
    sensor shapes of the block's scale; a ring of mesh points where the stator is."""
    from housing.modes_file import ModesData

    rng = np.random.default_rng(seed)
    seats = {s.name: np.asarray(s.center_m, float) for s in scene.housing.seats}
    sensors = {s.name: np.asarray(s.position_m, float) for s in scene.housing.sensors}
    ring = {f"ring{j}": np.array([0.06, 0.03 * math.cos(a), 0.03 * math.sin(a)])
            for j, a in enumerate(np.linspace(0, 2 * math.pi, 8, endpoint=False))}
    points = {**seats, **sensors, **ring}
    c, inertia = np.array([0.08, 0.0, 0.0]), mass * 0.05 ** 2
    n = max(int(n_modes), 6)
    shape = {}
    for p, x in points.items():
        phi = np.zeros((3, n))
        for k in range(3):
            e = np.eye(3)[k]
            phi[:, k] = e / math.sqrt(mass)
            phi[:, 3 + k] = np.cross(e, x - c) / math.sqrt(inertia)
        phi[:, 6:] = rng.standard_normal((3, n - 6)) / math.sqrt(mass)
        shape[p] = phi
    freqs = np.concatenate([np.zeros(6), 700.0 + 25.0 * np.arange(n - 6)])
    names = tuple(seats)
    return ModesData(
        frequencies_hz=freqs, modal_masses_kg=np.ones(n), damping_ratios=np.full(n, 0.02),
        seat_names=names, phi_seats=np.array([shape[s] for s in names]),
        residual_flexibility_m_per_N=np.zeros((3 * len(names), 3 * len(names))),
        sensor_names=tuple(sensors),
        phi_sensors=np.array([shape[s] for s in sensors]).reshape(len(sensors), 3, n),
        points=np.array(list(ring.values())), cells=np.zeros((0, 4), int), cell_type="tetra",
        mode_shapes=np.array([shape[p].T for p in ring]).transpose(1, 0, 2),
        n_rigid_modes=6, total_mass_kg=mass)

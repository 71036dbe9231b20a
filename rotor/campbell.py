"""The Campbell diagram: natural frequencies of the linearised model against speed.

The rotor model (rotor.model.RotorModel) is linearised about steady running at a reference
shaft's speed Omega [rad/s] (docs/numerics.md, "Campbell diagram"):

    M q'' + (C + sum_s Omega_s G_s) q' + (K + K_mesh) q = 0,

Omega_s = r_s Omega the speed of shaft s (r_s from the gear pairs' teeth, signed by their
meshing sense), G_s its gyroscopic matrix per unit spin (force -Omega_s G_s q'), K_mesh the
loaded forward flank's rank-one stiffness k u w^T of every gear mesh ('contact') or nothing
('open'). The bearings enter through their linear K and C (a bilinear axial law at its
inner stiffness k1). The quadratic eigenproblem is solved in its first-order form

    [[I, 0], [0, M]] z' = [[0, I], [-K, -C]] z,   z = (q, q'),

a generalised problem, so that massless DOFs (a housing seat's static correction) give
infinite eigenvalues and are dropped. Each eigenvalue lambda with Im(lambda) > 0 is a
mode: damped natural frequency |Im lambda| / 2 pi [Hz], damping ratio -Re lambda / |lambda|.
Non-oscillating roots (rigid-body rotation, overdamped ones) are dropped.

Whirl: a lateral mode whirls forward when the orbit of its shaft nodes (the two lateral
translations, and the tilt, as complex amplitudes) turns the way its shaft spins, backward
otherwise; a mode whose kinetic energy (diagonal-mass estimate) is mostly torsional, axial
or in the housing is tagged so. Modes are followed from one speed to the next by their
modal assurance criterion (MAC). Pure numpy/scipy: nothing of the coupling layer.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np
import scipy.linalg
from scipy.optimize import linear_sum_assignment

from .elements import Gyroscopic
from .model import RotorModel

log = logging.getLogger(__name__)

#: Whirl tags and their integer codes (modes.h5 ``whirl_code``).
WHIRL = ("forward", "backward", "torsional", "axial", "housing")
WHIRL_CODE = {name: i for i, name in enumerate(WHIRL)}

#: Roots below this frequency (or 1e-9 of the largest root) are rigid-body motions (the
#: free torsional rotation) at round-off size [Hz].
RIGID_HZ = 1e-2


@dataclass(frozen=True)
class Linearised:
    """The linearised model at unit reference speed.

    M, C, K : (n, n) [kg, N s/m, N/m and their rotational forms], K including K_mesh;
    gyroscopic : tuple of (shaft, ratio r_s, G_s per unit spin [kg m^2]);
    ratios : dict shaft -> r_s = Omega_s / Omega (signed);
    group : (n,) DOF group per DOF: 'lateral', 'axial', 'torsional', 'housing';
    pairs : per shaft, (index a, index b, sign) lateral DOF pairs whose complex amplitudes
        (a, b) describe the node's orbit in the shaft's frame (e2, e3), translations
        (v, w) and tilts (theta_z, -theta_y) (sign -1 on b for the tilt).
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    gyroscopic: tuple
    ratios: dict
    group: np.ndarray
    pairs: dict
    reference: str
    mesh: str

    @property
    def n(self) -> int:
        return self.M.shape[0]

    def damping(self, omega: float) -> np.ndarray:
        """C + sum_s Omega_s G_s at reference speed ``omega`` [rad/s]."""
        C = self.C.copy()
        for _, ratio, G in self.gyroscopic:
            C += (ratio * omega) * G
        return C


def gear_impacts(model: RotorModel) -> list:
    """The model's gear mesh elements (rotor.gear.GearImpact)."""
    return [e for e in model.nonlinear if hasattr(e, "pair") and hasattr(e, "force_rows")]


def speed_ratios(model: RotorModel, reference: str) -> dict:
    """Omega_s / Omega_reference of every shaft, through the gear pairs: |r| the teeth
    ratio, its sign from the meshing sense (the torsional constraint w_S . q = 0 of the
    mesh). A shaft no gear pair connects to the reference turns at the reference speed."""
    lay = model.layout
    if reference not in lay.shafts:
        raise ValueError(f"reference shaft {reference!r}: not a shaft of the model "
                         f"({', '.join(lay.shafts)})")
    links = []
    for g in gear_impacts(model):
        p, q = g.pair.pinion_shaft, g.pair.gear_shaft
        if p == q:
            continue
        c_p = g.w_S[lay.shaft_torsion_indices(p)].sum()
        c_g = -g.w_S[lay.shaft_torsion_indices(q)].sum()
        sign = 1.0 if c_p * c_g > 0 else -1.0
        # theta_g = (c_p / c_g) theta_p; |c_p / c_g| = r_p / r_g = z_p / z_g
        links.append((p, q, sign * g.pair.pinion_teeth / g.pair.gear_teeth))
    ratios = {reference: 1.0}
    todo = [reference]
    while todo:
        s = todo.pop()
        for p, q, r in links:
            if p == s and q not in ratios:
                ratios[q] = ratios[s] * r
                todo.append(q)
            elif q == s and p not in ratios:
                ratios[p] = ratios[s] / r
                todo.append(p)
    for name in lay.shafts:
        if name not in ratios:
            log.info("shaft %s: no gear pair links it to %s; it turns at the reference "
                     "speed", name, reference)
            ratios[name] = 1.0
    return ratios


def _groups(model: RotorModel):
    lay = model.layout
    group = np.empty(lay.n, dtype=object)
    pairs: dict = {}
    for i, name in enumerate(lay.names):
        if i >= lay.extra0:
            group[i] = "housing"
        elif name.endswith(".theta_x"):
            group[i] = "torsional"
        elif name.endswith(".u"):
            group[i] = "axial"
        else:
            group[i] = "lateral"
    if not lay.torsion_only:
        for shaft, d in lay.dofs.items():
            rows = []
            for node in range(len(d.beam_x)):
                dof = lambda k: lay.beam_dof(shaft, node, k)     # noqa: E731
                rows.append((dof(1), dof(2), 1.0))     # v, w along e2, e3
                rows.append((dof(4), dof(3), -1.0))    # tilt: the axis tip (theta_z, -theta_y)
            pairs[shaft] = rows
    return group, pairs


def linearise(model: RotorModel, reference: str, mesh: str = "contact",
              gyroscopic: Optional[dict] = None, damped: bool = True) -> Linearised:
    """The linear system about steady running, per unit reference speed.

    ``mesh``: 'contact' (every gear mesh's forward flank loaded: K += k u w^T with u its
    force row, w its penetration row) or 'open' (no mesh stiffness). ``gyroscopic``: shaft
    -> G per unit spin; by default the model's Gyroscopic elements (the shafts with
    ``gyroscopic`` on). ``damped=False`` sets C = 0 (the undamped modes).
    """
    if mesh not in ("contact", "open"):
        raise ValueError(f"mesh: 'contact' or 'open', got {mesh!r}")
    K = model.K.copy()
    if mesh == "contact":
        for g in gear_impacts(model):
            K += g.k * np.outer(g.force_rows[0], g.pen_rows[0])
    ratios = speed_ratios(model, reference)
    if gyroscopic is None:
        gyroscopic = {e.name[len("gyroscopic_"):]: e.G for e in model.nonlinear
                      if isinstance(e, Gyroscopic)}
    gyro = tuple((s, ratios[s], np.asarray(G, float)) for s, G in gyroscopic.items())
    group, pairs = _groups(model)
    C = model.C.copy() if damped else np.zeros_like(model.C)
    return Linearised(model.M.copy(), C, K, gyro, ratios, group, pairs, reference, mesh)


@dataclass
class Modes:
    """The modes at one speed, by increasing frequency.

    frequency_hz : (m,) damped natural frequencies [Hz]; damping_ratio : (m,) [-];
    shapes : (n, m) complex displacement shapes (unit norm, largest entry real);
    whirl : (m,) tags of WHIRL; whirl_index : (m,) in [-1, 1], +1 a circular forward orbit.
    """

    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    shapes: np.ndarray
    whirl: np.ndarray
    whirl_index: np.ndarray


def modes_at(system: Linearised, omega: float) -> Modes:
    """The oscillating modes of ``system`` at reference speed ``omega`` [rad/s]."""
    n = system.n
    Z, I = np.zeros((n, n)), np.eye(n)
    A = np.block([[Z, I], [-system.K, -system.damping(omega)]])
    B = np.block([[I, Z], [Z, system.M]])
    lam, vec = scipy.linalg.eig(A, B)
    finite = np.isfinite(lam)
    # rigid-body roots come out at round-off size, which grows with the stiffest element
    floor = max(2 * np.pi * RIGID_HZ, 1e-9 * np.abs(lam[finite]).max(initial=0.0))
    keep = finite & (lam.imag > floor)
    lam, vec = lam[keep], vec[:n, keep]
    order = np.argsort(lam.imag)
    lam, vec = lam[order], vec[:, order]
    norms = np.linalg.norm(vec, axis=0)
    vec = vec / np.where(norms > 0, norms, 1.0)
    big = np.argmax(np.abs(vec), axis=0)
    phase = vec[big, np.arange(vec.shape[1])]
    vec = vec * (np.abs(phase) / np.where(phase != 0, phase, 1.0))
    whirl, index = classify(system, vec)
    return Modes(lam.imag / (2 * np.pi), -lam.real / np.abs(lam), vec, whirl, index)


def classify(system: Linearised, shapes: np.ndarray):
    """(whirl tags, whirl indices) of complex shapes (n, m): the dominant DOF group by the
    kinetic energy |x_i|^2 M_ii (a massless DOF counts for nothing), and for a lateral one
    the sign of sum 2 Im(a conj(b)) M_aa sign(r_s) over the shafts' node orbits (a, b),
    normalised by sum (|a|^2 + |b|^2) M_aa."""
    m = np.clip(np.diag(system.M), 0.0, None)
    energy = np.abs(shapes) ** 2 * m[:, None]
    tags, index = [], np.zeros(shapes.shape[1])
    groups = ("lateral", "axial", "torsional", "housing")
    per_group = np.array([energy[system.group == g].sum(axis=0) for g in groups])
    for j in range(shapes.shape[1]):
        num = den = 0.0
        for shaft, rows in system.pairs.items():
            spin = np.sign(system.ratios.get(shaft, 1.0)) or 1.0
            for a, b, sb in rows:
                xa, xb = shapes[a, j], sb * shapes[b, j]
                num += 2.0 * m[a] * spin * (xa * np.conj(xb)).imag
                den += m[a] * (abs(xa) ** 2 + abs(xb) ** 2)
        index[j] = num / den if den > 0 else 0.0
        dominant = groups[int(np.argmax(per_group[:, j]))]
        if dominant == "lateral":
            dominant = "forward" if index[j] >= 0 else "backward"
        tags.append(dominant)
    return np.array(tags, dtype=object), index


def mac(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Modal assurance criterion |a_i^H b_j|^2 / (|a_i|^2 |b_j|^2) of columns a_i, b_j."""
    num = np.abs(a.conj().T @ b) ** 2
    den = np.outer(np.sum(np.abs(a) ** 2, axis=0), np.sum(np.abs(b) ** 2, axis=0))
    return num / np.where(den > 0, den, 1.0)


@dataclass
class Campbell:
    """Tracked modes over the speeds.

    speeds : (N,) reference speed [rad/s]; frequency_hz, damping_ratio, whirl_index :
    (N, m); whirl : (N, m) tags; shapes : (N, n, m) complex; mac : (N, m) the MAC of each
    tracked mode with itself at the previous speed (1 at the first).
    """

    speeds: np.ndarray
    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    whirl: np.ndarray
    whirl_index: np.ndarray
    shapes: np.ndarray
    mac: np.ndarray
    ratios: dict = field(default_factory=dict)


def campbell(system: Linearised, speeds, n_modes: int,
             progress: Optional[Callable[[int, int], None]] = None) -> Campbell:
    """The lowest ``n_modes`` modes at the first speed, followed over ``speeds`` [rad/s]:
    at each speed every mode takes the candidate (among the lowest 2 n_modes + 4) of
    largest MAC with its shape at the previous speed, one each (an assignment; a small
    frequency-distance term breaks ties between degenerate modes). At zero speed the
    orbit of a degenerate pair is arbitrary: its whirl tag is taken from the next speed.
    ``progress(i, N)`` is called after each speed."""
    speeds = np.asarray(speeds, float)
    N = len(speeds)
    first = modes_at(system, speeds[0])
    m = min(n_modes, len(first.frequency_hz))
    if m == 0:
        raise ValueError("the linearised system has no oscillating mode")
    n = system.n
    out = Campbell(speeds, np.zeros((N, m)), np.zeros((N, m)), np.empty((N, m), object),
                   np.zeros((N, m)), np.zeros((N, n, m), complex), np.ones((N, m)),
                   dict(system.ratios))
    prev = None
    for i, omega in enumerate(speeds):
        md = first if i == 0 else modes_at(system, omega)
        if prev is None:
            pick = np.arange(m)
        else:
            c = min(len(md.frequency_hz), 2 * m + 4)
            if c < m:
                raise ValueError(f"at {omega:g} rad/s only {c} oscillating modes remain "
                                 f"of the {m} followed")
            M_ = mac(prev, md.shapes[:, :c])
            f_prev = out.frequency_hz[i - 1]
            df = np.abs(f_prev[:, None] - md.frequency_hz[None, :c]) / np.maximum(
                f_prev[:, None], 1e-12)
            rows, pick = linear_sum_assignment(-(M_ - 1e-3 * df))
            pick = pick[np.argsort(rows)]
            out.mac[i] = M_[np.arange(m), pick]
        out.frequency_hz[i] = md.frequency_hz[pick]
        out.damping_ratio[i] = md.damping_ratio[pick]
        out.whirl[i] = md.whirl[pick]
        out.whirl_index[i] = md.whirl_index[pick]
        out.shapes[i] = md.shapes[:, pick]
        prev = out.shapes[i]
        if progress is not None:
            progress(i + 1, N)
    if N > 1 and speeds[0] == 0.0:
        out.whirl[0] = out.whirl[1]
    return out


# ---------------------------------------------------------------- excitation lines
@dataclass(frozen=True)
class Line:
    """An excitation line f = slope * Omega + offset [Hz], Omega the reference speed
    [rad/s]: an order n of a shaft (slope n r_s / 2 pi, offset 0) or a fixed frequency
    (slope 0)."""

    name: str
    slope: float
    offset_hz: float = 0.0

    def __call__(self, omega):
        return self.slope * np.asarray(omega, float) + self.offset_hz


def order_line(name: str, order: float, ratio: float = 1.0) -> Line:
    """Order ``order`` of a shaft turning at ``ratio`` times the reference speed."""
    return Line(name, order * abs(ratio) / (2 * np.pi))


@dataclass(frozen=True)
class Crossing:
    """Where an excitation line meets a mode's curve: a critical speed."""

    line: str
    mode: int
    whirl: str
    speed_rad_per_s: float
    frequency_hz: float

    @property
    def rpm(self) -> float:
        return self.speed_rad_per_s * 60.0 / (2 * np.pi)


def crossings(result: Campbell, lines) -> list[Crossing]:
    """Every sign change of f_mode - f_line between neighbouring speeds, located by linear
    interpolation of both curves (exact where both are straight between the points)."""
    out = []
    s = result.speeds
    for line in lines:
        fl = line(s)
        for j in range(result.frequency_hz.shape[1]):
            g = result.frequency_hz[:, j] - fl
            for i in range(len(s) - 1):
                if g[i] == 0.0 or g[i] * g[i + 1] < 0.0:
                    t = 0.0 if g[i] == 0.0 else g[i] / (g[i] - g[i + 1])
                    omega = s[i] + t * (s[i + 1] - s[i])
                    k = i if t < 0.5 else i + 1
                    out.append(Crossing(line.name, j + 1, str(result.whirl[k, j]),
                                        float(omega), float(line(omega))))
            if g[-1] == 0.0:
                out.append(Crossing(line.name, j + 1, str(result.whirl[-1, j]), float(s[-1]),
                                    float(fl[-1])))
    return sorted(out, key=lambda c: (c.speed_rad_per_s, c.mode))

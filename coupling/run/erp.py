"""Equivalent radiated power (ERP) of the housing from a run's modal coordinates
(docs/numerics.md, "Equivalent radiated power").

ERP is the sound power the housing's outer surface would radiate if every surface cell
radiated as a piece of an infinite plane wave: ERP = rho c sigma sum_i A_i v_n,i^2, A_i the
cell's area [m^2], v_n,i its normal velocity [m/s], sigma the radiation efficiency (1 by
default, or a table against frequency). With the normal components of the mode shapes at
the cells, Phi_n (n_cells, n_modes), v_n = Phi_n qdot and

    ERP = rho c sigma qdot^T R qdot,     R = Phi_n^T diag(A) Phi_n   (n_modes x n_modes),

so a spectrum or a level in any block costs only n_modes^2 per frequency line.

- The surface: a shell mesh (triangles) is all surface; a solid (tetrahedra) is reduced to
  its boundary faces, each oriented away from its tetrahedron's fourth vertex, which is
  outward. Every boundary face counts, the cavities' walls too.
- v_n,i: the mode shapes' mean at the cell's three vertices, dotted with its normal.
- The modal velocities: the stored states q(t) every ``output.state_interval_s`` (dt_s) give
  Q(f) by an FFT, and Qdot(f) = i 2 pi f Q(f), exact below the Nyquist limit 1 / (2 dt_s)
  (central differences would lose sin(w dt)/(w dt): 10 % at half the Nyquist frequency).
- Line powers: a block's mean is removed (the window would spread it onto the first
  line) and the block multiplied by the periodic Hann window w; line k carries
  P_k = rho c sigma(f_k) c_k Re(Qdot_k^H R Qdot_k) / (N sum w^2), c_k = 2 (1 at 0 and at
  Nyquist), so that the lines add up to the mean power over the block (Parseval, with the
  window's energy correction: exact for a sinusoid on a bin).
- Third-octave bands: centres 1000 * 10^(n/10) Hz, edges at 10^(+-1/20) of the centre;
  a band's power is the sum of its lines.
- Levels: L_W = 10 log10(P / 1e-12 W).

The rigid-body modes (the first ``n_rigid_modes``: the housing's swing on its suspension)
are kept apart: ``elastic`` excludes them, ``total`` includes them. With sigma = 1 the
rigid swing's ERP overstates what a body small against the wavelength radiates at 20 Hz
(a compact dipole radiates a fraction of order (k a)^2 of that), so the default figures are
the elastic ones; the total is written beside them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional, Union

import numpy as np

#: Air at 20 C and 101.325 kPa.
RHO_AIR_KG_PER_M3 = 1.204
C_AIR_M_PER_S = 343.2
#: Sound power reference [W].
P_REF_W = 1e-12

#: The faces of a tetrahedron (vertex numbers) and each face's opposite vertex.
_TET_FACES = ((1, 2, 3, 0), (0, 3, 2, 1), (0, 1, 3, 2), (0, 2, 1, 3))


@dataclass(frozen=True)
class Surface:
    """The radiating surface: triangles ``cells`` (n, 3) into the modes file's points,
    their areas [m^2], unit normals (n, 3) and centroids (n, 3) [m]."""

    cells: np.ndarray
    areas_m2: np.ndarray
    normals: np.ndarray
    centroids_m: np.ndarray

    @property
    def n_cells(self) -> int:
        return len(self.cells)


def boundary_faces(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(faces (n, 3), the opposite vertex of each (n,)) of a tetrahedral mesh: the faces
    that belong to one tetrahedron only. :func:`outer_surface` orients them outward."""
    cells = np.asarray(cells, np.int64)
    faces = np.concatenate([cells[:, list(f[:3])] for f in _TET_FACES])
    opposite = np.concatenate([cells[:, f[3]] for f in _TET_FACES])
    key = np.sort(faces, axis=1)
    _, first, counts = np.unique(key, axis=0, return_index=True, return_counts=True)
    once = first[counts == 1]
    return faces[np.sort(once)], opposite[np.sort(once)]


def outer_surface(points, cells, cell_type: str) -> Surface:
    """The surface cells of a modes file's mesh (module docstring): triangles as they are,
    a solid's boundary faces oriented outward."""
    X = np.asarray(points, float)
    cells = np.asarray(cells, np.int64)
    if cell_type == "triangle":
        tri, opposite = cells, None
    elif cell_type == "tetra":
        tri, opposite = boundary_faces(cells)
    else:
        raise ValueError(f"ERP surface: cell type {cell_type!r}: expected 'triangle' or "
                         "'tetra'")
    a, b, c = X[tri[:, 0]], X[tri[:, 1]], X[tri[:, 2]]
    cross = np.cross(b - a, c - a)
    centroids = (a + b + c) / 3.0
    if opposite is not None:
        # Outward: away from the tetrahedron's own fourth vertex, whatever its orientation.
        flip = np.einsum("ij,ij->i", cross, X[opposite] - centroids) > 0
        tri = np.where(flip[:, None], tri[:, [0, 2, 1]], tri)
        cross = np.where(flip[:, None], -cross, cross)
    twice = np.linalg.norm(cross, axis=1)
    keep = twice > 0
    return Surface(tri[keep], 0.5 * twice[keep], cross[keep] / twice[keep, None],
                   centroids[keep])


def normal_shapes(surface: Surface, mode_shapes) -> np.ndarray:
    """Phi_n (n_cells, n_modes): each mode's mean vertex displacement on a cell dotted
    with the cell's normal [m / sqrt(kg) for mass-normalised modes]."""
    shapes = np.asarray(mode_shapes, float)                           # (modes, N, 3)
    mean = shapes[:, surface.cells, :].mean(axis=2)                   # (modes, cells, 3)
    return np.einsum("mcj,cj->cm", mean, surface.normals)


def radiation_matrix(surface: Surface, phi_n: np.ndarray) -> np.ndarray:
    """R = Phi_n^T diag(A) Phi_n [m^2 per (modal unit)^2], symmetric (n_modes, n_modes)."""
    R = phi_n.T @ (surface.areas_m2[:, None] * phi_n)
    return 0.5 * (R + R.T)


Efficiency = Union[float, Callable[[np.ndarray], np.ndarray]]


def efficiency_table(f_Hz, sigma) -> Callable[[np.ndarray], np.ndarray]:
    """A radiation efficiency against frequency: linear interpolation in the table
    (f [Hz], sigma), held constant beyond its ends."""
    f_Hz, sigma = np.asarray(f_Hz, float), np.asarray(sigma, float)
    order = np.argsort(f_Hz)
    if len(f_Hz) == 0 or np.any(sigma < 0) or not np.all(np.isfinite(sigma)):
        raise ValueError("radiation efficiency table: expected finite sigma >= 0 at one or "
                         "more frequencies")
    return lambda f: np.interp(f, f_Hz[order], sigma[order])


def _sigma(efficiency: Efficiency, f) -> np.ndarray:
    f = np.asarray(f, float)
    if callable(efficiency):
        return np.asarray(efficiency(f), float) * np.ones_like(f)
    return float(efficiency) * np.ones_like(f)


@dataclass(frozen=True)
class Radiator:
    """What the ERP needs of a housing: its surface, Phi_n, R (all modes), which modes are
    rigid-body modes, the air and the radiation efficiency."""

    surface: Surface
    phi_n: np.ndarray
    R: np.ndarray
    n_rigid_modes: int
    rho_kg_per_m3: float = RHO_AIR_KG_PER_M3
    c_m_per_s: float = C_AIR_M_PER_S
    efficiency: Efficiency = 1.0

    @property
    def rho_c(self) -> float:
        """The air's characteristic impedance [kg / (m^2 s)]."""
        return self.rho_kg_per_m3 * self.c_m_per_s

    def mask(self, part: str) -> np.ndarray:
        """The modes of ``part``: "elastic" (rigid-body modes excluded) or "total"."""
        keep = np.ones(len(self.R), bool)
        if part == "elastic":
            keep[: self.n_rigid_modes] = False
        elif part != "total":
            raise ValueError(f"ERP part {part!r}: expected 'elastic' or 'total'")
        return keep

    def power(self, qdot, part: str = "total", f_Hz: float = 0.0) -> float:
        """The instantaneous ERP [W] of modal velocities ``qdot`` (n_modes,)."""
        v = np.where(self.mask(part), np.asarray(qdot, float), 0.0)
        return float(self.rho_c * _sigma(self.efficiency, f_Hz) * (v @ self.R @ v))

    def density(self, v_n) -> np.ndarray:
        """ERP density rho c sigma v_n^2 [W/m^2] of cell normal velocities [m/s] (sigma at
        0 Hz for a frequency-dependent efficiency: use for instantaneous frames)."""
        return self.rho_c * _sigma(self.efficiency, 0.0) * np.asarray(v_n, float) ** 2


def radiator(modes, rho_kg_per_m3: float = RHO_AIR_KG_PER_M3,
             c_m_per_s: float = C_AIR_M_PER_S, efficiency: Efficiency = 1.0) -> Radiator:
    """The Radiator of a modes file (``ModesData`` with a mesh)."""
    if len(modes.cells) == 0:
        raise ValueError("the housing's modes file has no mesh cells: no surface for the ERP")
    if not (rho_kg_per_m3 > 0 and c_m_per_s > 0):
        raise ValueError(f"air: expected rho > 0 and c > 0, got {rho_kg_per_m3}, {c_m_per_s}")
    surface = outer_surface(modes.points, modes.cells, modes.cell_type)
    phi_n = normal_shapes(surface, modes.mode_shapes)
    return Radiator(surface, phi_n, radiation_matrix(surface, phi_n), int(modes.n_rigid_modes),
                    float(rho_kg_per_m3), float(c_m_per_s), efficiency)


# ------------------------------------------------------------------- spectra of a block
def periodic_hann(n: int) -> np.ndarray:
    return 0.5 - 0.5 * np.cos(2 * math.pi * np.arange(n) / n)


def velocity_spectrum(dt_s: float, q: np.ndarray):
    """(f [Hz], Qdot (n_lines, n_modes) complex, the line weights c_k / (N sum w^2)) of
    modal coordinates q (n_samples, n_modes) sampled every ``dt_s`` [s]: mean removed,
    periodic Hann window, Qdot = i 2 pi f Q."""
    q = np.asarray(q, float)
    n = len(q)
    q = q - q.mean(axis=0)           # else the window turns the mean into a line at df
    w = periodic_hann(n)
    Q = np.fft.rfft(q * w[:, None], axis=0)
    f = np.fft.rfftfreq(n, dt_s)
    weight = np.full(len(f), 2.0)
    weight[0] = 1.0
    if n % 2 == 0:
        weight[-1] = 1.0
    return f, (2j * math.pi * f)[:, None] * Q, weight / (n * float(np.sum(w * w)))


def line_powers(rad: Radiator, f, Qdot, weight, part: str = "elastic") -> np.ndarray:
    """ERP of each spectral line [W] (module docstring)."""
    m = rad.mask(part)
    V = Qdot[:, m]
    quad = np.einsum("ki,ij,kj->k", V.conj(), rad.R[np.ix_(m, m)], V).real
    return rad.rho_c * _sigma(rad.efficiency, f) * weight * quad


def third_octave_bands(f_min: float, f_max: float):
    """(centres, lower edges, upper edges) [Hz] of the base-10 third-octave bands whose
    nominal centres lie in [f_min, f_max]."""
    # within 1 % of the band's nominal centre (20 Hz is 10^1.3 = 19.95 Hz)
    lo = math.ceil(10 * math.log10(max(f_min, 1e-3)) - 0.05)
    hi = math.floor(10 * math.log10(f_max) + 0.05)
    n = np.arange(lo, hi + 1)
    centres = 10.0 ** (n / 10.0)
    return centres, centres * 10 ** (-0.05), centres * 10 ** 0.05


#: The preferred numbers naming the third-octave bands (IEC 61260-1, Annex E).
_NOMINAL = (1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3, 8.0)


def nominal_centre(centre_Hz: float) -> float:
    """The band's nominal name [Hz]: 1000 * 10^(n/10) rounded to the preferred numbers."""
    n = int(round(10 * math.log10(centre_Hz)))
    return _NOMINAL[n % 10] * 10.0 ** (n // 10)


def band_sums(f, values, lower, upper) -> np.ndarray:
    """Sum of ``values`` (lines, ...) over the lines f in [lower, upper) of each band."""
    values = np.asarray(values)
    return np.array([values[(f >= a) & (f < b)].sum(axis=0) for a, b in zip(lower, upper)])


def to_db(power_W) -> np.ndarray:
    """Sound power level [dB re 1e-12 W]."""
    return 10.0 * np.log10(np.maximum(np.asarray(power_W, float), 1e-300) / P_REF_W)


@dataclass
class ErpSpectrum:
    """The ERP of one analysis window: lines [Hz] and their power [W] (elastic, total),
    the third-octave bands, and per band the ERP density of every surface cell [W/m^2]."""

    window_s: tuple
    sample_interval_s: float
    f_Hz: np.ndarray
    elastic_W: np.ndarray
    total_W: np.ndarray
    band_centres_Hz: np.ndarray
    band_lower_Hz: np.ndarray
    band_upper_Hz: np.ndarray
    band_elastic_W: np.ndarray
    band_total_W: np.ndarray
    band_density_W_per_m2: np.ndarray        # (bands, cells), elastic

    @property
    def nyquist_Hz(self) -> float:
        return 0.5 / self.sample_interval_s


def spectrum(rad: Radiator, t, q, f_band_min: float = 20.0,
             part_density: str = "elastic") -> ErpSpectrum:
    """The ERP spectrum and bands of modal coordinates q (n, n_modes) at the uniform times
    t [s] (module docstring). Bands from ``f_band_min`` up to the Nyquist limit (a band
    whose upper edge passes it is kept only when its centre lies below it; it holds the
    lines up to Nyquist)."""
    t = np.asarray(t, float)
    dt = float(np.median(np.diff(t)))
    f, Qdot, weight = velocity_spectrum(dt, q)
    elastic = line_powers(rad, f, Qdot, weight, "elastic")
    total = line_powers(rad, f, Qdot, weight, "total")
    df = f[1] - f[0] if len(f) > 1 else 1.0
    centres, lower, upper = third_octave_bands(max(f_band_min, 2 * df), f[-1])
    # ERP density of each cell in each band: rho c sigma sum_k w_k |Phi_n Qdot_k|^2, through
    # the band's cross-spectral matrix S = sum_k sigma_k w_k Qdot_k Qdot_k^H (modes x modes).
    m = rad.mask(part_density)
    density = np.zeros((len(centres), rad.surface.n_cells))
    s = _sigma(rad.efficiency, f) * weight
    for b, (lo, hi) in enumerate(zip(lower, upper)):
        sel = (f >= lo) & (f < hi)
        V = Qdot[sel][:, m]
        S = (V.T * s[sel]) @ V.conj()
        P = rad.phi_n[:, m]
        density[b] = rad.rho_c * np.einsum("ci,ij,cj->c", P, S, P).real
    return ErpSpectrum((float(t[0]), float(t[-1])), dt, f, elastic, total, centres, lower,
                       upper, band_sums(f, elastic, lower, upper),
                       band_sums(f, total, lower, upper), density)


def level_against_speed(rad: Radiator, t, q, speed=None, block_s: float = 0.05,
                        f_min_Hz: float = 20.0):
    """Per block of ``block_s`` seconds (half overlapping): its centre time [s], mean |speed|
    [rad/s] (NaN without a speed), and the ERP [W] (elastic, total) of its lines from
    ``f_min_Hz`` up (below it a block of 0.05 s resolves nothing: 1 / block_s = 20 Hz)."""
    t = np.asarray(t, float)
    dt = float(np.median(np.diff(t)))
    n = max(8, int(round(block_s / dt)))
    rows = []
    for start in range(0, len(t) - n + 1, max(1, n // 2)):
        f, Qdot, weight = velocity_spectrum(dt, q[start:start + n])
        sel = f >= f_min_Hz
        e = line_powers(rad, f, Qdot, weight, "elastic")[sel].sum()
        tot = line_powers(rad, f, Qdot, weight, "total")[sel].sum()
        w = math.nan if speed is None else float(np.mean(np.abs(speed[start:start + n])))
        rows.append((float(t[start + n // 2]), w, e, tot))
    return np.array(rows).reshape(-1, 4)


def run_modal_coordinates(result, n_modes: int):
    """(stored times [s], q of the modes 0..n_modes-1 (n, n_modes)) of a run, from its
    ``housing.q<i>`` state DOFs."""
    from coupling.run.paraview import modal_dofs

    rows, numbers = modal_dofs(result.layout.get("dof_names", []))
    t = np.asarray(result.states["time_s"], float)
    q = np.zeros((len(t), n_modes))
    q[:, numbers] = np.asarray(result.states["q"], float)[:, rows]
    return t, q


def analysis_window(t, window_s: Optional[float]) -> np.ndarray:
    """The stored states of the last ``window_s`` s (all of them for None)."""
    t = np.asarray(t, float)
    return np.ones(len(t), bool) if window_s is None else t >= t[-1] - window_s - 1e-12

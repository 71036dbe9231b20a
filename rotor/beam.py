"""Element matrices of a shaft: a 3D Timoshenko beam without torsion, and a torsion element.

The paper (its Eqs. 16-19) keeps the torsion of a shaft apart from its other motions. The
beam element here carries, per node and in the shaft's own frame (x along the axis),

    u (axial), v, w (lateral), theta_y, theta_z (bending rotations)

so its nodal vector is ``[u1, v1, w1, ty1, tz1, u2, v2, w2, ty2, tz2]`` (paper Eq. 19).
The torsion element carries ``[theta_x1, theta_x2]`` (paper Eq. 17) on its own node set.

Sign conventions: theta_z = dv/dx and theta_y = -dw/dx in the Euler-Bernoulli limit
(right-handed rotations). Timoshenko matrices follow Friswell et al., "Dynamics of Rotating
Machines" (2010), Sec. 5.4, with Phi = 12 E I / (kappa G A L^2); Phi = 0 gives
Euler-Bernoulli with rotary inertia.
"""
from __future__ import annotations

import math

import numpy as np

# Local beam DOF order within a node.
U, V, W, TY, TZ = range(5)
BEAM_DOFS = ("u", "v", "w", "theta_y", "theta_z")


def cowper_shear_coefficient(nu: float, hollow_ratio: float = 0.0) -> float:
    """Cowper's shear coefficient of a circular (hollow) section.

    ``hollow_ratio`` is d_inner / d_outer. For a solid section this is
    6 (1 + nu) / (7 + 6 nu) (docs/validation.md).
    """
    m2 = hollow_ratio ** 2
    return (6 * (1 + nu) * (1 + m2) ** 2) / ((7 + 6 * nu) * (1 + m2) ** 2 + (20 + 12 * nu) * m2)


def section_properties(d_outer: float, d_inner: float = 0.0):
    """Area A [m^2], second moment I [m^4] and polar moment J = 2 I [m^4] of a tube."""
    A = math.pi / 4 * (d_outer ** 2 - d_inner ** 2)
    I = math.pi / 64 * (d_outer ** 4 - d_inner ** 4)
    return A, I, 2 * I


def planar_bending(E: float, I: float, rho: float, A: float, L: float, phi: float):
    """Stiffness, translational and rotary-inertia mass of a planar Timoshenko element.

    DOFs ``[w1, psi1, w2, psi2]`` with psi = dw/dx in the Euler-Bernoulli limit.
    Returns ``(K, M_t, M_r)`` as 4x4 arrays [N/m, kg, kg] in consistent units.
    """
    p = phi
    K = E * I / ((1 + p) * L ** 3) * np.array([
        [12, 6 * L, -12, 6 * L],
        [6 * L, (4 + p) * L ** 2, -6 * L, (2 - p) * L ** 2],
        [-12, -6 * L, 12, -6 * L],
        [6 * L, (2 - p) * L ** 2, -6 * L, (4 + p) * L ** 2]])
    m1 = 70 * p ** 2 + 147 * p + 78
    m2 = (35 * p ** 2 + 77 * p + 44) * L / 4
    m3 = 35 * p ** 2 + 63 * p + 27
    m4 = (35 * p ** 2 + 63 * p + 26) * L / 4
    m5 = (7 * p ** 2 + 14 * p + 8) * L ** 2 / 4
    m6 = (7 * p ** 2 + 14 * p + 6) * L ** 2 / 4
    Mt = rho * A * L / (210 * (1 + p) ** 2) * np.array([
        [m1, m2, m3, -m4],
        [m2, m5, m4, -m6],
        [m3, m4, m1, -m2],
        [-m4, -m6, -m2, m5]])
    r1 = (15 * p - 3) * L
    r2 = (10 * p ** 2 + 5 * p + 4) * L ** 2
    r3 = (5 * p ** 2 - 5 * p - 1) * L ** 2
    Mr = rho * I / (30 * (1 + p) ** 2 * L) * np.array([
        [36, -r1, -36, -r1],
        [-r1, r2, r1, r3],
        [-36, r1, 36, r1],
        [-r1, r3, r1, r2]])
    return K, Mt, Mr


# Maps of the planar DOFs [w1, psi1, w2, psi2] into the 10 beam DOFs.
# x-y plane: (v, theta_z) with theta_z = dv/dx.
_XY = np.zeros((4, 10))
_XY[0, V], _XY[1, TZ], _XY[2, 5 + V], _XY[3, 5 + TZ] = 1, 1, 1, 1
# x-z plane: (w, -theta_y), since theta_y = -dw/dx.
_XZ = np.zeros((4, 10))
_XZ[0, W], _XZ[1, TY], _XZ[2, 5 + W], _XZ[3, 5 + TY] = 1, -1, 1, -1
# Axial: u.
_AX = np.zeros((2, 10))
_AX[0, U], _AX[1, 5 + U] = 1, 1


def beam_element(E: float, G: float, rho: float, d_outer: float, d_inner: float, L: float,
                 shear: bool = True, nu: float = 0.3):
    """Matrices of a 3D shaft beam element without torsion.

    Parameters
    ----------
    E, G : float
        Young's and shear moduli [Pa].
    rho : float
        Density [kg/m^3].
    d_outer, d_inner : float
        Diameters [m].
    L : float
        Element length [m].
    shear : bool
        Timoshenko (True) or Euler-Bernoulli (False); rotary inertia is kept in both.

    Returns
    -------
    K, M, Gy : (10, 10) arrays
        Stiffness [N/m], mass [kg] and gyroscopic matrix per unit spin speed [kg m^2]:
        the gyroscopic force is ``-Omega * Gy @ qdot``.
    """
    A, I, _ = section_properties(d_outer, d_inner)
    kappa = cowper_shear_coefficient(nu, d_inner / d_outer)
    phi = 12 * E * I / (kappa * G * A * L ** 2) if shear else 0.0
    Kb, Mt, Mr = planar_bending(E, I, rho, A, L, phi)
    K = _XY.T @ Kb @ _XY + _XZ.T @ Kb @ _XZ
    M = _XY.T @ (Mt + Mr) @ _XY + _XZ.T @ (Mt + Mr) @ _XZ
    K += _AX.T @ (E * A / L * np.array([[1, -1], [-1, 1]])) @ _AX
    M += _AX.T @ (rho * A * L / 6 * np.array([[2, 1], [1, 2]])) @ _AX
    # Gyroscopic matrix from the rotary inertia: for a spinning section of polar inertia
    # 2 rho I per length, theta_y'' ~ +Omega Ip theta_z', theta_z'' ~ -Omega Ip theta_y'.
    # With theta_z = N_psi P_xy q and theta_y = -N_psi P_xz q, and rho I int N^T N = Mr:
    mr = Mr / (rho * I) if rho * I > 0 else Mr
    Gy = 2 * rho * I * (-_XZ.T @ mr @ _XY + _XY.T @ mr @ _XZ)
    return K, M, Gy


def torsion_element(G: float, rho: float, J: float, L: float):
    """Stiffness [N m/rad] and consistent inertia [kg m^2] of a torsion element."""
    K = G * J / L * np.array([[1.0, -1.0], [-1.0, 1.0]])
    M = rho * J * L / 6 * np.array([[2.0, 1.0], [1.0, 2.0]])
    return K, M

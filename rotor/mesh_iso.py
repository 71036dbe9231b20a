"""The mesh stiffness of a spur or helical pair estimated from its geometry by ISO 6336-1
method B (the single stiffness c' and the mesh stiffness c_gamma_alpha), and the pair's
transverse contact and overlap ratios by ISO 21771 (docs/validation.md, "Mesh stiffness
by ISO 6336-1").

    q' = C1 + C2/zn1 + C3/zn2 + C4 x1 + C5 x1/zn1 + C6 x2 + C7 x2/zn2 + C8 x1^2 + C9 x2^2
    c'_th = 1 / q'                          [N/(mm um)]
    c'    = c'_th C_M C_R C_B cos(beta)     (C_M = 0.8)
    c_gamma_alpha = c' (0.75 eps_a + 0.25)  (x 0.9 for eps_a < 1.2)

with zn = z / (cos^2 beta_b cos beta) the virtual teeth, C_R the gear blank factor (1 for
solid discs), C_B = (1 + 0.5 (1.2 - h_fP/m_n)) (1 - 0.02 (20 - alpha_Pn [deg])) the basic
rack factor. These stiffnesses act along the transverse line of action; GEARS's contact
spring acts on the pitch circle per unit tangential load, so each is multiplied by
cos^2(alpha_t) (S = delta_b / cos alpha_t, W_t = F_bt cos alpha_t).

Inputs SI (lengths m, angles rad); the standard's c' and c_gamma in N/(mm um) are also
returned, to check against its worked examples.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from scipy.optimize import brentq

# ISO 6336-1 Table (method B, eq. for q'): C1 .. C9
_C = (0.04723, 0.15551, 0.25791, -0.00635, -0.11654, -0.00193, -0.24188, 0.00529, 0.00182)
C_M = 0.8                      # theory to measured, solid discs
N_PER_MM_UM = 1e9              # 1 N/(mm um) in N/m^2


def involute(a: float) -> float:
    return math.tan(a) - a


def blank_factor(web_over_face: float, rim_over_module: float) -> float:
    """C_R of a gear with a web (b_s / b) and a rim (s_R / m_n): 1 + ln(b_s/b) /
    (5 exp(s_R / (5 m_n))), b_s/b in [0.2, 1.2], s_R/m_n >= 1."""
    bs = min(max(web_over_face, 0.2), 1.2)
    sr = max(rim_over_module, 1.0)
    return 1.0 + math.log(bs) / (5.0 * math.exp(sr / 5.0))


@dataclass(frozen=True)
class IsoMesh:
    """What ISO 6336-1 and ISO 21771 give for one pair."""

    alpha_t: float                 # transverse pressure angle [rad]
    alpha_wt: float                # working transverse pressure angle [rad]
    center_distance: float         # [m]
    eps_alpha: float               # transverse contact ratio
    eps_beta: float                # overlap ratio
    zn: tuple                      # virtual teeth
    c_prime_th: float              # [N/(mm um)]
    c_prime: float                 # [N/(mm um)]
    c_gamma_alpha: float           # [N/(mm um)]
    single: float                  # c' b cos^2(alpha_t) [N/m], on the pitch circle
    mean: float                    # c_gamma_alpha b cos^2(alpha_t) [N/m]

    @property
    def double(self) -> float:
        """Two pairs' stiffness [N/m] that gives the contact-ratio model (rotor.mesh) the
        ISO mean with one pair at c': (mean - (2 - eps_a) single) / (eps_a - 1), for
        1 < eps_a < 2 (a helical mesh's eps_a too: its model has the same mean)."""
        if not 1.0 < self.eps_alpha < 2.0:
            raise ValueError(f"the contact-ratio model needs 1 < eps_alpha < 2, got "
                             f"{self.eps_alpha:.4g}")
        return (self.mean - (2.0 - self.eps_alpha) * self.single) / (self.eps_alpha - 1.0)


def iso6336(z1: int, z2: int, module_n: float, face_width: float,
            pressure_angle_n: float = math.radians(20.0), helix: float = 0.0,
            x1: float = 0.0, x2: float = 0.0, blank: float = 1.0,
            rack_dedendum: float = 1.25, rack_angle: Optional[float] = None,
            tip_diameters: Optional[tuple] = None, center_distance: Optional[float] = None,
            modulus_ratio: float = 1.0) -> IsoMesh:
    """ISO 6336-1 method B for an external pair: ``module_n`` normal module [m],
    ``face_width`` b [m], ``x1``, ``x2`` profile shifts, ``blank`` C_R, ``rack_dedendum``
    h_fP / m_n, ``rack_angle`` the rack's pressure angle [rad] (default the pair's),
    ``tip_diameters`` [m] (default d + 2 m_n (1 + x)), ``center_distance`` [m] (default
    the one the shifts give, without backlash), ``modulus_ratio`` E / E_steel."""
    an, b = pressure_angle_n, helix
    at = math.atan(math.tan(an) / math.cos(b))
    mt = module_n / math.cos(b)
    d1, d2 = z1 * mt, z2 * mt
    db1, db2 = d1 * math.cos(at), d2 * math.cos(at)
    if center_distance is None:
        target = involute(at) + 2.0 * math.tan(an) * (x1 + x2) / (z1 + z2)
        awt = brentq(lambda a: involute(a) - target, 1e-6, 1.5)
        center_distance = 0.5 * (db1 + db2) / math.cos(awt)
    else:
        awt = math.acos(0.5 * (db1 + db2) / center_distance)
    if tip_diameters is None:
        tip_diameters = (d1 + 2.0 * module_n * (1.0 + x1), d2 + 2.0 * module_n * (1.0 + x2))
    ra1, ra2 = 0.5 * tip_diameters[0], 0.5 * tip_diameters[1]
    g_alpha = (math.sqrt(ra1 ** 2 - (0.5 * db1) ** 2) + math.sqrt(ra2 ** 2 - (0.5 * db2) ** 2)
               - center_distance * math.sin(awt))
    eps_a = g_alpha / (math.pi * mt * math.cos(at))
    eps_b = face_width * math.sin(b) / (math.pi * module_n)
    beta_b = math.asin(math.sin(b) * math.cos(an))
    zn1, zn2 = (z / (math.cos(beta_b) ** 2 * math.cos(b)) for z in (z1, z2))
    C1, C2, C3, C4, C5, C6, C7, C8, C9 = _C
    q = (C1 + C2 / zn1 + C3 / zn2 + C4 * x1 + C5 * x1 / zn1 + C6 * x2 + C7 * x2 / zn2
         + C8 * x1 ** 2 + C9 * x2 ** 2)
    c_th = 1.0 / q
    a_rack = an if rack_angle is None else rack_angle
    C_B = (1.0 + 0.5 * (1.2 - rack_dedendum)) * (1.0 - 0.02 * (20.0 - math.degrees(a_rack)))
    c_prime = c_th * C_M * blank * C_B * math.cos(b) * modulus_ratio
    c_gamma = c_prime * (0.75 * eps_a + 0.25) * (0.9 if eps_a < 1.2 else 1.0)
    to_pitch = face_width * N_PER_MM_UM * math.cos(at) ** 2
    return IsoMesh(at, awt, center_distance, eps_a, eps_b, (zn1, zn2), c_th, c_prime, c_gamma,
                   c_prime * to_pitch, c_gamma * to_pitch)

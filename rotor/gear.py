"""The gear impact element (paper Sec. 2.2-2.3), with one normal per flank.

Relative displacement on the pitch circle (paper Eq. 4):

    S = (S_p + E_p(theta_p)) - (S_g + E_g(theta_g)),   S_p = r_p theta_p, S_g = r_g theta_g

Dynamic backlash B = B0 + Delta B (Eq. 7), where Delta B comes from the translations and
bending rotations of both members. Regimes: forward impact S >= B_f, reverse impact
S <= -B_r, free flight in between. Each flank has its own direction m of the force on the
gear, per unit tangential load W_t (docs/grinder.md): tangential +-t plus the separating part
tan(alpha) s_hat (radial tan(alpha) cos(gamma) and axial tan(alpha) sin(gamma) on each
member). The penetration of a flank is the relative displacement of the two contact points
along its m, so that

    delta_f = w_f . q + E_p - E_g - B0 = S - B_f,   delta_r = w_r . q - (E_p - E_g) - B0

and the generalized force is -f * w: nodal forces and moments on both members that are
equal and opposite, with moments about the pitch point (virtual work). Pitch errors are a
kinematic excitation: they shift delta but not where the force acts.

Contact laws, while delta > 0:

- 'paper' (Eqs. 9-10): f = k delta + C_g d(delta)/dt; the force jumps by C_g delta_dot at
  onset;
- 'hunt-crossley': f = k delta (1 + alpha d(delta)/dt), alpha [s/m] set by a coefficient of
  restitution at a reference impact speed (rotor.restitution); continuous at onset
  (docs/numerics.md, "Contact law with restitution (Hunt-Crossley)").

**Mesh stiffness and transmission error** (rotor.mesh): the spring k may vary with the
mesh position (contact ratio, a table, harmonics); a loaded flank then carries k(phi) d,
phi the phase of the mesh cycle at the pinion's rotation. The reference stiffness k_ref
(the mean over a cycle) is the conservative part, with potential k_ref d^2 / 2, and the
Newton tangent's; (k(phi) - k_ref) d is non-conservative work (the parametric excitation
that the drive feeds). A static transmission error e(phi) [m] adds to S as a pitch error
does. A helical pair ('helical', helix angle beta) loads each flank along
+-t + tan(alpha_t) s_hat +- tan(beta) a_p per unit tangential load, alpha_t the transverse
pressure angle: the tooth force's tangential, radial and axial parts W_t, W_t tan(alpha_t)
and W_t tan(beta).

**No-pull convention**: the total force is clamped at zero, f = max(law, 0), as Modelica's
backlash element does: a damped tooth pair separating fast never pulls the members
together. ``f`` (reported as the impact force) is the tangential load W_t on the pitch
circle, the quantity of the paper's Eq. 9; the full tooth force is f m. The damping part
of f (reported as the damping force) is C_g delta_dot or k delta alpha delta_dot.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .elements import Nonlinear, Surface
from .layout import Layout
from .mesh import MeshFunction, mesh_phase

TWO_PI = 2.0 * math.pi
#: Angles this close below a whole revolution [rad] count as its start: the paper's
#: sawtooth jumps from e back to 0 at theta = 0, where every run starts, and a round-off
#: sized backward rotation (1e-13 rad) must not read the full error e there. Moving the
#: jump by 1e-9 rad (7 pm on a 7 mm pitch circle) changes nothing physical.
SAWTOOTH_JUMP_GUARD_RAD = 1e-9


# ---------------------------------------------------------------------- pitch errors
@dataclass(frozen=True)
class PitchError:
    """Cumulative pitch deviation E(theta) [m] of one member and its slope dE/dtheta.

    kind 'none'; 'paper': E = e (theta mod 2 pi) / 2 pi (paper Eqs. 5-6, with
    0 <= theta < 2 pi; the jump sits SAWTOOTH_JUMP_GUARD_RAD below each whole turn); 'sinusoid': E = e sin(theta + phase), once per revolution;
    'table': one measured value per tooth [m], interpolated linearly and periodically
    between tooth positions theta_k = 2 pi k / N.
    """

    kind: str = "none"
    e: float = 0.0
    phase: float = 0.0
    table: tuple = ()

    def curvature(self, theta: float) -> float:
        """d^2E/dtheta^2 [m/rad^2] at theta: nonzero for the sinusoid only (the sawtooth
        and the table are linear between their jumps and knots, where it is undefined)."""
        if self.kind == "sinusoid":
            return -self.e * math.sin(theta + self.phase)
        return 0.0

    def __call__(self, theta: float):
        if self.kind == "none" or (self.kind != "table" and self.e == 0.0):
            return 0.0, 0.0
        if self.kind == "paper":
            x = theta % TWO_PI
            if x > TWO_PI - SAWTOOTH_JUMP_GUARD_RAD:
                x -= TWO_PI
            return self.e * x / TWO_PI, self.e / TWO_PI
        if self.kind == "sinusoid":
            return self.e * math.sin(theta + self.phase), self.e * math.cos(theta + self.phase)
        if self.kind == "table":
            n = len(self.table)
            if n == 0:
                return 0.0, 0.0
            x = (theta % TWO_PI) / TWO_PI * n
            k = int(x) % n
            c0, c1 = self.table[k], self.table[(k + 1) % n]
            return c0 + (x - int(x)) * (c1 - c0), (c1 - c0) * n / TWO_PI
        raise ValueError(f"unknown pitch error kind {self.kind!r}")

    def kernel_fields(self, kernel, member: str, who: str) -> dict:
        """This error's fields of the kernel's gear record (GK_PITCH_ERROR_FIELDS of
        rotor/kernel/gk_records.h) for ``member`` 'pinion' or 'gear'; ``who`` names the
        gear in a refusal."""
        code = _KERNEL_PITCH_KINDS.get(self.kind)
        if code is None:
            raise kernel.unsupported(f"{who}: pitch error kind {self.kind!r}")
        table = np.asarray(self.table, float).ravel() if self.kind == "table" else np.zeros(0)
        return {f"{member}_error_kind": kernel.code(code),
                f"{member}_error_table": kernel.doubles(table),
                f"{member}_error_n": len(table), f"{member}_error_e": float(self.e),
                f"{member}_error_phase": float(self.phase)}


# The kernel's codes of the pitch error kinds (GK_CONSTANTS of rotor/kernel/gk_records.h).
_KERNEL_PITCH_KINDS = {"none": "PITCH_NONE", "paper": "PITCH_PAPER",
                       "sinusoid": "PITCH_SINUSOID", "table": "PITCH_TABLE"}

#: The tooth contact laws (module docstring), with the kernel's codes (GK_CONSTANTS).
CONTACT_LAWS = {"paper": "CONTACT_PAPER", "hunt-crossley": "CONTACT_HUNT_CROSSLEY"}


# ------------------------------------------------------------------------ geometry
class GearGeometryError(ValueError):
    """The members' positions do not make a gear pair of the given kind."""


@dataclass(frozen=True)
class MeshGeometry:
    """Where and how the pair meshes; vectors are global, lengths [m]."""

    r_p: float
    r_g: float
    pitch_point: np.ndarray
    rho_p: np.ndarray          # pitch point minus pinion node
    rho_g: np.ndarray          # pitch point minus gear node
    t: np.ndarray              # tangent: motion of the pinion's pitch point for theta_p > 0
    s_hat: np.ndarray          # separating direction: pushes the gear away from the pinion
    m_forward: np.ndarray      # force on the gear per unit W_t, forward flank
    m_reverse: np.ndarray      # the same, reverse flank
    cone_p: float              # pitch cone angles [rad] (0 for spur)
    cone_g: float


def mesh_geometry(kind: str, X_p, a_p, X_g, a_g, r_p: float, r_g: float,
                  pressure_angle: float, tol: float = 0.02, helix: float = 0.0) -> MeshGeometry:
    """Pitch point, tangent and flank directions of a spur, helical or straight bevel pair.

    ``X_*`` are the member nodes (pitch-plane centres) [m], ``a_*`` the shaft axes,
    ``pressure_angle`` [rad] (a helical pair's normal one), ``helix`` [rad] a helical
    pair's helix angle beta (> 0: the forward flank's load pushes the gear along +a_p).
    Raises :class:`GearGeometryError` when the positions do not fit the pitch radii within
    ``tol`` (relative).
    """
    X_p, X_g = np.asarray(X_p, float), np.asarray(X_g, float)
    a_p, a_g = (np.asarray(a, float) / np.linalg.norm(a) for a in (a_p, a_g))
    d = X_g - X_p
    d_perp = d - (d @ a_p) * a_p
    if np.linalg.norm(d_perp) < 1e-12:
        raise GearGeometryError("the gear's centre lies on the pinion's axis")
    r_hat_p = d_perp / np.linalg.norm(d_perp)
    P = X_p + r_p * r_hat_p
    rho_p, rho_g = P - X_p, P - X_g
    axial_g = rho_g @ a_g
    radial_g = np.linalg.norm(rho_g - axial_g * a_g)
    if abs(radial_g - r_g) > tol * r_g or abs(axial_g) > tol * r_g:
        raise GearGeometryError(
            f"the pitch point is {radial_g:.6g} m from the gear's axis and {axial_g:.3g} m "
            f"off its pitch plane; expected r_g = {r_g:.6g} m and 0: place the members so "
            "that their pitch circles touch")
    parallel = np.linalg.norm(np.cross(a_p, a_g)) < 1e-6
    if kind in ("spur", "helical"):
        if not parallel:
            raise GearGeometryError(f"a {kind} pair needs parallel shafts")
        s_hat, cone_p, cone_g = r_hat_p, 0.0, 0.0
    else:
        if parallel:
            raise GearGeometryError("a bevel pair needs intersecting, non-parallel shafts")
        # Apex: the common point of the two axes.
        A = np.array([[a_p @ a_p, -a_p @ a_g], [a_p @ a_g, -a_g @ a_g]])
        lam, mu = np.linalg.solve(A, [(X_g - X_p) @ a_p, (X_g - X_p) @ a_g])
        apex_p, apex_g = X_p + lam * a_p, X_g + mu * a_g
        if np.linalg.norm(apex_p - apex_g) > tol * r_g:
            raise GearGeometryError("the shaft axes of a bevel pair must intersect "
                                    f"(they pass {np.linalg.norm(apex_p - apex_g):.3g} m apart)")
        g = P - apex_p
        g /= np.linalg.norm(g)
        s_hat = r_hat_p - (r_hat_p @ g) * g     # normal of the pitch cones at P
        s_hat /= np.linalg.norm(s_hat)
        cone_p = math.asin(min(1.0, r_p / np.linalg.norm(P - apex_p)))
        cone_g = math.asin(min(1.0, r_g / np.linalg.norm(P - apex_g)))
    t = np.cross(a_p, r_hat_p)
    if kind == "helical":
        # transverse pressure angle, and the axial part of the tooth load
        tan_a = math.tan(pressure_angle) / math.cos(helix)
        axial = math.tan(helix) * a_p
    else:
        tan_a, axial = math.tan(pressure_angle), np.zeros(3)
    return MeshGeometry(r_p, r_g, P, rho_p, rho_g, t, s_hat, t + tan_a * s_hat + axial,
                        -t + tan_a * s_hat - axial, cone_p, cone_g)


# -------------------------------------------------------------------------- element
@dataclass(frozen=True)
class GearPair:
    """A gear mesh between a pinion and a gear on two shafts.

    Parameters (SI): ``module`` [m] (a helical pair's normal module), ``pressure_angle``
    [rad] (its normal one), ``k`` contact stiffness [N/m] (with ``stiffness``, a
    rotor.mesh.MeshFunction of the mesh phase, its mean), ``transmission_error`` a
    MeshFunction [m] or None, ``helix`` [rad] a helical pair's helix angle (see
    mesh_geometry), ``c`` contact damping C_g [N s/m], ``B0`` initial backlash [m],
    ``n_B`` the paper's single backlash sensitivity vector (Eq. 8) or None to derive one
    per flank (the load acts along each flank's m either way), ``error_p``/``error_g``
    pitch errors, each in its member's meshing sense of rotation, ``contact_law`` 'paper'
    (k d + C_g d') or 'hunt-crossley' (k d (1 + alpha d'), with ``alpha`` [s/m], e.g.
    rotor.restitution.hunt_crossley_alpha; C_g must then be 0).
    """

    name: str
    kind: str
    pinion_shaft: str
    pinion_s: float
    pinion_teeth: int
    gear_shaft: str
    gear_s: float
    gear_teeth: int
    module: float
    pressure_angle: float
    k: float
    B0: float
    c: float = 0.0
    n_B: Optional[tuple] = None
    error_p: PitchError = field(default_factory=PitchError)
    error_g: PitchError = field(default_factory=PitchError)
    contact_law: str = "paper"
    alpha: float = 0.0
    stiffness: Optional[MeshFunction] = None
    transmission_error: Optional[MeshFunction] = None
    helix: float = 0.0

    def __post_init__(self):
        if self.kind not in ("spur", "helical", "bevel"):
            raise ValueError(f"gear {self.name}: kind 'spur', 'helical' or 'bevel', got "
                             f"{self.kind!r}")
        if self.helix != 0.0 and self.kind != "helical":
            raise ValueError(f"gear {self.name}: a helix angle belongs to a 'helical' pair")
        if not abs(self.helix) < math.radians(60.0):
            raise ValueError(f"gear {self.name}: helix angle within +-60 deg, got "
                             f"{math.degrees(self.helix):.4g} deg")
        if self.contact_law not in CONTACT_LAWS:
            raise ValueError(f"gear {self.name}: contact law 'paper' or 'hunt-crossley', "
                             f"got {self.contact_law!r}")
        if not (math.isfinite(self.alpha) and self.alpha >= 0.0):
            raise ValueError(f"gear {self.name}: alpha >= 0 s/m, got {self.alpha!r}")
        if self.contact_law == "paper" and self.alpha != 0.0:
            raise ValueError(f"gear {self.name}: alpha belongs to the 'hunt-crossley' law")
        if self.contact_law == "hunt-crossley" and self.c != 0.0:
            raise ValueError(f"gear {self.name}: the 'hunt-crossley' law has its damping "
                             f"from alpha; C_g must be 0, got {self.c!r} N s/m")

    @property
    def r_p(self) -> float:
        """Pitch radius [m]: z m / 2, with the transverse module m_n / cos(beta)."""
        return self.module * self.pinion_teeth / (2 * math.cos(self.helix))

    @property
    def r_g(self) -> float:
        return self.module * self.gear_teeth / (2 * math.cos(self.helix))

    def stations(self):
        return [(self.pinion_shaft, self.pinion_s), (self.gear_shaft, self.gear_s)]

    def geometry(self, shafts: dict) -> MeshGeometry:
        """Mesh geometry from the shafts (a dict name -> Shaft)."""
        sp, sg = shafts[self.pinion_shaft], shafts[self.gear_shaft]
        return mesh_geometry(self.kind, sp.point(self.pinion_s), sp.axis,
                             sg.point(self.gear_s), sg.axis, self.r_p, self.r_g,
                             self.pressure_angle, helix=self.helix)

    def add_linear(self, layout, M, C, K):
        pass

    def nonlinear(self, layout: Layout):
        return GearImpact(self, layout)


class GearImpact(Nonlinear):
    """Runtime gear impact element; see the module docstring for the law."""

    def __init__(self, pair: GearPair, layout: Layout):
        self.pair, self.name = pair, pair.name
        self.geo = geo = pair.geometry(layout.shafts)
        p, g = (pair.pinion_shaft, pair.pinion_s), (pair.gear_shaft, pair.gear_s)
        self.w_theta_p = layout.torsion_row(*p)
        self.w_theta_g = layout.torsion_row(*g)
        ax_p, ax_g = layout.shafts[p[0]].axis, layout.shafts[g[0]].axis
        # The gear's sense of rotation that meshes with positive pinion rotation: +1 when
        # its own positive rotation moves its pitch point along t, -1 otherwise (external
        # spur gears on parallel axes). Angles fed to E_g are in that meshing sense.
        self.sigma_g = 1.0 if np.cross(geo.rho_g, geo.t) @ ax_g > 0 else -1.0
        # S on the pitch circle from the torsional rotations alone (paper Eqs. 2-4).
        self.w_S = (np.cross(geo.rho_p, geo.t) @ ax_p) * self.w_theta_p \
            - (np.cross(geo.rho_g, geo.t) @ ax_g) * self.w_theta_g

        def flank(m):
            return layout.point_row(*p, geo.rho_p, m) - layout.point_row(*g, geo.rho_g, m)
        # Where the tooth load acts: along each flank's m at the pitch point.
        self.force_rows = (flank(geo.m_forward), flank(geo.m_reverse))
        if pair.n_B is None:
            self.pen_rows = self.force_rows      # penetration along the same m
        else:
            # The paper's single sensitivity: Delta B = (U_p - U_g) . n_B on both flanks.
            nB = np.asarray(pair.n_B, float)
            dU = layout.translation_row(*p, nB) - layout.translation_row(*g, nB)
            self.pen_rows = (self.w_S - dU, -self.w_S - dU)
        self.k, self.c, self.B0 = pair.k, pair.c, pair.B0
        self.hunt_crossley, self.alpha = pair.contact_law == "hunt-crossley", pair.alpha
        # the mesh's periodic functions, None where they do not vary (constant k, no error)
        self.stiffness = pair.stiffness if pair.stiffness is not None and \
            pair.stiffness.varies else None
        if self.stiffness is not None:
            self.k = self.stiffness.average()       # k_ref: tangent, potential, switching
        self.ste = pair.transmission_error if pair.transmission_error is not None and \
            pair.transmission_error.varies else None
        self.teeth = pair.pinion_teeth
        self._active = (False, False)

    def _unclamped(self, spring, rate):
        """The tooth load before the no-pull clamp [N] from the spring force k d [N] and
        d' [m/s]: k d + C_g d' ('paper') or k d + k d alpha d' ('hunt-crossley'; the same
        arithmetic as the kernel's)."""
        if self.hunt_crossley:
            return spring + spring * (self.alpha * rate)
        return spring + self.c * rate

    def pitch_error(self, q) -> float:
        """E = E_p - E_g [m], the pitch-error term of S at q (paper Eqs. 5-6)."""
        return self._errors(q)[0]

    def _errors(self, q):
        """E = E_p - E_g (+ the transmission error) along t [m], and dE/dq as (slope on
        theta_p, slope on theta_g)."""
        theta_p = self.w_theta_p @ q
        Ep, dEp = self.pair.error_p(theta_p)
        Eg, dEg = self.pair.error_g(self.sigma_g * (self.w_theta_g @ q))
        if self.ste is not None:
            e, de = self.ste(mesh_phase(self.teeth, theta_p))
            return Ep - Eg + e, dEp + de * self.teeth / TWO_PI, -self.sigma_g * dEg
        return Ep - Eg, dEp, -self.sigma_g * dEg

    def mesh_stiffness(self, q) -> float:
        """k at the mesh position of q [N/m] (k_ref when it does not vary)."""
        if self.stiffness is None:
            return self.k
        return self.stiffness(mesh_phase(self.teeth, self.w_theta_p @ q))[0]

    def _flanks(self, q, v):
        """Per flank (forward, reverse): (penetration [m], its gradient, force row,
        spring force k d [N], total force after the no-pull clamp [N]); None when open."""
        E, sp, sg = self._errors(q)
        k = self.mesh_stiffness(q)
        out = []
        for sign, w_pen, w_force in zip((1.0, -1.0), self.pen_rows, self.force_rows):
            d = w_pen @ q + sign * E - self.B0
            if d <= 0.0:
                out.append(None)
                continue
            grad = w_pen if sp == 0.0 and sg == 0.0 else \
                w_pen + sign * (sp * self.w_theta_p + sg * self.w_theta_g)
            spring = k * d
            total = max(self._unclamped(spring, grad @ v), 0.0)     # no-pull
            out.append((d, grad, w_force, spring, total))
        return out

    def evaluate(self, t, q, v, f_c, f_n):
        active = [False, False]
        for i, fl in enumerate(self._flanks(q, v)):
            if fl is None:
                continue
            d, grad, w_force, spring, total = fl
            # The load acts at the pitch point along m (w_force). The part -k_ref d grad
            # has the potential k_ref d^2 / 2; the rest (damping, the work of the
            # pitch-error excitation, of a prescribed n_B and of a varying mesh
            # stiffness) is non-conservative.
            conservative = spring if self.stiffness is None else self.k * d
            f_c -= conservative * grad
            f_n -= total * w_force - conservative * grad
            active[i] = total > 0.0
        self._active = tuple(active)
        return self._active

    def tangent(self):
        """K_t += k u w^T, C_t += C_g u w^T per loaded flank (u its force row, w its
        penetration row): the same terms throughout one discrete state, so that the
        Newton core keeps one factorization per state (a modified Newton). For the
        Hunt-Crossley law the exact slopes dW/dd = k (1 + alpha d') and dW/dd' = k d alpha
        vary within a contact; it keeps k and 0: k is the time mean of k (1 + alpha d')
        over any contact from d = 0 back to d = 0 (the mean of d' is zero there), and
        k d alpha is 0 at onset (docs/numerics.md, "Contact law with restitution
        (Hunt-Crossley)"). The exact tangent is :meth:`add_jacobian`'s."""
        return [(self.force_rows[i], self.pen_rows[i], self.k, self.c)
                for i in (0, 1) if self._active[i]]

    def add_jacobian(self, t, q, v, K_t, C_t):
        """Add -d(f_c + f_n)/dq into K_t and -d(f_c + f_n)/dv into C_t [(n, n) arrays]:
        the exact tangent of this element's force at (t, q, v), including the pitch-error
        slopes, the damping term, the no-pull clamp (zero where clamped).

        A loaded flank adds -W u to f_c + f_n (u its force row, W = law(d, d') its load),
        d = w . q +- E - B0 and d' = grad . v with grad = w +- (E_p' w_theta_p - sigma_g
        E_g' w_theta_g) (E_g at sigma_g theta_g); so -df/dq = u (dW/dd grad + dW/dd'
        dd'/dq)^T and -df/dv = u (dW/dd' grad)^T, dd'/dq = +-(E_p'' (w_theta_p . v)
        w_theta_p - E_g'' (w_theta_g . v) w_theta_g). Undefined where a pitch error jumps
        (the sawtooth's turn) or kinks (a table's tooth positions) and on a flank's
        switch, where the one-sided slopes differ.
        """
        cp = self.pair.error_p.curvature(self.w_theta_p @ q)
        cg = -self.pair.error_g.curvature(self.sigma_g * (self.w_theta_g @ q))
        k, dk = self.k, 0.0               # k at q, and dk / d theta_p [N/m/rad]
        if self.stiffness is not None:
            k, dk_dphi = self.stiffness(mesh_phase(self.teeth, self.w_theta_p @ q))
            dk = dk_dphi * self.teeth / TWO_PI
        if self.ste is not None:          # the error's curvature, as a pitch error's
            cp += self.ste.curvature(mesh_phase(self.teeth, self.w_theta_p @ q)) \
                * (self.teeth / TWO_PI) ** 2
        for sign, fl in zip((1.0, -1.0), self._flanks(q, v)):
            if fl is None or fl[4] <= 0.0:
                continue                      # open, or clamped by the no-pull rule
            d, grad, w_force, spring, _ = fl
            rate = grad @ v
            drate = sign * (cp * (self.w_theta_p @ v) * self.w_theta_p
                            + cg * (self.w_theta_g @ v) * self.w_theta_g)
            if self.hunt_crossley:
                dW_dd, dW_drate = k * (1.0 + self.alpha * rate), spring * self.alpha
            else:
                dW_dd, dW_drate = k, self.c
            # W depends on the mesh position through k(phi(theta_p)) too
            dW_dk = d * (1.0 + self.alpha * rate) if self.hunt_crossley else d
            K_t += np.outer(w_force, dW_dd * grad + dW_drate * drate
                            + dW_dk * dk * self.w_theta_p)
            C_t += np.outer(w_force, dW_drate * grad)

    def switching(self, q, v):
        """Per flank (forward, reverse): min(k' d, W) [N], k' = max(k, 1 N/m), W the
        unclamped load k d + C_g d' or k d (1 + alpha d').

        A flank carries load (``evaluate``'s state) when d > 0 and W > 0, that is exactly
        when this minimum is positive. It is d (scaled) while the flank approaches, and
        the no-pull force W while a damped contact separates, so the two switches (onset
        at d = 0, lift-off where the force reaches zero: W = 0, for Hunt-Crossley at d = 0
        or where 1 + alpha d' = 0) are zeros of one continuous function. A separate d
        would change sign without a change of state when a clamped flank opens, hence the
        minimum. (k' >= 1 keeps k' d > 0 exactly when d > 0 in floating point; W is
        computed with the same arithmetic as in ``evaluate``.) For Hunt-Crossley, where
        d < 0 and 1 + alpha d' < 0 make W positive, k' d < 0 keeps the minimum negative.
        """
        E, sp, sg = self._errors(q)
        scale = max(self.k, 1.0)
        k = self.mesh_stiffness(q)
        out = np.empty(2)
        for i, (sign, w_pen) in enumerate(zip((1.0, -1.0), self.pen_rows)):
            d = w_pen @ q + sign * E - self.B0
            rate = w_pen @ v if sp == 0.0 and sg == 0.0 else \
                (w_pen + sign * (sp * self.w_theta_p + sg * self.w_theta_g)) @ v
            out[i] = min(scale * d, self._unclamped(k * d, rate))
        return out

    def evaluate_in(self, state, t, q, v, f_c, f_n):
        """The contact regime ``state`` = (forward, reverse) held: a loaded flank keeps
        its law (k d + C_g d' or k d (1 + alpha d')) without the clamp or the d > 0 test
        (it may pull), an open flank carries nothing. The same split into f_c and f_n as
        ``evaluate`` (an open flank with d > 0, clamped, still books k d in f_c and -k d
        in f_n), so that where ``state`` is the state ``evaluate`` returns, both give the
        same arrays."""
        E, sp, sg = self._errors(q)
        k = self.mesh_stiffness(q)
        for i, (sign, w_pen, w_force) in enumerate(zip((1.0, -1.0), self.pen_rows,
                                                       self.force_rows)):
            d = w_pen @ q + sign * E - self.B0
            if not state[i] and d <= 0.0:
                continue
            grad = w_pen if sp == 0.0 and sg == 0.0 else \
                w_pen + sign * (sp * self.w_theta_p + sg * self.w_theta_g)
            spring = k * d
            conservative = spring if self.stiffness is None else self.k * d
            f_c -= conservative * grad
            if state[i]:
                f_n -= self._unclamped(spring, grad @ v) * w_force - conservative * grad
            else:
                f_n += conservative * grad
        self._active = (bool(state[0]), bool(state[1]))
        return self._active

    def surface(self, a, b):
        """The flanks whose state differs between a and b, held open on their onset surface
        d = 0 (a damped flank's force jumps from 0 to C_g d' there), the tooth load their
        unknown: in [0, max(k d + C_g d', 0)] (:class:`FlankOnset`). None for the
        Hunt-Crossley law, whose force is continuous at onset (k d (1 + alpha d') = 0 at
        d = 0): no surface to hold."""
        if self.hunt_crossley:
            return None
        flanks = [i for i in (0, 1) if a[i] != b[i]]
        held = tuple(False if i in flanks else bool(a[i]) for i in (0, 1))
        on = tuple(True if i in flanks else bool(a[i]) for i in (0, 1))
        return FlankOnset(self, flanks, held, on)

    def potential(self, q):
        zero = np.zeros_like(q)
        return sum(0.5 * self.k * fl[0] ** 2 for fl in self._flanks(q, zero) if fl is not None)

    def contact_forces(self, q, v):
        """(forward, reverse) pairs (total load W_t [N] >= 0, its damping part [N])."""
        return [(0.0, 0.0) if fl is None else (fl[4], fl[4] - fl[3])
                for fl in self._flanks(q, v)]

    @property
    def whine(self) -> bool:
        """Whether the mesh stiffness varies or a transmission error excites the mesh (then
        it also reports them)."""
        return self.stiffness is not None or self.ste is not None

    def signal_names(self) -> list[str]:
        """The names of ``signals``' entries, in order; with a varying mesh (``whine``)
        also the mesh stiffness and the dynamic transmission error."""
        n = self.name
        names = [f"{n}_S_m", f"{n}_backlash_forward_m", f"{n}_backlash_reverse_m",
                 f"{n}_impact_force_N", f"{n}_damping_force_N", f"{n}_contact_state",
                 f"{n}_pinion_accel_rad_per_s2", f"{n}_gear_accel_rad_per_s2"]
        if self.whine:
            names += [f"{n}_mesh_stiffness_N_per_m", f"{n}_dte_m"]
        return names

    def signals(self, t, q, v, a):
        E, _, _ = self._errors(q)
        S_kin = self.w_S @ q
        S = S_kin + E
        B_f = S - (self.pen_rows[0] @ q + E - self.B0)
        B_r = -S - (self.pen_rows[1] @ q - E - self.B0)
        (ff, dfd), (fr, drd) = self.contact_forces(q, v)
        state = (1 if ff > 0 else 0) - (1 if fr > 0 else 0)
        values = [S, B_f, B_r, ff - fr, dfd - drd, float(state), self.w_theta_p @ a,
                  self.w_theta_g @ a]
        if self.whine:
            # DTE: the members' relative displacement on the pitch circle from their
            # motion alone (S without the pitch and transmission errors) [m]
            values += [self.mesh_stiffness(q), S_kin]
        return dict(zip(self.signal_names(), values))

    def kernel_record(self, kernel):
        """The kernel's ``gear`` record (rotor/kernel/gk_records.h): both flanks' rows, the
        contact law, both members' pitch errors, the mesh stiffness and transmission error
        (constant, with nothing, where they do not vary), and the signals."""
        pair, who = self.pair, f"gear {self.name}"
        return kernel.element(
            "gear", signals=self.signal_names(),
            pen_forward=kernel.row(self.pen_rows[0]), pen_reverse=kernel.row(self.pen_rows[1]),
            force_forward=kernel.row(self.force_rows[0]),
            force_reverse=kernel.row(self.force_rows[1]), w_S=kernel.row(self.w_S),
            w_theta_p=kernel.row(self.w_theta_p), w_theta_g=kernel.row(self.w_theta_g),
            **pair.error_p.kernel_fields(kernel, "pinion", who),
            **pair.error_g.kernel_fields(kernel, "gear", who),
            law=kernel.code(CONTACT_LAWS[pair.contact_law]), k=float(self.k), c=float(self.c),
            alpha=float(self.alpha), B0=float(self.B0), sigma_g=float(self.sigma_g),
            teeth_p=int(self.teeth), whine=int(self.whine),
            **(self.stiffness or MeshFunction()).kernel_fields(kernel, "stiffness"),
            **(self.ste or MeshFunction()).kernel_fields(kernel, "ste"))


class FlankOnset(Surface):
    """Flanks of a gear mesh held on their onset surface d = 0 with the tooth load W_t [N]
    as an unknown (rotor.integrators.newton.SurfaceHold)."""

    def __init__(self, impact: GearImpact, flanks, held, on):
        self.impact, self.flanks, self.held, self.on = impact, list(flanks), held, on
        self.size = len(self.flanks)

    def rows(self, q, v):
        e = self.impact
        E, sp, sg = e._errors(q)
        g, W, N, hi = [], [], [], []
        for i in self.flanks:
            sign = 1.0 if i == 0 else -1.0
            w_pen = e.pen_rows[i]
            d = w_pen @ q + sign * E - e.B0
            grad = w_pen if sp == 0.0 and sg == 0.0 else \
                w_pen + sign * (sp * e.w_theta_p + sg * e.w_theta_g)
            g.append(d)
            W.append(grad)
            N.append(-e.force_rows[i])         # the load acts against the flank's m
            hi.append(max(e._unclamped(e.mesh_stiffness(q) * d, grad @ v), 0.0))
        return np.array(g), W, N, np.array(hi)

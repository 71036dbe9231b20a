"""Periodic functions of a gear mesh's position: the mesh stiffness and the static
transmission error (docs/numerics.md, "Mesh stiffness and transmission error").

The mesh position is counted in mesh cycles (one base pitch of travel along the line of
action): x = z_p theta_p / (2 pi), theta_p the pinion's rotation [rad]; the phase is
phi = x - floor(x) in [0, 1). A :class:`MeshFunction` of phi is

- 'constant': ``mean`` (the paper's contact spring);
- 'contact-ratio': one tooth pair's stiffness ``single`` while one pair carries the load,
  ``double`` while two do. A spur mesh of transverse contact ratio eps_a (1 < eps_a < 2)
  has two pairs in contact over the first eps_a - 1 of each cycle, one over the rest;
  ``smoothing`` [cycles] turns each step into a linear ramp of that width (the mean stays).
  A helical mesh (``overlap_ratio`` eps_b > 0) carries its load on contact lines inclined
  across the face: the number of lines in contact n(phi) = L(phi) / L_1 (their total
  length over one line's) varies continuously between floor and ceil of eps_a + eps_b, and
  the stiffness is single + (double - single) (n - 1), affine in the contact-line length
  (docs/numerics.md). Its mean is single + (double - single) (eps_a - 1);
- 'table': values at phi_i = i / N over one cycle, linear and periodic in between;
- 'harmonics': ``mean`` + sum of A_n cos(2 pi n phi + psi_n) over (n, A_n, psi_n).

Stiffness in N/m (on the pitch circle, per unit tangential tooth load, as the contact
spring k of rotor/gear.py), transmission error in m (along the pitch circle, added to S
as a pitch error is).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

TWO_PI = 2.0 * math.pi
MESH_KINDS = ("constant", "contact-ratio", "table", "harmonics")
# The kernel's codes (GK_CONSTANTS of rotor/kernel/gk_records.h)
_KERNEL_KINDS = {"constant": "MESH_CONSTANT", "contact-ratio": "MESH_CONTACT_RATIO",
                 "table": "MESH_TABLE", "harmonics": "MESH_HARMONICS"}


def mesh_phase(teeth: int, theta: float) -> float:
    """phi in [0, 1): the fraction of the current mesh cycle at pinion rotation theta
    [rad] of a pinion with ``teeth`` teeth (the kernel computes it with the same
    operations)."""
    x = teeth * theta / TWO_PI
    return x - math.floor(x)


def _box(phi: float, width: float, smoothing: float) -> float:
    """The periodic indicator of [0, width) at phi, averaged over a window of
    ``smoothing`` cycles centred on phi (0: the indicator itself)."""
    if smoothing <= 0.0:
        return 1.0 if phi < width else 0.0
    lo, hi = phi - 0.5 * smoothing, phi + 0.5 * smoothing
    covered = 0.0
    for j in (-1.0, 0.0, 1.0):
        covered += max(0.0, min(hi, j + width) - max(lo, j))
    return covered / smoothing


def lines_in_contact(phi: float, contact_ratio: float, overlap_ratio: float = 0.0,
                     smoothing: float = 0.0) -> float:
    """n(phi): the tooth pairs in contact (spur), or the contact lines' total length over
    one line's (helical: each line spans overlap_ratio base pitches across the face; the
    line j leads at u_j = phi + j and covers [u_j - eps_b, u_j] of the path [0, eps_a],
    in base pitches). Its mean over a cycle is ``contact_ratio``."""
    ea, eb = contact_ratio, overlap_ratio
    if eb <= 0.0:
        whole = math.floor(ea)
        return whole + _box(phi, ea - whole, smoothing)
    total, j = 0.0, 0
    while j < ea + eb + 1.0:
        u = phi + j
        total += max(0.0, min(u, ea) - max(u - eb, 0.0))
        j += 1
    return total / eb


@dataclass(frozen=True)
class MeshFunction:
    """A periodic function of the mesh phase; see the module docstring. Units: N/m for a
    stiffness, m for a transmission error."""

    kind: str = "constant"
    mean: float = 0.0                 # 'constant' and 'harmonics'
    single: float = 0.0               # 'contact-ratio': one pair's stiffness [N/m]
    double: float = 0.0               # two pairs' [N/m]
    contact_ratio: float = 1.0        # transverse eps_a
    overlap_ratio: float = 0.0        # eps_b (helical), 0 for spur
    smoothing: float = 0.0            # ramp width [mesh cycles] (spur)
    table: tuple = ()                 # 'table': N values over one cycle
    harmonics: tuple = ()             # 'harmonics': ((n, A_n, psi_n [rad]), ...)

    def __post_init__(self):
        if self.kind not in MESH_KINDS:
            raise ValueError(f"mesh function kind: expected one of {MESH_KINDS}, "
                             f"got {self.kind!r}")
        if self.kind == "contact-ratio":
            if not 1.0 <= self.contact_ratio < 3.0:
                raise ValueError("contact_ratio: expected 1 <= eps_a < 3, got "
                                 f"{self.contact_ratio!r}")
            if self.overlap_ratio < 0.0 or not 0.0 <= self.smoothing < 1.0:
                raise ValueError("overlap_ratio >= 0 and 0 <= smoothing < 1 expected")
            if self.overlap_ratio > 0.0 and self.smoothing > 0.0:
                raise ValueError("smoothing is for a spur mesh: a helical one "
                                 "(overlap_ratio > 0) varies continuously already")
        if self.kind == "table" and len(self.table) < 2:
            raise ValueError("a mesh table needs at least 2 values over the cycle")

    @property
    def varies(self) -> bool:
        """Whether the function changes with the mesh position."""
        return self.kind != "constant" and not (self.kind == "harmonics" and not self.harmonics)

    def __call__(self, phi: float):
        """(value, d value / d phi) at the phase phi in [0, 1); the slope is per mesh
        cycle (multiply by z_p / 2 pi for one per pinion radian). 'contact-ratio' reports
        a zero slope: only a stiffness uses it, and a stiffness's slope enters nothing."""
        kind = self.kind
        if kind == "constant":
            return self.mean, 0.0
        if kind == "harmonics":
            value, slope = self.mean, 0.0
            for n, amp, psi in self.harmonics:
                arg = TWO_PI * n * phi + psi
                value += amp * math.cos(arg)
                slope -= amp * TWO_PI * n * math.sin(arg)
            return value, slope
        if kind == "table":
            n = len(self.table)
            x = phi * n
            k = int(x) % n
            c0, c1 = self.table[k], self.table[(k + 1) % n]
            return c0 + (x - int(x)) * (c1 - c0), (c1 - c0) * n
        lines = lines_in_contact(phi, self.contact_ratio, self.overlap_ratio, self.smoothing)
        return self.single + (self.double - self.single) * (lines - 1.0), 0.0

    def curvature(self, phi: float) -> float:
        """d^2 value / d phi^2 at phi (per mesh cycle squared): the harmonics' only; the
        others are piecewise linear, where it is zero or undefined."""
        if self.kind != "harmonics":
            return 0.0
        return -sum(amp * (TWO_PI * n) ** 2 * math.cos(TWO_PI * n * phi + psi)
                    for n, amp, psi in self.harmonics)

    def kernel_fields(self, kernel, prefix: str) -> dict:
        """This function's fields of the kernel's gear record (GK_MESH_FUNCTION_FIELDS of
        rotor/kernel/gk_records.h) under ``prefix`` ('stiffness' or 'ste')."""
        if self.kind == "table":
            pool = [float(x) for x in self.table]
        elif self.kind == "harmonics":
            pool = [float(x) for h in self.harmonics for x in h]
        else:
            pool = []
        n = len(self.table) if self.kind == "table" else len(self.harmonics)
        return {f"{prefix}_kind": kernel.code(_KERNEL_KINDS[self.kind]),
                f"{prefix}_table": kernel.doubles(pool), f"{prefix}_n": n,
                f"{prefix}_mean": float(self.mean), f"{prefix}_single": float(self.single),
                f"{prefix}_double": float(self.double),
                f"{prefix}_ratio": float(self.contact_ratio),
                f"{prefix}_overlap": float(self.overlap_ratio),
                f"{prefix}_smoothing": float(self.smoothing)}

    def average(self) -> float:
        """The mean over one mesh cycle (the reference stiffness of the Newton tangent and
        of the potential; rotor/gear.py)."""
        if self.kind in ("constant", "harmonics"):
            return self.mean
        if self.kind == "table":
            return sum(self.table) / len(self.table)
        return self.single + (self.double - self.single) * (self.contact_ratio - 1.0)

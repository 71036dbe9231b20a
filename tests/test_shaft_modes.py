"""Shaft free vibration through the real assembly, against closed forms.

Every case builds rotor.shaft.Shaft objects (plus Disk / Bearing where needed), assembles
them with rotor.model.assemble, and solves K x = w^2 M x with scipy.linalg.eigh (or, with
spin, the gyroscopic quadratic problem as a first-order state-space problem).

References are docs/validation.md unless a docstring says otherwise.

About "Euler-Bernoulli" here: rotor/beam.py keeps the rotary inertia of the section when
``shear=False`` (Phi = 0 gives "Euler-Bernoulli with rotary inertia", i.e. the Rayleigh
beam). The classical beta_n L tables are for a beam *without* rotary inertia. For the
L/d = 50 shaft of the convergence study the rotary inertia lowers the 4th free-free
frequency by 0.35 %, so a mesh study against the table would plateau there. The mesh
studies therefore use the exact Rayleigh-beam frequencies (roots of the analytical
frequency determinant, computed below, whose rotary-inertia-free limit reproduces the
tabulated beta_n L), and the tabulated beta_n L are checked on a slender shaft
(L/d = 200), where the rotary-inertia shift (< 0.03 %) is far below the tolerance.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg as sl
from scipy.optimize import brentq

from rotor.elements import Bearing, Disk, Gyroscopic
from rotor.model import assemble
from rotor.shaft import Shaft

# Steel
E_STEEL, RHO_STEEL, NU_STEEL = 206e9, 7850.0, 0.3
G_STEEL = E_STEEL / (2.0 * (1.0 + NU_STEEL))

LATERAL = ("v", "w", "theta_y", "theta_z")
CONSTRAINED = {"free": (), "pinned": ("v", "w"), "clamped": LATERAL}

BETA_L = {  # docs/validation.md
    ("free", "free"): (4.7300, 7.8532, 10.9956, 14.1372),
    ("pinned", "pinned"): tuple(n * math.pi for n in range(1, 5)),
    ("clamped", "free"): (1.8751, 4.6941, 7.8548, 10.9955),
}
RIGID_MODES = {("free", "free"): 4, ("pinned", "pinned"): 0, ("clamped", "free"): 0}


def section(d):
    return math.pi * d ** 2 / 4.0, math.pi * d ** 4 / 64.0


def steel_shaft(L, d, n_beam=8, shear=False, **kw):
    return Shaft("s", L, d, E_STEEL, G_STEEL, RHO_STEEL, nu=NU_STEEL, beam_elements=n_beam,
                 shear=shear, **kw)


# ------------------------------------------------------------------------ references
def rayleigh_beam_frequencies(E, I, rho, A, L, bc, n_modes, rotary=True):
    """Exact angular frequencies [rad/s] of a uniform Rayleigh beam (Euler-Bernoulli
    stiffness, translational and rotary inertia), by root finding on the frequency
    determinant of w = C1 cosh(a x) + C2 sinh(a x) + C3 cos(b x) + C4 sin(b x).

    Field equation EI w'''' + rho I w^2 w'' - rho A w^2 w = 0. End conditions: clamped
    w = w' = 0; pinned w = w'' = 0; free w'' = 0 and EI w''' + rho I w^2 w' = 0 (the natural
    condition of the variational form, which the consistent FE mass also uses).
    ``rotary=False`` is the classical Euler-Bernoulli beam of the beta_n L tables.
    """
    rI = rho * I if rotary else 0.0

    def bc_rows(x, kind, om):
        disc = math.sqrt((rI * om ** 2) ** 2 + 4.0 * E * I * rho * A * om ** 2)
        a = math.sqrt((-rI * om ** 2 + disc) / (2.0 * E * I))
        b = math.sqrt((rI * om ** 2 + disc) / (2.0 * E * I))
        # cosh/sinh columns scaled by 1/cosh(a L) so the determinant stays O(1)
        ch, sh = math.cosh(a * x) / math.cosh(a * L), math.sinh(a * x) / math.cosh(a * L)
        c, s = math.cos(b * x), math.sin(b * x)
        p0 = np.array([ch, sh, c, s])
        p1 = np.array([a * sh, a * ch, -b * s, b * c])
        p2 = np.array([a * a * ch, a * a * sh, -b * b * c, -b * b * s])
        p3 = np.array([a ** 3 * sh, a ** 3 * ch, b ** 3 * s, -b ** 3 * c])
        rows = {"clamped": (p0, p1), "pinned": (p0, p2),
                "free": (p2, E * I * p3 + rI * om ** 2 * p1)}[kind]
        return [r / np.max(np.abs(r)) for r in rows]

    def det(om):
        return np.linalg.det(np.array(bc_rows(0.0, bc[0], om) + bc_rows(L, bc[1], om)))

    scale = math.sqrt(E * I / (rho * A)) / L ** 2      # omega = (beta L)^2 * scale
    grid = np.linspace(0.5, (n_modes + 1.5) ** 2 * 12.0, 8000) * scale
    vals = np.array([det(om) for om in grid])
    roots = []
    for i in np.nonzero(vals[:-1] * vals[1:] < 0)[0]:
        roots.append(brentq(det, grid[i], grid[i + 1], xtol=1e-13 * grid[i], rtol=1e-15))
        if len(roots) == n_modes:
            break
    assert len(roots) == n_modes
    return np.array(roots)


def timoshenko_pinned_frequency(E, G, rho, A, I, kappa, k):
    """Lower root of the exact Timoshenko dispersion relation for wavenumber k:
    E I k^4 - rho A w^2 - (rho I + E I rho/(kappa G)) k^2 w^2 + (rho I rho/(kappa G)) w^4 = 0.
    For pinned-pinned ends, w = sin(k x), psi = cos(k x) with k = n pi / L is exact."""
    a = rho * I * rho / (kappa * G)
    b = -(rho * A + (rho * I + E * I * rho / (kappa * G)) * k ** 2)
    c = E * I * k ** 4
    return math.sqrt(2.0 * c / (-b + math.sqrt(b * b - 4.0 * a * c)))  # stable lower root


# --------------------------------------------------------------------------- helpers
def subset(model, shaft, dofs, constrained=()):
    """Global indices of the shaft's DOFs named in ``dofs`` (beam: u, v, w, theta_y,
    theta_z; torsion: theta_x), without the (node, dof) pairs in ``constrained``."""
    out = []
    for i, name in enumerate(model.layout.names):
        sname, node, dof = name.split(".")
        if sname == shaft and dof in dofs and (node, dof) not in constrained:
            out.append(i)
    return np.array(out)


def assert_decoupled(model, idx, *matrices):
    """The block of each matrix between ``idx`` and the other DOFs is exactly zero."""
    other = np.setdiff1d(np.arange(model.n), idx)
    for X in (model.M, model.K) + matrices:
        assert np.abs(X[np.ix_(idx, other)]).max(initial=0.0) == 0.0


def end_constraints(model, bc):
    """(node, dof) pairs removed by exact elimination for end conditions bc = (left, right)."""
    n_last = len(model.layout.dofs["s"].beam_x) - 1
    return ([(f"b0", d) for d in CONSTRAINED[bc[0]]]
            + [(f"b{n_last}", d) for d in CONSTRAINED[bc[1]]])


PLANES = (("v", "theta_z"), ("w", "theta_y"))


def assert_mirrored_planes(model, shaft, constrained=()):
    """The (w, theta_y) plane's M and K are the (v, theta_z) plane's under the sign change
    theta_y = -theta_z, bit for bit (so both planes have the same frequencies by
    construction, with no round-off in the comparison). Returns the (v, theta_z) indices."""
    iv, iw = (subset(model, shaft, plane, constrained) for plane in PLANES)
    sign = np.array([-1.0 if model.layout.names[i].endswith("theta_z") else 1.0 for i in iv])
    for X in (model.M, model.K):
        assert np.array_equal(X[np.ix_(iw, iw)], sign[:, None] * X[np.ix_(iv, iv)] * sign)
    return iv


def bending_frequencies(shaft, bc, n_modes=4):
    """The lowest ``n_modes`` elastic bending frequencies [rad/s] of one shaft with end
    conditions bc, in the (v, theta_z) plane.

    Each plane's DOFs are checked to be exactly decoupled from everything else (axial,
    torsion, other plane), and the (w, theta_y) plane's M and K to be the (v, theta_z)
    plane's under the sign change theta_y = -theta_z, bit for bit, so both planes have the
    same frequencies by construction. (Comparing the two planes' eigenvalues instead is
    decided by round-off: eigh's error on the lowest one is about eps * w_max^2 / w_1^2,
    1e-9 relative on a 32-element mesh, and it depends on the BLAS kernels of the CPU.)
    The two rigid-body modes per plane of the free-free case are skipped."""
    model = assemble([shaft], [])
    cons = end_constraints(model, bc)
    n_rigid = RIGID_MODES[bc] // 2
    for plane in PLANES:
        assert_decoupled(model, subset(model, "s", plane))
    iv = assert_mirrored_planes(model, "s", cons)
    w2 = sl.eigh(model.K[np.ix_(iv, iv)], model.M[np.ix_(iv, iv)], eigvals_only=True)
    if n_rigid:
        assert np.all(np.abs(w2[:n_rigid]) < 1e-8 * w2[n_rigid])
    return np.sqrt(w2[n_rigid:n_rigid + n_modes])


def rates(h, err):
    """Observed orders log(e_i / e_{i+1}) / log(h_i / h_{i+1})."""
    h, err = np.asarray(h, float), np.asarray(err, float)
    h = h.reshape((-1,) + (1,) * (err.ndim - 1))
    return np.log(err[:-1] / err[1:]) / np.log(h[:-1] / h[1:])


# ---------------------------------------------------------------- bending, EB shaft
def test_rayleigh_reference_reproduces_tabulated_beta_L():
    """Oracle check: the frequency-determinant solver without rotary inertia reproduces the
    docs/validation.md beta_n L for all three end conditions to their 4 printed decimals
    (|d(beta L)| < 6e-5)."""
    A, I = section(0.02)
    scale = math.sqrt(E_STEEL * I / (RHO_STEEL * A))
    for bc, table in BETA_L.items():
        om = rayleigh_beam_frequencies(E_STEEL, I, RHO_STEEL, A, 1.0, bc, 4, rotary=False)
        np.testing.assert_allclose(np.sqrt(om / scale), table, rtol=0, atol=6e-5)


def test_free_free_bending_mesh_convergence():
    """Free-free Euler-Bernoulli steel shaft, L = 1 m, d = 0.02 m, 4/8/16/32 elements.

    Reference: exact Rayleigh-beam frequencies (the model's Phi = 0 physics, see the module
    docstring), whose no-rotary-inertia limit is docs/validation.md beta_n L = 4.7300, 7.8532,
    10.9956, 14.1372. Modes 1-4, each in both planes, rigid-body modes skipped.
    Tolerance: error decreasing monotonically, final (32 elements) relative error < 0.1 %
    for every mode, and observed rate between the last two meshes > 3 (cubic Hermite:
    frequency error ~ h^4)."""
    L, d = 1.0, 0.02
    A, I = section(d)
    ref = rayleigh_beam_frequencies(E_STEEL, I, RHO_STEEL, A, L, ("free", "free"), 4)
    meshes = (4, 8, 16, 32)
    err = np.array([bending_frequencies(steel_shaft(L, d, n), ("free", "free"))[:4] / ref - 1
                    for n in meshes])
    print("\nfree-free EB relative errors (rows 4, 8, 16, 32 elements; modes 1-4):\n", err)
    assert np.all(err > 0)                        # consistent mass: upper bounds
    assert np.all(np.diff(err, axis=0) < 0)       # monotone convergence
    r = rates(L / np.array(meshes), err)
    print("observed rates:\n", r)
    assert np.all(err[-1] < 1e-3)
    assert np.all(r[-1] > 3.0)
    assert np.all(r[-1] < 4.5)


@pytest.mark.parametrize("bc", [("pinned", "pinned"), ("clamped", "free")])
def test_bending_supported_mesh_convergence(bc):
    """Pinned-pinned (v = w = 0 at both ends) and clamped-free (all lateral DOFs of node 0
    removed), by exact elimination of the DOF rows/columns. L = 1 m, d = 0.02 m, EB.

    Reference: exact Rayleigh-beam frequencies (pinned-pinned: w^2 = EI k^4 / (rho A +
    rho I k^2), k = n pi / L; clamped-free: frequency determinant). Modes 1-4.
    Tolerance: monotone convergence over 4/8/16/32 elements, final relative error < 1e-4,
    last observed rate > 3 (h^4)."""
    L, d = 1.0, 0.02
    A, I = section(d)
    ref = rayleigh_beam_frequencies(E_STEEL, I, RHO_STEEL, A, L, bc, 4)
    if bc == ("pinned", "pinned"):
        k = np.arange(1, 5) * math.pi / L
        np.testing.assert_allclose(
            ref, np.sqrt(E_STEEL * I * k ** 4 / (RHO_STEEL * A + RHO_STEEL * I * k ** 2)),
            rtol=1e-12)
    meshes = (4, 8, 16, 32)
    err = np.array([bending_frequencies(steel_shaft(L, d, n), bc)[:4] / ref - 1
                    for n in meshes])
    print(f"\n{bc} EB relative errors (rows 4, 8, 16, 32 elements):\n", err)
    assert np.all(err > 0)
    assert np.all(np.diff(err, axis=0) < 0)
    r = rates(L / np.array(meshes), err)
    print("observed rates:\n", r)
    assert np.all(err[-1] < 1e-4)
    assert np.all(r[-1] > 3.0)


@pytest.mark.parametrize("bc", list(BETA_L))
def test_bending_matches_tabulated_beta_L_slender(bc):
    """docs/validation.md closed forms omega_n = (beta_n L)^2 sqrt(E I / (rho A L^4)) with the
    tabulated beta_n L (free-free, pinned-pinned, clamped-free), first 4 elastic modes, each
    in both planes. Slender EB shaft L = 1 m, d = 0.005 m (L/d = 200), 32 elements, so that
    the model's rotary inertia shifts the frequencies by < 0.03 %.
    Tolerance: 0.1 % relative."""
    L, d = 1.0, 0.005
    A, I = section(d)
    ref = np.array(BETA_L[bc]) ** 2 * math.sqrt(E_STEEL * I / (RHO_STEEL * A * L ** 4))
    err = bending_frequencies(steel_shaft(L, d, 32), bc)[:4] / ref - 1
    print(f"\n{bc} vs tabulated beta L, L/d = 200:", err)
    assert np.all(np.abs(err) < 1e-3)


# ------------------------------------------------------------------ torsion and axial
def test_torsion_clamped_free_convergence():
    """Torsion, clamped-free (theta_x removed at station 0), torsion mesh 4..64 elements.

    Reference: docs/validation.md omega_n = (2n - 1) pi / (2L) sqrt(G / rho), modes 1-3.
    Tolerance: monotone convergence, observed rate 2 +- 0.2 between the last two meshes
    (linear elements, consistent mass: error ~ h^2), final error (64 elements) < 1e-3 for
    modes 1-3. Also: the torsion-only model gives the same torsion block."""
    L, d = 1.0, 0.02
    n_modes = np.arange(1, 4)
    ref = (2 * n_modes - 1) * math.pi / (2 * L) * math.sqrt(G_STEEL / RHO_STEEL)
    meshes = (4, 8, 16, 32, 64)
    err = []
    for n in meshes:
        shaft = steel_shaft(L, d, 4, torsion_elements=n)
        full = assemble([shaft], [])
        idx = subset(full, "s", ("theta_x",), [("t0", "theta_x")])
        assert_decoupled(full, subset(full, "s", ("theta_x",)))
        w = np.sqrt(sl.eigh(full.K[np.ix_(idx, idx)], full.M[np.ix_(idx, idx)],
                            eigvals_only=True))
        tor = assemble([shaft], [], torsion_only=True)
        assert tor.n == n + 1
        np.testing.assert_array_equal(tor.K[1:, 1:], full.K[np.ix_(idx, idx)])
        np.testing.assert_array_equal(tor.M[1:, 1:], full.M[np.ix_(idx, idx)])
        err.append(w[:3] / ref - 1)
    err = np.array(err)
    r = rates(L / np.array(meshes), err)
    print("\ntorsion clamped-free relative errors (4..64 elements; modes 1-3):\n", err,
          "\nobserved rates:\n", r)
    assert np.all(err > 0)
    assert np.all(np.diff(err, axis=0) < 0)
    assert np.all(err[-1] < 1e-3)
    assert np.all(np.abs(r[-1] - 2.0) < 0.2)


def test_axial_clamped_free_convergence():
    """Axial (u DOFs of the beam part), clamped-free (u removed at node 0), 4..64 beam
    elements.

    Reference: docs/validation.md omega_n = (2n - 1) pi / (2L) sqrt(E / rho), modes 1-3.
    Tolerance: monotone convergence, rate 2 +- 0.2 (linear axial elements, consistent mass),
    final error < 1e-3."""
    L, d = 1.0, 0.02
    n_modes = np.arange(1, 4)
    ref = (2 * n_modes - 1) * math.pi / (2 * L) * math.sqrt(E_STEEL / RHO_STEEL)
    meshes = (4, 8, 16, 32, 64)
    err = []
    for n in meshes:
        model = assemble([steel_shaft(L, d, n)], [])
        idx = subset(model, "s", ("u",), [("b0", "u")])
        assert len(idx) == n
        assert_decoupled(model, subset(model, "s", ("u",)))
        w = np.sqrt(sl.eigh(model.K[np.ix_(idx, idx)], model.M[np.ix_(idx, idx)],
                            eigvals_only=True))
        err.append(w[:3] / ref - 1)
    err = np.array(err)
    r = rates(L / np.array(meshes), err)
    print("\naxial clamped-free relative errors (4..64 elements; modes 1-3):\n", err,
          "\nobserved rates:\n", r)
    assert np.all(err > 0)
    assert np.all(np.diff(err, axis=0) < 0)
    assert np.all(err[-1] < 1e-3)
    assert np.all(np.abs(r[-1] - 2.0) < 0.2)


# ---------------------------------------------------------- Timoshenko vs EB (Rayleigh)
def kappa_cowper(nu):
    return 6.0 * (1.0 + nu) / (7.0 + 6.0 * nu)      # docs/validation.md, solid section


def test_timoshenko_stubby_pinned_pinned():
    """Stubby steel shaft L/d = 5 (L = 0.1 m, d = 0.02 m), pinned-pinned, 64 elements.

    Reference: exact Timoshenko dispersion relation, lower root, k = n pi / L, Cowper's
    kappa = 6 (1 + nu) / (7 + 6 nu) (docs/validation.md); modes n = 1-4, both planes.
    Tolerance: 0.5 % relative. Also: the EB model (shear=False, with rotary inertia)
    matches w^2 = EI k^4 / (rho A + rho I k^2) to 0.5 %, and Timoshenko is clearly lower
    than EB: by more than 2 % on mode 1, and by the exact ratio to within 0.1 %."""
    L, d = 0.1, 0.02
    A, I = section(d)
    kap = kappa_cowper(NU_STEEL)
    k = np.arange(1, 5) * math.pi / L
    ref_t = np.array([timoshenko_pinned_frequency(E_STEEL, G_STEEL, RHO_STEEL, A, I, kap, kk)
                      for kk in k])
    ref_eb = np.sqrt(E_STEEL * I * k ** 4 / (RHO_STEEL * A + RHO_STEEL * I * k ** 2))
    w_t = bending_frequencies(steel_shaft(L, d, 64, shear=True), ("pinned", "pinned"))[:4]
    w_eb = bending_frequencies(steel_shaft(L, d, 64, shear=False), ("pinned", "pinned"))[:4]
    err_t, err_eb = w_t / ref_t - 1, w_eb / ref_eb - 1
    drop = 1 - w_t / w_eb
    print("\nstubby L/d=5: Timoshenko err", err_t, "\n  EB err", err_eb,
          "\n  Timoshenko below EB by", drop, "(exact", 1 - ref_t / ref_eb, ")")
    assert np.all(np.abs(err_t) < 5e-3)
    assert np.all(np.abs(err_eb) < 5e-3)
    assert drop[0] > 0.02
    assert np.all(np.diff(drop) > 0)              # shear matters more at short wavelengths
    np.testing.assert_allclose(w_t / w_eb, ref_t / ref_eb, rtol=1e-3)


def element_phi(L_elem, d):
    A, I = section(d)
    return 12 * E_STEEL * I / (kappa_cowper(NU_STEEL) * G_STEEL * A * L_elem ** 2)


@pytest.mark.parametrize("L,d,meshes,order", [(0.1, 0.02, (4, 8, 16, 32), 2.0),
                                               (1.0, 0.01, (2, 4, 8), 4.0)])
def test_timoshenko_mesh_convergence(L, d, meshes, order):
    """Pinned-pinned Timoshenko shaft against the exact dispersion relation (lower root,
    modes 1-2), refining the mesh.

    The element (Friswell Sec. 5.4 = the interdependent-interpolation element with its
    consistent mass) has shape functions that depend on the element's own
    Phi_e = 12 E I / (kappa G A h^2), which grows as h^-2. For Phi_e << 1 they are the cubic
    Hermite ones (error ~ h^4); for Phi_e >> 1 both w and psi tend to linear interpolation,
    so the consistent translational mass is that of linear elements and the asymptotic
    frequency error is ~ h^2. Stubby L/d = 5 with 4..32 elements has Phi_e = 1.4..90
    (shear-dominated: expected order 2); slender L/d = 100 with 2..8 elements has
    Phi_e < 0.015 (expected order 4).
    Tolerance: monotone convergence; last observed rate within 0.3 of the expected order."""
    A, I = section(d)
    kap = kappa_cowper(NU_STEEL)
    ref = np.array([timoshenko_pinned_frequency(E_STEEL, G_STEEL, RHO_STEEL, A, I, kap,
                                                n * math.pi / L) for n in (1, 2)])
    err = np.array([bending_frequencies(steel_shaft(L, d, n, shear=True),
                                        ("pinned", "pinned"), 2) / ref - 1 for n in meshes])
    r = rates(L / np.array(meshes), err)
    phis = [element_phi(L / n, d) for n in meshes]
    print(f"\nTimoshenko L/d = {L / d:g}, Phi_e = {np.round(phis, 4)}, errors (modes 1-2):\n",
          err, "\nrates:\n", r)
    assert np.all(err > 0)
    assert np.all(np.diff(err, axis=0) < 0)
    assert np.all(np.abs(r[-1] - order) < 0.3)


def test_timoshenko_equals_eb_for_slender_shaft():
    """Slender steel shaft L/d = 100 (L = 1 m, d = 0.01 m), pinned-pinned, 32 elements.

    Reference: Timoshenko (shear=True) and EB (shear=False) model frequencies must agree,
    modes 1-3, within 0.1 % relative (exact shear shift of mode 3: 0.08 %); the Timoshenko
    one stays the lower."""
    L, d = 1.0, 0.01
    w_t = bending_frequencies(steel_shaft(L, d, 32, shear=True), ("pinned", "pinned"))[:3]
    w_eb = bending_frequencies(steel_shaft(L, d, 32, shear=False), ("pinned", "pinned"))[:3]
    rel = 1 - w_t / w_eb
    print("\nslender L/d=100: Timoshenko below EB by", rel)
    assert np.all(rel > 0)
    assert np.all(rel < 1e-3)


# ------------------------------------------------------------- gyroscopic whirl speeds
def whirl_modes(model, Omega, shaft="s"):
    """Undamped whirl modes at spin Omega: (frequencies [rad/s], right vectors) of
    M q'' + Omega G q' + K q = 0, G from the model's Gyroscopic element of ``shaft``.

    The lateral DOFs (exactly decoupled from axial and torsion, checked) are written as the
    first-order state-space problem in the compliance form: with mu = 1/lambda,
    [[0, I], [-K^-1 M, -Omega K^-1 G]] [x; mu x] = mu [x; mu x]. The low modes are the
    largest mu, so they come out to full precision even though the stiff, light shaft puts
    the other eigenvalues orders of magnitude higher."""
    gyro = next(e for e in model.nonlinear if isinstance(e, Gyroscopic)
                and e.name == f"gyroscopic_{shaft}")
    idx = subset(model, shaft, LATERAL)
    assert_decoupled(model, idx, gyro.G)
    M, K, G = (X[np.ix_(idx, idx)] for X in (model.M, model.K, gyro.G))
    np.testing.assert_array_equal(G, -G.T)
    n = len(idx)
    KiM, KiG = np.linalg.solve(K, M), np.linalg.solve(K, G)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-KiM, -Omega * KiG]])
    mu, X = np.linalg.eig(A)
    lam = 1.0 / mu
    keep = lam.imag > 0
    lam, X = lam[keep], X[:n, keep]
    order = np.argsort(lam.imag)
    full = np.zeros((model.n, len(order)), complex)
    full[idx] = X[:, order]
    return lam[order], full


def forward_fraction(model, x, s=0.0, shaft="s"):
    """+1 for a circular forward whirl (orbit v + i w ~ exp(+i w t), the spin sense about
    +e1), -1 for backward, read off the translations (v, w) at station s."""
    lay = model.layout
    node = lay.beam_node(shaft, s)
    V, W = x[lay.beam_dof(shaft, node, 1)], x[lay.beam_dof(shaft, node, 2)]
    return -2.0 * (np.conj(V) * W).imag / (abs(V) ** 2 + abs(W) ** 2)


def classify(model, x, s_mid, a, shaft="s"):
    """'cyl' if the section at s_mid translates more than it tilts (times a), else 'con'."""
    lay = model.layout
    node = lay.beam_node(shaft, s_mid)
    tr = np.linalg.norm(x[[lay.beam_dof(shaft, node, j) for j in (1, 2)]])
    rot = np.linalg.norm(x[[lay.beam_dof(shaft, node, j) for j in (3, 4)]])
    return "cyl" if tr > a * rot else "con"


def rigid_rotor_check(model, Omega, m, Ip, Id, a, k, s_mid, rtol):
    """Lowest 4 whirl modes against the rigid-rotor closed form; returns relative errors."""
    lam, X = whirl_modes(model, Omega)
    lam, X = lam[:4], X[:, :4]
    assert np.all(np.abs(lam.real) < 1e-10 * lam.imag)      # undamped: pure whirl
    w = lam.imag
    kinds = [classify(model, X[:, j], s_mid, a) for j in range(4)]
    assert kinds.count("cyl") == 2 and kinds.count("con") == 2
    cyl = w[[j for j in range(4) if kinds[j] == "cyl"]]
    con = [j for j in range(4) if kinds[j] == "con"]
    disc = math.sqrt((Ip * Omega) ** 2 + 8.0 * k * a * a * Id)
    w_f, w_b = (Ip * Omega + disc) / (2 * Id), (-Ip * Omega + disc) / (2 * Id)
    w_c = math.sqrt(2.0 * k / m)
    j_b, j_f = sorted(con, key=lambda j: w[j])
    errs = {"cyl": cyl / w_c - 1, "forward": w[j_f] / w_f - 1, "backward": w[j_b] / w_b - 1}
    np.testing.assert_allclose(cyl, w_c, rtol=rtol)
    np.testing.assert_allclose(w[j_f], w_f, rtol=rtol)
    np.testing.assert_allclose(w[j_b], w_b, rtol=rtol)
    if Omega > 0:   # whirl sense: the higher conical mode whirls with the spin
        assert forward_fraction(model, X[:, j_f]) > 0.99
        assert forward_fraction(model, X[:, j_b]) < -0.99
    else:
        # Not spinning, the conical pair is one frequency twice: the two planes are mirror
        # images. Checked on the matrices, exactly (the two computed frequencies differ by
        # round-off: 2e-9 with OpenBLAS's Sandybridge kernels on the E = 1e14 Pa shaft).
        assert_mirrored_planes(model, "s")
    return errs, w[j_f], w[j_b]


@pytest.mark.parametrize("Omega", [0.0, 300.0, 1000.0, 3000.0])
def test_gyroscopic_whirl_rigid_rotor_with_disk(Omega):
    """Rigid rotor: very stiff, very light shaft (rho = 1 kg/m^3, E = 1e14 Pa, d = 0.05 m,
    L = 0.4 m) with a disk m = 10 kg, Ip = 0.2, Id = 0.1 kg m^2 at the middle, on two
    isotropic linear bearings k_r = 1e6 N/m (axial k1 = 1e6 N/m) at a = 0.2 m either side.

    Reference: rigid-rotor closed form (docs/validation.md, rotor references: gyroscopic split,
    coincident at Omega = 0): conical modes Id w^2 -/+ Ip Omega w - 2 k a^2 = 0, i.e.
    w_f = (Ip Omega + sqrt((Ip Omega)^2 + 8 k a^2 Id)) / (2 Id), w_b = (-Ip Omega + sqrt(.))
    / (2 Id); cylindrical w = sqrt(2 k / m) independent of Omega.
    Tolerance: 0.5 % relative (the shaft's own mass and flexibility, ~1e-4, are the only
    departures from the rigid rotor); at Omega = 0 the two planes' matrices mirror each
    other exactly; at Omega > 0 the higher conical mode whirls forward and the lower
    backward (orbit sense > 0.99)."""
    m, Ip, Id, a, k = 10.0, 0.2, 0.1, 0.2, 1e6
    shaft = Shaft("s", 2 * a, 0.05, 1e14, 1e14 / 2.6, 1.0, beam_elements=4,
                  torsion_elements=0, gyroscopic=True, direction=(1.0, 0.0, 0.0))
    elements = [Disk("disk", "s", a, m, Ip, Id),
                Bearing("b1", "s", 0.0, k_r=k, k1=1e6), Bearing("b2", "s", 2 * a, k_r=k, k1=1e6)]
    model = assemble([shaft], elements)
    errs, w_f, w_b = rigid_rotor_check(model, Omega, m, Ip, Id, a, k, a, 5e-3)
    print(f"\nOmega = {Omega}: w_f = {w_f:.3f}, w_b = {w_b:.3f}, rel errors {errs}")


def test_gyroscopic_whirl_rigid_cylinder_shaft_only():
    """The shaft's own gyroscopic matrix: a rigid solid steel cylinder (E = 1e14 Pa,
    Timoshenko elements, d = 0.2 m, L = 0.2 m, no disk) on bearings k_r = 1e6 N/m at its ends,
    at Omega = 0 and 1000 rad/s.

    Reference: the same rigid-rotor closed form with m = rho A L, Ip = m d^2 / 8,
    Id = m (d^2 / 16 + L^2 / 12), a = L / 2 (cubic beam shape functions carry rigid-body
    motion exactly, so the consistent mass and gyroscopic matrices integrate these exactly).
    Tolerance: 0.5 % relative, whirl sense as in the disk case."""
    L, d, k = 0.2, 0.2, 1e6
    A, I = section(d)
    m = RHO_STEEL * A * L
    Ip, Id = m * d ** 2 / 8, m * (d ** 2 / 16 + L ** 2 / 12)
    shaft = Shaft("s", L, d, 1e14, 1e14 / 2.6, RHO_STEEL, beam_elements=4,
                  torsion_elements=0, gyroscopic=True)
    elements = [Bearing("b1", "s", 0.0, k_r=k, k1=1e6), Bearing("b2", "s", L, k_r=k, k1=1e6)]
    model = assemble([shaft], elements)
    for Omega in (0.0, 1000.0):
        errs, w_f, w_b = rigid_rotor_check(model, Omega, m, Ip, Id, L / 2, k, L / 2, 5e-3)
        print(f"\nrigid cylinder, Omega = {Omega}: w_f = {w_f:.3f}, w_b = {w_b:.3f}, {errs}")


# ------------------------------------------------- unbalance response (Jeffcott rotor)
def jeffcott_whirl(shaft, disk, k_b, c_b, Omega):
    """Closed-form synchronous whirl of a disk on a massless, simply supported Timoshenko
    shaft in two equal bearings (radial k_b [N/m], damping c_b [N s/m]) at spin Omega
    [rad/s]: complex amplitudes (Z [m] of v + i w, Psi [rad] of theta_z - i theta_y) of
    the disk's centre and tilt, v + i w = Z exp(i Omega t), the unbalance force
    m e Omega^2 exp(i Omega t) along +y at t = 0.

    Flexibility at the disk (station a, b = L - a; force and the moment conjugate to the
    section's slope), by the unit-load method: bending
    [[a^2 b^2, a b (b - a)], [a b (b - a), a^2 - a b + b^2]] / (3 E I L), shear
    [[a b / L, 0], [0, 1 / L]] / (kappa G A) (Cowper's kappa, docs/validation.md "Beams and
    shafts"), and the bearings' rigid-body motion [[a^2 + b^2, a - b], [a - b, 2]] /
    (k L^2) with k = k_b + i Omega c_b. In forward synchronous whirl the disk's equations
    Id theta_y'' + Ip Omega theta_z' = M_y, Id theta_z'' - Ip Omega theta_y' = M_z become
    -(Id - Ip) Omega^2 Psi = M (docs/validation.md "Rotors": the gyroscopic effect), so
        (F^-1 - Omega^2 diag(m, Id - Ip)) [Z, Psi] = [m e Omega^2, 0].
    At mid-span (a = b) the tilt drops out and this is the Jeffcott rotor of
    docs/validation.md, r = m e Omega^2 / |k_s - m Omega^2| with k_s the shaft and bearings
    in series (complex with the bearings' damping: c_b acts through them only)."""
    E, nu, d, L = shaft.youngs_modulus_Pa, shaft.poisson_ratio, shaft.diameter_m, shaft.length_m
    G = E / (2 * (1 + nu))
    A, I = section(d)
    kappa = 6 * (1 + nu) / (7 + 6 * nu)
    a = disk.position_m
    b = L - a
    bending = np.array([[a * a * b * b, a * b * (b - a)],
                        [a * b * (b - a), a * a - a * b + b * b]]) / (3 * E * I * L)
    shear = np.array([[a * b / L, 0.0], [0.0, 1.0 / L]]) / (kappa * G * A)
    k = k_b + 1j * Omega * c_b
    bearings = np.array([[a * a + b * b, a - b], [a - b, 2.0]]) / (k * L * L)
    D = np.linalg.inv(bending + shear + bearings) \
        - Omega ** 2 * np.diag([disk.mass_kg, disk.Id_kg_m2 - disk.Ip_kg_m2])
    Z, Psi = np.linalg.solve(D, [disk.unbalance_kg_m * Omega ** 2, 0.0])
    return Z, Psi


@pytest.mark.parametrize("position, Omega", [(0.3, 500.0), (0.3, 150.0), (0.15, 300.0)],
                         ids=["mid-span-500", "mid-span-150", "off-centre-300"])
def test_jeffcott_scene_unbalance_whirl_matches_the_closed_form(position, Omega):
    """The built-in `jeffcott` scene (10 kg disk, unbalance 1e-4 kg m, on a 0.6 m x 20 mm
    steel Timoshenko shaft with gyroscopic terms, bearings 1e8 N/m and 200 N s/m) in the
    massless-shaft limit (density 0, rigid in torsion: the speed is constant anyway), so
    that jeffcott_whirl's closed form is exact for the model. Cases: the scene's disk at
    mid-span and its 500 rad/s (above the critical speed, 190 rad/s: the whirl is
    11.67 um against the unbalance, phase -180 deg); the same at 150 rad/s (16.91 um in
    phase: there a 1 % stiffness error moves the whirl 2.6 %); the disk moved to 0.15 m at
    300 rad/s (40.19 um, tilted 1.7e-4 rad: the gyroscopic term changes the whirl by 28 %).

    The disk starts on the closed-form orbit (its centre and tilt, their speeds; the
    massless DOFs where the model's dynamic stiffness puts them for that motion, a
    consistent start, not the reference) and runs 0.1 s at the scene's dt = 0.1 ms. If the
    closed form were not the model's steady whirl, the difference would start a free whirl
    of its size. Tolerance: |v + i w - Z exp(i Omega t)| < 1 % of |Z| at every step (so
    amplitude within 1 % and phase within 0.01 rad throughout), and the same for the tilt
    off centre. Measured: 0.12 %, 0.013 %, 0.12 % (Newmark's O(dt^2) error: 0.03 % at
    half the step), tilt 0.12 %."""
    from coupling.scene.build import build_rotor
    from coupling.scene.load import load_scene
    from rotor.integrators import NewmarkStepper, integrate

    scene = load_scene("jeffcott")
    shaft = dataclasses.replace(scene.shafts[0], density_kg_per_m3=0.0, torsion_elements=0,
                                initial_speed_rad_per_s=Omega)
    disk = dataclasses.replace(scene.disks[0], position_m=position)
    scene = dataclasses.replace(scene, shafts=(shaft,), disks=(disk,))
    left, right = scene.bearings
    assert left.radial_stiffness_N_per_m == right.radial_stiffness_N_per_m
    assert left.radial_damping_N_s_per_m == right.radial_damping_N_s_per_m
    Z, Psi = jeffcott_whirl(shaft, disk, left.radial_stiffness_N_per_m,
                            left.radial_damping_N_s_per_m, Omega)
    model = build_rotor(scene)
    lay = model.layout
    rv, rw = (lay.translation_row("shaft", position, e) for e in ((0, 1, 0), (0, 0, 1)))
    ty, tz = (lay.rotation_row("shaft", position, e) for e in ((0, 1, 0), (0, 0, 1)))
    # Phasors X of each disk DOF, DOF = Re(X exp(i Omega t)): v + i w = Z e^{i Omega t}
    # gives w = Re(-i Z e^{i Omega t}); theta_z - i theta_y = Psi e^{i Omega t} likewise.
    disk_dofs = {int(np.flatnonzero(r)[0]): x
                 for r, x in ((rv, Z), (rw, -1j * Z), (tz, Psi), (ty, 1j * Psi))}
    gyro = sum(e.G for e in model.nonlinear if isinstance(e, Gyroscopic))
    dynamic = model.K + 1j * Omega * (model.C + Omega * gyro) - Omega ** 2 * model.M
    lateral = [i for i, name in enumerate(lay.names)
               if name.rsplit(".", 1)[1] in LATERAL and i not in disk_dofs]
    X = np.zeros(lay.n, complex)
    X[list(disk_dofs)] = list(disk_dofs.values())
    X[lateral] = -np.linalg.solve(dynamic[np.ix_(lateral, lateral)],
                                  dynamic[np.ix_(lateral, list(disk_dofs))] @ X[list(disk_dofs)])
    assert not model.M[np.ix_(lateral, lateral)].any()          # massless, as claimed
    q0, v0 = model.initial_state()
    q0, v0 = q0 + X.real, v0 + (1j * Omega * X).real
    t, z, psi = [], [], []

    def record(s, info):
        t.append(s.t)
        z.append(rv @ s.q + 1j * (rw @ s.q))
        psi.append(tz @ s.q - 1j * (ty @ s.q))

    stats = integrate(model, NewmarkStepper(model, rtol=1e-10), 0.1, scene.solver.dt_s,
                      q0, v0, on_step=record)
    assert stats.status == "ok"
    rotating = np.exp(1j * Omega * np.array(t))
    err = np.abs(np.array(z) - Z * rotating).max() / abs(Z)
    fit = np.mean(np.array(z) / rotating)
    print(f"\n|Z| = {abs(Z) * 1e6:.4g} um at {np.degrees(np.angle(Z)):.4g} deg: largest "
          f"departure {err:.2g} of |Z|; mean amplitude ratio {abs(fit / Z):.6f}, phase "
          f"{np.degrees(np.angle(fit / Z)):.2g} deg")
    assert err < 0.01, err
    if abs(Psi) > 0:
        tilt_err = np.abs(np.array(psi) - Psi * rotating).max() / abs(Psi)
        print(f"|Psi| = {abs(Psi):.4g} rad: largest departure {tilt_err:.2g} of |Psi|")
        assert tilt_err < 0.01, tilt_err


# ------------------------------------------------------------------- frame invariance
def rotation_taking_x_to(direction, twist):
    """A rotation matrix R (built independently of rotor.shaft.shaft_frame) with
    R e_x = direction / |direction|, followed by a rotation ``twist`` about that axis."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    ex = np.array([1.0, 0.0, 0.0])
    v, c = np.cross(ex, d), float(ex @ d)
    if np.linalg.norm(v) < 1e-12:
        R = np.eye(3) if c > 0 else np.diag([-1.0, -1.0, 1.0])
    else:
        vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
        R = np.eye(3) + vx + vx @ vx / (1 + c)
    kx = np.array([[0, -d[2], d[1]], [d[2], 0, -d[0]], [-d[1], d[0], 0]])
    T = np.eye(3) + math.sin(twist) * kx + (1 - math.cos(twist)) * kx @ kx
    return T @ R


def oriented_system(R, start=(0.0, 0.0, 0.0)):
    """A steel shaft along R e_x with a disk, two bearings, and extra springs defined in
    *global* directions R e (translation, rotation and offset-point rows), so that the
    layout's global-to-shaft-frame mapping is exercised, not just the local matrices."""
    L, d = 0.6, 0.03
    shaft = Shaft("s", L, d, E_STEEL, G_STEEL, RHO_STEEL, nu=NU_STEEL, start=np.array(start),
                  direction=R @ [1.0, 0.0, 0.0], beam_elements=6, torsion_elements=3,
                  gyroscopic=True)
    elements = [Disk("disk", "s", 0.25, 3.0, 0.01, 0.006),
                Bearing("b1", "s", 0.0, k_r=2e7, k1=1e7), Bearing("b2", "s", L, k_r=3e7, k1=0.0)]
    model = assemble([shaft], elements)
    lay, K = model.layout, model.K.copy()
    g = lambda v: R @ np.asarray(v, float)
    springs = [
        (lay.translation_row("s", 0.6, g([0.0, 1.0, 0.0])), 5e6),          # anisotropic
        (lay.translation_row("s", 0.25, g([1.0, 1.0, 0.5])), 2e6),         # oblique
        (lay.rotation_row("s", 0.0, g([0.3, 1.0, -0.4])), 4e4),            # tilt + twist
        (lay.point_row("s", 0.25, g([0.0, 0.0, 0.05]), g([0.0, 1.0, 0.0])), 1e7),  # mesh-like
    ]
    for w, kk in springs:
        K += kk * np.outer(w, w)
    gyro = next(e for e in model.nonlinear if isinstance(e, Gyroscopic))
    return model, K, gyro.G


def all_frequencies(model, K, G, Omega):
    """All |Im lambda| of M q'' + Omega G q' + K q = 0 on every DOF, compliance form."""
    n = model.n
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(K, model.M), -Omega * np.linalg.solve(K, G)]])
    mu = np.linalg.eigvals(A)
    lam = 1.0 / mu
    return np.sort(lam.imag[lam.imag > 0])


@pytest.mark.parametrize("direction,twist", [((1.0, 2.0, -0.5), 0.0), ((1.0, 2.0, -0.5), 0.7),
                                             ((0.0, 0.0, 1.0), 1.1), ((0.0, 0.0, -1.0), 0.0),
                                             ((-1.0, 0.0, 0.0), 0.3)])
def test_frame_invariance(direction, twist):
    """Frame invariance (no published number: a symmetry of the exact problem).

    (1) A plain shaft with a disk and two bearings along ``direction`` has the same M and K
    and frequencies as along x; (2) the same system plus springs in global directions R e
    (R an independent rotation taking x to ``direction``, with a twist about it), with the
    gyroscopic term at Omega = 0 and 2000 rad/s, has the same whirl frequencies as the
    system along x with springs along e. Also the frame is orthonormal and right-handed
    with e1 along the axis. Tolerance: 1e-9 relative."""
    R = rotation_taking_x_to(direction, twist)
    shaft = Shaft("s", 1.0, 0.02, E_STEEL, G_STEEL, RHO_STEEL, direction=direction)
    F = shaft.frame
    np.testing.assert_allclose(F @ F.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(F) > 0
    np.testing.assert_allclose(F[0], R[:, 0], atol=1e-14)

    def plain(direction):
        s = Shaft("s", 1.0, 0.02, E_STEEL, G_STEEL, RHO_STEEL, direction=direction,
                  beam_elements=8, torsion_elements=2)
        els = [Disk("disk", "s", 0.5, 2.0, 0.004, 0.002),
               Bearing("b1", "s", 0.1, k_r=1e6, k1=1e6), Bearing("b2", "s", 0.9, k_r=1e6)]
        return assemble([s], els)

    m_x, m_d = plain((1.0, 0.0, 0.0)), plain(direction)
    w_x = np.sqrt(np.abs(sl.eigh(m_x.K, m_x.M, eigvals_only=True)))
    w_d = np.sqrt(np.abs(sl.eigh(m_d.K, m_d.M, eigvals_only=True)))
    elastic = w_x > 1e-6 * w_x.max()
    assert np.count_nonzero(~elastic) == 1          # the free torsional rotation
    assert np.all(w_d[~elastic] < 1e-6 * w_x.max())
    np.testing.assert_allclose(w_d[elastic], w_x[elastic], rtol=1e-9)

    ref = oriented_system(np.eye(3))
    rot = oriented_system(R, start=(0.3, -1.0, 2.0))
    for Omega in (0.0, 2000.0):
        f_ref, f_rot = all_frequencies(*ref, Omega), all_frequencies(*rot, Omega)
        np.testing.assert_allclose(f_rot, f_ref, rtol=1e-9)


@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (1.0, 2.0, -0.5), (0.0, 0.0, 1.0),
                                       (0.3, -0.2, -1.0)])
@pytest.mark.parametrize("shear", [False, True])
def test_rigid_body_motions_in_global_terms(direction, shear):
    """Kinematic consistency of the shaft frame and the layout rows (exact, no reference
    number needed): a rigid motion q of a free shaft, written in *global* terms through the
    rows (translation t plus rotation a about the global origin: every section rotates by a
    and every axis point p(s) moves by t + a x p(s)), must

    - be representable exactly (the stacked row equations are consistent, residual < 1e-12),
    - store no energy: |K q| <= 1e-10 |K| |q|,
    - have the exact rigid-body kinetic energy: q^T M q = m |t + a x c|^2 + a^T I_c a, with c
      the centre of mass and I_c = Ip e1 e1^T + Id (1 - e1 e1^T), m = rho A L,
      Ip = rho J L, Id = m (d^2 / 16 + L^2 / 12) (cubic shape functions carry rigid motion
      exactly); 1e-12 relative,
    - move any offset material point (layout.point_row) by t + a x (p(s) + offset).
    Torsion mesh of 3 elements, beam mesh of 5 (non-uniform after refinement)."""
    L, d = 0.7, 0.04
    start = np.array([0.2, -0.4, 1.3])
    shaft = Shaft("s", L, d, E_STEEL, G_STEEL, RHO_STEEL, start=start, direction=direction,
                  beam_elements=5, torsion_elements=3, shear=shear)
    model = assemble([shaft], [])
    lay = model.layout
    e = np.eye(3)
    rng = np.random.default_rng(7)
    for _ in range(3):
        t, a = rng.normal(size=3) * 1e-3, rng.normal(size=3) * 1e-3
        rows, rhs = [], []
        for s in lay.dofs["s"].beam_x:
            p = shaft.point(s)
            for k in range(3):
                rows.append(lay.translation_row("s", s, e[k]))
                rhs.append((t + np.cross(a, p))[k])
                rows.append(lay.rotation_row("s", s, e[k]))
                rhs.append(a[k])
        Rm, b = np.array(rows), np.array(rhs)
        q = np.linalg.lstsq(Rm, b, rcond=None)[0]
        assert np.linalg.norm(Rm @ q - b) < 1e-12 * np.linalg.norm(b)
        assert np.linalg.norm(model.K @ q) <= 1e-10 * np.linalg.norm(model.K, 2) * np.linalg.norm(q)
        A, _ = section(d)
        m = RHO_STEEL * A * L
        Ip, Id = RHO_STEEL * math.pi * d ** 4 / 32 * L, m * (d ** 2 / 16 + L ** 2 / 12)
        e1 = shaft.axis
        Ic = Ip * np.outer(e1, e1) + Id * (np.eye(3) - np.outer(e1, e1))
        vc = t + np.cross(a, shaft.point(L / 2))
        np.testing.assert_allclose(q @ model.M @ q, m * vc @ vc + a @ Ic @ a, rtol=1e-12)
        offset, dirn, s = np.array([0.01, -0.03, 0.02]), np.array([0.6, 0.0, 0.8]), L
        np.testing.assert_allclose(lay.point_row("s", s, offset, dirn) @ q,
                                   (t + np.cross(a, shaft.point(s) + offset)) @ dirn,
                                   rtol=1e-12)


def test_attachment_outside_shaft_is_rejected():
    """Mesh sanity (rotor/shaft.py refine_stations): an attachment beyond the shaft's ends
    must raise instead of silently extending the beam mesh past [0, L]; one within round-off
    of an end (1e-12 m) lands on the end node, and the mesh still spans exactly [0, L]."""
    shaft = steel_shaft(1.0, 0.02, 4)
    for s in (1.2, -0.1):
        with pytest.raises(ValueError, match="outside the shaft"):
            assemble([shaft], [Disk("disk", "s", s, 1.0, 0.01, 0.005)])
    model = assemble([shaft], [Disk("d1", "s", 1.0 + 1e-12, 1.0, 0.01, 0.005),
                               Disk("d0", "s", -1e-12, 1.0, 0.01, 0.005)])
    bx = model.layout.dofs["s"].beam_x
    assert bx[0] == 0.0 and bx[-1] == 1.0 and len(bx) == 5

"""Bearings, losses and the motor against their laws; integrator recovery and iteration
counts."""
from __future__ import annotations

import math

import numpy as np
import pytest

from rotor.elements import Bearing, Disk, Loss
from rotor.motor import Motor, linear_motor_law, table_motor_law
from rotor.integrators import NewmarkStepper, integrate
from rotor.model import assemble
from rotor.shaft import Shaft


def one_node_shaft():
    return Shaft("s", 0.1, 0.01, 2e11, 8e10, rho=7800.0, beam_elements=1, torsion_elements=1)


def test_bilinear_axial_bearing_follows_paper_eq14_and_is_continuous():
    """Paper Eq. 14 in the continuous form of docs/grinder.md: f = k1 e up to a, then
    sign(e) (k1 a + k2 (|e| - a)). The model's axial force (linear K part plus the
    nonlinear element) equals it at every e, the element's force is minus the gradient of
    its potential (central differences, 1e-6), and it is odd in e."""
    b = Bearing("b", "s", 0.0, k_r=1e7, k1=2e5, k2=2e7, a=1e-4)
    model = assemble([one_node_shaft()], [b])
    bare = assemble([one_node_shaft()], [])               # the shaft alone
    wa = model.layout.translation_row("s", 0.0, (1.0, 0.0, 0.0))
    for e in (-3e-4, -1.2e-4, -1e-4, -5e-5, 0.0, 3e-5, 1e-4, 1.0001e-4, 2.5e-4):
        q = e * wa
        f_c, f_n, _ = model.forces(0.0, q, 0 * q)
        # Spring force of the bearing on the shaft node: the model's minus the shaft's.
        total = ((model.K - bare.K) @ q - f_c - f_n) @ wa
        expect = 2e5 * e if abs(e) <= 1e-4 else math.copysign(2e5 * 1e-4 + 2e7 * (abs(e) - 1e-4), e)
        assert total == pytest.approx(expect, rel=1e-12, abs=1e-12)
        assert b.axial_force(e) == pytest.approx(expect, rel=1e-12, abs=1e-12)
        h = 1e-9
        if abs(abs(e) - 1e-4) < 10 * h:
            continue                                       # no derivative at the knee

        def V(x):
            return model.potential(x) - bare.potential(x)
        dV = (V(q + h * wa) - V(q - h * wa)) / (2 * h)
        assert dV == pytest.approx(total, rel=1e-6, abs=1e-6)
    left, right = b.axial_force(1e-4 * (1 - 1e-12)), b.axial_force(1e-4 * (1 + 1e-12))
    assert right - left < 1e-6 * abs(right)     # a jump would be (k2 - k1) a = 1980 N


def test_motor_torque_follows_paper_eq1():
    """T_m = T0(omega) (1 - cos(4 pi f_m (t - t_on))), zero before switch-on; linear law
    T0 = T_s (1 - omega/omega_0) and a table law, interpolated and held at its ends."""
    law = linear_motor_law(0.8, 1500.0)
    assert law(750.0) == pytest.approx(0.4)
    m = Motor("s", 0.05, law, f_mains=50.0, t_on=0.01)
    assert m.torque(0.005, 0.0) == 0.0
    assert m.torque(0.01 + 1 / 400, 0.0) == pytest.approx(0.8)           # quarter period
    assert m.torque(0.01 + 1 / 200, 750.0) == pytest.approx(0.8)          # peak 2 T0
    assert m.torque(0.01 + 1 / 100, 0.0) == pytest.approx(0.0, abs=1e-12)  # 100 Hz period
    steady = Motor("s", 0.05, law, pulsating=False)
    assert steady.torque(0.123, 300.0) == pytest.approx(0.8 * 0.8)
    table = table_motor_law([0.0, 1000.0, 2000.0], [0.8, 0.3, 0.0])
    assert table(500.0) == pytest.approx(0.55) and table(-5.0) == 0.8 and table(3e3) == 0.0


def test_fan_loss_is_quadratic_and_brush_loss_linear_in_speed():
    """Loss elements (docs/grinder.md): fan torque -c w|w|, brush torque -c w, both opposing the
    rotation in either direction; checked through the assembled model's forces."""
    shaft = one_node_shaft()
    fan, brush = Loss("fan", "s", 0.05, "quadratic", 7.5e-8), Loss("brush", "s", 0.05, "linear", 1e-5)
    model = assemble([shaft], [Disk("d", "s", 0.05, 0.1, 1e-4), fan, brush], torsion_only=True)
    w = model.layout.torsion_row("s", 0.05)
    for omega in (1255.0, -300.0):
        v = omega * np.ones(model.n)
        f_c, f_n, _ = model.forces(0.0, np.zeros(model.n), v)
        torque = (f_n - model.C @ v) @ np.ones(model.n)   # all torsion DOFs turn together
        assert torque == pytest.approx(-7.5e-8 * omega * abs(omega) - 1e-5 * omega, rel=1e-12)
    assert w.sum() == pytest.approx(1.0)


def test_failing_step_recovers_by_halving():
    """Step rejection and halving: a motor whose torque falls by 1 N m per rad/s, a slope
    left out of the modified-Newton tangent, makes the iteration contract by about 0.5 per
    iteration at dt = 1e-4 s (too slow for 10 iterations) and by 0.125 at dt/4. The run
    completes through halvings; with no halving allowed it stops with a clear message."""
    from rotor.integrators import IntegrationError

    def run(max_halvings):
        shaft = Shaft("s", 0.1, 0.01, 2e11, 8e10, rho=1e-3, torsion_elements=0)
        steep = Motor("s", 0.05, table_motor_law([0.0, 2.0], [2.0, 0.0]), pulsating=False)
        model = assemble([shaft], [Disk("d", "s", 0.05, 0.0, 1e-4), steep], torsion_only=True)
        st = NewmarkStepper(model, rtol=1e-8, max_iterations=10)
        return integrate(model, st, 2e-3, 1e-4, max_halvings=max_halvings)

    stats = run(8)
    assert stats.halvings > 0 and stats.status == "ok"
    with pytest.raises(IntegrationError, match="did not converge"):
        run(0)


def test_iterations_per_step_stay_flat_as_dt_shrinks():
    """docs/numerics.md: a relative convergence test keeps the iterations per step flat as dt
    falls (an absolute one rose from 1.85 to 43 from 1e-5 to 3e-7 s). grinder-rigid's
    first 3 ms: mean iterations at dt = 3e-7 s no more than at 1e-5 s (+0.2)."""
    from coupling.scene.build import build_rotor
    from coupling.scene.load import load_scene

    means = []
    for dt in (1e-5, 3e-7):
        model = build_rotor(load_scene("grinder-rigid"))
        stats = integrate(model, NewmarkStepper(model, rtol=1e-8), 3e-3, dt)
        means.append(stats.mean_iterations)
    assert means[1] <= means[0] + 0.2, means


def test_a_diverging_iterate_does_not_loosen_the_convergence_test():
    """Regression (found by the generalized-alpha review): the force scale that a group at
    rest is judged against was raised by rejected, diverging iterates, so the halves of a
    failed step accepted an unconverged predictor. One DOF on a softening cubic spring
    (k3 = 1e12, no tangent) from x0 = 1 at dt = 0.1: the run must stop clearly, never
    return a state of 5e9 m as converged."""
    from rotor.elements import Nonlinear
    from rotor.integrators import IntegrationError, NewmarkStepper, integrate
    from rotor.layout import Layout
    from rotor.model import RotorModel
    from rotor.shaft import Shaft

    class Cubic(Nonlinear):
        name = "cubic"

        def evaluate(self, t, q, v, f_c, f_n):
            f_c += 1e12 * q ** 3
            return None

    lay = Layout([Shaft("s", 0.1, 0.01, 2e11, 8e10, rho=1.0, torsion_elements=0)], {"s": []},
                 True)
    model = RotorModel(lay, np.eye(1), np.zeros((1, 1)), np.eye(1), [Cubic()], [])
    finals = []
    try:
        integrate(model, NewmarkStepper(model), 0.1, 0.1, np.ones(1), np.zeros(1),
                  max_halvings=2, on_step=lambda s, info: finals.append(s.q[0]))
    except IntegrationError as exc:
        assert "did not converge" in str(exc) or "non-finite" in str(exc)
    else:
        assert abs(finals[-1]) < 10.0, finals[-1]

"""Partitioned rotor-housing coupling: the rotor and the modal housing each solve their own
Newmark step and exchange seat motion and bearing forces until the interface converges
(docs/numerics.md, "Rotor-housing coupling").

One exchange (Dirichlet-Neumann):

1. the rotor (with the housing's massless DOFs) solves its step (Newton, as
   :class:`rotor.integrators.NewmarkStepper`) with the housing's DOFs held at the current
   guess of their step increment Delta_H;
2. the bearing forces on the seats F_H follow from that rotor state;
3. the housing solves its linear Newmark step under F_H alone (its own M, C, K:
   diagonal modal blocks, plus the seats' static corrections when they are modelled),
   giving Delta_H~;
4. the seat-motion residual is r = S (Delta_H~ - Delta_H) [m], S the seats' rows.

It stops when max|r| <= interface_rtol max|S Delta_H~| (or r is exactly zero). The next
guess is Delta_H + w r: w = 1 for the plain fixed point, and Aitken's dynamic factor
w_k+1 = -w_k r_k . (r_k+1 - r_k) / |r_k+1 - r_k|^2, starting from w_0, for 'aitken'.

The housing's side is its DOFs with mass (the modal coordinates); its massless
static-correction DOFs (the residual flexibility) are solved with the rotor
(rotor/partition.py). The plain exchange contracts like k_b beta dt^2 / m_seat: stiff
bearings on a light housing diverge, and the step fails with a message that says so (the
loop in rotor.integrators.base may then halve the step). The condensed strategy, where
the modal coordinates are DOFs of the rotor's own Newmark system, needs no exchange.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import lu_factor, lu_solve

from rotor.integrators.base import State, StepFailure
from rotor.integrators.newmark import NewmarkStepper
from rotor.partition import interface_failure, partition

RELAXATIONS = ("fixed-point", "aitken")


class PartitionedStepper(NewmarkStepper):
    """Newmark average acceleration on rotor and housing, exchanged each step.

    Parameters
    ----------
    model : RotorModel with its housing as ``model.block`` (coupling.modal_housing)
    relaxation : 'fixed-point' or 'aitken'
    interface_rtol : relative tolerance of the seat motion between two exchanges
    max_interface_iterations : exchanges before the step is declared failed
    aitken_initial : Aitken's first relaxation factor w_0
    rtol, max_iterations : the rotor's Newton iteration, as NewmarkStepper
    """

    def __init__(self, model, relaxation: str = "aitken", interface_rtol: float = 1e-8,
                 max_interface_iterations: int = 50, aitken_initial: float = 0.1,
                 rtol: float = 1e-8, max_iterations: int = 30):
        if relaxation not in RELAXATIONS:
            raise ValueError(f"relaxation: expected one of {RELAXATIONS}, got {relaxation!r}")
        if model.block is None:
            raise ValueError("a partitioned coupling needs a model with a housing block")
        super().__init__(model, rtol=rtol, max_iterations=max_iterations)
        self.name = f"newmark/{relaxation}"
        self.relaxation, self.interface_rtol = relaxation, interface_rtol
        self.max_interface_iterations, self.aitken_initial = max_interface_iterations, aitken_initial
        part = partition(model)
        self.H, self.R = part.housing, part.rotor
        self.Mb, self.Cb, self.Kb = part.Mb, part.Cb, part.Kb
        # What the rotor's bearings put on the housing rows of K and C (their springs and
        # dampers acting on the seats), without the housing's own block.
        self.K_HX, self.C_HX, self.S = part.K_HX, part.C_HX, part.S
        self._housing_lu: dict = {}
        self._housing_factorizations = 0
        self.interface_iterations = 0
        self.max_interface_seen = 0
        self.steps_taken = 0

    @property
    def factorizations(self) -> int:
        return self.newton.factorizations + self._housing_factorizations

    # -- the housing's step: linear, its own matrices only -------------------------------
    def _housing_step(self, F_H, s0: State, dt):
        b, g = self.beta, self.gamma
        cM, cC = 1.0 / (b * dt * dt), g / (b * dt)
        lu = self._housing_lu.get(dt)
        if lu is None:
            lu = lu_factor(self.Kb + cC * self.Cb + cM * self.Mb, check_finite=False)
            self._housing_lu[dt] = lu
            self._housing_factorizations += 1
        q0, v0, a0 = s0.q[self.H], s0.v[self.H], s0.a[self.H]
        a_c = -cM * dt * v0 - (0.5 / b - 1.0) * a0
        v_c = v0 + dt * ((1.0 - g) * a0 + g * a_c)
        rhs = F_H - self.Mb @ a_c - self.Cb @ v_c - self.Kb @ q0
        return lu_solve(lu, rhs, check_finite=False)

    def _seat_forces(self, f_c, f_n, q1, v1):
        """Generalized forces of the bearings (and of anything else acting on the housing,
        such as the motor reaction) on the housing rows [N per modal coordinate]."""
        return (f_c + f_n)[self.H] - self.K_HX @ q1 - self.C_HX @ v1

    # -- the rotor's step with the seats prescribed -------------------------------------
    def _rotor_step(self, s0: State, dt, delta):
        """Newton on the rotor rows with delta[H] held (the shared Newton core on the rotor's
        rows); returns (delta, forces, iterations)."""
        eq = self.equations(s0, dt, rows=self.R,
                            label=f"{self.name}, the rotor with the seats held: ")
        sol = self.newton.solve(eq, delta)
        return sol.delta, (sol.f_c, sol.f_n, sol.states, sol.q1, sol.v1, sol.a1), sol.iterations

    # -- one step: exchanges until the interface converges -------------------------------
    def step(self, s0: State, dt: float):
        t1 = s0.t + dt
        delta = self.predict(s0, dt)
        w = self.aitken_initial if self.relaxation == "aitken" else 1.0
        r_prev, history, newton = None, [], 0
        for k in range(1, self.max_interface_iterations + 1):
            delta, (f_c, f_n, states, q1, v1, a1), it = self._rotor_step(s0, dt, delta)
            newton += it
            d_H = self._housing_step(self._seat_forces(f_c, f_n, q1, v1), s0, dt)
            r_H = d_H - delta[self.H]
            r = self.S @ r_H
            size = np.abs(r).max(initial=0.0)
            history.append(size)
            if not np.isfinite(size):
                break
            if size <= self.interface_rtol * np.abs(self.S @ d_H).max(initial=0.0):
                delta = delta.copy()
                delta[self.H] = d_H
                v1, a1 = self.kinematics(delta, s0, dt)
                f_c, f_n, states = self.model.forces(t1, s0.q + delta, v1)
                self.interface_iterations += k
                self.max_interface_seen = max(self.max_interface_seen, k)
                self.steps_taken += 1
                return State(t1, s0.q + delta, v1, a1, f_n, states), newton
            if self.relaxation == "aitken" and r_prev is not None:
                dr = r - r_prev
                denom = dr @ dr
                if denom > 0.0:
                    w = -w * (r_prev @ dr) / denom
            delta = delta.copy()
            delta[self.H] += w * r_H
            r_prev = r
            if size > 1e8 * max(history[0], 1e-300) and k > 2:
                break                             # plainly diverging: stop early
        raise StepFailure(self._interface_failure(t1, dt, history))

    def _interface_failure(self, t1, dt, history) -> str:
        return interface_failure(t1, dt, self.relaxation, history[0], history[-1],
                                 len(history))

    def extra_stats(self) -> dict:
        """Interface statistics for the run's summary."""
        n = max(self.steps_taken, 1)
        return {"coupling": self.relaxation,
                "mean_interface_iterations_per_step": self.interface_iterations / n,
                "max_interface_iterations_per_step": self.max_interface_seen}

"""The one place GEARS builds a time stepper from solver settings: the run, the studies and
the benchmark all call :func:`make_stepper` (or :func:`scene_stepper` for a scene).

The scheme comes from ``rotor.integrators.SCHEMES``; a housed model whose coupling is
'fixed-point' or 'aitken' gets the partitioned Newmark exchange (coupling.partitioned)
instead. Defaults are the scene keys' defaults (coupling.scene.spec.SolverSpec,
HousingSpec).
"""
from __future__ import annotations

from typing import Optional

from coupling.partitioned import RELAXATIONS, PartitionedStepper
from rotor.integrators import SCHEMES


def make_stepper(model, scheme: str = "newmark", coupling: Optional[str] = None,
                 rtol: float = 1e-8, max_iterations: int = 30, rho_inf: float = 0.9,
                 housing=None):
    """A stepper for ``model``: ``scheme`` (a name of SCHEMES; ``rho_inf`` [-] for
    generalized-alpha), or the partitioned exchange when ``coupling`` is 'fixed-point' or
    'aitken' (its interface settings from ``housing``, a HousingSpec, when given).
    ``rtol`` [-] and ``max_iterations`` set the Newton core of either."""
    if coupling in RELAXATIONS and model.block is not None:
        interface = {} if housing is None else dict(
            interface_rtol=housing.interface_rtol,
            max_interface_iterations=housing.max_interface_iterations,
            aitken_initial=housing.aitken_initial_relaxation)
        return PartitionedStepper(model, coupling, rtol=rtol, max_iterations=max_iterations,
                                  **interface)
    extra = {"rho_inf": rho_inf} if scheme == "generalized-alpha" else {}
    return SCHEMES[scheme](model, rtol=rtol, max_iterations=max_iterations, **extra)


def scene_stepper(scene, model):
    """The stepper of a scene's [solver] (and its housing's coupling)."""
    sv, h = scene.solver, scene.housing
    return make_stepper(model, sv.scheme, h.coupling if h is not None else None, sv.rtol,
                        sv.max_iterations, sv.rho_inf, h)

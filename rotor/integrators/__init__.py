"""Time integrators. ``SCHEMES`` maps a scheme's scene name to its stepper class; each
takes ``(model, rtol=..., max_iterations=...)`` and its own keyword parameters."""
from .base import IntegrationError, StepFailure, integrate
from .bathe import BatheStepper
from .events import EventNewmarkStepper
from .generalized_alpha import GeneralizedAlphaStepper
from .newmark import NewmarkStepper

SCHEMES = {"newmark": NewmarkStepper, "newmark-events": EventNewmarkStepper,
           "generalized-alpha": GeneralizedAlphaStepper, "bathe": BatheStepper}

__all__ = ["SCHEMES", "IntegrationError", "StepFailure", "integrate", "NewmarkStepper",
           "GeneralizedAlphaStepper", "BatheStepper", "EventNewmarkStepper"]

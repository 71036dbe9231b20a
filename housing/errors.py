"""Errors of the housing stage, which the `gears` command reports without a traceback.

``housing`` sits below the rest of GEARS and imports nothing of it, so its errors are its
own; each carries the exit code the command line gives it (2: bad input, 1: a computed
model that failed a self-check), which is how ``coupling.cli`` reports them.
"""
from __future__ import annotations


class HousingError(Exception):
    """Base of the housing stage's errors."""

    exit_code = 1


class HousingInputError(HousingError, ValueError):
    """A housing request, CAD file, modes file or region name that cannot be used as given."""

    exit_code = 2


class HousingNotImplementedError(HousingInputError, NotImplementedError):
    """A housing feature that GEARS does not have yet."""


class HousingCheckError(HousingError):
    """A computed housing model that failed a self-check (rigid-body modes, residuals)."""

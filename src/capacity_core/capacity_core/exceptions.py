"""Exceptions of :mod:`capacity_core`.

Every error raised for bad input is a :class:`ValueError` subclass, so callers
can catch ``ValueError`` or the more specific classes below.
"""

__all__ = [
    "CapacityError",
    "InputShapeError",
    "NonFiniteInputError",
    "LimitsError",
    "DirectionError",
    "RobotModelError",
]


class CapacityError(ValueError):
    """Base class of the package's errors (a ``ValueError``)."""


class InputShapeError(CapacityError):
    """An array argument has the wrong number of dimensions or sizes."""


class NonFiniteInputError(CapacityError):
    """An array argument contains NaN or infinity."""


class LimitsError(CapacityError):
    """Inconsistent limits, e.g. ``tau_min > tau_max`` for some joint."""


class DirectionError(CapacityError):
    """A direction vector is not of unit norm (within tolerance) or is zero."""


class RobotModelError(CapacityError):
    """Unknown robot, frame or joint name, or a model that cannot be loaded."""

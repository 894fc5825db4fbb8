"""Argument checks shared by the public functions (internal)."""

import numpy as np

from .exceptions import InputShapeError, LimitsError, NonFiniteInputError

__all__ = ["as_matrix", "as_vector", "as_limits", "as_finite_array"]


def as_finite_array(name, x, ndim):
    """``x`` as a float64 array with ``ndim`` dimensions and finite entries."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputShapeError(f"{name} must be a numeric array, got {type(x).__name__}") from exc
    if a.ndim != ndim:
        raise InputShapeError(f"{name} must be {ndim}-D, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise NonFiniteInputError(f"{name} contains NaN or inf")
    return a


def as_matrix(name, x):
    """A finite 2-D float array with at least one row and one column."""
    a = as_finite_array(name, x, 2)
    if a.shape[0] == 0 or a.shape[1] == 0:
        raise InputShapeError(f"{name} must be non-empty, got shape {a.shape}")
    return a


def as_vector(name, x, n):
    """A finite 1-D float array of length ``n``."""
    a = as_finite_array(name, x, 1)
    if a.shape[0] != n:
        raise InputShapeError(f"{name} must have shape ({n},), got {a.shape}")
    return a


def as_limits(tau_min, tau_max, n, names=("tau_min", "tau_max")):
    """Validated (lower, upper) limit vectors of length ``n``; lower <= upper."""
    lo = as_vector(names[0], tau_min, n)
    hi = as_vector(names[1], tau_max, n)
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        i = int(bad[0])
        raise LimitsError(
            f"{names[0]} > {names[1]} for index {i} ({lo[i]!r} > {hi[i]!r})"
            + (f" and {bad.size - 1} more" if bad.size > 1 else "")
        )
    return lo, hi

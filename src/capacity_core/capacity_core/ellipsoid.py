"""Force and velocity ellipsoids (for comparison with the polytopes).

Force ellipsoid with (possibly asymmetric, biased) limits: with residual limits
``lo = tau_min - tau_bias``, ``hi = tau_max - tau_bias``, centre
``c = (lo + hi) / 2`` and half widths ``h = (hi - lo) / 2``,

.. math:: E_f = \\{ f : \\| H^{-1} (J^T f - c) \\|_2 \\le 1 \\},\\quad H = diag(h)

which is inscribed in the torque box, hence ``E_f ⊆ P_f``.  For symmetric limits
and no bias it is the classical ellipsoid ``||W^{-1} J^T f|| <= 1``,
``W = diag(tau_max)`` (pycapacity's ``force_ellipsoid``): radii ``1 / sigma_i``
and axes ``U`` of ``svd(J W^{-1})``.
"""

from dataclasses import dataclass

import numpy as np

from ._validation import as_limits, as_matrix, as_vector

__all__ = ["Ellipsoid", "force_ellipsoid", "velocity_ellipsoid"]


@dataclass(frozen=True, eq=False)
class Ellipsoid:
    """``{center + axes @ diag(radii) @ z : |z| <= 1}``.

    Attributes
    ----------
    center : ndarray, shape (m,)
    radii : ndarray, shape (m,)
        Semi-axis lengths, descending; ``inf`` along directions the arm resists
        without torque (rank-deficient J), all 0 when empty.
    axes : ndarray, shape (m, m)
        Orthonormal semi-axis directions (columns).
    empty : bool
        True when the bias leaves no feasible force.
    """

    center: np.ndarray
    radii: np.ndarray
    axes: np.ndarray
    empty: bool = False

    def contains(self, points, tol=1e-9):
        """Boolean mask of the rows of ``points`` (p, m) inside the ellipsoid."""
        P = np.atleast_2d(np.asarray(points, dtype=float)) - self.center
        z = P @ self.axes
        with np.errstate(divide="ignore", invalid="ignore"):
            w = np.where(np.isinf(self.radii), 0.0, z / np.where(self.radii > 0, self.radii, 1.0))
        w = np.where((self.radii == 0) & (np.abs(z) > tol), np.inf, w)
        return np.einsum("ij,ij->i", w, w) <= 1.0 + tol


def force_ellipsoid(J, tau_min, tau_max, tau_bias=None, *, rank_tol=1e-9):
    """Force ellipsoid inscribed in the torque limits (see module docstring).

    Parameters
    ----------
    J : array_like, shape (m, n)
    tau_min, tau_max : array_like, shape (n,)
    tau_bias : array_like, shape (n,), optional

    Returns
    -------
    Ellipsoid
    """
    J = as_matrix("J", J)
    m, n = J.shape
    lo, hi = as_limits(tau_min, tau_max, n)
    if tau_bias is not None:
        b = as_vector("tau_bias", tau_bias, n)
        lo, hi = lo - b, hi - b
    c = 0.5 * (lo + hi)
    h = 0.5 * (hi - lo)
    if np.any(h <= 0):
        return Ellipsoid(np.zeros(m), np.zeros(m), np.eye(m), True)
    A = J / h  # J H^{-1}
    U, s, Vt = np.linalg.svd(A)
    s_full = np.zeros(m)
    s_full[: s.size] = s
    r = int(np.sum(s_full > rank_tol * max(s_full[0], 1e-300)))
    # f0 minimises |H^-1 (J^T f - c)|: least squares on A^T f = H^-1 c
    hc = c / h
    f0, *_ = np.linalg.lstsq(A.T, hc, rcond=rank_tol)
    resid = float(np.sum((A.T @ f0 - hc) ** 2))
    scale = 1.0 - resid
    if scale < 0:
        return Ellipsoid(f0, np.zeros(m), U, True)
    radii = np.full(m, np.inf)
    radii[:r] = np.sqrt(scale) / s_full[:r]
    return Ellipsoid(f0, radii, U, False)


def velocity_ellipsoid(J, dq_max):
    """Velocity manipulability ellipsoid ``{J dq : |W^{-1} dq| <= 1}``, ``W = diag(dq_max)``.

    Returns
    -------
    Ellipsoid
        Radii ``sigma_i`` and axes U of ``svd(J W)``.
    """
    J = as_matrix("J", J)
    m, n = J.shape
    w = as_vector("dq_max", dq_max, n)
    U, s, _ = np.linalg.svd(J * w)
    radii = np.zeros(m)
    radii[: s.size] = s
    return Ellipsoid(np.zeros(m), radii, U, False)

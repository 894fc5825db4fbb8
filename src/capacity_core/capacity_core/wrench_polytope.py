"""Residual wrench polytope of one arm: the 6-D analogue of the residual force polytope.

The wrench ``w = (F, m)`` [N, N m] the hand applies **on** the load at its TCP, axes world aligned
(pinocchio ``LOCAL_WORLD_ALIGNED``, linear rows first), such that

.. math:: \\tau_{min} \\le J_6^T w + \\tau_{bias} \\le \\tau_{max}

i.e. ``A w <= b`` with ``A = [J6^T; -J6^T]``, ``b = [tau_max - tau_bias; tau_bias - tau_min]``.

The **normalised margin** of joint j is
``margin_j = min(tau_max_j - tau_j, tau_j - tau_min_j) / (tau_max_j - tau_min_j)``
with ``tau = J6^T w + tau_bias``: 0.5 at mid-range, 0 at a limit, negative beyond it
(:func:`normalized_margins`). The load sharing over these polytopes is :mod:`capacity_core.wrench`,
which re-exports every name of this module.
"""

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ._validation import as_limits, as_matrix, as_vector
from .exceptions import InputShapeError, LimitsError, NonFiniteInputError
from .kinematics import residual_bias

__all__ = ["WrenchPolytope", "normalized_margins", "residual_wrench_polytope", "arm_wrench_polytope"]


def _readonly(a):
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class WrenchPolytope:
    """Residual wrench polytope ``{w : A w <= b}`` of one arm (immutable).

    Attributes
    ----------
    A : ndarray, shape (2n, 6)
        ``[J6^T; -J6^T]``.
    b : ndarray, shape (2n,)
        ``[tau_max - tau_bias; tau_bias - tau_min]`` [N m].
    J6 : ndarray, shape (6, n)
        TCP frame Jacobian, world-aligned axes, linear rows first.
    tau_min, tau_max, tau_bias : ndarray, shape (n,)
        Joint limits and bias torques [N m].
    residual_min, residual_max : ndarray, shape (n,)
        ``tau_min - tau_bias`` and ``tau_max - tau_bias`` [N m]: bounds on ``J6^T w``.
    tcp_position : ndarray, shape (3,), or None
        TCP position in the world frame [m] (needed by :func:`distribute_wrench`).
    """

    A: np.ndarray
    b: np.ndarray
    J6: np.ndarray
    tau_min: np.ndarray
    tau_max: np.ndarray
    tau_bias: np.ndarray
    residual_min: np.ndarray
    residual_max: np.ndarray
    tcp_position: np.ndarray = None

    @property
    def n(self):
        """Number of joints."""
        return self.J6.shape[1]

    def joint_torques(self, w):
        """``J6^T w + tau_bias`` [N m], shape (n,), for a wrench w (6,)."""
        return self.J6.T @ np.asarray(w, dtype=float) + self.tau_bias

    def margins(self, w):
        """Normalised joint-torque margins (n,) of wrench w (see the module docstring)."""
        return normalized_margins(self.joint_torques(w), self.tau_min, self.tau_max)

    def contains(self, w, tol=1e-9):
        """True if ``A w <= b + tol`` (tol in N m)."""
        return bool(np.all(self.A @ np.asarray(w, dtype=float) <= self.b + tol))


def normalized_margins(tau, tau_min, tau_max):
    """``min(tau_max - tau, tau - tau_min) / (tau_max - tau_min)``, elementwise.

    Parameters
    ----------
    tau, tau_min, tau_max : array_like, shape (n,)
        Joint torques and limits [N m] (``tau_max > tau_min``).

    Returns
    -------
    ndarray, shape (n,)
        Dimensionless: 0.5 at mid-range, 0 at a limit, < 0 beyond it.
    """
    tau = np.asarray(tau, dtype=float)
    lo = np.asarray(tau_min, dtype=float)
    hi = np.asarray(tau_max, dtype=float)
    return np.minimum(hi - tau, tau - lo) / (hi - lo)


def residual_wrench_polytope(J6, tau_min, tau_max, tau_bias, tcp_position=None):
    """H-representation of the residual wrench polytope of one arm.

    Parameters
    ----------
    J6 : array_like, shape (6, n)
        Frame Jacobian at the TCP, ``LOCAL_WORLD_ALIGNED``, rows (v, omega).
    tau_min, tau_max : array_like, shape (n,)
        Joint torque limits [N m], ``tau_min < tau_max``.
    tau_bias : array_like, shape (n,)
        Bias torques [N m] (gravity etc., :func:`~capacity_core.residual_bias`).
    tcp_position : array_like, shape (3,), optional
        TCP position in the world [m].

    Returns
    -------
    WrenchPolytope
        ``{w : tau_min <= J6^T w + tau_bias <= tau_max}``, w = (F [N], m [N m]).

    Raises
    ------
    InputShapeError, NonFiniteInputError, LimitsError
        Named argument of the wrong shape, non-finite, or ``tau_min >= tau_max``.
    """
    J6 = as_matrix("J6", J6)
    if J6.shape[0] != 6:
        raise InputShapeError(f"J6 must have shape (6, n), got {J6.shape}")
    n = J6.shape[1]
    lo, hi = as_limits(tau_min, tau_max, n)
    if np.any(lo == hi):
        raise LimitsError(f"tau_max must exceed tau_min for every joint (equal at {np.flatnonzero(lo == hi)})")
    bias = as_vector("tau_bias", tau_bias, n)
    tcp = None if tcp_position is None else _readonly(as_vector("tcp_position", tcp_position, 3))
    return WrenchPolytope(
        A=_readonly(np.vstack([J6.T, -J6.T])),
        b=_readonly(np.concatenate([hi - bias, bias - lo])),
        J6=_readonly(J6),
        tau_min=_readonly(lo),
        tau_max=_readonly(hi),
        tau_bias=_readonly(bias),
        residual_min=_readonly(lo - bias),
        residual_max=_readonly(hi - bias),
        tcp_position=tcp,
    )


def arm_wrench_polytope(
    robot, data, q, dq=None, ddq=None, wrench_nominal=None, base_position=None, base_yaw=0.0
):
    """Residual wrench polytope of a robot at q, in the world frame.

    Parameters
    ----------
    robot : RobotModel
    data : pinocchio.Data
        Scratch space of ``robot`` (``robot.create_data()``).
    q : array_like, shape (n,)
        Joint positions [rad]; ``dq``, ``ddq`` [rad/s, rad/s^2] add the dynamics
        term to the bias as in :func:`~capacity_core.residual_bias`.
    wrench_nominal : array_like, shape (6,), optional
        Wrench the hand already applies (world axes) [N, N m]: adds ``J6^T w_nominal``.
    base_position : array_like, shape (3,), optional
        Robot base origin in the world [m] (default 0).
    base_yaw : float
        Base rotation about the world z axis [rad] (upright bases only, so the
        model's gravity stays valid).

    Returns
    -------
    WrenchPolytope
        With ``J6`` and ``tcp_position`` of ``robot.tip_frame`` in world axes.
    """
    q = as_vector("q", q, robot.model.nq)
    yaw = float(base_yaw)
    if not math.isfinite(yaw):
        raise NonFiniteInputError(f"base_yaw is not finite ({base_yaw})")
    base = np.zeros(3) if base_position is None else as_vector("base_position", base_position, 3)
    R = pin.utils.rpyToMatrix(0.0, 0.0, yaw)
    J6 = pin.computeFrameJacobian(robot.model, data, q, robot.tip_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    J6 = np.vstack([R @ J6[:3], R @ J6[3:]])
    tcp = base + R @ data.oMf[robot.tip_frame_id].translation
    bias = residual_bias(robot, data, q, dq=dq, ddq=ddq)
    if wrench_nominal is not None:
        bias = bias + J6.T @ as_vector("wrench_nominal", wrench_nominal, 6)
    return residual_wrench_polytope(J6, robot.tau_min, robot.tau_max, bias, tcp)

"""Task Jacobian, joint-space dynamics terms and residual bias (pinocchio).

Pure functions of ``(robot, data, q, ...)``: ``robot`` is a
:class:`~capacity_core.robots.RobotModel` (fixed description), ``data`` a
``pinocchio.Data`` made by ``robot.create_data()`` (scratch space, one per
thread).  Units: SI (rad, rad/s, N m, N).

Bias convention (package wide): ``J(q)^T f = tau - tau_bias`` with

.. math:: \\tau_{bias} = g(q) + M(q)\\ddot q + C(q,\\dot q)\\dot q + J(q)^T f_{nominal}

(Eq. residual_constraints of the paper), where f is the force the tip applies
on the environment / load.
"""

import math

import numpy as np
import pinocchio as pin

from ._validation import as_vector
from .exceptions import InputShapeError, NonFiniteInputError, RobotModelError

__all__ = [
    "task_jacobian",
    "gravity_torque",
    "mass_matrix",
    "coriolis_matrix",
    "residual_bias",
    "joint_positions_from_names",
]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _q(robot, q, name="q"):
    return as_vector(name, q, robot.model.nq)


def task_jacobian(robot, data, q):
    """Linear task Jacobian at the tip frame, LOCAL_WORLD_ALIGNED.

    Parameters
    ----------
    robot : RobotModel
    data : pinocchio.Data
    q : array_like, shape (n,)
        Joint positions [rad].

    Returns
    -------
    J : ndarray, shape (m, n)
        Rows ``robot.task_axes`` of the linear part of the frame Jacobian
        (m = 3, or 2 for the planar arm) [m/rad].
    """
    q = _q(robot, q)
    J6 = pin.computeFrameJacobian(robot.model, data, q, robot.tip_frame_id, _LWA)
    return J6[list(robot.task_axes)]


def gravity_torque(robot, data, q):
    """Generalized gravity g(q) [N m], shape (n,)."""
    q = _q(robot, q)
    return pin.computeGeneralizedGravity(robot.model, data, q).copy()


def mass_matrix(robot, data, q):
    """Joint-space inertia matrix M(q) [kg m^2], shape (n, n), symmetric."""
    q = _q(robot, q)
    M = pin.crba(robot.model, data, q)
    M = np.triu(M)
    return M + np.triu(M, 1).T


def coriolis_matrix(robot, data, q, dq):
    """Coriolis-centrifugal matrix C(q, dq), shape (n, n): tau_c = C dq."""
    q = _q(robot, q)
    dq = as_vector("dq", dq, robot.model.nv)
    return pin.computeCoriolisMatrix(robot.model, data, q, dq).copy()


def residual_bias(robot, data, q, dq=None, ddq=None, f_nominal=None, include_gravity=True):
    """Residual bias torque of Eq. residual_constraints.

    Parameters
    ----------
    robot, data, q
        As in :func:`task_jacobian`.
    dq, ddq : array_like, shape (n,), optional
        Joint velocities [rad/s] and accelerations [rad/s^2]; when given the
        dynamics term ``M(q) ddq + C(q, dq) dq`` is added (recursive Newton-Euler).
    f_nominal : array_like, shape (m,), optional
        Force [N] the tip already applies on the environment/load; adds
        ``J(q)^T f_nominal``.
    include_gravity : bool
        False: without ``g(q)`` (the other terms only; all zero without dq, ddq and f_nominal).

    Returns
    -------
    tau_bias : ndarray, shape (n,)
        ``g(q) [+ M ddq + C dq] [+ J^T f_nominal]`` [N m], so that the residual
        force polytope is ``{f : tau_min <= J^T f + tau_bias <= tau_max}``.
    """
    q = _q(robot, q)
    model = robot.model
    if dq is None and ddq is None:
        tau = pin.computeGeneralizedGravity(model, data, q).copy() if include_gravity else np.zeros(model.nv)
    else:
        v = np.zeros(model.nv) if dq is None else as_vector("dq", dq, model.nv)
        a = np.zeros(model.nv) if ddq is None else as_vector("ddq", ddq, model.nv)
        tau = pin.rnea(model, data, q, v, a).copy()
        if not include_gravity:
            tau -= pin.computeGeneralizedGravity(model, data, q)
    if f_nominal is not None:
        fn = as_vector("f_nominal", f_nominal, robot.m)
        tau += task_jacobian(robot, data, q).T @ fn
    return tau


def joint_positions_from_names(robot, names, positions, ignore_unknown=False):
    """Map a JointState-like ``(names, positions)`` to the model's q order.

    Parameters
    ----------
    robot : RobotModel
    names : sequence of str
        Joint names (any order, e.g. ``sensor_msgs/JointState.name``).
    positions : sequence of float
        Positions matching ``names``.
    ignore_unknown : bool
        If False (default) names that are neither model joints nor the robot's
        locked joints (e.g. the Panda fingers, always ignored) raise.

    Returns
    -------
    q : ndarray, shape (n,)

    Raises
    ------
    ValueError
        Length mismatch, duplicate, unknown or missing joints (named), or a
        non-finite position (named).
    """
    names = list(names)
    try:
        values = [float(p) for p in positions]
    except (TypeError, ValueError) as exc:
        raise InputShapeError("positions must be a sequence of numbers") from exc
    if len(names) != len(values):
        raise InputShapeError(f"got {len(names)} names but {len(values)} positions")
    index = {jn: i for i, jn in enumerate(robot.joint_names)}
    q = np.full(len(robot.joint_names), np.nan)
    seen = set()
    unknown = []
    for jn, val in zip(names, values):
        if jn in seen:
            raise InputShapeError(f"joint {jn!r} given twice")
        seen.add(jn)
        i = index.get(jn)
        if i is None:
            if jn not in robot.locked_joints and not ignore_unknown:
                unknown.append(jn)
            continue
        if not math.isfinite(val):
            raise NonFiniteInputError(f"position of joint {jn!r} is not finite ({val})")
        q[i] = val
    if unknown:
        raise RobotModelError(f"unknown joint(s) for robot {robot.name!r}: {', '.join(unknown)}")
    missing = [jn for jn in robot.joint_names if jn not in seen]
    if missing:
        raise RobotModelError(f"missing joint(s) for robot {robot.name!r}: {', '.join(missing)}")
    return q

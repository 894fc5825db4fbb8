"""Force capacity along one direction: the m = 1 polytope in closed form.

For a unit direction u (m,) and f = s u, the limits
``tau_min <= s J^T u + tau_bias <= tau_max`` are n scalar intervals
``lo_i <= s a_i <= hi_i`` with ``a = J^T u``, ``lo = tau_min - tau_bias``,
``hi = tau_max - tau_bias``.  Hence

.. math:: s_{max} = \\min_i \\begin{cases} hi_i / a_i & a_i > 0 \\\\ lo_i / a_i & a_i < 0 \\end{cases},
          \\qquad
          s_{min} = \\max_i \\begin{cases} lo_i / a_i & a_i > 0 \\\\ hi_i / a_i & a_i < 0 \\end{cases}

and the limiting joints are the arg-min / arg-max.  These are exactly the two
vertices of the m = 1 force polytope (the paper's Section IV uses them for
``f_max`` in z).  Nothing here imports numba: it is plain-float Python, meant
for 40-1000 Hz loops.

Special cases (never NaN, never an exception for a valid input):

- ``feasible`` is False when no force along u satisfies all limits: either
  ``min_force > max_force`` (the bias pushes some joint past its limits whatever
  s is) or a joint with ``|a_i| <= zero_tol * max|a|`` (its torque does not
  depend on s) is outside its residual limits -- that joint is then reported
  as both ``limiting_joint_max`` and ``limiting_joint_min``.  The numbers
  returned are still the bounds computed from the other joints.
- If every ``a_i`` is ~0 (u in null(J^T): singular configuration) the arm
  resists any force along u: ``max_force = inf``, ``min_force = -inf`` and the
  limiting joints are -1.
- With a feasible bias ``min_force <= 0 <= max_force``.
"""

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ._validation import as_vector
from .exceptions import DirectionError, InputShapeError, LimitsError, NonFiniteInputError

__all__ = ["ForceCapacity", "max_force_along", "max_vertical_force", "arm_capacity_along"]

_INF = math.inf
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_Z = (0.0, 0.0, 1.0)


@dataclass(frozen=True, slots=True)
class ForceCapacity:
    """Largest and smallest force along a direction [N].

    Attributes
    ----------
    max_force : float
        Largest s such that f = s u is feasible (may be inf, see module doc).
    min_force : float
        Smallest such s (<= 0 when the bias is feasible).
    limiting_joint_max, limiting_joint_min : int
        Index (in q order) of the joint whose limit sets max_force / min_force
        (-1 if unbounded).
    feasible : bool
        False when the interval [min_force, max_force] is empty.
    """

    max_force: float
    min_force: float
    limiting_joint_max: int
    limiting_joint_min: int
    feasible: bool = True


_NEW = object.__new__
_CAP_SETTERS = tuple(
    ForceCapacity.__dict__[f].__set__
    for f in ("max_force", "min_force", "limiting_joint_max", "limiting_joint_min", "feasible")
)


def _capacity(smax, smin, jmax, jmin, feasible):
    """ForceCapacity(...) without the frozen ``__init__``'s per-field overhead (hot path)."""
    s0, s1, s2, s3, s4 = _CAP_SETTERS
    res = _NEW(ForceCapacity)
    s0(res, smax)
    s1(res, smin)
    s2(res, jmax)
    s3(res, jmin)
    s4(res, feasible)
    return res


def _closed_form(a, tau_min, tau_max, bias, zero_tol):
    """Plain-float kernel on lists: a = J^T u, limits and bias -> ForceCapacity.

    Raises LimitsError if some tau_min > tau_max (checked here, in the same loop).
    """
    amax = 0.0
    for x in a:
        if x > amax:
            amax = x
        elif -x > amax:
            amax = -x
    thr = zero_tol * amax
    smax = _INF
    smin = -_INF
    jmax = -1
    jmin = -1
    bad = -1
    for i in range(len(a)):
        bi = bias[i]
        lo = tau_min[i] - bi
        hi = tau_max[i] - bi
        if lo > hi:
            raise LimitsError(f"tau_min > tau_max for index {i} ({tau_min[i]!r} > {tau_max[i]!r})")
        ai = a[i]
        if ai > thr:
            up = hi / ai
            dn = lo / ai
        elif ai < -thr:
            up = lo / ai
            dn = hi / ai
        else:
            if lo > 0.0 or hi < 0.0:
                bad = i
            continue
        if up < smax:
            smax = up
            jmax = i
        if dn > smin:
            smin = dn
            jmin = i
    if bad >= 0:
        return _capacity(smax, smin, bad, bad, False)
    return _capacity(smax, smin, jmax, jmin, smin <= smax)


def _not_finite(values):
    s = sum(values)
    return s - s != 0.0


def _array(name, x):
    try:
        return np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputShapeError(f"{name} must be a numeric array, got {type(x).__name__}") from exc


def _list(name, x, n):
    a = _array(name, x)
    if a.shape != (n,):
        raise InputShapeError(f"{name} must have shape ({n},), got {a.shape}")
    return a.tolist()


def _unit(direction, m, unit_tol):
    try:
        u = [float(x) for x in direction]
    except (TypeError, ValueError) as exc:
        raise InputShapeError("direction must be a sequence of numbers") from exc
    if len(u) != m:
        raise InputShapeError(f"direction must have length {m}, got {len(u)}")
    nrm = math.sqrt(sum(x * x for x in u))
    if not math.isfinite(nrm):
        raise NonFiniteInputError("direction contains NaN or inf")
    if abs(nrm - 1.0) > unit_tol:
        raise DirectionError(f"direction must be a unit vector (|u| = {nrm:.9g}, unit_tol = {unit_tol})")
    return u


def max_force_along(J, direction, tau_min, tau_max, tau_bias=None, *, unit_tol=1e-6, zero_tol=1e-9):
    """Largest / smallest force along a unit direction, with the limiting joints.

    Parameters
    ----------
    J : array_like, shape (m, n)
        Task Jacobian (m = 3 for the linear part; any m >= 1).
    direction : array_like, shape (m,)
        Unit vector u (``|u| - 1 <= unit_tol``); the force is ``f = s u`` [N].
    tau_min, tau_max : array_like, shape (n,)
        Torque limits [N m].
    tau_bias : array_like, shape (n,), optional
        Bias torque, ``J^T f = tau - tau_bias``.
    unit_tol : float
    zero_tol : float
        Joints with ``|a_i| <= zero_tol * max|a|`` are decoupled from s.

    Returns
    -------
    ForceCapacity
    """
    J = _array("J", J)
    if J.ndim != 2 or J.size == 0:
        raise InputShapeError(f"J must be 2-D (m, n) and non-empty, got shape {J.shape}")
    m, n = J.shape
    u = _unit(direction, m, unit_tol)
    lo = _list("tau_min", tau_min, n)
    hi = _list("tau_max", tau_max, n)
    b = [0.0] * n if tau_bias is None else _list("tau_bias", tau_bias, n)
    a = (J.T @ np.array(u)).tolist()
    for name, vals in (("J", a), ("tau_min", lo), ("tau_max", hi), ("tau_bias", b)):
        if _not_finite(vals):
            if name == "J" and np.isfinite(J).all():  # overflow of a finite J
                continue
            raise NonFiniteInputError(f"{name} contains NaN or inf")
    return _closed_form(a, lo, hi, b, zero_tol)


def max_vertical_force(J, tau_min, tau_max, tau_bias=None, **kw):
    """:func:`max_force_along` with direction (0, 0, 1) (J must be (3, n))."""
    return max_force_along(J, _Z, tau_min, tau_max, tau_bias, **kw)


def _task_direction(robot, direction, unit_tol):
    if direction is _Z and robot.task_axes == (0, 1, 2):
        return _Z
    d = list(direction) if not isinstance(direction, np.ndarray) else direction.tolist()
    axes = robot.task_axes
    if len(d) == 3 and len(axes) != 3:
        off = [abs(float(d[i])) for i in range(3) if i not in axes]
        if max(off) > unit_tol:
            raise DirectionError(
                f"direction {tuple(d)} leaves the task plane of {robot.name!r} (axes {axes})"
            )
        d = [d[i] for i in axes]
    u = _unit(d, len(axes), unit_tol)
    if axes == (0, 1, 2) and u == [0.0, 0.0, 1.0]:
        return _Z
    return u


def arm_capacity_along(
    robot,
    data,
    q,
    direction=_Z,
    dq=None,
    ddq=None,
    f_nominal=None,
    *,
    unit_tol=1e-6,
    zero_tol=1e-9,
):
    """Residual force capacity of an arm along a world direction (fast path).

    Computes J (tip frame, LOCAL_WORLD_ALIGNED, linear rows ``robot.task_axes``)
    and the bias ``g(q) [+ M ddq + C dq] [+ J^T f_nominal]`` with pinocchio,
    then the closed form of :func:`max_force_along` with the robot's URDF
    limits.  A few microseconds per call for the Panda.

    Parameters
    ----------
    robot : RobotModel
    data : pinocchio.Data
        Scratch data of this robot (``robot.create_data()``).
    q : array_like, shape (n,)
    direction : sequence of 3 floats (world) or of m floats (task space)
        Unit direction, default +z (lifting).
    dq, ddq : array_like, shape (n,), optional
    f_nominal : array_like, shape (m,), optional
        Force the tip already applies on the load/environment [N].

    Returns
    -------
    ForceCapacity
    """
    model = robot.model
    q = _array("q", q)
    if q.shape != (model.nq,):
        raise InputShapeError(f"q must have shape ({model.nq},), got {q.shape}")
    u = _task_direction(robot, direction, unit_tol)
    J6 = pin.computeFrameJacobian(model, data, q, robot.tip_frame_id, _LWA)
    if dq is None and ddq is None:
        bias = pin.computeGeneralizedGravity(model, data, q)
    else:
        v = np.zeros(model.nv) if dq is None else as_vector("dq", dq, model.nv)
        acc = np.zeros(model.nv) if ddq is None else as_vector("ddq", ddq, model.nv)
        bias = pin.rnea(model, data, q, v, acc)
    axes = robot.task_axes
    if u is _Z:
        a = J6[2].tolist()
    else:
        Jt = J6[:3] if len(axes) == 3 else J6[list(axes)]
        a = (Jt.T @ np.array(u)).tolist()
    if f_nominal is not None:
        Jt = J6[:3] if len(axes) == 3 else J6[list(axes)]
        bias = bias + as_vector("f_nominal", f_nominal, len(axes)) @ Jt
    b = bias.tolist()
    # NaN/inf in q propagate through sin/cos into J and g: check the outputs
    if _not_finite(a) or _not_finite(b):
        raise NonFiniteInputError("q contains NaN or inf")
    return _closed_form(a, robot.tau_min_list, robot.tau_max_list, b, zero_tol)

"""Residual wrench polytopes and wrench-optimal load sharing between N arms (issue 14).

Wrench polytope
---------------
The 6-D analogue of the residual force polytope: the wrench ``w = (F, m)``
[N, N m] the hand applies **on** the load at its TCP, axes world aligned
(pinocchio ``LOCAL_WORLD_ALIGNED``, linear rows first), such that

.. math:: \\tau_{min} \\le J_6^T w + \\tau_{bias} \\le \\tau_{max}

i.e. ``A w <= b`` with ``A = [J6^T; -J6^T]``, ``b = [tau_max - tau_bias; tau_bias - tau_min]``.

Load sharing
------------
N arms hold one rigid object.  Arm i applies ``w_i = (F_i, m_i)`` at its TCP
``p_i``; the object needs the wrench ``(F_obj, M_obj)`` about its centre of
mass ``c`` (holding a mass M still: ``F_obj = (0, 0, M g)``, ``M_obj = 0``)::

    sum_i F_i = F_obj,        sum_i m_i + (p_i - c) x F_i = M_obj        (equilibrium)

The **normalised margin** of joint j is
``margin_j = min(tau_max_j - tau_j, tau_j - tau_min_j) / (tau_max_j - tau_min_j)``
with ``tau = J6^T w + tau_bias``: 0.5 at mid-range, 0 at a limit, negative
beyond it.  :func:`distribute_wrench` maximises the smallest margin ``t`` over
all joints of all arms (an LP), then reports :func:`max_wrench_scale`, the
largest ``s`` such that ``s (F_obj, M_obj)`` can still be carried (carriable
mass ``s* M``).

Optional gripper constraints (the same in both LPs):

- ``hand_force_bounds`` h_i: the horizontal (world x-y) hand force
  ``|F_i,xy| <= h_i``, approximated by the **inscribed** regular octagon
  ``|F_x cos(k pi/4) + F_y sin(k pi/4)| <= h_i cos(pi/8)``, k = 0..3: always
  ``|F_xy| <= h_i`` and at least ``0.924 h_i`` is allowed in every direction.
  The vertical force is bounded by the joint torques only.
- ``hand_moment_bounds`` mu: per axis ``|m_i,k| <= mu_i,k`` (world axes).
- ``grasp_sets``: per hand the rows ``(A_i, b_i)`` of its grasp wrench set,
  ``A_i w_i <= b_i`` with ``w_i`` in the polytope's axes
  (:func:`capacity_core.grasp_wrench_set`, rotated by :meth:`GraspWrenchSet.in_frame`):
  what the grasp transmits. These rows do not scale with the object wrench.
- ``max_internal_force`` H / ``max_internal_moment`` T: for every pair of
  hands i < j with unit axis ``e_ij = (p_j - p_i) / |p_j - p_i|`` the squeeze
  (or pull) ``|e_ij . (F_i - F_j)| / 2 <= H`` and the twist about the grasp
  axis ``|e_ij . (m_i - m_j)| / 2 <= T`` (the virtual-linkage internal
  forces; for two arms exactly the internal squeeze and torsion).

Uniqueness: the max-min LP alone has many optima (only the bottleneck joint is
fixed), so its objective adds ``regularization * sum_k |w_k|`` (an L1 penalty
on all wrench components, N and N m alike, i.e. a 1 m length scale).  With the
default 1e-6 the margin stays optimal unless trading it would save more than
1e6 N of wrench per unit margin, and the optimum is unique for generic data,
hence reproducible and the same for every solver.  It is a vertex of the LP:
piecewise continuous in time, it can jump when the optimal vertex changes (a
strictly convex QP would be needed for a Lipschitz solution).

Solvers (``method``): ``"direct"`` (default) passes the model to the HiGHS
library vendored by scipy (``scipy.optimize._highspy``, a private module of the
pinned scipy; falls back to linprog's ``"highs"`` if it is missing) with
:data:`DIRECT_OPTIONS` (primal simplex, no presolve): about 0.2-0.35 ms per LP,
6x faster than ``linprog`` (``test/benchmarks/bench_wrench.py``).  ``"highs"``,
``"highs-ds"``, ``"highs-ipm"`` go through :func:`scipy.optimize.linprog`.
Solver failures never raise: they give ``feasible = False`` and a ``status``
string.  The direct solver keeps one HiGHS object per thread.
"""

import math
import threading
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ._validation import as_limits, as_matrix, as_vector
from .exceptions import InputShapeError, LimitsError, NonFiniteInputError
from .kinematics import residual_bias

__all__ = [
    "WrenchPolytope",
    "WrenchDistribution",
    "WrenchScale",
    "WRENCH_METHODS",
    "residual_wrench_polytope",
    "arm_wrench_polytope",
    "distribute_wrench",
    "max_wrench_scale",
    "normalized_margins",
]

WRENCH_METHODS = ("direct", "highs", "highs-ds", "highs-ipm")

#: octagon directions (k pi / 4, k = 0..3) and its apothem / circumradius
_OCT = np.array([[math.cos(k * math.pi / 4), math.sin(k * math.pi / 4)] for k in range(4)])
_OCT_APOTHEM = math.cos(math.pi / 8)
#: object-wrench scale treated as unbounded by :func:`max_wrench_scale`
SCALE_CAP = 1e6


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


@dataclass(frozen=True, eq=False)
class WrenchDistribution:
    """Result of :func:`distribute_wrench` (immutable).

    Attributes
    ----------
    wrenches : ndarray, shape (N, 6)
        Hand wrenches ``(F_i, m_i)`` on the object at each TCP, world axes [N, N m].
        **Zeros when infeasible** (never NaN).
    joint_torques : tuple of ndarray, shapes (n_i,)
        ``J6_i^T w_i + tau_bias_i`` [N m] of the returned wrenches (the bias when infeasible).
    joint_margins : tuple of ndarray, shapes (n_i,)
        Normalised margins of ``joint_torques``.
    min_margin : float
        Smallest normalised margin over all joints of all arms; ``-inf`` when infeasible.
    limiting_joint : tuple of int, or None
        ``(arm, joint)`` of ``min_margin`` (None when infeasible).
    feasible : bool
        The LP found wrenches in equilibrium within all bounds and with
        ``min_margin >= min_margin`` requested.
    status : str
        ``"optimal"``, ``"infeasible"`` or ``"solver_error: ..."``.
    solve_time : float
        Wall time of the call [s] (building and solving both LPs).
    max_scale : float
        :func:`max_wrench_scale` ``.scale`` (``nan`` if not computed).
    """

    wrenches: np.ndarray
    joint_torques: tuple
    joint_margins: tuple
    min_margin: float
    limiting_joint: tuple
    feasible: bool
    status: str
    solve_time: float
    max_scale: float


@dataclass(frozen=True, eq=False)
class WrenchScale:
    """Result of :func:`max_wrench_scale` (immutable).

    Attributes
    ----------
    scale : float
        s*, the largest s >= 0 such that ``s * object_wrench`` can be carried:
        ``0.0`` if even s = 0 is infeasible (e.g. the bias alone breaks a limit),
        ``inf`` if s reaches :data:`SCALE_CAP` (unbounded), ``nan`` on a solver error.
    wrenches : ndarray, shape (N, 6)
        A distribution carrying ``s* object_wrench`` (zeros if none) [N, N m].
    feasible : bool
        The LP had a solution (s = 0 allowed).
    status : str
        ``"optimal"``, ``"infeasible"``, ``"unbounded"`` or ``"solver_error: ..."``.
    solve_time : float
        Wall time [s].
    """

    scale: float
    wrenches: np.ndarray
    feasible: bool
    status: str
    solve_time: float


# --------------------------------------------------------------------------- input checks


def _check_polytopes(polytopes):
    try:
        polys = tuple(polytopes)
    except TypeError as exc:
        raise InputShapeError("polytopes must be a sequence of WrenchPolytope") from exc
    if not polys:
        raise InputShapeError("polytopes must not be empty")
    for i, p in enumerate(polys):
        if not isinstance(p, WrenchPolytope):
            raise InputShapeError(f"polytopes[{i}] is a {type(p).__name__}, not a WrenchPolytope")
        if p.tcp_position is None:
            raise InputShapeError(f"polytopes[{i}].tcp_position is None; distribute_wrench needs it")
    return polys


def _bound(name, value, shape):
    """None, or ``value`` broadcast to ``shape``, finite and >= 0."""
    if value is None:
        return None
    try:
        a = np.broadcast_to(np.asarray(value, dtype=float), shape).astype(float)
    except (TypeError, ValueError) as exc:
        raise InputShapeError(f"{name} must be a number or an array broadcasting to {shape}") from exc
    if not np.isfinite(a).all():
        raise NonFiniteInputError(f"{name} contains NaN or inf")
    if np.any(a < 0):
        raise LimitsError(f"{name} must be >= 0, got {value}")
    return a


def _scalar(name, value, lo, hi, allow_inf=False):
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise InputShapeError(f"{name} must be a number, got {type(value).__name__}") from exc
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        raise NonFiniteInputError(f"{name} is not finite ({v})")
    if not lo <= v <= hi:
        raise LimitsError(f"{name} must be in [{lo}, {hi}], got {v}")
    return v


@dataclass(frozen=True, eq=False)
class _Problem:
    """The checked arguments shared by :func:`distribute_wrench` and :func:`max_wrench_scale`, and the
    LP rows both of their LPs are built from (computed once)."""

    polys: tuple
    w_obj: np.ndarray             # (6,) N, N m
    com: np.ndarray               # (3,) m
    o: dict                       # hf, hm, fi, mi: gripper bounds (None: none); margin; method
    torque_rows: tuple            # _torque_rows: (M_w, r, b)
    grasp: np.ndarray             # _grasp_matrix (6, 6N)
    gripper_rows: tuple           # _gripper_rows: (M, u)
    grasp_rows: tuple             # _grasp_rows: (M, b), one-sided M w <= b


def _problem(polytopes, object_wrench, com, *, max_internal_force, max_internal_moment, hand_force_bounds,
             hand_moment_bounds, min_margin, method, grasp_sets=None):
    """Check the arguments common to both public LPs (each error names its argument) and build their rows."""
    polys = _check_polytopes(polytopes)
    N = len(polys)
    w_obj = as_vector("object_wrench", object_wrench, 6)
    c = as_vector("com", com, 3)
    o = {
        "hf": _bound("hand_force_bounds", hand_force_bounds, (N,)),
        "hm": _bound("hand_moment_bounds", hand_moment_bounds, (N, 3)),
        "fi": _bound("max_internal_force", max_internal_force, ()),
        "mi": _bound("max_internal_moment", max_internal_moment, ()),
        "margin": _scalar("min_margin", min_margin, -math.inf, 0.5, allow_inf=True),
        "method": method,
    }
    if method not in WRENCH_METHODS:
        raise InputShapeError(f"method must be one of {WRENCH_METHODS}, got {method!r}")
    return _Problem(polys, w_obj, c, o, _torque_rows(polys), _grasp_matrix(polys, c), _gripper_rows(polys, o),
                    _grasp_rows(grasp_sets, N))


def _grasp_rows(grasp_sets, N):
    """One-sided rows ``M w <= b`` of every hand's grasp wrench set ((k_i, 6) A_i, (k_i,) b_i > 0)."""
    if grasp_sets is None:
        return np.zeros((0, 6 * N)), np.zeros(0)
    sets = tuple(grasp_sets)
    if len(sets) != N:
        raise InputShapeError(f"grasp_sets must have one (A, b) per polytope ({N}), got {len(sets)}")
    blocks, ub = [], []
    for i, item in enumerate(sets):
        try:
            A, b = item
        except (TypeError, ValueError) as exc:
            raise InputShapeError(f"grasp_sets[{i}] must be a pair (A (k, 6), b (k,))") from exc
        A = np.asarray(A, dtype=float)
        b = np.asarray(b, dtype=float).reshape(-1)
        if A.ndim != 2 or A.shape[1] != 6 or b.shape != (A.shape[0],):
            raise InputShapeError(f"grasp_sets[{i}]: A must be (k, 6) and b (k,), got {A.shape}, {b.shape}")
        if not (np.isfinite(A).all() and np.isfinite(b).all()):
            raise NonFiniteInputError(f"grasp_sets[{i}] contains NaN or inf")
        if np.any(b <= 0):
            raise LimitsError(f"grasp_sets[{i}]: b must be > 0 (the zero wrench inside the set)")
        M = np.zeros((A.shape[0], 6 * N))
        M[:, 6 * i : 6 * i + 6] = A
        blocks.append(M)
        ub.append(b)
    return np.vstack(blocks), np.concatenate(ub)


# --------------------------------------------------------------------------- LP rows on w


def _skew(r):
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def _grasp_matrix(polys, com):
    """G (6, 6N): object wrench at com = G w (w stacked hand wrenches)."""
    G = np.zeros((6, 6 * len(polys)))
    for i, p in enumerate(polys):
        k = 6 * i
        G[:3, k : k + 3] = np.eye(3)
        G[3:, k : k + 3] = _skew(p.tcp_position - com)
        G[3:, k + 3 : k + 6] = np.eye(3)
    return G


def _torque_rows(polys):
    """Rows ``A_i w_i + r_i t <= b_i`` of all arms: (M_w, r, b); r the joint ranges."""
    rows = sum(2 * p.n for p in polys)
    Mw = np.zeros((rows, 6 * len(polys)))
    rr = np.empty(rows)
    b = np.empty(rows)
    k = 0
    for i, p in enumerate(polys):
        m = 2 * p.n
        Mw[k : k + m, 6 * i : 6 * i + 6] = p.A
        rng = p.tau_max - p.tau_min
        rr[k : k + m] = np.concatenate([rng, rng])
        b[k : k + m] = p.b
        k += m
    return Mw, rr, b


def _gripper_rows(polys, o):
    """Ranged rows ``-u <= M w <= u`` of the octagon and internal-force bounds."""
    N = len(polys)
    blocks, ub = [], []
    if o["hf"] is not None:
        for i in range(N):
            Mi = np.zeros((4, 6 * N))
            Mi[:, 6 * i : 6 * i + 2] = _OCT
            blocks.append(Mi)
            ub.append(np.full(4, o["hf"][i] * _OCT_APOTHEM))
    for key, off in (("fi", 0), ("mi", 3)):
        if o[key] is None:
            continue
        for i in range(N):
            for j in range(i + 1, N):
                e = polys[j].tcp_position - polys[i].tcp_position
                d = np.linalg.norm(e)
                if d == 0.0:
                    raise InputShapeError(f"polytopes[{i}] and [{j}] share a TCP position; no grasp axis")
                row = np.zeros((1, 6 * N))
                row[0, 6 * i + off : 6 * i + off + 3] = 0.5 * e / d
                row[0, 6 * j + off : 6 * j + off + 3] = -0.5 * e / d
                blocks.append(row)
                ub.append(np.array([float(o[key])]))
    if not blocks:
        return np.zeros((0, 6 * N)), np.zeros(0)
    return np.vstack(blocks), np.concatenate(ub)


def _moment_bounds(N, o):
    """Upper bounds (6N,) on |w| components: inf except the hand moments."""
    ub = np.full((N, 6), np.inf)
    if o["hm"] is not None:
        ub[:, 3:] = o["hm"]
    return ub.ravel()


# --------------------------------------------------------------------------- solvers


@dataclass(frozen=True)
class _LP:
    """min c x  s.t.  row_lo <= M x <= row_hi,  col_lo <= x <= col_hi."""

    c: np.ndarray
    M: np.ndarray
    row_lo: np.ndarray
    row_hi: np.ndarray
    col_lo: np.ndarray
    col_hi: np.ndarray


_HIGHS = {}
_LOCAL = threading.local()
#: HiGHS options of the "direct" method: these LPs are tiny (~25 columns, ~40 rows), where
#: presolve costs more than it saves and the primal simplex needs the fewest iterations.
DIRECT_OPTIONS = {"output_flag": False, "presolve": "off", "solver": "simplex", "simplex_strategy": 4}


#: The scipy the "direct" method was written for: it uses scipy's private vendored HiGHS bindings
#: (``scipy.optimize._highspy._core``: ``_Highs``, ``HighsLp``, ``MatrixFormat``, ``HighsStatus``,
#: ``HighsModelStatus``), which scipy may move or change in any release. ``test/core/test_highs_private.py``
#: asserts that the installed scipy is this one (and ``launch_scripts/requirements.txt`` pins it) and
#: exercises each entity, so a scipy upgrade fails there, loudly: re-check them, then bump this with the pin.
PINNED_SCIPY = "1.17.1"


def _highs_core():
    if "core" not in _HIGHS:
        try:
            from scipy.optimize._highspy import _core  # private, pinned scipy (PINNED_SCIPY)

            _HIGHS["core"] = _core
        except ImportError:  # pragma: no cover - other scipy layouts
            _HIGHS["core"] = None
    return _HIGHS["core"]


def _highs_instance(core):
    """One HiGHS object per thread, options set once (passModel discards the previous basis)."""
    h = getattr(_LOCAL, "highs", None)
    if h is None:
        h = core._Highs()
        for key, value in DIRECT_OPTIONS.items():
            h.setOptionValue(key, value)
        _LOCAL.highs = h
    return h


def _solve_direct(lp, core):
    """Solve with scipy's vendored HiGHS: (status, x or None)."""
    rows, cols = np.nonzero(lp.M)
    h = _highs_instance(core)
    model = core.HighsLp()
    model.num_col_, model.num_row_ = lp.M.shape[1], lp.M.shape[0]
    model.col_cost_, model.col_lower_, model.col_upper_ = lp.c, lp.col_lo, lp.col_hi
    model.row_lower_, model.row_upper_ = lp.row_lo, lp.row_hi
    a = model.a_matrix_
    a.format_ = core.MatrixFormat.kRowwise
    a.num_col_, a.num_row_ = lp.M.shape[1], lp.M.shape[0]
    a.start_ = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=lp.M.shape[0]))]).astype(np.int32)
    a.index_ = cols.astype(np.int32)
    a.value_ = lp.M[rows, cols]
    model.a_matrix_ = a
    if h.passModel(model) == core.HighsStatus.kError:
        return "solver_error: model rejected", None
    h.run()
    ms = h.getModelStatus()
    if ms == core.HighsModelStatus.kOptimal:
        return "optimal", np.array(h.getSolution().col_value)
    if ms in (core.HighsModelStatus.kInfeasible, core.HighsModelStatus.kUnboundedOrInfeasible):
        return "infeasible", None
    return "solver_error: " + h.modelStatusToString(ms), None


def _solve_linprog(lp, method):
    """Solve with scipy.optimize.linprog: (status, x or None)."""
    from scipy.optimize import linprog

    eq = lp.row_lo == lp.row_hi
    up = ~eq & np.isfinite(lp.row_hi)
    low = ~eq & np.isfinite(lp.row_lo)
    A_ub = np.vstack([lp.M[up], -lp.M[low]])
    b_ub = np.concatenate([lp.row_hi[up], -lp.row_lo[low]])
    bounds = [(None if not np.isfinite(a) else a, None if not np.isfinite(b) else b) for a, b in zip(lp.col_lo, lp.col_hi)]
    res = linprog(
        lp.c, A_ub=A_ub if len(b_ub) else None, b_ub=b_ub if len(b_ub) else None,
        A_eq=lp.M[eq] if eq.any() else None, b_eq=lp.row_hi[eq] if eq.any() else None,
        bounds=bounds, method=method,
    )
    if res.status == 0:
        return "optimal", np.asarray(res.x)
    if res.status == 2:
        return "infeasible", None
    return f"solver_error: {res.message}", None


def _solve(lp, method):
    """Dispatch; any exception of the solver becomes a ``solver_error`` status."""
    try:
        core = _highs_core() if method == "direct" else None
        if core is not None:
            return _solve_direct(lp, core)
        return _solve_linprog(lp, "highs" if method == "direct" else method)
    except Exception as exc:  # noqa: BLE001 - never leak a solver exception
        return f"solver_error: {type(exc).__name__}: {exc}", None


# --------------------------------------------------------------------------- the two LPs


def _margin_lp(problem, regularization):
    """LP over x = [p (6N), n (6N), t], w = p - n: max t - reg sum(p + n)."""
    N, w_obj, o = len(problem.polys), problem.w_obj, problem.o
    (Mw, rr, b), G, (Mg, ug) = problem.torque_rows, problem.grasp, problem.gripper_rows
    Ms, us = problem.grasp_rows
    M = np.vstack([
        np.hstack([Mw, -Mw, rr[:, None]]),
        np.hstack([G, -G, np.zeros((6, 1))]),
        np.hstack([Mg, -Mg, np.zeros((len(ug), 1))]),
        np.hstack([Ms, -Ms, np.zeros((len(us), 1))]),
    ])
    row_lo = np.concatenate([np.full(len(b), -np.inf), w_obj, -ug, np.full(len(us), -np.inf)])
    row_hi = np.concatenate([b, w_obj, ug, us])
    ub = _moment_bounds(N, o)
    c = np.concatenate([np.full(12 * N, regularization), [-1.0]])
    col_lo = np.concatenate([np.zeros(12 * N), [o["margin"]]])
    col_hi = np.concatenate([ub, ub, [0.5]])
    return _LP(c, M, row_lo, row_hi, col_lo, col_hi)


def _scale_lp(problem):
    """LP over x = [w (6N), s]: max s with G w = s w_obj and the margin >= min_margin."""
    N, w_obj, o = len(problem.polys), problem.w_obj, problem.o
    (Mw, rr, b), G, (Mg, ug) = problem.torque_rows, problem.grasp, problem.gripper_rows
    Ms, us = problem.grasp_rows
    M = np.vstack([
        np.hstack([Mw, np.zeros((len(b), 1))]),
        np.hstack([G, -w_obj[:, None]]),
        np.hstack([Mg, np.zeros((len(ug), 1))]),
        np.hstack([Ms, np.zeros((len(us), 1))]),
    ])
    row_lo = np.concatenate([np.full(len(b), -np.inf), np.zeros(6), -ug, np.full(len(us), -np.inf)])
    row_hi = np.concatenate([b - rr * o["margin"], np.zeros(6), ug, us])
    ub = _moment_bounds(N, o)
    c = np.concatenate([np.zeros(6 * N), [-1.0]])
    return _LP(c, M, row_lo, row_hi, np.concatenate([-ub, [0.0]]), np.concatenate([ub, [SCALE_CAP]]))


def _scale(problem):
    t0 = time.perf_counter()
    N = len(problem.polys)
    status, x = _solve(_scale_lp(problem), problem.o["method"])
    if x is None:
        scale = 0.0 if status == "infeasible" else math.nan
        return WrenchScale(scale, np.zeros((N, 6)), False, status, time.perf_counter() - t0)
    s = float(x[-1])
    if s >= SCALE_CAP * (1 - 1e-9):
        s, status = math.inf, "unbounded"
    return WrenchScale(s, x[:-1].reshape(N, 6), True, status, time.perf_counter() - t0)


def max_wrench_scale(
    polytopes,
    object_wrench,
    com,
    *,
    max_internal_force=None,
    max_internal_moment=None,
    hand_force_bounds=None,
    hand_moment_bounds=None,
    grasp_sets=None,
    min_margin=0.0,
    method="direct",
):
    """Largest scale s* of the object wrench that the arms can still carry (an LP).

    Maximises s >= 0 subject to equilibrium with ``s * object_wrench``, every
    joint's normalised margin ``>= min_margin`` and the gripper bounds.

    Parameters
    ----------
    polytopes, object_wrench, com, max_internal_force, max_internal_moment,
    hand_force_bounds, hand_moment_bounds, grasp_sets, min_margin, method
        As in :func:`distribute_wrench`.

    Returns
    -------
    WrenchScale
        ``scale * M`` is the carriable mass when ``object_wrench`` is the weight of M.
    """
    return _scale(_problem(polytopes, object_wrench, com, max_internal_force=max_internal_force,
                           max_internal_moment=max_internal_moment, hand_force_bounds=hand_force_bounds,
                           hand_moment_bounds=hand_moment_bounds, min_margin=min_margin, method=method,
                           grasp_sets=grasp_sets))


def _result(polys, x, status, max_scale, t0):
    """WrenchDistribution from the LP solution x (None if infeasible)."""
    N = len(polys)
    w = np.zeros((N, 6)) if x is None else x[: 6 * N] - x[6 * N : 12 * N]
    w = w.reshape(N, 6)
    taus = tuple(p.joint_torques(w[i]) for i, p in enumerate(polys))
    margins = tuple(normalized_margins(tau, p.tau_min, p.tau_max) for tau, p in zip(taus, polys))
    if x is None:
        worst, limiting = -math.inf, None
    else:
        arm = int(np.argmin([m.min() for m in margins]))
        limiting = (arm, int(np.argmin(margins[arm])))
        worst = float(margins[arm].min())
    return WrenchDistribution(
        wrenches=w, joint_torques=taus, joint_margins=margins, min_margin=worst,
        limiting_joint=limiting, feasible=x is not None, status=status,
        solve_time=time.perf_counter() - t0, max_scale=max_scale,
    )


def distribute_wrench(
    polytopes,
    object_wrench,
    com,
    *,
    max_internal_force=None,
    max_internal_moment=None,
    hand_force_bounds=None,
    hand_moment_bounds=None,
    grasp_sets=None,
    regularization=1e-6,
    min_margin=0.0,
    compute_max_scale=True,
    method="direct",
):
    """Hand wrenches of N arms carrying one object that maximise the smallest torque margin.

    Solves ``max t - regularization * sum_i |w_i|_1`` over ``w_i`` (6,) and t subject
    to equilibrium (module docstring), ``tau_min + t r <= J6_i^T w_i + tau_bias_i <=
    tau_max - t r`` (``r = tau_max - tau_min`` per joint, so t is the smallest
    normalised margin), ``min_margin <= t <= 0.5`` and the gripper bounds.

    Parameters
    ----------
    polytopes : sequence of WrenchPolytope, length N
        One per arm, with ``tcp_position`` (the grasp point p_i, world) [m].
    object_wrench : array_like, shape (6,)
        ``(F_obj, M_obj)`` required at the centre of mass, world axes [N, N m]
        (``(0, 0, M g, 0, 0, 0)`` to hold mass M).
    com : array_like, shape (3,)
        Object centre of mass in the world [m].
    max_internal_force, max_internal_moment : float, optional
        Pairwise squeeze [N] / twist [N m] bounds (module docstring).
    hand_force_bounds : float or array_like (N,), optional
        Horizontal hand force bound h_i [N] (inscribed octagon of ``|F_xy| <= h_i``).
    hand_moment_bounds : float or array_like (3,) or (N, 3), optional
        Per-axis hand moment bounds [N m].
    grasp_sets : sequence of N pairs (A_i (k_i, 6), b_i (k_i,)), optional
        Each hand's grasp wrench set ``A_i w_i <= b_i`` in the polytopes' axes (b_i > 0).
    regularization : float
        L1 weight (>= 0) [1/N, 1/(N m)] making the optimum unique; 0 disables it.
    min_margin : float
        Required smallest margin (<= 0.5); ``-inf`` accepts limit violations
        (then the least-violating distribution is returned, margin < 0).
    compute_max_scale : bool
        Also solve :func:`max_wrench_scale` (same constraints) for ``max_scale``.
    method : {"direct", "highs", "highs-ds", "highs-ipm"}
        Solver (module docstring).

    Returns
    -------
    WrenchDistribution
        Infeasible (or a solver error): ``feasible`` False, ``status`` says why,
        zero wrenches, ``min_margin = -inf``.

    Raises
    ------
    InputShapeError, NonFiniteInputError, LimitsError
        Bad argument (named).
    """
    t0 = time.perf_counter()
    problem = _problem(polytopes, object_wrench, com, max_internal_force=max_internal_force,
                       max_internal_moment=max_internal_moment, hand_force_bounds=hand_force_bounds,
                       hand_moment_bounds=hand_moment_bounds, min_margin=min_margin, method=method,
                       grasp_sets=grasp_sets)
    reg = _scalar("regularization", regularization, 0.0, math.inf)
    status, x = _solve(_margin_lp(problem, reg), method)
    max_scale = _scale(problem).scale if compute_max_scale else math.nan
    return _result(problem.polys, x, status, max_scale, t0)

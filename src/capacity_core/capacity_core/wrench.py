"""Wrench-optimal load sharing between N arms over their residual wrench polytopes.

The polytopes (``{w : A w <= b}`` of the hand wrench ``w = (F, m)`` [N, N m] on the load at the
TCP, world axes, linear rows first) and the normalised joint margins are
:mod:`capacity_core.wrench_polytope`; their names are re-exported here.  The LPs below are built
as matrices by :mod:`capacity_core.wrench_lp` and solved here.

Load sharing
------------
N arms hold one rigid object.  Arm i applies ``w_i = (F_i, m_i)`` at its TCP
``p_i``; the object needs the wrench ``(F_obj, M_obj)`` about its centre of
mass ``c`` (holding a mass M still: ``F_obj = (0, 0, M g)``, ``M_obj = 0``)::

    sum_i F_i = F_obj,        sum_i m_i + (p_i - c) x F_i = M_obj        (equilibrium)

With the **normalised margin** of joint j (:func:`normalized_margins`:
``min(tau_max_j - tau_j, tau_j - tau_min_j) / (tau_max_j - tau_min_j)``,
``tau = J6^T w + tau_bias``; 0.5 at mid-range, 0 at a limit, negative beyond
it), :func:`distribute_wrench` maximises the smallest margin ``t`` over
all joints of all arms -- and, with ``grasp_sets``, over every hand's
normalised grasp margin too (below) -- (an LP), then reports
:func:`max_wrench_scale`, the largest ``s`` such that ``s (F_obj, M_obj)``
can still be carried (carriable mass ``s* M``; the grasp sets only as hard
constraints there).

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
  In :func:`distribute_wrench` they are hard rows and also a margin: the
  **normalised grasp margin** of hand i is ``(1 - max_k A_i,k w_i / b_i,k) / 2``
  (0.5 at the zero wrench, 0 on the set's edge: the same fraction of the full
  width from the edge as the torque margin of the joint range), and t is the
  smallest of all torque and grasp margins, so the LP does not push the hands
  to the sets' edges with internal wrenches that relieve the joints.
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

Solvers (``method``): ``"direct"`` (default) passes the model to HiGHS through
its own Python binding, ``highspy`` (public API; falls back to linprog's
``"highs"`` if it is not installed) with :data:`DIRECT_OPTIONS` (primal simplex,
no presolve): about 0.2-0.35 ms per LP, 6x faster than ``linprog``
(``test/benchmarks/bench_wrench.py``), and ``import highspy`` takes ~25 ms where
``scipy.optimize`` takes ~0.5-0.6 s (a load-sharing node imports no scipy).  ``"highs"``,
``"highs-ds"``, ``"highs-ipm"`` go through :func:`scipy.optimize.linprog`.
Solver failures never raise: they give ``feasible = False`` and a ``status``
string.  The direct solver keeps one HiGHS object per thread.
"""

import math
import threading
import time
from dataclasses import dataclass

import numpy as np

from ._validation import as_vector
from .exceptions import InputShapeError, LimitsError, NonFiniteInputError
from .wrench_lp import (  # noqa: F401 - _LP: the solvers' input, for their contract test
    SCALE_CAP, _LP, _grasp_matrix, _grasp_rows, _gripper_rows, _margin_lp, _scale_lp, _torque_rows)
from .wrench_polytope import WrenchPolytope, arm_wrench_polytope, normalized_margins, residual_wrench_polytope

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
        Smallest normalised **torque** margin over all joints of all arms (the LP's t, the
        smallest of it and the grasp margins, may be smaller); ``-inf`` when infeasible.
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


# --------------------------------------------------------------------------- solvers


_HIGHS = {}
_LOCAL = threading.local()
#: HiGHS options of the "direct" method: these LPs are tiny (~25 columns, ~40 rows), where
#: presolve costs more than it saves and the primal simplex needs the fewest iterations.
DIRECT_OPTIONS = {"output_flag": False, "presolve": "off", "solver": "simplex", "simplex_strategy": 4}


def _highs_core():
    """The ``highspy`` module (HiGHS's Python binding), None if it is not installed (then linprog's "highs")."""
    if "core" not in _HIGHS:
        try:
            import highspy

            _HIGHS["core"] = highspy
        except ImportError:  # pragma: no cover - highspy is in the requirements
            _HIGHS["core"] = None
    return _HIGHS["core"]


def _highs_instance(core):
    """One HiGHS object per thread, options set once (passModel discards the previous basis)."""
    h = getattr(_LOCAL, "highs", None)
    if h is None:
        h = core.Highs()
        for key, value in DIRECT_OPTIONS.items():
            h.setOptionValue(key, value)
        _LOCAL.highs = h
    return h


def _solve_direct(lp, core):
    """Solve with HiGHS (highspy): (status, x or None)."""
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
    bounds = [(None if not np.isfinite(a) else a, None if not np.isfinite(b) else b)
              for a, b in zip(lp.col_lo, lp.col_hi)]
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
            status, x = _solve_direct(lp, core)
            if not status.startswith("solver_error") or status.endswith("model rejected"):
                return status, x
            # the primal simplex without presolve can stop at 'Unknown' on an infeasible LP (5 of 802 least-violating
            # LPs of a 70 N gripper run, test_wrench); linprog's HiGHS (presolve, its own choice) decides those
        return _solve_linprog(lp, "highs" if method == "direct" else method)
    except Exception as exc:  # noqa: BLE001 - never leak a solver exception
        return f"solver_error: {type(exc).__name__}: {exc}", None

# --------------------------------------------------------------------------- the two public LPs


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
    """Hand wrenches of N arms carrying one object that maximise the smallest torque and grasp margin.

    Solves ``max t - regularization * sum_i |w_i|_1`` over ``w_i`` (6,) and t subject
    to equilibrium (module docstring), ``tau_min + t r <= J6_i^T w_i + tau_bias_i <=
    tau_max - t r`` (``r = tau_max - tau_min`` per joint), ``t <= 0.5`` and the gripper
    bounds; with ``grasp_sets`` also ``A_i w_i <= (1 - 2 t) b_i`` and ``A_i w_i <= b_i``
    (hard, for t < 0). So t is the smallest of every joint's normalised torque margin and
    every hand's normalised grasp margin ``(1 - gauge) / 2`` (the gauge
    ``max_k A_i,k w_i / b_i,k`` of the wrench in its set): a light load is carried with the
    grasps as far from their edges as the joints from their limits, not with internal
    wrenches that spend the sets. Every joint's margin is at least ``min_margin`` (a
    negative one allows the torque margin, never a grasp, beyond its limit).
    ``WrenchDistribution.min_margin`` stays the smallest **torque** margin of the result.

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
        Required smallest torque margin (<= 0.5); ``-inf`` accepts limit violations
        (then the least-violating distribution is returned, margin < 0; the grasp sets stay hard).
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

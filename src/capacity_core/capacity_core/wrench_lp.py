"""The two load-sharing LPs of :mod:`capacity_core.wrench` as matrices.

Built from the checked arguments (``_Problem`` of :mod:`capacity_core.wrench`), on the stacked hand
wrenches ``w`` (6N,): the joint-torque rows of every arm (:func:`_torque_rows`), the equilibrium
(the grasp matrix, :func:`_grasp_matrix`), the gripper rows (octagon and internal-force bounds,
:func:`_gripper_rows`; hand moment bounds as column bounds, :func:`_moment_bounds`) and the grasp
wrench sets (:func:`_grasp_rows`). :func:`_margin_lp` and :func:`_scale_lp` assemble them into the
max-min margin LP and the max-scale LP, each an :class:`_LP`, the form the solvers take.

The margin LP maximises the smallest of two normalised margins, the joints' torque margin (a
fraction of each joint's range) and the grasps' margin ((1 - gauge) / 2 of every hand's wrench in
its grasp wrench set: 0.5 at the zero wrench, 0 on the set's edge), so it does not spend the grasp
sets on internal wrenches that relieve the joints; the grasp sets also stay hard constraints. The
scale LP is unchanged by it: the largest carriable scale with the sets as hard constraints only.
"""

import math
from dataclasses import dataclass

import numpy as np

from .exceptions import InputShapeError, LimitsError, NonFiniteInputError

#: octagon directions (k pi / 4, k = 0..3) and its apothem / circumradius
_OCT = np.array([[math.cos(k * math.pi / 4), math.sin(k * math.pi / 4)] for k in range(4)])
_OCT_APOTHEM = math.cos(math.pi / 8)
#: object-wrench scale treated as unbounded by :func:`~capacity_core.wrench.max_wrench_scale`
SCALE_CAP = 1e6


@dataclass(frozen=True)
class _LP:
    """min c x  s.t.  row_lo <= M x <= row_hi,  col_lo <= x <= col_hi."""

    c: np.ndarray
    M: np.ndarray
    row_lo: np.ndarray
    row_hi: np.ndarray
    col_lo: np.ndarray
    col_hi: np.ndarray


# --------------------------------------------------------------------------- LP rows on w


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


# --------------------------------------------------------------------------- the two LPs


def _margin_lp(problem, regularization):
    """LP over x = [p (6N), n (6N), t], w = p - n: max t - reg sum(p + n).

    t is the smallest of the normalised torque margin (rows ``A_i w + r t <= b_i``) and the
    normalised grasp margin (rows ``A_g w + 2 t b_g <= b_g``: the gauge of every hand's wrench in
    its set at most ``1 - 2 t``, the same fraction of the full width from the edge as t of the
    joint range); the grasp sets' own rows ``A_g w <= b_g`` stay hard, so a negative t (the
    least-violating distribution) never leaves a set (they are implied, and left out, when t >= 0:
    a gripper's set has ~240 rows a hand). ``min_margin`` m bounds t below when m <= 0 (the grasp
    margin is >= 0 on the hard rows, so it binds the torque margin alone); a positive m is required
    of the torque margin alone, as hard rows ``A_i w <= b_i - r m``, and t >= 0.
    """
    N, w_obj, o = len(problem.polys), problem.w_obj, problem.o
    (Mw, rr, b), G, (Mg, ug) = problem.torque_rows, problem.grasp, problem.gripper_rows
    Ms, us = problem.grasp_rows
    m = o["margin"]
    positive = len(us) > 0 and m > 0.0      # min_margin > 0 on the torque rows, not on the grasp margin
    t_lo = 0.0 if positive else m
    none = (np.zeros((0, 6 * N)), np.zeros(0))
    Mh, bh = (Mw, b - rr * m) if positive else none
    Mk, uk = (Ms, us) if t_lo < 0.0 else none         # the hard grasp rows, needed only for t < 0
    M = np.vstack([
        np.hstack([Mw, -Mw, rr[:, None]]),
        np.hstack([G, -G, np.zeros((6, 1))]),
        np.hstack([Mg, -Mg, np.zeros((len(ug), 1))]),
        np.hstack([Ms, -Ms, 2.0 * us[:, None]]),
        np.hstack([Mk, -Mk, np.zeros((len(uk), 1))]),
        np.hstack([Mh, -Mh, np.zeros((len(bh), 1))]),
    ])
    inf_lo = np.full(len(us) + len(uk) + len(bh), -np.inf)
    row_lo = np.concatenate([np.full(len(b), -np.inf), w_obj, -ug, inf_lo])
    row_hi = np.concatenate([b, w_obj, ug, us, uk, bh])
    ub = _moment_bounds(N, o)
    c = np.concatenate([np.full(12 * N, regularization), [-1.0]])
    col_lo = np.concatenate([np.zeros(12 * N), [t_lo]])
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

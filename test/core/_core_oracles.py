"""Independent oracles for the capacity_core tests (test-only code).

pycddlib (double description H->V), scipy HalfspaceIntersection (qhull) and
scipy linprog (HiGHS) -- none of them shares code with capacity_core.
"""

import cdd
import numpy as np
from scipy.optimize import linprog
from scipy.spatial import HalfspaceIntersection


def h_rep(J, tau_min, tau_max, tau_bias=None):
    """A f <= b form of {f : tau_min <= J^T f + tau_bias <= tau_max}."""
    J = np.asarray(J, float)
    b0 = np.zeros(J.shape[1]) if tau_bias is None else np.asarray(tau_bias, float)
    A = np.vstack([J.T, -J.T])
    b = np.concatenate([np.asarray(tau_max) - b0, -(np.asarray(tau_min) - b0)])
    return A, b


def cdd_vertices(J, tau_min, tau_max, tau_bias=None):
    """Vertices by pycddlib 3 (rows of the generator matrix with a leading 1)."""
    A, b = h_rep(J, tau_min, tau_max, tau_bias)
    mat = cdd.matrix_from_array(np.hstack([b[:, None], -A]).tolist(), rep_type=cdd.RepType.INEQUALITY)
    gens = np.array(cdd.copy_generators(cdd.polyhedron_from_matrix(mat)).array, dtype=float)
    if gens.size == 0:
        return np.zeros((0, A.shape[1]))
    assert np.all(gens[:, 0] == 1.0), "oracle expects a bounded polytope (no rays)"
    return gens[:, 1:]


def chebyshev_center(A, b):
    """Centre and radius of the largest ball in {A x <= b} (linprog)."""
    norms = np.linalg.norm(A, axis=1)
    m = A.shape[1]
    res = linprog(
        np.r_[np.zeros(m), -1.0],
        A_ub=np.hstack([A, norms[:, None]]),
        b_ub=b,
        bounds=[(None, None)] * m + [(0, None)],
        method="highs",
    )
    assert res.status == 0
    return res.x[:m], res.x[m]


def qhull_vertices(J, tau_min, tau_max, tau_bias=None):
    """Vertices by scipy.spatial.HalfspaceIntersection (m >= 2, full-dimensional)."""
    A, b = h_rep(J, tau_min, tau_max, tau_bias)
    c, radius = chebyshev_center(A, b)
    assert radius > 1e-9
    hs = HalfspaceIntersection(np.hstack([A, -b[:, None]]), c)
    return unique_rows(hs.intersections, 1e-7)


def lp_support(J, tau_min, tau_max, tau_bias, c):
    """max c.f over the polytope (linprog HiGHS)."""
    A, b = h_rep(J, tau_min, tau_max, tau_bias)
    res = linprog(-np.asarray(c), A_ub=A, b_ub=b, bounds=[(None, None)] * A.shape[1], method="highs")
    assert res.status == 0, res.message
    return -res.fun


def unique_rows(P, tol):
    out = []
    scale = 1.0 + np.abs(P).max() if len(P) else 1.0
    for p in P:
        if not any(np.abs(p - q).max() <= tol * scale for q in out):
            out.append(p)
    return np.array(out).reshape(-1, P.shape[1])


def assert_same_vertex_set(V, W, rtol=1e-6, atol=0.0, what=""):
    """Order-free equality of two vertex sets: same count, each within tolerance."""
    V = np.asarray(V, float)
    W = np.asarray(W, float)
    assert V.shape == W.shape, f"{what}: {V.shape[0]} vertices vs {W.shape[0]} expected"
    if V.shape[0] == 0:
        return
    tol = atol + rtol * (1.0 + np.abs(W).max())
    D = np.abs(V[:, None, :] - W[None, :, :]).max(axis=2)
    assert D.min(axis=1).max() <= tol, f"{what}: a vertex has no match (err {D.min(axis=1).max():.3g} > {tol:.3g})"
    assert D.min(axis=0).max() <= tol, f"{what}: an expected vertex is missing (err {D.min(axis=0).max():.3g})"


def random_problem(rng, n=None, m=None, bias=True):
    """Random J (m, n), asymmetric limits tau_min < 0 < tau_max, small feasible bias."""
    n = int(rng.integers(1, 9)) if n is None else n
    m = int(rng.integers(1, min(n, 6) + 1)) if m is None else m
    J = rng.standard_normal((m, n))
    tau_max = rng.uniform(0.5, 5.0, n)
    tau_min = -rng.uniform(0.5, 5.0, n)
    tau_bias = rng.uniform(-0.4, 0.4, n) * np.minimum(tau_max, -tau_min) if bias else None
    return J, tau_min, tau_max, tau_bias


def max_min_margin(J6s, tau_min, tau_max, biases, tcps, com, w_obj, grasp_sets=None, hand_moment=None,
                   hand_force=None, grasp_objective=True):
    """max t over the hand wrenches w_i (world axes, at the TCPs; linprog HiGHS), subject to
    sum F_i = F_obj, sum m_i + (p_i - com) x F_i = M_obj, every joint ``tau_min + t r <= J6^T w + bias <=
    tau_max - t r`` (r = tau_max - tau_min), t <= 0.5, the hand bounds (|m_k| <= hand_moment, the inscribed
    octagon |F_x cos a + F_y sin a| <= hand_force cos(pi/8), a = k pi/4) and per hand ``A w <= b`` and, with
    ``grasp_objective``, ``A w <= (1 - 2 t) b``. Returns (t*, (N, 6) wrenches), or (None, None) if infeasible."""
    N = len(J6s)
    nx = 6 * N + 1
    A_ub, b_ub = [], []
    A_eq = np.zeros((6, nx))
    for i in range(N):
        J = np.asarray(J6s[i], float)
        r = np.asarray(tau_max[i], float) - np.asarray(tau_min[i], float)
        for sgn, lim in ((1.0, np.asarray(tau_max[i]) - biases[i]), (-1.0, -(np.asarray(tau_min[i]) - biases[i]))):
            blk = np.zeros((J.shape[1], nx))
            blk[:, 6 * i:6 * i + 6] = sgn * J.T
            blk[:, -1] = r
            A_ub.append(blk)
            b_ub.append(lim)
        d = np.asarray(tcps[i], float) - np.asarray(com, float)
        A_eq[:3, 6 * i:6 * i + 3] = np.eye(3)
        A_eq[3:, 6 * i + 3:6 * i + 6] = np.eye(3)
        A_eq[3:, 6 * i:6 * i + 3] = [[0.0, -d[2], d[1]], [d[2], 0.0, -d[0]], [-d[1], d[0], 0.0]]
        if hand_force is not None:
            for a in np.arange(4) * np.pi / 4:
                for sgn in (1.0, -1.0):
                    row = np.zeros((1, nx))
                    row[0, 6 * i:6 * i + 2] = sgn * np.array([np.cos(a), np.sin(a)])
                    A_ub.append(row)
                    b_ub.append([hand_force * np.cos(np.pi / 8)])
        if grasp_sets is not None:
            A, b = (np.asarray(v, float) for v in grasp_sets[i])
            for weight_t in ((0.0, 2.0) if grasp_objective else (0.0,)):
                blk = np.zeros((len(b), nx))
                blk[:, 6 * i:6 * i + 6] = A
                blk[:, -1] = weight_t * b
                A_ub.append(blk)
                b_ub.append(b)
    m = np.inf if hand_moment is None else hand_moment
    bounds = ([(None, None)] * 3 + [(-m if np.isfinite(m) else None, m if np.isfinite(m) else None)] * 3) * N
    c = np.zeros(nx)
    c[-1] = -1.0
    res = linprog(c, A_ub=np.vstack(A_ub), b_ub=np.concatenate(b_ub), A_eq=A_eq, b_eq=np.asarray(w_obj, float),
                  bounds=bounds + [(None, 0.5)], method="highs")
    if res.status == 2:
        return None, None
    assert res.status == 0, res.message
    return res.x[-1], res.x[:-1].reshape(N, 6)

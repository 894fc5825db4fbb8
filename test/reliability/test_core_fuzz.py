"""Fuzzing the capacity_core API (seeded): random shapes, singular and near-singular Jacobians,
zero rows and columns, degenerate limits (tau_min == tau_max), infeasible biases, NaN/inf, wrong
shapes and types. Every call either returns finite results or raises one of the documented
ValueError subclasses (capacity_core.exceptions); where the result is defined it matches an
independent oracle (scipy linprog / HiGHS support functions, the torque limits themselves)."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog

import capacity_core as cc
from capacity_core.exceptions import CapacityError
from capacity_core.load_sharing import evaluate_shares, limit_share_rate, split_load

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'core'))
from _core_oracles import h_rep  # noqa: E402

N_CASES = 240
KINDS = ('regular', 'wide', 'singular', 'near_singular', 'zero_rows', 'zero_cols', 'degenerate_limits',
         'zero_J', 'infeasible_bias', 'tiny_scale', 'huge_scale')


@pytest.fixture(scope='module', autouse=True)
def _kernels():
    cc.warmup()


def make_case(rng, kind):
    """A valid (J, tau_min, tau_max, bias) of the given kind."""
    n = int(rng.integers(1, 8))
    m = int(rng.integers(1, min(n, 6) + 1))
    if kind == 'wide':                       # more task rows than joints: always rank deficient
        m = int(rng.integers(n + 1, n + 3)) if n < 5 else n
    J = rng.standard_normal((m, n))
    if kind == 'singular' and m > 1:
        r = int(rng.integers(1, m))
        J = rng.standard_normal((m, r)) @ rng.standard_normal((r, n))
    elif kind == 'near_singular':
        U, _, Vt = np.linalg.svd(J, full_matrices=False)
        s = np.logspace(0, -float(rng.choice([4, 7, 9, 11, 13])), len(_))
        J = (U * s) @ Vt
    elif kind == 'zero_rows' and m > 1:
        J[rng.choice(m, int(rng.integers(1, m)), replace=False)] = 0.0
    elif kind == 'zero_cols':
        J[:, rng.choice(n, int(rng.integers(1, n + 1)), replace=False)] = 0.0
    elif kind == 'zero_J':
        J[:] = 0.0
    elif kind == 'tiny_scale':
        J *= 1e-6
    elif kind == 'huge_scale':
        J *= 1e6
    tau_max = rng.uniform(0.5, 5.0, n)
    tau_min = -rng.uniform(0.5, 5.0, n)
    bias = rng.uniform(-0.4, 0.4, n) * np.minimum(tau_max, -tau_min)
    if kind == 'degenerate_limits':
        k = rng.choice(n, int(rng.integers(1, n + 1)), replace=False)
        tau_min[k] = tau_max[k] = bias[k] + rng.choice([0.0, 0.0, 0.3], len(k))   # often exactly at bias
    elif kind == 'infeasible_bias':
        j = int(rng.integers(n))
        bias[j] = tau_max[j] + rng.uniform(0.1, 2.0)
    return J, tau_min, tau_max, bias


def corrupt(rng, J, tau_min, tau_max, bias):
    """An invalid variant: (args, name of the corrupted argument)."""
    args = [J.copy(), tau_min.copy(), tau_max.copy(), bias.copy()]
    which = int(rng.integers(4))
    how = rng.choice(['nan', 'inf', '-inf', 'shape', 'empty', 'order'])
    a = args[which]
    if how in ('nan', 'inf', '-inf'):
        a.flat[int(rng.integers(a.size))] = {'nan': np.nan, 'inf': np.inf, '-inf': -np.inf}[how]
    elif how == 'shape':
        args[which] = a[..., :-1] if a.shape[-1] > 1 else np.zeros(a.shape[:-1] + (a.shape[-1] + 1,))
    elif how == 'empty':
        args[which] = np.zeros((0, J.shape[1])) if which == 0 else np.zeros(0)
    elif how == 'order':
        j = int(rng.integers(J.shape[1]))
        args[1][j], args[2][j] = args[2][j] + 1.0, args[1][j]
    return args


def lp_support(J, tau_min, tau_max, bias, c, null_space):
    """max c.f over {tau_min <= J^T f + bias <= tau_max} ∩ {N^T f = 0} (None if infeasible).

    Solved for J / k (k = max |J|, so HiGHS' absolute tolerances fit): P(J) = P(J / k) / k."""
    k = np.abs(J).max() if np.any(J) else 1.0
    A, b = h_rep(J / k, tau_min, tau_max, bias)
    eq = {} if null_space.shape[1] == 0 else {'A_eq': null_space.T, 'b_eq': np.zeros(null_space.shape[1])}
    res = linprog(-np.asarray(c), A_ub=A, b_ub=b, bounds=[(None, None)] * A.shape[1], method='highs', **eq)
    if res.status == 2:
        return None
    assert res.status == 0, res.message
    return -res.fun / k


def _expect_documented_error(fn, *args, **kw):
    with pytest.raises(CapacityError):
        fn(*args, **kw)


@pytest.mark.parametrize('method', cc.METHODS)
def test_force_polytope_matches_linprog_or_raises_a_documented_error(method):
    rng = np.random.default_rng({'vertex_search': 1, 'sasaki': 2, 'chiacchio': 3}[method])
    checked = empty = 0
    for case in range(N_CASES if method == 'vertex_search' else N_CASES // 3):
        kind = KINDS[case % len(KINDS)]
        J, lo, hi, b = make_case(rng, kind)
        if method == 'chiacchio' and J.shape[1] > 6:
            J, lo, hi, b = J[:, :6], lo[:6], hi[:6], b[:6]
        res = cc.force_polytope(J, lo, hi, b, method)
        V, m = res.vertices, J.shape[0]
        assert V.ndim == 2 and V.shape[1] == m and np.all(np.isfinite(V)), (case, kind)
        N = res.null_space
        assert N.shape == (m, m - res.rank) and np.allclose(N.T @ N, np.eye(m - res.rank), atol=1e-9)
        scale = np.abs(J).max() if np.any(J) else 1.0
        assert np.abs(J.T @ N).max(initial=0.0) <= 1e-8 * scale, (case, kind)       # null(J^T) really
        # Every vertex satisfies the limits and lies in range(J).
        if len(V):
            tau = V @ J + b
            slack = 1e-6 * (1.0 + np.abs(hi - lo).max())
            assert np.all(tau <= hi + slack) and np.all(tau >= lo - slack), (case, kind)
            assert np.abs(V @ N).max(initial=0.0) <= 1e-6 * (1.0 + np.abs(V).max()), (case, kind)
        # Support function in random directions of range(J) = the LP's optimum.
        for _ in range(3):
            c = rng.standard_normal(m)
            c -= N @ (N.T @ c)
            if np.linalg.norm(c) < 1e-6:
                continue
            c /= np.linalg.norm(c)
            ref = lp_support(J, lo, hi, b, c, N)
            if ref is None:
                assert res.is_empty, (case, kind, 'LP infeasible but vertices found')
                empty += 1
                break
            # a single-point polytope too has its vertex (test_vertex_search_single_point_polytope)
            assert not res.is_empty, (case, kind, method, 'LP feasible but no vertex',
                                      'single point' if _is_single_point(J, lo, hi, b, N) else '')
            size = 1.0 + np.abs(V).max()
            assert np.max(V @ c) == pytest.approx(ref, abs=1e-6 * size), (case, kind, method)
            checked += 1
        # The same problem with one argument corrupted: a documented error, nothing else.
        args = corrupt(rng, J, lo, hi, b)
        _expect_documented_error(cc.force_polytope, *args, method)
    assert checked > 50 and empty > 0


def _is_single_point(J, lo, hi, b, N):
    """The polytope (section) is one point: its support is the same in +c and -c for every axis c."""
    m = J.shape[0]
    for c in np.eye(m):
        up, down = lp_support(J, lo, hi, b, c, N), lp_support(J, lo, hi, b, -c, N)
        if up is None or abs(up + down) > 1e-9:
            return False
    return True


def test_vertex_search_single_point_polytope():
    J = np.array([[0.216, 1.601, -1.263]])                 # fuzz case 160 (seed 1), rounded
    lo = np.array([-2.536, 1.191, 0.853])
    hi = np.array([4.147, 1.191, 0.853])                    # joints 2 and 3: tau_min == tau_max
    b = np.array([-0.412, 1.191, 0.853])                    # ... == the bias: J^T f = 0 on them
    for method in ('sasaki', 'chiacchio'):
        np.testing.assert_allclose(cc.force_polytope(J, lo, hi, b, method).vertices, [[0.0]], atol=1e-12)
    assert cc.max_force_along(J, [1.0], lo, hi, b).max_force == 0.0
    np.testing.assert_allclose(cc.force_polytope(J, lo, hi, b).vertices, [[0.0]], atol=1e-12)


def test_max_force_along_matches_linprog_or_raises_a_documented_error():
    rng = np.random.default_rng(11)
    bounded = unbounded = infeasible = 0
    for case in range(N_CASES):
        kind = KINDS[case % len(KINDS)]
        J, lo, hi, b = make_case(rng, kind)
        m = J.shape[0]
        u = rng.standard_normal(m)
        u /= np.linalg.norm(u)
        cap = cc.max_force_along(J, u, lo, hi, b)
        assert not math.isnan(cap.max_force) and not math.isnan(cap.min_force), (case, kind)
        a = J.T @ u
        a_eff = np.where(np.abs(a) <= 1e-9 * np.abs(a).max(initial=0.0), 0.0, a)   # the documented zero_tol
        A = np.concatenate([a_eff, -a_eff])[:, None]
        rhs = np.concatenate([hi - b, b - lo])
        hi_lp = linprog([-1.0], A_ub=A, b_ub=rhs, bounds=[(None, None)], method='highs')
        lo_lp = linprog([1.0], A_ub=A, b_ub=rhs, bounds=[(None, None)], method='highs')
        if hi_lp.status == 2:                                  # no force along u is feasible
            assert cap.feasible is False, (case, kind)
            infeasible += 1
        elif hi_lp.status == 3:                                # unbounded: u in null(J^T)
            assert cap.max_force == math.inf and cap.min_force == -math.inf and cap.limiting_joint_max == -1
            unbounded += 1
        else:
            assert cap.feasible and hi_lp.status == 0 and lo_lp.status == 0, (case, kind)
            tol = 1e-7 * (1.0 + abs(hi_lp.x[0]) + abs(lo_lp.x[0]))
            assert cap.max_force == pytest.approx(hi_lp.x[0], abs=tol), (case, kind)
            assert cap.min_force == pytest.approx(lo_lp.x[0], abs=tol), (case, kind)
            assert 0 <= cap.limiting_joint_max < J.shape[1]
            bounded += 1
        args = corrupt(rng, J, lo, hi, b)
        _expect_documented_error(cc.max_force_along, args[0], u, *args[1:])
        bad_u = u * rng.choice([0.0, 2.0, np.nan])
        _expect_documented_error(cc.max_force_along, J, bad_u, lo, hi, b)
    assert bounded > 100 and unbounded > 0 and infeasible > 0


def test_ellipsoid_is_inside_the_limits_or_reported_empty():
    rng = np.random.default_rng(21)
    for case in range(N_CASES):
        kind = KINDS[case % len(KINDS)]
        J, lo, hi, b = make_case(rng, kind)
        e = cc.force_ellipsoid(J, lo, hi, b)
        assert np.all(np.isfinite(e.center)) and not np.any(np.isnan(e.radii)), (case, kind)
        if e.empty:                   # conservative: E is inscribed in P, so it may be empty when P is not
            assert np.all(e.radii == 0.0)
            continue
        assert not cc.force_polytope(J, lo, hi, b).is_empty or kind == 'degenerate_limits', (case, kind)
        finite = np.isfinite(e.radii)
        z = rng.standard_normal((20, J.shape[0]))
        z[:, ~finite] = 0.0
        z /= np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-300)
        f = e.center + (z * np.where(finite, e.radii, 0.0)) @ e.axes.T
        tau = f @ J + b
        slack = 1e-6 * (1.0 + np.abs(hi - lo).max())
        assert np.all(tau <= hi + slack) and np.all(tau >= lo - slack), (case, kind)
        args = corrupt(rng, J, lo, hi, b)
        _expect_documented_error(cc.force_ellipsoid, *args)


def test_geometry_and_velocity_polytopes_never_crash():
    rng = np.random.default_rng(31)
    for case in range(N_CASES // 2):
        m = int(rng.integers(1, 4))
        k = int(rng.integers(1, 12))
        P = rng.standard_normal((k, m)) * rng.choice([1e-9, 1.0, 1e6])
        if case % 3 == 1:
            P[:, -1] = 0.0                                   # flat point sets
        if case % 5 == 2:
            P = np.repeat(P[:1], k, axis=0)                  # all equal
        E = cc.extreme_points(P)
        assert np.all(np.isfinite(E)) and E.shape[1] == m and 1 <= len(E) <= k
        S = cc.minkowski_sum(P, E)
        assert np.all(np.isfinite(S))
        if m in (2, 3):
            faces = cc.polytope_faces(P)
            assert faces.vertices.shape[1] == m
        bad = P.copy()
        bad.flat[0] = np.nan
        for fn in (cc.extreme_points, lambda x: cc.minkowski_sum(x, P)):
            _expect_documented_error(fn, bad)
        n = int(rng.integers(1, 7))
        J = rng.standard_normal((m, n)) * (case % 4 != 0)
        dq = rng.uniform(0.1, 2.0, n)
        V = cc.velocity_polytope_vertices(J, -dq, dq)
        assert np.all(np.isfinite(V)) and V.shape[1] == m
        _expect_documented_error(cc.velocity_polytope_vertices, J, dq, -dq)


def test_batch_agrees_with_single_calls():
    rng = np.random.default_rng(41)
    n, m = 7, 3
    Js = np.zeros((200, m, n))
    for k in range(len(Js)):       # each kind's J embedded in a 3 x 7 (extra rows/columns zero)
        J = make_case(rng, KINDS[k % len(KINDS)])[0][:m, :n]
        Js[k, :J.shape[0], :J.shape[1]] = J
    lo, hi = -rng.uniform(0.5, 5.0, n), rng.uniform(0.5, 5.0, n)
    batch = cc.force_polytope_vertices_batch(Js, lo, hi)
    for i in range(0, len(Js), 7):
        single = cc.force_polytope(Js[i], lo, hi)
        assert batch.rank[i] == single.rank
        V, W = batch[i], single.vertices
        assert V.shape == W.shape
        if len(W):
            D = np.abs(V[:, None, :] - W[None, :, :]).max(axis=2)
            assert D.min(axis=1).max() <= 1e-7 * (1.0 + np.abs(W).max())
    bad = Js.copy()
    bad[3, 0, 0] = np.inf
    _expect_documented_error(cc.force_polytope_vertices_batch, bad, lo, hi)
    _expect_documented_error(cc.force_polytope_vertices_batch, Js, hi, lo)


def test_load_sharing_law_never_publishes_nonsense():
    """split_load / evaluate_shares / limit_share_rate: a ValueError for bad input, else finite
    non-negative shares summing to 1 and feasibility exactly as documented."""
    rng = np.random.default_rng(51)
    specials = [0.0, -1.0, 1e-300, 1e300, np.nan, np.inf, -np.inf]
    for case in range(3 * N_CASES):
        n = int(rng.integers(1, 5))
        caps = rng.uniform(-20.0, 150.0, n)
        if case % 4 == 1:
            caps[int(rng.integers(n))] = rng.choice(specials)
        demand = rng.choice([117.72, 0.0, -5.0, np.nan, np.inf, 1e-9]) if case % 6 == 2 else 117.72
        margin = rng.choice([0.0, 0.1, 0.99, 1.0, -0.1, np.nan]) if case % 5 == 3 else 0.0
        strategy = 'adaptive' if case % 3 else 'constant'
        finite = np.all(np.isfinite(caps)) and np.isfinite(demand) and demand > 0 and 0.0 <= margin < 1.0
        if not finite:
            with pytest.raises(ValueError):
                split_load(caps, demand, strategy, margin=margin)
            continue
        split = split_load(caps, demand, strategy, margin=margin)
        assert np.all(np.isfinite(split.shares)) and np.all(split.shares >= 0.0)
        assert split.shares.sum() == pytest.approx(1.0, abs=1e-12)
        assert np.all(np.isfinite(split.setpoints)) and split.setpoints.sum() == pytest.approx(demand, rel=1e-12)
        usable = np.maximum(caps, 0.0)
        expected = usable.sum() > 0 and np.all(split.setpoints <= (1 - margin) * usable + 1e-9 * demand)
        assert split.feasible == expected
        if strategy == 'adaptive' and usable.sum() > 0:
            assert split.feasible == (demand <= (1 - margin) * usable.sum() * (1 + 1e-9) or
                                      np.all(split.setpoints <= (1 - margin) * usable + 1e-9 * demand))
        # Rate limit from a previous split: still shares summing to 1, moved by <= rate * dt.
        prev = rng.dirichlet(np.ones(n))
        rate, dt = rng.choice([0.0, 0.5, 5.0]), rng.choice([0.0, 0.025, 1.0, -0.5])
        limited = limit_share_rate(prev, split.shares, rate, dt)
        assert np.all(np.isfinite(limited)) and limited.sum() == pytest.approx(1.0, abs=1e-12)
        if rate > 0:
            assert np.abs(limited - prev).max() <= rate * max(dt, 0.0) + 1e-12
        again = evaluate_shares(limited, caps, demand, margin)
        assert np.all(np.isfinite(again.setpoints))


@pytest.mark.parametrize('fn', ['force_polytope', 'max_force_along'])
@pytest.mark.parametrize('which', range(4))
def test_non_numeric_argument_raises_a_documented_error(fn, which):
    J, lo, hi, b = make_case(np.random.default_rng(61), 'regular')
    args = [J, lo, hi, b]
    args[which] = 'not a number'
    if fn == 'max_force_along':
        args.insert(1, np.eye(J.shape[0])[0])
    _expect_documented_error(getattr(cc, fn), *args)

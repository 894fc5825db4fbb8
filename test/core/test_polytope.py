"""capacity_core.polytope: vertex sets against independent oracles."""

import math

import numpy as np
import pytest
from _core_oracles import (
    assert_same_vertex_set,
    cdd_vertices,
    lp_support,
    qhull_vertices,
    random_problem,
)

import capacity_core as cc

N_SEEDS = 26
CASES_PER_SEED = 20  # 26 x 20 = 520 random problems


def _feasible(J, tau_min, tau_max, tau_bias, V, rtol=1e-7):
    tau = V @ J + (0.0 if tau_bias is None else tau_bias)
    scale = 1.0 + np.abs(np.r_[tau_min, tau_max]).max()
    assert np.all(tau >= tau_min - rtol * scale)
    assert np.all(tau <= tau_max + rtol * scale)


def _support_matches_lp(rng, J, tau_min, tau_max, tau_bias, V, n_dirs=2):
    for _ in range(n_dirs):
        c = rng.standard_normal(J.shape[0])
        c /= np.linalg.norm(c)
        expected = lp_support(J, tau_min, tau_max, tau_bias, c)
        np.testing.assert_allclose((V @ c).max(), expected, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("seed", range(N_SEEDS))
def test_random_problems_match_cdd_lp_and_baselines(seed):
    rng = np.random.default_rng(1000 + seed)
    for case in range(CASES_PER_SEED):
        J, tmin, tmax, bias = random_problem(rng)
        what = f"seed {seed} case {case} (m, n) = {J.shape}"
        res = cc.force_polytope(J, tmin, tmax, bias)
        assert res.rank == J.shape[0] and res.is_bounded
        assert np.isfinite(res.vertices).all()
        assert_same_vertex_set(res.vertices, cdd_vertices(J, tmin, tmax, bias), what=what)
        _feasible(J, tmin, tmax, bias, res.vertices)
        _support_matches_lp(rng, J, tmin, tmax, bias, res.vertices)
        for method in ("sasaki", "chiacchio"):
            other = cc.force_polytope_vertices(J, tmin, tmax, bias, method=method)
            assert_same_vertex_set(other, res.vertices, what=f"{what} {method}")


@pytest.mark.parametrize("seed", range(4))
def test_random_problems_match_qhull(seed):
    rng = np.random.default_rng(2000 + seed)
    for _ in range(15):
        n = int(rng.integers(2, 8))
        m = int(rng.integers(2, min(n, 5) + 1))
        J, tmin, tmax, bias = random_problem(rng, n, m)
        V = cc.force_polytope_vertices(J, tmin, tmax, bias)
        assert_same_vertex_set(V, qhull_vertices(J, tmin, tmax, bias), rtol=1e-6)


@pytest.mark.parametrize("name", ["panda", "ur5", "planar4r"])
def test_robot_configurations_with_gravity(robots, name):
    robot = robots[name]
    data = robot.create_data()
    rng = np.random.default_rng(7)
    for _ in range(40):
        q = cc.random_configuration(robot, rng)
        J = cc.task_jacobian(robot, data, q)
        g = cc.gravity_torque(robot, data, q)
        res = cc.force_polytope(J, robot.tau_min, robot.tau_max, g)
        assert_same_vertex_set(res.vertices, cdd_vertices(J, robot.tau_min, robot.tau_max, g), what=name)
        _feasible(J, robot.tau_min, robot.tau_max, g, res.vertices)
        _support_matches_lp(rng, J, robot.tau_min, robot.tau_max, g, res.vertices, n_dirs=1)
        for method in ("sasaki", "chiacchio"):
            assert_same_vertex_set(
                cc.force_polytope_vertices(J, robot.tau_min, robot.tau_max, g, method=method), res.vertices
            )


def test_panda_matches_pycapacity(panda):
    from pycapacity.robot import force_polytope as pyc_force_polytope

    data = panda.create_data()
    rng = np.random.default_rng(11)
    for _ in range(40):
        q = cc.random_configuration(panda, rng)
        J = cc.task_jacobian(panda, data, q)
        g = cc.gravity_torque(panda, data, q)
        ours = cc.force_polytope_vertices(J, panda.tau_min, panda.tau_max, g)
        # pycapacity: max BEFORE min, bias with the same sign as ours
        # (P = {f : J^T f = tau - t_bias}); vertices as columns.
        theirs = pyc_force_polytope(J, panda.tau_max, panda.tau_min, g).vertices.T
        # pycapacity rounds the torque vertices to 1e-7 N m before f = J^T+ tau,
        # so its forces carry up to ~1e-7 / sigma_min N of error.
        sigma_min = np.linalg.svd(J, compute_uv=False)[-1]
        assert_same_vertex_set(ours, theirs, rtol=1e-7, atol=1e-6 + 2e-7 / sigma_min)


def test_bias_shifts_polytope():
    """With J square invertible, the polytope is J^-T [lo, hi] box: check the bias sign."""
    J = np.array([[2.0, 0.0], [0.0, 0.5]])
    tmin, tmax = np.array([-1.0, -2.0]), np.array([3.0, 1.0])
    bias = np.array([1.0, -1.0])
    V = cc.force_polytope_vertices(J, tmin, tmax, bias)
    # J^T f = tau - bias: f1 in [(-1-1)/2, (3-1)/2] = [-1, 1], f2 in [(-2+1)/.5, (1+1)/.5] = [-2, 4]
    expected = np.array([[x, y] for x in (-1.0, 1.0) for y in (-2.0, 4.0)])
    assert_same_vertex_set(V, expected, rtol=1e-12)


def test_square_jacobian_gives_parallelotope():
    rng = np.random.default_rng(3)
    J, tmin, tmax, bias = random_problem(rng, n=4, m=4)
    res = cc.force_polytope(J, tmin, tmax, bias)
    assert res.vertices.shape == (16, 4)
    assert res.n_inversions == 0 and res.matrix_size == 0
    assert_same_vertex_set(res.vertices, cdd_vertices(J, tmin, tmax, bias))


def test_batch_equals_single_calls(panda):
    data = panda.create_data()
    rng = np.random.default_rng(5)
    qs = [cc.random_configuration(panda, rng) for _ in range(30)]
    Js = np.array([cc.task_jacobian(panda, data, q) for q in qs])
    G = np.array([cc.gravity_torque(panda, data, q) for q in qs])
    batch = cc.force_polytope_vertices_batch(Js, panda.tau_min, panda.tau_max, G)
    assert len(batch) == 30 and batch.offsets[0] == 0 and batch.offsets[-1] == len(batch.vertices)
    parts = batch.split()
    for i in range(30):
        single = cc.force_polytope(Js[i], panda.tau_min, panda.tau_max, G[i])
        np.testing.assert_allclose(batch[i], single.vertices, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(parts[i], batch[i])
        assert batch.n_inversions[i] == single.n_inversions
        assert batch.rank[i] == 3
    threaded = cc.force_polytope_vertices_batch(Js, panda.tau_min, panda.tau_max, G, n_threads=3)
    np.testing.assert_array_equal(threaded.offsets, batch.offsets)
    np.testing.assert_array_equal(threaded.vertices, batch.vertices)
    np.testing.assert_array_equal(threaded.n_inversions, batch.n_inversions)
    # per-configuration limits and no bias
    per = cc.force_polytope_vertices_batch(Js, np.tile(panda.tau_min - 1, (30, 1)), np.tile(panda.tau_max, (30, 1)))
    assert_same_vertex_set(per[3], cc.force_polytope_vertices(Js[3], panda.tau_min - 1, panda.tau_max))


def test_batch_empty_stack():
    batch = cc.force_polytope_vertices_batch(np.zeros((0, 3, 7)), -np.ones(7), np.ones(7))
    assert len(batch) == 0 and batch.vertices.shape == (0, 3)


# ---------------------------------------------------------------------------
# rank-deficient J
# ---------------------------------------------------------------------------
def _section_oracle(J, tmin, tmax, bias, r):
    """cdd vertices of P_f ∩ range(J), computed in the r-dim coordinates of range(J)."""
    U = np.linalg.svd(J)[0][:, :r]
    G = cdd_vertices(U.T @ J, tmin, tmax, bias)  # (U1 g)^T J = g^T (U1^T J)
    return G @ U.T


@pytest.mark.parametrize("method", cc.METHODS)
def test_rank_deficient_random(method):
    rng = np.random.default_rng(17)
    for _ in range(20):
        n = int(rng.integers(3, 7))
        m = int(rng.integers(2, min(n, 4) + 1))
        r = int(rng.integers(1, m))
        J = rng.standard_normal((m, r)) @ rng.standard_normal((r, n))
        _, tmin, tmax, bias = random_problem(rng, n, m)
        res = cc.force_polytope(J, tmin, tmax, bias, method=method)
        assert res.rank == r and not res.is_bounded
        assert np.isfinite(res.vertices).all()
        assert res.null_space.shape == (m, m - r)
        np.testing.assert_allclose(J.T @ res.null_space, 0.0, atol=1e-9)
        assert_same_vertex_set(res.vertices, _section_oracle(J, tmin, tmax, bias, r), rtol=1e-6)
        # vertices lie in range(J)
        np.testing.assert_allclose(res.vertices @ res.null_space, 0.0, atol=1e-8)


def test_stretched_out_robots_are_singular(panda, ur5, planar4r):
    from scipy.optimize import minimize_scalar

    # UR5 straight up: exactly singular (rank 1 for the linear Jacobian)
    d = ur5.create_data()
    J = cc.task_jacobian(ur5, d, np.array([0, -math.pi / 2, 0, -math.pi / 2, 0, 0]))
    res = cc.force_polytope(J, ur5.tau_min, ur5.tau_max)
    assert res.rank == 1 and res.vertices.shape == (2, 3) and np.isfinite(res.vertices).all()
    # planar 4R stretched along x: only z forces need torque
    d = planar4r.create_data()
    J = cc.task_jacobian(planar4r, d, np.zeros(4))
    res = cc.force_polytope(J, planar4r.tau_min, planar4r.tau_max)
    assert res.rank == 1
    np.testing.assert_allclose(np.abs(res.null_space[:, 0]), [1.0, 0.0], atol=1e-12)
    # stretched-out Panda (q6 aligning the hand with the arm), near-singular:
    # with rank_tol = 1e-6 it is treated as rank 2
    d = panda.create_data()

    def q_of(t):
        return np.array([0, 0, 0, 0, 0, t, 0.0])

    def smin(t):
        return np.linalg.svd(cc.task_jacobian(panda, d, q_of(t)), compute_uv=False)[-1]

    t = minimize_scalar(smin, bounds=(-0.6, -0.2), method="bounded", options={"xatol": 1e-12}).x
    J = cc.task_jacobian(panda, d, q_of(t))
    g = cc.gravity_torque(panda, d, q_of(t))
    for method in cc.METHODS:
        res = cc.force_polytope(J, panda.tau_min, panda.tau_max, g, method=method, rank_tol=1e-6)
        assert res.rank == 2 and np.isfinite(res.vertices).all() and len(res.vertices) >= 3


def test_zero_jacobian():
    res = cc.force_polytope(np.zeros((3, 5)), -np.ones(5), np.ones(5))
    assert res.rank == 0
    np.testing.assert_array_equal(res.vertices, np.zeros((1, 3)))
    empty = cc.force_polytope(np.zeros((3, 5)), -np.ones(5), np.ones(5), tau_bias=np.full(5, 2.0))
    assert empty.is_empty and empty.vertices.shape == (0, 3)


def test_infeasible_bias_gives_empty_polytope():
    J = np.array([[1.0, 1.0, 0.0]])
    tmin, tmax = -np.ones(3), np.ones(3)
    bias = np.array([0.0, 0.0, 5.0])  # joint 3 is decoupled and beyond its limit
    for method in cc.METHODS:
        res = cc.force_polytope(J, tmin, tmax, bias, method=method)
        assert res.is_empty
    assert cdd_vertices(J, tmin, tmax, bias).shape[0] == 0


# ---------------------------------------------------------------------------
# intersection, sum, velocity polytope
# ---------------------------------------------------------------------------
def test_intersection_is_stacked_problem_and_true_intersection():
    rng = np.random.default_rng(23)
    J1, tmin1, tmax1, b1 = random_problem(rng, 4, 2)
    J2, tmin2, tmax2, b2 = random_problem(rng, 3, 2)
    res = cc.force_polytope_intersection(J1, tmin1, tmax1, J2, tmin2, tmax2, b1, b2)
    expected = cdd_vertices(np.hstack([J1, J2]), np.r_[tmin1, tmin2], np.r_[tmax1, tmax2], np.r_[b1, b2])
    assert_same_vertex_set(res.vertices, expected)
    _feasible(J1, tmin1, tmax1, b1, res.vertices)
    _feasible(J2, tmin2, tmax2, b2, res.vertices)


def test_sum_support_is_sum_of_supports():
    rng = np.random.default_rng(29)
    J1, tmin1, tmax1, b1 = random_problem(rng, 4, 3)
    J2, tmin2, tmax2, b2 = random_problem(rng, 5, 3)
    S = cc.force_polytope_sum(J1, tmin1, tmax1, J2, tmin2, tmax2, b1, b2)
    for _ in range(10):
        c = rng.standard_normal(3)
        expected = lp_support(J1, tmin1, tmax1, b1, c) + lp_support(J2, tmin2, tmax2, b2, c)
        np.testing.assert_allclose((S @ c).max(), expected, rtol=1e-7)


def test_velocity_polytope_matches_pycapacity(panda):
    from pycapacity.robot import velocity_polytope

    d = panda.create_data()
    J = cc.task_jacobian(panda, d, cc.random_configuration(panda, np.random.default_rng(2)))
    V = cc.velocity_polytope_vertices(J, panda.dq_min, panda.dq_max)
    theirs = velocity_polytope(J, panda.dq_max, panda.dq_min).vertices.T
    from _core_oracles import unique_rows

    from capacity_core.geometry import extreme_points

    assert_same_vertex_set(V, extreme_points(unique_rows(theirs, 1e-9)), rtol=1e-9)
    # support along random directions = sum_i max over the box corners
    rng = np.random.default_rng(4)
    for _ in range(5):
        c = rng.standard_normal(3)
        a = c @ J
        np.testing.assert_allclose((V @ c).max(), np.sum(np.maximum(a * panda.dq_min, a * panda.dq_max)), rtol=1e-12)


def test_velocity_polytope_rank_deficient():
    V = cc.velocity_polytope_vertices(np.array([[1.0, 2.0], [2.0, 4.0]]), -np.ones(2), np.ones(2))
    assert_same_vertex_set(V, np.array([[3.0, 6.0], [-3.0, -6.0]]), rtol=1e-12)


# ---------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------
J3 = np.ones((3, 7))
LO, HI = -np.ones(7), np.ones(7)


@pytest.mark.parametrize(
    "args, match",
    [
        ((np.ones(7), LO, HI), "J must be"),
        ((np.ones((3, 0)), LO, HI), "J must be"),
        ((J3, np.ones(6), HI), r"tau_min must have shape \(7,\)"),
        ((J3, LO, np.ones((7, 1))), "tau_max must have shape"),
        ((J3, LO, HI, np.ones(3)), "tau_bias must have shape"),
        ((np.where(np.eye(3, 7) > 0, np.nan, 1.0), LO, HI), "J contains NaN"),
        ((J3, np.r_[LO[:6], -np.inf], HI), "tau_min contains NaN"),
        ((J3, LO, np.r_[np.nan, HI[1:]]), "tau_max contains NaN"),
        ((J3, LO, HI, np.r_[np.zeros(6), np.nan]), "tau_bias contains NaN"),
        ((J3, np.r_[LO[:2], 5.0, LO[3:]], HI), r"tau_min > tau_max for index 2"),
    ],
)
def test_bad_input_raises_value_error(args, match):
    for method in cc.METHODS:
        with pytest.raises(ValueError, match=match):
            cc.force_polytope(*args, method=method)


def test_bad_method_and_batch_input():
    with pytest.raises(ValueError, match="method must be one of"):
        cc.force_polytope(J3, LO, HI, method="qhull")
    with pytest.raises(cc.InputShapeError, match="Js must be 3-D"):
        cc.force_polytope_vertices_batch(J3, LO, HI)
    with pytest.raises(cc.LimitsError, match="configuration 1, joint 0"):
        cc.force_polytope_vertices_batch(np.ones((2, 3, 7)), np.array([LO, np.r_[2.0, LO[1:]]]), HI)
    with pytest.raises(cc.NonFiniteInputError, match="tau_bias"):
        cc.force_polytope_vertices_batch(np.ones((2, 3, 7)), LO, HI, np.full((2, 7), np.nan))
    with pytest.raises(cc.InputShapeError, match="tau_bias must have shape"):
        cc.force_polytope_vertices_batch(np.ones((2, 3, 7)), LO, HI, np.zeros((3, 7)))


def test_many_vertices_grow_the_output():
    """More vertices than the kernels' initial buffer (256 rows): they rerun with a larger one."""
    rng = np.random.default_rng(7)
    J, tmin, tmax, bias = random_problem(rng, n=14, m=6)
    ref = cdd_vertices(J, tmin, tmax, bias)
    assert len(ref) > 256
    for method in ("vertex_search", "sasaki"):
        assert_same_vertex_set(cc.force_polytope_vertices(J, tmin, tmax, bias, method=method), ref)


# ---------------------------------------------------------------------------
# zero-width joints (tau_min == tau_max): equality constraints
# ---------------------------------------------------------------------------
def test_single_point_polytope_from_zero_width_joints():
    J = np.array([[0.216, 1.601, -1.263]])
    lo = np.array([-2.536, 1.191, 0.853])
    hi = np.array([4.147, 1.191, 0.853])  # joints 2 and 3: tau_min == tau_max == bias
    b = np.array([-0.412, 1.191, 0.853])
    for method in cc.METHODS:
        res = cc.force_polytope(J, lo, hi, b, method=method)
        np.testing.assert_allclose(res.vertices, [[0.0]], atol=1e-12)
        assert res.rank == 1


@pytest.mark.parametrize("method", cc.METHODS)
def test_zero_width_joints_match_cdd(method):
    rng = np.random.default_rng(71)
    for _ in range(40):
        n = int(rng.integers(2, 7))
        m = int(rng.integers(1, min(n, 4) + 1))
        J, tmin, tmax, bias = random_problem(rng, n, m)
        k = rng.choice(n, int(rng.integers(1, n)), replace=False)
        tmin[k] = tmax[k] = bias[k] + rng.choice([0.0, 0.3], len(k))
        res = cc.force_polytope(J, tmin, tmax, bias, method=method)
        assert np.isfinite(res.vertices).all()
        if res.rank < m:
            continue  # cdd would report lines; the section is checked elsewhere
        assert_same_vertex_set(res.vertices, cdd_vertices(J, tmin, tmax, bias), rtol=1e-6)


def test_batch_with_zero_width_joints():
    rng = np.random.default_rng(73)
    Js = rng.standard_normal((5, 3, 7))
    tmin, tmax = -np.ones(7), np.ones(7)
    B = np.zeros((5, 7))
    lo = np.tile(tmin, (5, 1))
    hi = np.tile(tmax, (5, 1))
    lo[2, 3] = hi[2, 3] = 0.0  # one degenerate configuration in the middle
    batch = cc.force_polytope_vertices_batch(Js, lo, hi, B)
    for t in range(5):
        assert_same_vertex_set(batch[t], cdd_vertices(Js[t], lo[t], hi[t], B[t]), rtol=1e-6)
    assert batch.rank.tolist() == [3] * 5


@pytest.mark.parametrize("which", range(4))
def test_non_numeric_argument_names_it(which):
    args = [np.ones((3, 7)), -np.ones(7), np.ones(7), np.zeros(7)]
    names = ["J", "tau_min", "tau_max", "tau_bias"]
    args[which] = "not a number"
    with pytest.raises(cc.InputShapeError, match=names[which]):
        cc.force_polytope(*args)
    with pytest.raises(cc.InputShapeError, match=names[which]):
        cc.force_polytope_vertices_batch(np.ones((2, 3, 7)) if which else "x", *args[1:])

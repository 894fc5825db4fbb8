"""Work counts of the three methods against Table I's formulas."""

from math import comb

import numpy as np
import pytest
from _core_oracles import random_problem

import capacity_core as cc


@pytest.mark.parametrize("n, m", [(4, 2), (6, 3), (7, 3), (3, 1), (5, 5), (8, 4)])
def test_counts_random(n, m):
    rng = np.random.default_rng(n * 10 + m)
    prop = []
    for _ in range(25):
        J, tmin, tmax, bias = random_problem(rng, n, m)
        ch = cc.force_polytope(J, tmin, tmax, bias, method="chiacchio")
        sa = cc.force_polytope(J, tmin, tmax, bias, method="sasaki")
        vs = cc.force_polytope(J, tmin, tmax, bias)
        # Chiacchio: C(2n, m) inversions of 2n x 2n
        assert ch.n_inversions == comb(2 * n, m) and ch.matrix_size == 2 * n
        # Sasaki: C(n, m) inversions of m x m, 2^m tests per face set
        assert sa.n_inversions == comb(n, m) and sa.matrix_size == m
        assert sa.n_condition_checks == 2**m * comb(n, m)
        # proposed: <= C(n, m) inversions of (n-m) x (n-m), 2^m C(n, m) box tests
        assert vs.n_inversions <= comb(n, m) and vs.matrix_size == n - m
        assert vs.n_condition_checks == 2**m * comb(n, m)
        prop.append(vs.n_inversions)
    if n > m:
        assert np.mean(prop) < comb(n, m)


@pytest.mark.parametrize(
    "name, n, m, chiacchio, sasaki",
    [("planar4r", 4, 2, 28, 6), ("ur5", 6, 3, 220, 20), ("panda", 7, 3, 364, 35)],
)
def test_table1_counts_on_robots(robots, name, n, m, chiacchio, sasaki):
    """Table I: Chiacchio C(2n,m) (the paper prints 24 for (4,2), i.e. C(8,2) - 4: it
    apparently skipped the 4 structurally singular pairs of both limits of one joint;
    the formula of its header gives 28), Sasaki C(n,m), proposed <= C(n,m) and below
    Sasaki on average."""
    robot = robots[name]
    data = robot.create_data()
    rng = np.random.default_rng(99)
    prop = []
    for _ in range(30):
        q = cc.random_configuration(robot, rng)
        J = cc.task_jacobian(robot, data, q)
        g = cc.gravity_torque(robot, data, q)
        assert J.shape == (m, n)
        assert cc.force_polytope(J, robot.tau_min, robot.tau_max, g, method="chiacchio").n_inversions == chiacchio
        assert cc.force_polytope(J, robot.tau_min, robot.tau_max, g, method="sasaki").n_inversions == sasaki
        res = cc.force_polytope(J, robot.tau_min, robot.tau_max, g)
        assert res.n_inversions <= sasaki and res.matrix_size == n - m
        prop.append(res.n_inversions)
    assert np.mean(prop) < sasaki


def test_bounding_box_condition_skips_inversions():
    """A face set whose 2^m origins all fall outside the box of T costs no inversion:
    a Jacobian with a zero column (joint decoupled from the tip) skips every face set
    that holds that joint at a (non-zero) limit."""
    rng = np.random.default_rng(1)
    J = rng.standard_normal((3, 7))
    J[:, 6] = 0.0
    res = cc.force_polytope(J, -np.ones(7), np.ones(7))
    # the C(6, 2) = 15 face sets with joint 7 fixed at +-1 cannot meet Im(J^T)
    assert res.n_inversions <= comb(7, 3) - comb(6, 2)

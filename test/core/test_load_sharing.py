"""capacity_core.load_sharing: the paper's split law, the baseline, margins, the share rate limit, and one
tick's split by every strategy with the optimal strategy's fallbacks."""
import numpy as np
import pytest

from capacity_core import Grasp

from capacity_testing import REPO
from capacity_core.load_sharing import (ADAPTIVE, CONSTANT, HELD, LAMBDA, LEAST_VIOLATING, OPTIMAL, OPTIMAL_FALLBACKS,
                                        PRIMARY, STRATEGIES, STRATEGY_SPLITS, SplitSettings, TickInputs, TickSplit,
                                        evaluate_shares, limit_share_rate, split_load, split_tick)

G = 12.0 * 9.81


def test_adaptive_shares_are_proportional_and_setpoints_sum_to_the_demand():
    rng = np.random.default_rng(0)
    for _ in range(200):
        n = rng.integers(1, 5)
        caps = rng.uniform(5.0, 150.0, n)
        split = split_load(caps, G)
        np.testing.assert_allclose(split.shares, caps / caps.sum(), rtol=1e-14)
        assert split.setpoints.sum() == pytest.approx(G, rel=1e-14)
        # Every arm works at the same fraction G / F_max of its capacity.
        np.testing.assert_allclose(split.setpoints / caps, G / caps.sum(), rtol=1e-12)
        assert split.feasible == (caps.sum() >= G)
        assert split.total_capacity == pytest.approx(caps.sum())


def test_two_arm_law_of_the_paper():
    split = split_load([44.0, 110.0], G)
    lam = 44.0 / (44.0 + 110.0)
    np.testing.assert_allclose(split.setpoints, [lam * G, (1 - lam) * G])
    assert split.feasible


def test_constant_baseline_is_infeasible_when_one_arm_is_below_half_the_weight():
    assert not split_load([44.0, 110.0], G, strategy='constant').feasible
    assert split_load([60.0, 110.0], G, strategy='constant').feasible
    split = split_load([60.0, 110.0], G, strategy='constant', constant_shares=[0.3, 0.7])
    np.testing.assert_allclose(split.setpoints, [0.3 * G, 0.7 * G])


def test_negative_capacity_counts_as_zero_and_no_capacity_is_infeasible():
    split = split_load([-5.0, 100.0], 50.0)
    np.testing.assert_allclose(split.shares, [0.0, 1.0])
    assert split.feasible
    split = split_load([-5.0, 0.0], 50.0)
    np.testing.assert_allclose(split.shares, [0.5, 0.5])
    assert not split.feasible and np.all(np.isfinite(split.setpoints))


def test_margin_changes_feasibility_not_shares():
    caps = np.array([60.0, 70.0])           # F_max = 130 N > G = 117.7 N, ratio 0.906
    assert split_load(caps, G, margin=0.05).feasible
    tight = split_load(caps, G, margin=0.15)
    assert not tight.feasible
    np.testing.assert_allclose(tight.shares, caps / caps.sum())


@pytest.mark.parametrize('kwargs, word', [
    (dict(capacities=[np.nan, 1.0], demand=G), 'capacities'),
    (dict(capacities=[], demand=G), 'capacities'),
    (dict(capacities=[1.0, 1.0], demand=0.0), 'demand'),
    (dict(capacities=[1.0, 1.0], demand=G, strategy='greedy'), 'strategy'),
    (dict(capacities=[1.0, 1.0], demand=G, strategy='constant', constant_shares=[0.6, 0.6]), 'constant_shares'),
    (dict(capacities=[1.0, 1.0], demand=G, margin=1.0), 'margin'),
])
def test_bad_input_raises_value_error_naming_it(kwargs, word):
    with pytest.raises(ValueError, match=word):
        split_load(**kwargs)


def test_rate_limit_moves_shares_at_most_max_rate_and_keeps_their_sum():
    previous, target = np.array([0.5, 0.5]), np.array([0.2, 0.8])
    step = limit_share_rate(previous, target, max_rate=1.0, dt=0.025)
    np.testing.assert_allclose(step, [0.475, 0.525])
    assert step.sum() == pytest.approx(1.0)
    shares = previous
    for _ in range(11):
        shares = limit_share_rate(shares, target, 1.0, 0.025)
    np.testing.assert_allclose(shares, [0.225, 0.775])
    shares = limit_share_rate(shares, target, 1.0, 0.025)
    np.testing.assert_allclose(shares, target)        # reached, no overshoot
    np.testing.assert_allclose(limit_share_rate(previous, target, 0.0, 0.025), target)   # disabled
    np.testing.assert_allclose(limit_share_rate(None, target, 1.0, 0.025), target)


def test_evaluate_shares_of_rate_limited_split():
    split = evaluate_shares([0.5, 0.5], [44.0, 110.0], G)
    assert not split.feasible
    np.testing.assert_allclose(split.setpoints, [G / 2, G / 2])


# ------------------------------------------------------------------ one tick: the strategy table and the fallbacks
# Two hands 0.3 m apart along the object's x axis, every frame aligned with the base; each arm's "joints" are
# the six wrench components (J = I, J^T w = w), so its polytope is the box |w_k| <= bound_k and every number
# below follows by hand.
GRASPS = (Grasp(position=np.array([-0.15, 0.0, 0.0]), rotation=np.eye(3)),
          Grasp(position=np.array([0.15, 0.0, 0.0]), rotation=np.eye(3)))
UP = np.tile([0.0, 0.0, 1.0], (2, 1))


def _tick(capacities, fz_bound=None, tilt=0.0, dt=0.025):
    """Each arm's polytope bounds its vertical force by ``fz_bound`` (one number or one per arm; default the
    capacities): the rules' moment-aware capacities are then these bounds (the box's rows are independent)."""
    fz = np.broadcast_to(np.asarray(capacities if fz_bound is None else fz_bound, dtype=float), (2,))
    bounds = [np.array([200.0, 200.0, f, 50.0, 50.0, 50.0]) for f in fz]
    c, s = np.cos(tilt), np.sin(tilt)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    return TickInputs(capacities=np.asarray(capacities, dtype=float), directions=UP, tcp_rotations=np.array([rx, rx]),
                      dt=dt, jacobians=(np.eye(6), np.eye(6)), residual_min=tuple(-b for b in bounds),
                      residual_max=tuple(bounds))


def _settings(strategy, **kw):
    return SplitSettings(strategy=strategy, mass=12.0, demand=G, grasps=GRASPS, object_grasps=GRASPS,
                         bounds=dict(hand_force_bound=40.0, hand_moment_bound=10.0), **kw)


def test_every_strategy_has_one_function_of_one_signature():
    assert tuple(STRATEGY_SPLITS) == STRATEGIES
    for name in STRATEGIES:
        split = split_tick(_tick([70.0, 100.0], 100.0), _settings(name))
        assert isinstance(split, TickSplit) and split.source == PRIMARY and split.feasible
        assert split.setpoints.sum() == pytest.approx(G, abs=1e-6)
    with pytest.raises(ValueError, match="'greedy'"):
        split_tick(_tick([50.0, 100.0], 100.0), _settings('greedy'))
    with pytest.raises(ValueError, match='strategy'):
        split_load([1.0, 1.0], G, strategy=OPTIMAL)        # not a fixed-share rule: optimal_split / split_tick


def test_rule_split_commands_the_balancing_couple_shared_equally():
    """lambda = 1/3, 2/3: the couple -sum p_i x F_i = (0, 0.15 (f_2 - f_1), 0), half on each hand."""
    split = split_tick(_tick([50.0, 100.0]), _settings(ADAPTIVE))
    f = np.array([1.0, 2.0]) / 3.0 * G
    np.testing.assert_allclose(split.shares, [1 / 3, 2 / 3], rtol=1e-14)
    np.testing.assert_allclose(split.forces, [[0.0, 0.0, f[0]], [0.0, 0.0, f[1]]], rtol=1e-14)
    couple = 0.15 * (f[1] - f[0])
    np.testing.assert_allclose(split.moments, [[0.0, couple / 2, 0.0]] * 2, rtol=1e-12)
    assert split.moment_residual < 1e-12
    assert split.carriable_mass == pytest.approx(12.0 * 150.0 / G, rel=1e-12)     # F_max / g
    constant = split_tick(_tick([50.0, 100.0]), _settings(CONSTANT))
    np.testing.assert_allclose(constant.shares, [0.5, 0.5])
    assert not constant.feasible and 'infeasible: demand 117.7 N' in constant.reason     # 58.9 N > 50 N
    np.testing.assert_allclose(constant.moments, 0.0, atol=1e-12)                        # even split: no couple


def test_rule_split_is_rate_limited_from_the_previous_one():
    start = split_tick(_tick([100.0, 100.0], 100.0), _settings(ADAPTIVE))
    step = split_tick(_tick([50.0, 100.0], dt=0.025), _settings(ADAPTIVE, max_share_rate=1.0), start)
    np.testing.assert_allclose(step.shares, [0.475, 0.525], rtol=1e-12)     # 1/s * 25 ms toward 1/3, 2/3


def test_optimal_split_within_the_limits():
    """Symmetric hands: each carries G / 2 = 58.9 N of its 100 N, margin (100 - 58.9) / 200, no moments."""
    split = split_tick(_tick([100.0, 100.0], 100.0), _settings(OPTIMAL))
    assert split.feasible and split.source == PRIMARY and split.reason == ''
    np.testing.assert_allclose(split.forces, [[0.0, 0.0, G / 2]] * 2, atol=1e-6)
    np.testing.assert_allclose(split.moments, 0.0, atol=1e-6)
    np.testing.assert_allclose(split.margins, [(100.0 - G / 2) / 200.0] * 2, atol=1e-9)
    assert split.carriable_mass == pytest.approx(200.0 / 9.81, rel=1e-6)         # both hands at 100 N
    assert split.solve_time > 0.0


def test_optimal_fallback_chain():
    """Hands of 50 N vertical: 117.7 N does not fit (100 N at most). In order: (1) the last feasible split
    held, marked infeasible; (2) without one, the least-violating distribution (each hand 58.9 N, margin
    (50 - 58.9) / 100); (3) when even that breaks the gripper bounds (the object tilted 60 deg: 102 N of its
    weight sideways in its frame > 2 x 40 N), the lambda split. Every one balanced, infeasible, never NaN."""
    settings = _settings(OPTIMAL)
    assert OPTIMAL_FALLBACKS == (HELD, LEAST_VIOLATING, LAMBDA)
    feasible = split_tick(_tick([100.0, 100.0], 100.0), settings)

    held = split_tick(_tick([40.0, 60.0], 50.0), settings, previous=feasible)
    assert held.source == HELD and not held.feasible and 'holding the last feasible one' in held.reason
    np.testing.assert_array_equal(held.forces, feasible.forces)
    np.testing.assert_array_equal(held.moments, feasible.moments)
    assert held.carriable_mass == pytest.approx(100.0 / 9.81, rel=1e-6)        # of this tick's polytopes

    least = split_tick(_tick([40.0, 60.0], 50.0), settings, previous=None)
    assert least.source == LEAST_VIOLATING and not least.feasible and 'least-violating' in least.reason
    np.testing.assert_allclose(least.forces, [[0.0, 0.0, G / 2]] * 2, atol=1e-6)
    np.testing.assert_allclose(least.margins, [(50.0 - G / 2) / 100.0] * 2, atol=1e-9)
    assert least.moment_residual < 1e-6
    held_infeasible = split_tick(_tick([40.0, 60.0], 50.0), settings, previous=least)
    assert held_infeasible.source == LEAST_VIOLATING      # an infeasible split is never the one held

    lam = split_tick(_tick([40.0, 60.0], (80.0, 120.0), tilt=np.radians(60.0)), settings)
    assert lam.source == LAMBDA and not lam.feasible and 'sending the lambda split' in lam.reason
    np.testing.assert_allclose(lam.shares, [0.4, 0.6], rtol=1e-14)
    assert lam.setpoints.sum() == pytest.approx(G, rel=1e-14) and lam.moment_residual < 1e-9
    for split in (held, least, lam):
        assert np.all(np.isfinite(split.forces)) and np.all(np.isfinite(split.moments))


def test_optimal_needs_the_grasps():
    with pytest.raises(ValueError, match='grasps'):
        split_tick(_tick([100.0, 100.0], 100.0), SplitSettings(strategy=OPTIMAL, mass=12.0, demand=G))


# ----------------------------------------------------------------------- the lambda rule's true margins
def _panda_tick(robot, data, qs, rotations):
    """TickInputs as two capacity nodes publish them at joint angles ``qs`` (gravity bias, base axes)."""
    import pinocchio as pin

    import capacity_core

    J, lo, hi, caps = [], [], [], []
    for q in qs:
        J.append(pin.computeFrameJacobian(robot.model, data, q, robot.tip_frame_id, pin.LOCAL_WORLD_ALIGNED))
        g = capacity_core.gravity_torque(robot, data, q)
        lo.append(robot.tau_min - g)
        hi.append(robot.tau_max - g)
        caps.append(capacity_core.arm_capacity_along(robot, data, q, (0.0, 0.0, 1.0)).max_force)
    return TickInputs(capacities=np.array(caps), directions=UP, tcp_rotations=np.asarray(rotations), dt=0.025,
                      jacobians=tuple(J), residual_min=tuple(lo), residual_max=tuple(hi)), J, lo, hi


def test_lambda_capacities_are_true_margins_at_the_commanded_moments():
    """Random Panda configurations holding the default box's grasps: every capacity the lambda rule publishes is
    the largest vertical force the arm can add to the moment it is commanded (oracle: linprog over that force),
    the shares are lambda_i = c_i / sum c_j of them, and a split whose published margins c_i - f_i are all
    positive commands torques within every limit (its 'feasible' says so); one that is not is marked infeasible."""
    import pinocchio as pin
    from scipy.optimize import linprog

    import capacity_core

    robot = capacity_core.load_robot('panda')
    data = robot.model.createData()
    desc = capacity_core.load_object_description(REPO / 'config' / 'object.yaml')
    grasps = tuple(desc.grasps[a] for a in ('left_arm', 'right_arm'))
    rng = np.random.default_rng(11)
    seen = {True: 0, False: 0}
    for _ in range(60):
        qs = [pin.randomConfiguration(robot.model) for _ in range(2)]
        rotations = [_tcp_rotation(robot, data, q) for q in qs]
        tick, J, lo, hi = _panda_tick(robot, data, qs, rotations)
        mass = float(rng.uniform(4.0, 14.0))
        settings = SplitSettings(strategy=ADAPTIVE, mass=mass, demand=mass * 9.81, grasps=grasps,
                                 object_grasps=grasps, grasp_set=capacity_core.grasp_wrench_set(desc.grasp))
        split = split_tick(tick, settings)
        for i in range(2):
            A = J[i].T
            res = linprog([-1.0], A_ub=np.vstack([A[:, 2:3], -A[:, 2:3]]),
                          b_ub=np.concatenate([hi[i] - A[:, 3:] @ split.moments[i],
                                               A[:, 3:] @ split.moments[i] - lo[i]]),
                          bounds=[(None, None)], method='highs')
            if res.status == 0:
                assert split.capacities[i] == pytest.approx(-res.fun, abs=1e-6)
        usable = np.maximum(split.capacities, 0.0)
        if usable.sum() > 0:
            np.testing.assert_allclose(split.shares, usable / usable.sum(), atol=1e-9)
        margins_positive = bool(np.all(split.capacities - split.setpoints > 1e-9))
        tau = [J[i].T @ np.concatenate([split.forces[i], split.moments[i]]) - lo[i] + robot.tau_min for i in range(2)]
        within = all(np.all(t <= robot.tau_max + 1e-9) and np.all(t >= robot.tau_min - 1e-9) for t in tau)
        if margins_positive:
            assert within, (qs, split.capacities, split.setpoints)
        assert split.feasible == (within and margins_positive and max(split.grasp_ratios) <= 1.0)
        seen[split.feasible] += 1
    assert seen[True] >= 5 and seen[False] >= 5, seen


def _tcp_rotation(robot, data, q):
    import pinocchio as pin

    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.tip_frame_id].rotation.copy()


def test_rule_splits_respect_the_grasp_wrench_set():
    """A weak parallel grip (20 N, mu 0.5: 20 N of pull-out per hand): the 12 kg lambda split is marked
    infeasible for the grasp, with each hand's ratio the set's gauge of its TCP-frame wrench."""
    import dataclasses

    import capacity_core

    desc = capacity_core.load_object_description(REPO / 'config' / 'object.yaml')
    weak = capacity_core.grasp_wrench_set(dataclasses.replace(desc.grasp, type='parallel_gripper', grip_force=20.0))
    split = split_tick(_tick([200.0, 200.0]), _settings(ADAPTIVE, grasp_set=weak))
    assert not split.feasible and 'grasp wrench ratios' in split.reason
    for i in range(2):
        w_tcp = np.concatenate([split.forces[i], split.moments[i]])      # base_R_tcp = I in _tick
        assert split.grasp_ratios[i] == pytest.approx(float(weak.ratio(w_tcp)))
        assert split.grasp_ratios[i] > 1.0
    assert split.carriable_mass == pytest.approx(12.0 / max(split.grasp_ratios), rel=1e-9)
    held = split_tick(_tick([200.0, 200.0]), _settings(ADAPTIVE, grasp_set=capacity_core.grasp_wrench_set(desc.grasp)))
    assert held.feasible and max(held.grasp_ratios) < 1.0


def test_torque_reserve_leaves_room_on_every_joint():
    """With torque_reserve r every strategy's feasible split leaves at least r Nm below every joint's limit (the
    room the arm controllers' feedback needs), and the rules' capacities are those of the polytopes shrunk by r."""
    import pinocchio as pin

    import capacity_core

    robot = capacity_core.load_robot('panda')
    data = robot.model.createData()
    desc = capacity_core.load_object_description(REPO / 'config' / 'object.yaml')
    grasps = tuple(desc.grasps[a] for a in ('left_arm', 'right_arm'))
    rng = np.random.default_rng(12)
    feasible = 0
    for _ in range(30):
        qs = [pin.randomConfiguration(robot.model) for _ in range(2)]
        tick, J, lo, hi = _panda_tick(robot, data, qs, [_tcp_rotation(robot, data, q) for q in qs])
        mass = float(rng.uniform(3.0, 10.0))
        for strategy in (ADAPTIVE, OPTIMAL):
            settings = SplitSettings(strategy=strategy, mass=mass, demand=mass * 9.81, grasps=grasps,
                                     object_grasps=grasps, grasp_set=capacity_core.grasp_wrench_set(desc.grasp),
                                     torque_reserve=2.0)
            split = split_tick(tick, settings)
            if strategy == ADAPTIVE:
                shrunk = TickInputs(capacities=tick.capacities, directions=tick.directions,
                                    tcp_rotations=tick.tcp_rotations, jacobians=tick.jacobians,
                                    residual_min=tuple(v + 2.0 for v in lo), residual_max=tuple(v - 2.0 for v in hi))
                plain = split_tick(shrunk, SplitSettings(**{**settings.__dict__, 'torque_reserve': 0.0}))
                np.testing.assert_allclose(split.capacities, plain.capacities, atol=1e-9)
            if not split.feasible:
                continue
            feasible += 1
            for i in range(2):
                tau = J[i].T @ np.concatenate([split.forces[i], split.moments[i]]) + (robot.tau_max - hi[i])
                assert np.all(tau <= robot.tau_max - 2.0 + 1e-6) and np.all(tau >= robot.tau_min + 2.0 - 1e-6)
    assert feasible >= 10


def _random_rows(rng, n_arms):
    """Random joint rows of the adaptive law (7 joints per arm), couplings from weak to strong."""
    from capacity_core.load_sharing import _ArmRows

    return _ArmRows(a=np.ascontiguousarray(rng.normal(size=(n_arms, 7)) * 0.5),
                    P=np.ascontiguousarray(rng.normal(size=(n_arms, 7, n_arms)) * rng.uniform(0.5, 30.0)),
                    lo=np.ascontiguousarray(-30.0 - 20.0 * rng.random((n_arms, 7))),
                    hi=np.ascontiguousarray(30.0 + 20.0 * rng.random((n_arms, 7))))


@pytest.mark.parametrize('n_arms', [2, 3])
def test_moment_aware_shares_are_a_fixed_point_of_the_lp_capacities(n_arms):
    """The adaptive law's compiled kernel (one implementation, the node's and the maps'): on random joint rows
    ``lo <= a f + P s <= hi``, each returned capacity is the LP's largest f at the returned shares (scipy
    linprog, independent), and the shares are lambda_i = c_i / sum c_j of the capacities at themselves (a fixed
    point, to 1e-9: the bisection stops within 1e-14 of one, the damped iteration moves < 1e-14). With three
    arms the iteration may cycle: then the capacities are still the LP's at the shares it returns."""
    from scipy.optimize import linprog

    from capacity_core.load_sharing import moment_aware_shares

    rng = np.random.default_rng(3 + n_arms)
    checked = 0
    for _ in range(40):
        rows = _random_rows(rng, n_arms)
        shares, caps, residual = moment_aware_shares(rows)
        assert shares.sum() == pytest.approx(1.0, abs=1e-12)
        assert residual == 0.0 or n_arms > 2

        def lp_capacity(i, s):
            off = rows.P[i] @ s
            res = linprog([-1.0], A_ub=np.vstack([rows.a[i][:, None], -rows.a[i][:, None]]),
                          b_ub=np.concatenate([rows.hi[i] - off, off - rows.lo[i]]), bounds=[(None, None)],
                          method='highs')
            return -res.fun if res.status == 0 else (-np.inf if res.status == 2 else np.inf)

        oracle = np.array([lp_capacity(i, shares) for i in range(n_arms)])
        if np.maximum(caps, 0.0).sum() <= 1e-6:
            # at the law's root no arm can lift (every capacity <= 0): equal shares, the split is infeasible
            if residual == 0.0:
                np.testing.assert_array_equal(shares, np.full(n_arms, 1.0 / n_arms))
            continue
        usable = np.maximum(oracle, 0.0)
        finite = np.isfinite(oracle)
        np.testing.assert_allclose(caps[finite], oracle[finite], rtol=1e-7, atol=1e-6)
        assert np.all(np.isneginf(caps[~finite]) == np.isneginf(oracle[~finite]))
        if residual == 0.0:
            np.testing.assert_allclose(shares, usable / usable.sum(), atol=1e-9)
            checked += 1
    assert checked >= 20, checked


@pytest.mark.parametrize('n_arms', [2, 3])
def test_the_law_runs_the_same_interpreted_and_compiled(n_arms):
    """capacity_core.sharing_law is one source with two executions: Python on lists (the node) and numba on
    arrays (the maps, capacity_core.sharing_kernels): the same shares, capacities and residual, bit for bit."""
    import capacity_core.sharing_kernels as compiled
    from capacity_core.load_sharing import _capacities, moment_aware_shares

    rng = np.random.default_rng(20 + n_arms)
    for _ in range(30):
        rows = _random_rows(rng, n_arms)
        shares, caps, residual = moment_aware_shares(rows)
        s, c = np.empty(n_arms), np.empty(n_arms)
        r = compiled.moment_aware_shares(rows.a, rows.P, rows.lo, rows.hi, 1e-14, 200, s, c)
        np.testing.assert_array_equal(shares, s)
        np.testing.assert_array_equal(caps, c)
        assert residual == r
        for i in range(n_arms):
            assert compiled.arm_capacity(rows.a, rows.P, rows.lo, rows.hi, i, s) == _capacities(rows, s)[i]


def test_the_two_arm_law_ends_on_the_root_plain_bisection_finds():
    """The two-arm law stops bisecting once both capacities are linear over its bracket and solves that piece's
    quadratic: on random rows (weak to strong couplings, some arms clipped at 0 or infeasible) its lambda is the one
    a plain bisection of ``lambda - c_1 / (c_1 + c_2)`` to 1e-14 reaches (within 1e-12), in a fraction of the
    capacity evaluations where both arms lift (a root on a kink of either capacity, or where one is clipped at 0, is
    bisected to the end as before)."""
    import capacity_core.sharing_law as law

    def bisection(a, P, lo, hi):
        lo_lam, hi_lam, s = 0.0, 1.0, [0.0, 0.0]
        while hi_lam - lo_lam > 1e-14:
            lam = 0.5 * (lo_lam + hi_lam)
            s[0], s[1] = lam, 1.0 - lam
            c0, c1 = (max(law.arm_capacity(a, P, lo, hi, i, s), 0.0) for i in (0, 1))
            share0 = c0 / (c0 + c1) if c0 + c1 > 0.0 else 0.5
            lo_lam, hi_lam = (lam, hi_lam) if lam - share0 < 0.0 else (lo_lam, lam)
        return 0.5 * (lo_lam + hi_lam)

    calls = [0]
    piece = law.arm_capacity_piece

    def counted(*args):
        calls[0] += 1
        return piece(*args)

    rng = np.random.default_rng(7)
    kinds, lifting_calls = set(), []
    for k in range(300):
        rows = _random_rows(rng, 2)
        a, P, lo, hi = rows.lists()
        if k % 3 == 0:   # strong couplings: arms clipped at 0, infeasible moments
            P = (np.asarray(P) * 8.0).tolist()
        s, c = [0.0, 0.0], [0.0, 0.0]
        law.arm_capacity_piece = counted
        try:
            calls[0] = 0
            law.moment_aware_shares(a, P, lo, hi, 1e-14, 200, s, c)
        finally:
            law.arm_capacity_piece = piece
        expected = bisection(a, P, lo, hi)
        s0 = [expected, 1.0 - expected]
        c_expected = [law.arm_capacity(a, P, lo, hi, i, s0) for i in (0, 1)]
        if min(c_expected) > 0.0:
            kinds.add('both lift')
            lifting_calls.append(calls[0])
        else:
            kinds.add('one or none lifts')
        np.testing.assert_allclose(c, c_expected, rtol=1e-9, atol=1e-9)
        total = sum(max(v, 0.0) for v in c_expected)
        if total > 0.0:
            np.testing.assert_allclose(s, [max(v, 0.0) / total for v in c_expected], atol=1e-12)
    assert kinds == {'both lift', 'one or none lifts'}
    assert np.median(lifting_calls) <= 30 and np.mean(np.array(lifting_calls) <= 40) >= 0.95, lifting_calls

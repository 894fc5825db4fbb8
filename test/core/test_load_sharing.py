"""capacity_core.load_sharing: the paper's split law, the baseline, margins and the share rate limit."""
import numpy as np
import pytest

from capacity_core.load_sharing import evaluate_shares, limit_share_rate, split_load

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

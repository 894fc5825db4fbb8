"""Beyond the paper, with the real chain: on the far_reach path the lambda rule (with its balancing
hand moments) trips the reflex at 12 kg, the wrench-optimal distribution carries it. Asserted from
the bags and the summary of one run_experiment call per strategy.

The grasp is the default fixture (200 N / 15 Nm per adapter): with the arms' feedback unclipped it was
overloaded by 0.1 % for 50 ms at the brake release (15.01 Nm about TCP x, the LP commanding its own 10 Nm bound);
the controllers' feedback budget (1.5 Nm per joint) keeps it at 0.95 of the rating (README, "Grasps")."""
import json

import numpy as np
import pytest

from capacity_testing import REPO, run_experiments

pytestmark = pytest.mark.slow


@pytest.fixture(scope='module')
def far_reach(tmp_path_factory):
    out = tmp_path_factory.mktemp('far_reach')
    # --force: the experiment predicts (rightly) that the lambda rule cannot carry it; run it to see the reflex.
    # The two runs go side by side, each in its own ROS domain (capacity_testing.run_experiments).
    # --no-markers --no-figures: nothing here reads them (the bags' markers and the figures: test_experiment.py)
    scenario = ['--scenario', str(REPO / 'config' / 'scenarios' / 'far_reach.yaml'), '--no-markers', '--no-figures']
    run_experiments([(out, ('--strategy', 'adaptive', '--force')), (out / 'o', ('--strategy', 'optimal'))],
                    *scenario, timeout=400)
    return {**json.loads((out / 'summary.json').read_text()),
            **json.loads((out / 'o' / 'summary.json').read_text())}, out


def test_lambda_rule_trips_where_the_wrench_lp_carries(far_reach):
    summary, out = far_reach
    adaptive, optimal = summary['adaptive'], summary['optimal']
    assert adaptive['success'] is False
    assert adaptive['reflex_events'][0]['reason'] == 'torque_limit'
    assert optimal['success'] is True and optimal['reflex_events'] == []
    assert max(max(j.values()) for j in optimal['peak_torque_ratio'].values()) <= 1.0
    assert optimal['max_object_error'] <= 0.03 and optimal['max_orientation_error_deg'] <= 3.0
    assert abs(optimal['operator_weight_share']) < 0.10


def test_optimal_splits_are_balanced_and_report_their_margin(far_reach):
    from capacity_bringup.bag import read_bag

    _, out = far_reach
    shares = [m for _, m in read_bag(out / 'o' / 'optimal', topics=['/load_share'])['/load_share'] if not m.stale]
    assert shares and all(s.strategy == 'optimal' for s in shares)
    assert all(s.feasible and s.moment_residual < 1e-6 for s in shares)
    # the LP balances the weight in the object frame each arm sees; the arms' views differ by the grasp
    # compliance (~0.2 deg), which turns the +-40 N squeeze into ~0.1-0.2 N of vertical difference
    assert all(abs(sum(s.setpoints) - 12.0 * 9.81) < 0.005 * 12.0 * 9.81 for s in shares)
    carriable = np.array([s.carriable_mass for s in shares])
    margins = np.array([min(s.torque_margins) for s in shares])
    assert carriable.min() > 12.0 and np.all(margins > 0.0)
    # where the lambda rule's pure vertical capacity falls below the weight, the LP still carries it
    vertical = np.array([sum(s.capacities) for s in shares])
    assert np.any(vertical < 12.0 * 9.81)

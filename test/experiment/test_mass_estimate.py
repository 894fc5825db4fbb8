"""The load weighed by the arms (mass_source: estimate), end to end: the sim's torque sensors, the capacity nodes'
measured wrenches, the load-sharing node's weighing on the brakes, then the split of what it weighed.

The case: the node is told 10 kg (--mass 10) and the box weighs 12 kg. Told, the arms carry 10 kg
and the operator the rest (17 % of the weight, measured); weighed, the arms carry it. Oracle: the simulated
box's true mass and, in the bag, the operator's force during the hold (what the arms cannot see).
"""
import json

import numpy as np
import pytest

from capacity_testing import run_experiments
from test_experiment import bag_messages

pytestmark = pytest.mark.slow
TRUE_MASS = 12.0


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    """The same 3 s run told 10 kg of a 12 kg box, weighed and not, side by side (own ROS domains)."""
    root = tmp_path_factory.mktemp('weighing')
    results = run_experiments([(root / 'weighed', ('--estimate-mass',)), root / 'told'], '--strategy', 'adaptive',
                              '--no-markers', '--no-figures', '--duration', '3', '--mass', '10',
                              '--true-mass', str(TRUE_MASS))
    return {name: (root / name, json.loads((root / name / 'summary.json').read_text())['adaptive'], result)
            for name, result in zip(('weighed', 'told'), results)}


@pytest.fixture(scope='module')
def weighed(runs):
    return runs['weighed']


def test_the_pair_weighs_the_box_on_its_brakes_and_splits_what_it_weighed(weighed):
    out, summary, _ = weighed
    [est] = bag_messages(out / 'adaptive', '/object/mass_estimate')
    # the operator's vertical force during the hold is the part of the weight the arms do not carry
    ops = [m for m in bag_messages(out / 'adaptive', '/object/operator_wrench')
           if m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
           <= est.header.stamp.sec + est.header.stamp.nanosec * 1e-9]
    carried = TRUE_MASS - np.mean([m.wrench.force.z for m in ops[-5:]]) / 9.81
    assert abs(est.mass - carried) <= 3.0 * est.mass_std and est.mass_std < 0.5, (est.mass, est.mass_std, carried)
    assert abs(est.mass - TRUE_MASS) < 0.5 and est.samples >= 10 and est.header.frame_id == 'object'
    shares = bag_messages(out / 'adaptive', '/load_share')
    first = shares[0].header.stamp.sec + shares[0].header.stamp.nanosec * 1e-9
    assert first >= est.duration                                   # no split before the weighing
    assert all(s.demand == pytest.approx(est.mass * 9.81, rel=1e-12) for s in shares)   # never the told 10 kg
    assert summary['mass_source'] == 'estimate' and summary['mass_estimate'] == pytest.approx(est.mass)


def test_weighed_the_arms_carry_it_and_the_run_passes(weighed):
    _, summary, result = weighed
    assert summary['success'] is True, result.stdout
    assert summary['operator_weight_share'] < 0.05 and not summary['reflex_events']


def test_told_the_wrong_mass_the_operator_carries_the_rest_and_the_run_fails(runs):
    """The same run without the weighing: the arms carry the told 10 kg, the operator the rest (> 5 %: fails)."""
    out, summary, _ = runs['told']
    assert summary['mass_source'] == 'given' and summary['mass_estimate'] is None
    assert summary['operator_weight_share'] > 0.10 and summary['success'] is False
    assert summary['demand_error'] == pytest.approx(2.0 / 12.0, abs=1e-6)   # and the split's margins were 10 kg's
    assert any('made for a weight 16.7 % off' in f for f in summary['failures']), summary['failures']
    assert not bag_messages(out / 'adaptive', '/object/mass_estimate')

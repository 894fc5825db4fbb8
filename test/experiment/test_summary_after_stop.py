"""What the summary says once the pair has stopped: no "infeasible" time counted for arms on their brakes, and
an arm the supervisor stopped before it was ever commanded is reported as stopped, not as a 0.00 peak."""
import pytest

from test_plot import JOINTS, write_bag

LIMITS_BY_NAME = dict(zip(JOINTS, [87.0] * 4 + [12.0] * 3))


@pytest.mark.parametrize('reflex, expected', [(True, 1.2), (False, 1.6)])
def test_half_split_infeasible_time_stops_with_the_pair(tmp_path, reflex, expected):
    from capacity_bringup.analysis import load_run, summarize

    run = load_run(write_bag(tmp_path / 'run', reflex=reflex))
    summary = summarize(run, tau_max=LIMITS_BY_NAME)
    # the synthetic capacities: the left arm below 0.5 G until 1.2 s, both in [3.2, 3.6); the reflex at 2.0 s
    assert summary['half_split_infeasible_time'] == pytest.approx(expected, abs=1e-9)
    assert summary['stop_time'] == (pytest.approx(2.0) if reflex else None)


def test_an_arm_stopped_before_any_torque_is_reported_so():
    from capacity_bringup.experiment import _peak_text

    events = [{'time': 0.5, 'arm': 'left_arm', 'joint': 'panda_joint2', 'reason': 'torque_limit'},
              {'time': 0.5, 'arm': 'right_arm', 'joint': '', 'reason': 'supervisor'}]
    zeros = {f'panda_joint{k}': 0.0 for k in range(1, 8)}
    assert _peak_text('right_arm', zeros, events) == 'right_arm: stopped by the supervisor at 0.500 s before any torque'
    assert _peak_text('left_arm', dict(zeros, panda_joint2=1.07), events) == 'left_arm: 1.07 (panda_joint2)'
    assert _peak_text('left_arm', zeros, []) == 'left_arm: no torque commanded'

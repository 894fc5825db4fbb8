"""summary.json's grasp fields from /<arm>/grasp_state series: the worst failure over arms and time, its first
time, the maxima of the per-interval peaks, a slip bound tighter than the simulation's."""
import numpy as np
import pytest

from capacity_bringup.analysis import GraspSeries, RunSeries, summarize_grasp


def _series(failures, slip_mm, slip_deg, ratio):
    n = len(failures)
    return GraspSeries(t=0.5 * np.arange(n), grasp_type='parallel_gripper',
                       wrench=np.tile([1.0, -2.0, -60.0, 0.5, 0, 0], (n, 1)),
                       max_ratio=np.array(ratio), max_slip_mm=np.array(slip_mm), max_slip_deg=np.array(slip_deg),
                       contacts=np.full(n, 8), failure=list(failures))


def test_worst_failure_first_time_and_maxima():
    run = RunSeries(bag='', arms=['left_arm', 'right_arm'])
    run.grasp = {'left_arm': _series(['none', 'none', 'slip', 'slip'], [0.1, 0.5, 2.5, 3.0], [0.1, 0.2, 0.3, 0.4],
                                     [0.5, 0.9, 1.0, 0.8]),
                 'right_arm': _series(['none', 'slip', 'dropped', 'dropped'], [0.2, 2.2, 25.0, 90.0],
                                      [0.1, 1.5, 9.0, 30.0], [0.6, 1.0, 0.2, 0.0])}
    s = summarize_grasp(run)
    assert s['grasp_failure'] == 'dropped' and s['grasp_failure_time'] == pytest.approx(0.5)
    assert s['max_grasp_slip_mm'] == 90.0 and s['max_grasp_slip_deg'] == 30.0 and s['max_grasp_wrench_ratio'] == 1.0
    assert s['grasp']['left_arm']['failure'] == 'slip' and s['grasp']['left_arm']['failure_time'] == pytest.approx(1.0)
    assert s['grasp']['right_arm']['max_wrench'] == [1.0, 2.0, 60.0, 0.5, 0.0, 0.0]


def test_a_tighter_slip_bound_and_no_grasp_states():
    run = RunSeries(bag='', arms=['left_arm'])
    run.grasp = {'left_arm': _series(['none'] * 3, [0.1, 0.9, 1.2], [0.1, 0.2, 0.3], [0.5, 0.6, 0.7])}
    assert summarize_grasp(run)['grasp_failure'] == 'none'
    assert summarize_grasp(run, slip_max_mm=1.0)['grasp_failure'] == 'slip'
    assert summarize_grasp(run, slip_max_deg=0.25)['grasp_failure'] == 'slip'
    empty = summarize_grasp(RunSeries(bag='', arms=['left_arm']))
    assert empty['grasp_failure'] is None and np.isnan(empty['max_grasp_slip_mm'])

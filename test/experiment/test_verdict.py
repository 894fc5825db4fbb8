"""The verdict counts who carried: success needs the operator's weight share and force saturation within
config/verdict.yaml's bounds, computed from the operator wrench series; bad verdict files are one error."""
import numpy as np
import pytest

from capacity_bringup.analysis import GraspSeries, RunSeries, Verdict, summarize
from capacity_testing import REPO

JOINTS = [f'panda_joint{i}' for i in range(1, 8)]
LIMITS = dict(zip(JOINTS, [87.0] * 4 + [12.0] * 3))
WEIGHT = 12.0 * 9.81


def _run(op_force_z, op_force_x=None, torque=0.5):
    """A 10 s 'run' at 100 Hz, held on target, torques at half their limits, the grasp monitored and held (0.1 mm),
    the operator's wrench given."""
    t = np.arange(0, 1000) * 0.01
    run = RunSeries(bag='', arms=['left_arm'], strategy='adaptive', demand=WEIGHT)
    run.share_t = t[::4]
    k = len(run.share_t)
    run.capacities, run.setpoints = np.full((k, 1), 150.0), np.full((k, 1), WEIGHT)
    run.shares, run.stale, run.moment_residual = np.ones((k, 1)), np.zeros(k, bool), np.zeros(k)
    run.demands = np.full(k, WEIGHT)
    run.commanded['left_arm'] = (t, np.tile(0.5 * np.array(list(LIMITS.values())), (len(t), 1)), JOINTS)
    run.object_error = (t, np.full(len(t), 0.005))
    run.object_height_error = np.zeros(len(t))
    run.orientation_error = run.tilt = np.full(len(t), np.radians(0.5))
    force = np.zeros((len(t), 3))
    force[:, 2] = op_force_z
    if op_force_x is not None:
        force[:, 0] = op_force_x
    run.operator = (t, force, np.tile([0.0, 0.0, torque], (len(t), 1)))
    n = len(t[::10])
    run.grasp = {'left_arm': GraspSeries(t=t[::10], grasp_type='fixture',
                                         wrench=np.tile([0, 0, -WEIGHT, 0, 0, 0], (n, 1)),
                                         max_ratio=np.full(n, 0.3), max_slip_mm=np.full(n, 0.1),
                                         max_slip_deg=np.full(n, 0.05), contacts=np.zeros(n), failure=['none'] * n)}
    return run


def test_a_run_the_arms_carry_succeeds():
    s = summarize(_run(0.01 * WEIGHT), LIMITS, weight=WEIGHT, operator_force_max=30.0, operator_torque_max=2.0)
    assert s['success'] is True and s['failures'] == []
    assert s['operator_weight_share'] == pytest.approx(0.01)
    assert s['operator_force_saturation'] == 0.0 and s['operator_torque_saturation'] == 0.0


def test_a_person_carrying_six_percent_fails():
    share = 0.06
    s = summarize(_run(share * WEIGHT), LIMITS, weight=WEIGHT, operator_force_max=30.0)
    assert s['operator_weight_share'] == pytest.approx(share)
    assert s['success'] is False
    # the verdict says why, and only that (the torques, the target, the grasp are fine)
    assert s['failures'] == ['the operator carried 6.0 % of the weight (bound 5 %)']
    from capacity_bringup.experiment import verdict
    assert verdict(s) == 'FAILED (the operator carried 6.0 % of the weight (bound 5 %))'
    # the same run under a looser, declared bound passes: the bound is the verdict file's, not a constant
    loose = Verdict(max_operator_weight_share=0.07)
    assert summarize(_run(share * WEIGHT), LIMITS, weight=WEIGHT, verdict=loose, operator_force_max=30.0)['success']


def test_a_saturated_operator_fails():
    t = np.arange(0, 1000) * 0.01
    push = np.where((t > 5.0) & (t < 5.2), 30.0, 2.0)   # at its 30 N cap for 0.2 s of the 9.5 s after settling
    s = summarize(_run(0.0, op_force_x=push), LIMITS, weight=WEIGHT, operator_force_max=30.0, operator_torque_max=2.0)
    after = t >= 0.5
    expected = np.mean(push[after] >= 0.99 * 30.0)
    assert s['operator_force_saturation'] == pytest.approx(expected) and expected > 0.01
    assert s['success'] is False
    assert s['failures'] == [f"the operator's force at its cap {100 * expected:.1f} % of the time (bound 1 %)"]
    # below the saturation level (29 N of a 30 N cap) the same push does not count
    s = summarize(_run(0.0, op_force_x=np.minimum(push, 29.0)), LIMITS, weight=WEIGHT, operator_force_max=30.0)
    assert s['operator_force_saturation'] == 0.0 and s['success'] is True


def test_the_torque_saturation_is_reported():
    s = summarize(_run(0.0, torque=2.0), LIMITS, weight=WEIGHT, operator_force_max=30.0, operator_torque_max=2.0)
    assert s['operator_torque_saturation'] == 1.0
    assert s['success'] is True      # the rule gates on the force only; the torque's is published


def test_the_shipped_verdict_file_is_the_default():
    assert Verdict.from_yaml(REPO / 'config' / 'verdict.yaml') == Verdict()


@pytest.mark.parametrize('text, names', [
    ('max_operator_share: 0.05\n', 'max_operator_share'),
    ('max_position_error: -0.01\n', 'max_position_error'),
    ('saturation_level: 1.5\n', 'saturation_level'),
    ('settle_time: .nan\n', 'settle_time'),
    ('- 1\n- 2\n', 'mapping'),
])
def test_bad_verdict_files(tmp_path, text, names):
    path = tmp_path / 'verdict.yaml'
    path.write_text(text)
    with pytest.raises(ValueError, match=names):
        Verdict.from_yaml(path)


def test_every_failed_criterion_is_named_with_its_number():
    run = _run(0.0)
    run.object_error = (run.object_error[0], np.full(len(run.object_error[0]), 0.045))
    run.orientation_error = np.full(len(run.object_error[0]), np.radians(3.5))
    t, torques, names = run.commanded['left_arm']
    torques = torques.copy()
    torques[500, 5] = 12.6                      # joint 6 at 1.05 of its 12 Nm once
    run.commanded['left_arm'] = (t, torques, names)
    s = summarize(run, LIMITS, weight=WEIGHT, operator_force_max=30.0)
    assert s['success'] is False
    assert s['failures'] == ['torque above its limit (left_arm panda_joint6 at 1.050 of it)',
                             'object 45.0 mm off target (bound 30 mm)',
                             'object 3.50 deg off its orientation (bound 3 deg)']


@pytest.mark.parametrize('told_kg, fails', [(10.0, True), (11.5, False), (12.5, False), (13.0, True)])
def test_a_split_made_for_the_wrong_weight_fails(told_kg, fails):
    """The arms carried the 12 kg (the operator nothing), but the split was made for ``told_kg``: its capacity
    margins are the told load's, not the arms'. Beyond 5 % off the true weight the run fails, saying so."""
    run = _run(0.0)
    run.demands = np.full(len(run.share_t), told_kg * 9.81)
    run.demands[:10] = WEIGHT                   # before the settle time: not judged
    s = summarize(run, LIMITS, weight=WEIGHT, operator_force_max=30.0)
    assert s['demand_error'] == pytest.approx(abs(told_kg - 12.0) / 12.0)
    assert s['success'] is not fails
    if fails:
        pct = 100 * abs(told_kg - 12.0) / 12.0
        assert s['failures'] == [f'the split was made for a weight {pct:.1f} % off the true one (bound 5 %): its '
                                 "capacity margins are not the arms'"]
    # without the true weight there is nothing to judge it against
    assert np.isnan(summarize(run, LIMITS, operator_force_max=30.0)['demand_error'])


def test_a_run_whose_grasp_was_not_monitored_fails(monkeypatch):
    """A bag without grasp states (the monitor absent or not recorded) cannot show the grasp held: the run fails,
    saying so, unless its grasp type has no monitor."""
    from capacity_bringup import analysis

    run = _run(0.0)
    run.grasp = {}
    for grasp_type in ('fixture', None):
        s = summarize(run, LIMITS, weight=WEIGHT, operator_force_max=30.0, grasp_type=grasp_type)
        assert s['success'] is False and s['grasp_failure'] is None
        assert s['failures'] == [f"no grasp state recorded (the {grasp_type or 'unknown'} grasp was not monitored: "
                                 'it cannot be judged held)']
    held = summarize(_run(0.0), LIMITS, weight=WEIGHT, operator_force_max=30.0, grasp_type='fixture')
    assert held['success'] is True and held['grasp_failure'] == 'none'
    monkeypatch.setattr(analysis, 'UNMONITORED_GRASP_TYPES', frozenset({'suction'}))
    s = summarize(run, LIMITS, weight=WEIGHT, operator_force_max=30.0, grasp_type='suction')
    assert s['success'] is True and s['failures'] == []


@pytest.mark.parametrize('stamps, missing', [
    ({'a': [0.0, 0.025, 0.05], 'b': [0.0, 0.025, 0.05]}, {}),                      # complete
    ({'a': [0.0, 0.025, 0.05, 0.075], 'b': [0.0, 0.05, 0.075]}, {'b': 1}),          # b lost one inside
    ({'a': [0.0, 0.025, 0.05], 'b': [0.0, 0.025]}, {'b': 1}),                        # b lost the last one
    ({'a': [0.0, 0.025, 0.075], 'b': [0.0, 0.025, 0.075]}, {'a': 1, 'b': 1}),       # both lost 0.05
    ({'a': [0.0, 0.025, 0.05], 'b': []}, {}),                                         # b absent: not judged here
    ({'a': [1.0], 'b': [1.0]}, {}),                                                   # one sample: no grid
    ({'a': [0.0, 0.025, 0.025, 0.05]}, {}),                                           # a duplicate is no sample more
    ({'a': [0.0, 0.0249, 0.0502, 0.0748, 0.1001]}, {}),                              # jitter is no gap
    ({'a': [0.0, 0.0249, 0.0502, 0.1001, 0.125]}, {'a': 1}),                         # a jittery stream's gap
    ({'a': [0.0, 0.025, 0.1, 0.125, 0.15]}, {'a': 2}),                               # a gap of three steps
])
def test_missing_samples_counts_every_grid_time_a_topic_lacks(stamps, missing):
    from capacity_bringup.analysis import missing_samples

    assert missing_samples(stamps) == missing


def test_a_bag_missing_telemetry_fails_naming_the_topics():
    run = _run(0.0)
    run.samples_missing = {'/left_arm/commanded_torque': 2}
    s = summarize(run, LIMITS, weight=WEIGHT, operator_force_max=30.0)
    assert s['success'] is False and s['samples_missing'] == {'/left_arm/commanded_torque': 2}
    assert s['failures'] == ['2 telemetry samples missing from the bag (/left_arm/commanded_torque: 2): the verdict '
                             'does not see every state']
    assert summarize(_run(0.0), LIMITS, weight=WEIGHT, operator_force_max=30.0)['success'] is True

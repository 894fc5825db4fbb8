"""The default scenario: Fig. 3's property, predicted vs simulated capacities, both strategies;
scenario files: parsing, validation, smooth targets."""
import dataclasses

import numpy as np
import pytest

from capacity_bringup.capacity_check import format_capacity_table, scenario_capacities
from dual_arm_sim.scenario import ScenarioError, scenario_from_dict
from dual_arm_sim.simulation import DualArmSimulation


@pytest.fixture(scope='module')
def predicted(config, default_scenario):
    return scenario_capacities(config, default_scenario)


def test_default_scenario_has_the_fig3_property(predicted):
    print(format_capacity_table(predicted))
    half = 0.5 * predicted.weight
    assert len(predicted.poses) == 4
    weak = {a for p in predicted.poses for a in p.half_infeasible}
    assert weak == {'left_arm', 'right_arm'}          # each arm is the weak one somewhere
    for p in predicted.poses:
        assert p.total >= 1.15 * predicted.weight     # the pair carries it, comfortably
        assert min(p.capacity.values()) < half or p.pose in ('pose2', 'pose3')
    assert predicted.min_total_ratio >= 1.15          # everywhere along the path
    assert predicted.has_fig3_property(1.15)


def test_carriable_masses_per_pose_match_the_map_kernel(config, default_scenario, predicted):
    """capacity_check's per-pose masses (the node's law, capacity_core.split_tick) against the capacity map's compiled
    kernel at the same object poses (its own IK, capacities, shares and wrench bounds); optimal against the map's LP,
    and every mass at most what the grasp set alone allows (2 hands x 200 N / g for the fixture)."""
    from capacity_maps.map_cell import cell_from_config, map_line

    cell = cell_from_config(config)
    targets = default_scenario.sample(np.array([p.time for p in predicted.poses]))
    yaws = [2.0 * np.arctan2(row[6], row[3]) for row in targets]          # level poses: the yaw of the quaternion
    line = map_line(cell, targets[:, 0:3], np.array(yaws), optimal=True)
    assert line.reachable.all()
    for k, p in enumerate(predicted.poses):
        for strategy in ('constant', 'adaptive', 'optimal'):
            assert p.carriable[strategy] == pytest.approx(line.mass[strategy][k], rel=1e-4, abs=0.02), \
                (p.pose, strategy)
            assert p.carriable[strategy] <= 2 * 200.0 / 9.81
    assert predicted.poses[0].carriable['adaptive'] > 12.0 > predicted.poses[0].carriable['constant']
    assert 'carriable [kg]' in format_capacity_table(predicted)


def _run_strategy(config, scenario, law, duration):
    sim = DualArmSimulation(config, scenario)
    for name, f in law(sim).items():
        sim.set_force_setpoint(name, f)
    traj = sim.run(duration, record_rate=100.0, setpoint_fn=law, setpoint_period=0.025)
    return sim, traj


@pytest.mark.parametrize('friction', [False, True])
def test_adaptive_carries_it_and_capacities_match_prediction(config, default_scenario, predicted,
                                                             adaptive, friction):
    """The prediction is the controller's frictionless fixed point (capacity_check): without joint
    friction the simulated arms settle there (1.5 N); with it, stiction stops the null-space
    posture short of it and the capacities differ by up to ~5 % (measured 4.5 N at pose 2)."""
    if not friction:
        config = dataclasses.replace(config, hardware=dataclasses.replace(
            config.hardware, friction_coulomb=(0.0,) * 7, friction_viscous=(0.0,) * 7))
    tolerance = 0.06 * predicted.weight if friction else 1.5
    sim, traj = _run_strategy(config, default_scenario, adaptive, default_scenario.duration)
    assert not sim.events
    for name, arm in sim.built.arms.items():
        assert (np.abs(traj.effort[name]) / arm.tau_max).max() < 0.95
    err = np.linalg.norm(traj.object_position - traj.target_position, axis=1)
    assert err.max() < 0.03                            # the operator's path is followed
    assert err[-1] < 0.01                              # joint stiction holds it ~6 mm short
    times = np.array([t for t, _ in adaptive.log])
    for p in predicted.poses:                          # settled configurations as predicted
        k = int(np.argmin(np.abs(times - p.time)))
        sim_caps = adaptive.log[k][1]
        for arm, c in p.capacity.items():
            assert sim_caps[arm] == pytest.approx(c, abs=tolerance), (p.pose, arm)


def test_constant_split_trips_at_pose1(config, default_scenario, predicted, constant):
    sim, _ = _run_strategy(config, default_scenario, constant, 0.5)
    weak = predicted.poses[0].half_infeasible
    assert [(e.arm, e.reason) for e in sim.events] == [('left_arm', 'torque_limit'), ('right_arm', 'supervisor')]
    assert weak == ['left_arm']
    assert sim.events[0].joint == predicted.poses[0].limiting_joint['left_arm']
    assert sim.events[0].time < 0.01


def _two_pose(**over):
    raw = {'name': 't', 'duration': 3.0,
           'poses': {'a': {'position': [0.4, 0.0, 0.3]},
                     'b': {'position': [0.5, 0.1, 0.2], 'rpy': [0.0, 0.2, 0.5]}},
           'waypoints': [{'t': 0.0, 'pose': 'a'}, {'t': 0.5, 'pose': 'a'},
                         {'t': 2.5, 'pose': 'b'}, {'t': 3.0, 'pose': 'b'}]}
    raw.update(over)
    return raw


def test_targets_are_smooth_and_vectorised_sampling_agrees():
    sc = scenario_from_dict(_two_pose())
    ts = np.arange(0.0, 3.2, 0.001)
    table = sc.sample(ts)
    for k in range(0, len(ts), 97):
        pos, quat, vel, omega = sc.target(ts[k])
        np.testing.assert_allclose(table[k], np.concatenate((pos, quat, vel, omega)), atol=1e-12)
    # starts and stops at rest, velocity = derivative of position, no jumps
    np.testing.assert_allclose(table[0, 7:13], 0.0, atol=1e-12)
    np.testing.assert_allclose(table[-1, 7:13], 0.0, atol=1e-12)
    np.testing.assert_allclose(np.gradient(table[:, 0:3], ts, axis=0)[1:-1], table[1:-1, 7:10],
                               atol=2e-4)
    assert np.abs(np.diff(table[:, 0:3], axis=0)).max() < 1e-3
    np.testing.assert_allclose(np.linalg.norm(table[:, 3:7], axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(table[-1, 0:3], [0.5, 0.1, 0.2], atol=1e-12)


@pytest.mark.parametrize('over, message', [
    ({'waypoints': [{'t': 0.0, 'pose': 'zz'}]}, "'zz' is not in poses"),
    ({'waypoints': [{'t': 0.0, 'pose': 'a'}, {'t': -1.0, 'pose': 'b'}]}, 'goes back in time'),
    ({'waypoints': [{'t': 1.0, 'pose': 'a'}]}, 'waypoints[0].t must be 0'),
    ({'poses': {'a': {'position': [0.4, 0.0]}}}, 'poses.a'),
    ({'duration': -2.0}, 'duration must be > 0'),
])
def test_malformed_scenarios_are_rejected(over, message):
    with pytest.raises(ScenarioError, match=message.replace('[', r'\[').replace(']', r'\]')):
        scenario_from_dict(_two_pose(**over))


def test_capacities_until_a_time_are_the_start_of_the_whole_paths(config, default_scenario, predicted):
    """``until`` (a run shorter than its scenario): the same samples as the whole path up to that time, and only the
    poses whose hold has ended by then."""
    short = scenario_capacities(config, default_scenario, carriable=False, until=8.0)
    n = short.path.t.size
    assert short.path.t[-1] == pytest.approx(8.0) and np.array_equal(short.path.t, predicted.path.t[:n])
    for arm in short.path.capacity:
        assert np.allclose(short.path.capacity[arm], predicted.path.capacity[arm][:n], atol=1e-9)
    assert [p.pose for p in short.poses] == ['pose1', 'pose2']       # pose1 held until 3 s, pose2 until 8 s


def test_the_experiments_check_covers_the_path_its_run_follows(tmp_path):
    """run_experiment's check before the start: on far_reach (the pair lifts 21.5 kg in the middle, 10.9 kg at
    far_low from 7 s) 15 kg is refused for the whole run, and not for a run of 2 s, which stays in the middle."""
    from capacity_bringup.experiment import parse_args, preflight
    from capacity_testing import REPO

    far = str(REPO / 'config' / 'scenarios' / 'far_reach.yaml')
    whole = parse_args(['--scenario', far, '--mass', '15', '--strategy', 'adaptive', '--out', str(tmp_path)])
    problems, _ = preflight(whole, ['adaptive'])
    assert len(problems) == 1 and 'at most 10.9 kg at pose far_low (t = 7.00 s)' in problems[0], problems
    short = parse_args(['--scenario', far, '--mass', '15', '--strategy', 'adaptive', '--duration', '2',
                        '--out', str(tmp_path)])
    assert preflight(short, ['adaptive']) == ([], [])

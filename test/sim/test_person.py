"""The simulated person (delay line, low pass, intrinsic impedance at a handle) against a numpy reference, and the
pair's co-manipulation: it holds the box where it is when nobody pushes and follows the delayed person."""
import dataclasses

import numpy as np
import pytest

from dual_arm_sim.config import ConfigError, load_config
from dual_arm_sim.operator import Operator, OperatorGains, PersonGains
from dual_arm_sim.scenario import hold_and_move, scenario_from_dict
from dual_arm_sim.simulation import DualArmSimulation

from simutil import SYMMETRIC_POSE, SetpointLaw, hold_scenario

DT = 0.001


class _Data:
    """The fields of MjData the operator reads, for one free body (index 1) at rest at the origin."""

    def __init__(self):
        self.xpos = np.zeros((2, 3))
        self.xquat = np.array([[1.0, 0, 0, 0], [1.0, 0, 0, 0]])
        self.xmat = np.tile(np.eye(3).reshape(-1), (2, 1))
        self.qvel = np.zeros(6)
        self.xfrc_applied = np.zeros((2, 6))


def _operator(target_x, person):
    scenario = scenario_from_dict({'name': 'step', 'duration': 1.0,
                                   'poses': {'p': {'position': [target_x, 0.0, 0.0], 'rpy': [0, 0, 0]}},
                                   'waypoints': [{'t': 0.0, 'pose': 'p'}, {'t': 1.0, 'pose': 'p'}]}, 'step')
    return Operator(scenario, OperatorGains(model='person', force_max=30.0, torque_max=2.0, person=person), 1, 0, DT)


def test_the_person_reacts_after_the_delay_through_the_low_pass():
    """A 2 cm error from t = 0: the intrinsic impedance pushes at once (K_i e), the voluntary correction adds
    nothing for `delay` steps and then K_v e (1 - (1 - a)^k), a the low pass's per-step gain; the wrench on the
    centre of mass carries the handle's moment."""
    person = PersonGains(delay=0.05, bandwidth=2.0, handle=(0.10, 0.0, 0.0))
    op, data = _operator(0.02, person), _Data()
    c = DT * 2 * np.pi * person.bandwidth
    a = c / (1 + c)
    forces = [op.apply(data, k * DT)[0][0] for k in range(200)]
    steps = int(round(person.delay / DT))
    expected = [person.intrinsic_stiffness * 0.02 + (0.0 if k < steps else person.voluntary_stiffness * 0.02 *
                (1 - (1 - a) ** (k - steps + 1))) for k in range(200)]
    np.testing.assert_allclose(forces, expected, rtol=1e-12, atol=1e-12)
    assert forces[steps - 1] == pytest.approx(6.0) and forces[-1] > 6.5     # 300 N/m * 2 cm, then the correction
    # a force along x at the handle (on the x axis) turns nothing; the wrench on the body is the force
    np.testing.assert_allclose(data.xfrc_applied[1], [forces[-1], 0, 0, 0, 0, 0], atol=1e-12)


def test_a_sideways_push_at_the_handle_is_a_moment_about_the_centre_of_mass_and_caps_hold():
    person = PersonGains(delay=0.0, handle=(0.10, 0.0, 0.0))
    scenario = scenario_from_dict({'name': 'side', 'duration': 1.0,
                                   'poses': {'p': {'position': [0.0, 0.5, 0.0], 'rpy': [0, 0, 0]}},
                                   'waypoints': [{'t': 0.0, 'pose': 'p'}, {'t': 1.0, 'pose': 'p'}]}, 'side')
    op = Operator(scenario, OperatorGains(model='person', force_max=30.0, person=person), 1, 0, DT)
    data = _Data()
    force, torque = op.apply(data, 0.0)
    assert np.linalg.norm(force) == pytest.approx(30.0)                 # 0.5 m * 900 N/m, capped at 30 N
    np.testing.assert_allclose(force, [0.0, 30.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(torque, 0.0, atol=1e-12)                 # the person's own torque at the handle
    np.testing.assert_allclose(data.xfrc_applied[1][3:], [0.0, 0.0, 0.10 * 30.0], atol=1e-9)   # r x F


def _edited_sim_yaml(tmp_path, edit):
    """A copy of config/sim.yaml changed by ``edit(mapping)``, its object and scenario paths absolute."""
    import yaml

    from capacity_testing import REPO
    sim_yaml = yaml.safe_load((REPO / 'config' / 'sim.yaml').read_text())
    edit(sim_yaml)
    sim_yaml['object'] = str(REPO / 'config' / 'object.yaml')
    sim_yaml['scenario'] = str(REPO / 'config' / 'scenarios' / 'fig3_four_poses.yaml')
    path = tmp_path / 'sim.yaml'
    path.write_text(yaml.safe_dump(sim_yaml))
    return str(path)


@pytest.mark.parametrize('raw, words', [
    ({'model': 'robot'}, 'operator.model'),
    ({'model': 'person', 'person': {'delay': 0.1805}}, 'operator.person.delay'),
    ({'model': 'person', 'person': {'intrinsic_stiffness': -1.0}}, 'intrinsic_stiffness'),
    ({'model': 'person', 'person': {'reaction': 0.2}}, 'reaction'),
])
def test_bad_operator_settings_name_the_key(tmp_path, raw, words):
    def edit(sim_yaml):
        sim_yaml['operator'].update({k: v for k, v in raw.items() if k != 'person'})
        sim_yaml['operator']['person'].update(raw.get('person', {}))

    with pytest.raises(ConfigError, match=words):
        load_config(_edited_sim_yaml(tmp_path, edit))


@pytest.mark.parametrize('raw, words', [
    ({'enabled': 'yes'}, 'enabled'),
    ({'mass': [1.0, 0.0, 1.0]}, 'mass'),
    ({'admittance_damping': [1.0, 2.0]}, 'admittance_damping'),
])
def test_bad_follow_settings_name_the_key(tmp_path, raw, words):
    with pytest.raises(ConfigError, match=words):
        load_config(_edited_sim_yaml(tmp_path, lambda sim_yaml: _inline_controller(sim_yaml)['follow'].update(raw)))


def _inline_controller(sim_yaml):
    """sim.yaml's controller: as an inline mapping (config/controller.yaml's section), returned for editing."""
    import yaml

    from capacity_testing import REPO
    sim_yaml['controller'] = yaml.safe_load((REPO / 'config' / 'controller.yaml').read_text())['controller']
    return sim_yaml['controller']


def _carry(config, scenario, robot, seconds):
    sim = DualArmSimulation(config, scenario)
    law = SetpointLaw(robot, 'adaptive')
    for name, w in law(sim).items():
        sim.set_force_setpoint(name, w)
    start = sim.state()
    rows = []

    def fn(s):
        st = s.state()
        yaw = 2 * np.arctan2(st.object_quat[3], st.object_quat[0])
        rows.append((st.object_position.copy(), yaw, st.target_position.copy(), st.operator_force.copy()))
        return law(s)

    sim.run(seconds, record_rate=10.0, setpoint_fn=fn)
    return sim, start, rows


def test_the_pair_holds_the_box_where_nobody_pushes(config, robot):
    """Nobody pushes (the operator's force and torque capped at 0): without co-manipulation the box drifts
    (the arms' unequal inertia and friction turn and move it); with it the pair holds position and yaw."""
    nobody = dataclasses.replace(config.operator, force_max=0.0, torque_max=0.0)
    drift = {}
    for follow in (False, True):
        cfg = dataclasses.replace(config.with_follow(follow), operator=nobody)
        sim, start, rows = _carry(cfg, hold_scenario(SYMMETRIC_POSE, 6.0), robot, 6.0)
        assert not sim.events, sim.events
        p0, yaw0 = start.object_position, 2 * np.arctan2(start.object_quat[3], start.object_quat[0])
        drift[follow] = (max(np.linalg.norm(p - p0) for p, _, _, _ in rows),
                         max(abs(np.degrees(y - yaw0)) for _, y, _, _ in rows))
    assert drift[True][0] < 0.005 and drift[True][1] < 0.5, drift
    assert drift[True][0] < drift[False][0] and drift[True][1] < drift[False][1], drift


def test_the_pair_follows_the_delayed_person(config, robot):
    """The 180 ms person leads the box 20 cm sideways and back down; the pair follows with no reflex, the person
    carrying almost nothing; without the pair following, the same person cannot hold the box (it falls behind and
    overshoots: a larger error)."""
    scenario = scenario_from_dict(hold_and_move([((0.45, -0.10, 0.30), (0, 0, 0)), ((0.45, 0.10, 0.30), (0, 0, 0))],
                                                hold=2.0, move=2.0, first_hold=1.0, name='side', description=''),
                                  'side')
    person = config.with_operator('person', 0.18)
    errors = {}
    for follow in (True, False):
        sim, _, rows = _carry(person.with_follow(follow), scenario, robot, scenario.duration)
        err = max(np.linalg.norm(p - t) for p, _, t, _ in rows[20:])
        errors[follow] = err
        if follow:
            assert not sim.events, sim.events
            share = np.mean([f[2] for _, _, _, f in rows[20:]]) / (sim.mass * 9.81)
            assert abs(share) < 0.05
            assert err < 0.05
            assert abs(rows[-1][0][1] - 0.10) < 0.02        # it went where the person led it
    assert errors[True] < errors[False], errors

"""Honest carrying physics, simulated: the arms carry the weight and the couple, the operator only
guides; finite brakes, a supervisor, position/velocity reflexes, actuation delay and torque-rate
limit, state estimation from joint states. Physics actually simulated (DualArmSimulation)."""
import dataclasses
import math

import mujoco
import numpy as np
import pytest

from dual_arm_sim import _kernels as K
from dual_arm_sim.config import ConfigError, config_from_dict, load_config
from dual_arm_sim.kinematics import quat_to_mat
from dual_arm_sim.simulation import DualArmSimulation

from simutil import SYMMETRIC_POSE, SetpointLaw, hold_scenario

SETTLE = 0.5


def carry(sim, law, duration):
    """Run with the law at 40 Hz; per update: (t, position error, orientation error, tilt,
    operator force, operator torque, estimate position error)."""
    rows = []

    def fn(s):
        st = s.state()
        R, Rt = quat_to_mat(st.object_quat), quat_to_mat(st.target_quat)
        angle = np.arccos(np.clip((np.trace(R @ Rt.T) - 1.0) / 2.0, -1.0, 1.0))
        tilt = np.arccos(np.clip(R[:, 2] @ Rt[:, 2], -1.0, 1.0))
        rows.append((s.scenario_time, np.linalg.norm(st.object_position - st.target_position), angle, tilt,
                     st.operator_force.copy(), st.operator_torque.copy(),
                     np.linalg.norm(st.object_estimate[:3] - st.object_position)))
        return law(s)

    for name, w in law(sim).items():
        sim.set_force_setpoint(name, w)
    sim.run(duration, record_rate=10.0, setpoint_fn=fn)
    t = np.array([r[0] for r in rows])
    k = t >= SETTLE
    return {'t': t, 'err': np.array([r[1] for r in rows])[k], 'angle': np.degrees([r[2] for r in rows])[k],
            'tilt': np.degrees([r[3] for r in rows])[k], 'op_force': np.array([r[4] for r in rows])[k],
            'op_torque': np.array([r[5] for r in rows])[k], 'est_err': np.array([r[6] for r in rows])}


@pytest.fixture(scope='module')
def adaptive_run(robot):
    config = load_config()
    sim = DualArmSimulation(config)
    return sim, carry(sim, SetpointLaw(robot, 'adaptive'), 20.0)


def test_defaults_are_a_realistic_pair(config):
    hw = config.hardware
    assert config.operator.force_max == 30.0 and config.operator.torque_max == 2.0
    assert hw.torque_rate_limit == 1000.0 and hw.actuation_delay == 0.001
    assert hw.state_estimate == 'forward_kinematics' and hw.supervisor and hw.position_limit_reflex
    assert all(np.isfinite(hw.brake_torque)) and min(hw.friction_coulomb) > 0.0
    sim = DualArmSimulation(config, hold_scenario(duration=1.0))
    for arm in sim.built.arms.values():      # the joint friction is in the model
        np.testing.assert_allclose(sim.model.dof_frictionloss[arm.dof_adr], hw.friction_coulomb)
        np.testing.assert_allclose(sim.model.dof_damping[arm.dof_adr], hw.friction_viscous)
    ideal = DualArmSimulation(config.ideal(), hold_scenario(duration=1.0))
    assert not np.any(ideal.model.dof_frictionloss) and ideal.config.operator.force_max == 150.0


def test_adaptive_split_with_moments_carries_the_path_the_arms_holding_the_weight(adaptive_run):
    sim, run = adaptive_run
    assert not sim.events
    assert run['err'].max() <= 0.03 and run['angle'].max() <= 3.0, (run['err'].max(), run['angle'].max())
    # the operator only guides: bounded by a person's limits, and a small share of the weight
    assert np.linalg.norm(run['op_force'], axis=1).max() <= 30.0 + 1e-9
    assert np.linalg.norm(run['op_torque'], axis=1).max() <= 2.0 + 1e-9
    assert abs(run['op_force'][:, 2].mean()) / sim.weight < 0.10
    # the controllers' estimate (forward kinematics of both arms) is within the grasp compliance
    assert run['est_err'].max() < 3e-3


def test_the_arms_hold_the_couple_when_the_operator_holds_no_torque(robot):
    """Operator torque 0 Nm: the couple of the 0.31 / 0.69 split (6.5 Nm) is the arms' alone, and
    the object stays level and on target. Its yaw is then held by nobody: it drifts (the arms'
    unequal inertia dragged through the two grasps), so the full orientation verdict needs the
    operator's 2 Nm — measured and stated, not hidden."""
    config = load_config()
    config = dataclasses.replace(config, operator=dataclasses.replace(config.operator, torque_max=0.0))
    sim = DualArmSimulation(config)
    run = carry(sim, SetpointLaw(robot, 'adaptive'), 20.0)
    assert not sim.events
    assert np.abs(run['op_torque']).max() == 0.0
    assert run['err'].max() <= 0.03 and run['tilt'].max() <= 3.0, (run['err'].max(), run['tilt'].max())
    assert run['angle'].max() > 10.0        # the yaw drift (if this fails, something now holds yaw)


def test_a_reflex_stops_the_pair_and_finite_brakes_let_the_object_down(robot):
    """50/50 at pose 1: the left arm trips, the supervisor stops the right; the brakes (87 Nm) cannot
    hold what the motors could not, so the object sinks onto the operator (30 N)."""
    sim = DualArmSimulation(load_config())
    carry(sim, SetpointLaw(robot, 'constant'), 3.0)
    reasons = [(e.arm, e.reason) for e in sim.events]
    assert reasons == [('left_arm', 'torque_limit'), ('right_arm', 'supervisor')]
    assert all(sim.state().arms[n].stopped for n in sim.arm_names)
    st = sim.state()
    assert st.object_position[2] < st.target_position[2] - 0.05      # came down
    for n in sim.arm_names:
        assert np.all(st.arms[n].effort == 0.0)                        # motors off


def test_ideal_brakes_hold_any_torque_finite_ones_slip(robot):
    results = {}
    for name, brake in (('ideal', (np.inf,) * 7), ('weak', (5.0,) * 7)):
        config = load_config()
        config = dataclasses.replace(config, hardware=dataclasses.replace(config.hardware, brake_torque=brake))
        sim = DualArmSimulation(config, hold_scenario(SYMMETRIC_POSE, 3.0))
        law = SetpointLaw(robot, 'constant')
        for arm, w in law(sim).items():
            sim.set_force_setpoint(arm, w)
        sim.step(300)
        q0 = sim.state().arms['left_arm'].position
        event = sim.reflexes['left_arm'].trip(sim.data, sim.time, 'torque_limit', 'panda_joint2', 0.0, 0.0)
        sim._stop_pair(event)
        sim.step(500)
        results[name] = np.abs(sim.state().arms['left_arm'].position - q0).max()
    assert results['ideal'] < 2e-3 < 0.05 < results['weak'], results


def test_joint_position_and_velocity_limits_are_reflexes(config):
    sim = DualArmSimulation(config, hold_scenario(duration=2.0))
    sim.step(5)
    arm = sim.built.arms['left_arm']
    sim.data.qpos[arm.qpos_adr[3]] = arm.q_max[3] + 1e-4             # joint 4 on its end stop
    events = sim.step(1)
    assert [(e.arm, e.reason, e.joint) for e in events] == [
        ('left_arm', 'joint_position_limit', 'panda_joint4'), ('right_arm', 'supervisor', '')]
    assert events[0].limit == pytest.approx(arm.q_max[3])
    sim = DualArmSimulation(config, hold_scenario(duration=2.0))
    sim.step(5)
    arm = sim.built.arms['right_arm']
    sim.data.qvel[arm.dof_adr[5]] = -3.0                             # joint 6 faster than 2.61 rad/s
    events = sim.step(1)
    assert (events[0].arm, events[0].reason, events[0].joint) == ('right_arm', 'joint_velocity_limit', 'panda_joint6')
    assert events[0].limit == pytest.approx(-2.61)


def test_motor_torque_is_delayed_one_step_and_rate_limited(robot, config):
    sim = DualArmSimulation(config, hold_scenario(SYMMETRIC_POSE, 3.0))
    law = SetpointLaw(robot, 'constant')
    for arm, w in law(sim).items():
        sim.set_force_setpoint(arm, w)
    sim.step(500)
    w = law(sim)['left_arm'].copy()
    w[2] += 40.0                                                       # a 40 N step in the setpoint
    sim.set_force_setpoint('left_arm', w)
    commanded, applied = [], []
    for _ in range(60):
        sim.step(1)
        st = sim.state().arms['left_arm']
        commanded.append(st.commanded)
        applied.append(st.effort)
    commanded, applied = np.array(commanded), np.array(applied)
    steps = np.abs(np.diff(applied, axis=0))
    assert steps.max() <= 1.0 + 1e-9                                   # 1000 Nm/s at 1 ms
    assert steps.max() > 0.99                                          # ...and it is what limits here
    # after the ramp the motor follows the command of the previous cycle
    assert np.abs(applied[-1] - commanded[-2]).max() < 0.05


def test_estimate_is_the_mean_of_each_arms_forward_kinematics(config):
    sim = DualArmSimulation(config, hold_scenario(duration=1.0))
    rng = np.random.default_rng(5)
    d = sim.data
    for _ in range(5):
        for arm in sim.built.arms.values():
            d.qpos[arm.qpos_adr] += rng.normal(0.0, 0.01, 7)
            d.qvel[arm.dof_adr] = rng.normal(0.0, 0.2, 7)
        mujoco.mj_forward(sim.model, d)
        sim._measure()                                   # the joint states, then a preview cycle
        sim.controller.control(sim._q_meas, sim._dq_meas, advance=False)
        est = sim.controller.object_estimate.copy()
        positions, velocities = [], []
        for name, arm in sim.built.arms.items():
            jacp, jacr = np.zeros((3, sim.model.nv)), np.zeros((3, sim.model.nv))
            mujoco.mj_jacBody(sim.model, d, jacp, jacr, arm.tcp_body)
            R_obj = d.xmat[arm.tcp_body].reshape(3, 3) @ quat_to_mat(arm.grasp_quat).T
            r = R_obj @ arm.grasp_position
            w = jacr[:, arm.dof_adr] @ d.qvel[arm.dof_adr]
            positions.append(d.xpos[arm.tcp_body] - r)
            velocities.append(jacp[:, arm.dof_adr] @ d.qvel[arm.dof_adr] - np.cross(w, r))
        np.testing.assert_allclose(est[:3], np.mean(positions, axis=0), atol=1e-12)
        np.testing.assert_allclose(est[12:15], np.mean(velocities, axis=0), atol=1e-12)
        np.testing.assert_allclose(est[3:12].reshape(3, 3) @ est[3:12].reshape(3, 3).T, np.eye(3), atol=1e-12)
    # the estimate is not the simulator's truth (the arms moved, the object did not)
    truth = np.zeros(K.OBJ_EST_SIZE)
    K.ground_truth_object(d.xpos, d.xmat, d.qvel, sim.built.object_body, sim.built.object_dof_adr, truth)
    assert np.linalg.norm(truth[:3] - est[:3]) > 1e-3


def test_mass_mismatch_is_carried_by_the_operator_within_a_persons_force(robot):
    """True mass 13 kg, the law assumes 12 kg: the missing 9.8 N is the operator's."""
    sim = DualArmSimulation(load_config().with_mass(13.0), hold_scenario(SYMMETRIC_POSE, 4.0))
    run = carry(sim, SetpointLaw(robot, 'adaptive', nominal_mass=12.0), 4.0)
    assert not sim.events
    assert run['op_force'][-20:, 2].mean() == pytest.approx(9.81, abs=1.5)
    assert run['err'].max() <= 0.03


@pytest.mark.parametrize('key, value, words', [
    ('friction_coulomb', [0.5, 0.5, 0.5, -0.5, 0.5, 0.5, 0.5], 'friction_coulomb'),
    ('actuation_delay', 0.0015, 'multiple'),
    ('torque_rate_limit', 0.0, 'torque_rate_limit'),
    ('brake_torque', [0.0] * 7, 'brake_torque'),
    ('state_estimate', 'oracle', 'state_estimate'),
    ('supervisor', 'yes', 'supervisor'),
    ('gripper', 1.0, 'unknown key'),
])
def test_bad_hardware_settings_name_the_key(key, value, words):
    import yaml

    from capacity_testing import REPO

    raw = yaml.safe_load((REPO / 'config' / 'sim.yaml').read_text())
    raw['hardware'][key] = value
    with pytest.raises(ConfigError, match=words):
        config_from_dict(raw, base_dir=str(REPO / 'config'))


def _tripped_after(robot, braked, config=None):
    """The adaptive law holding the box at the symmetric pose for 1 s, then a reflex (the left arm's torque limit,
    the supervisor stopping the right), ``braked`` s on the finite brakes with the law still publishing."""
    sim = DualArmSimulation(config or load_config(), hold_scenario(SYMMETRIC_POSE, 6.0))
    law = SetpointLaw(robot, 'adaptive')

    def apply():
        for arm, w in law(sim).items():
            sim.set_force_setpoint(arm, w)
    for _ in range(40):
        apply()
        sim.step(25)
    sim._stop_pair(sim.reflexes['left_arm'].trip(sim.data, sim.time, 'torque_limit', 'panda_joint2', 0.0, 0.0))
    for _ in range(int(round(braked / 0.025))):
        apply()
        sim.step(25)
    return sim, apply


@pytest.mark.parametrize('braked, budget, resumes', [(0.05, None, True), (0.3, None, True), (0.3, math.inf, False)])
def test_error_recovery_resumes_the_pair_where_the_physics_allows(robot, braked, budget, resumes):
    """brakes -> hold -> resume. Recovered at once, the pair carries on. After 0.3 s on the finite brakes the box
    has tilted (2.4 deg at the release): the controller's feedback, clipped to feedback_torque_max (1.5 Nm per
    joint), levels it again within the torque limits; unclipped (``budget`` inf) the levelling asks the left joint
    6 12.2 Nm > 12 Nm at the release and it trips again."""
    config = load_config()
    if budget is not None:
        config = dataclasses.replace(config, controller=dataclasses.replace(config.controller,
                                                                            feedback_torque_max=budget))
    sim, apply = _tripped_after(robot, braked, config)
    assert sim.recover(0.1) == ['left_arm', 'right_arm']
    assert all(sim.state().arms[n].stopped for n in sim.arm_names)        # the hold: brakes on, motors off
    sim.step(50)
    assert all(np.all(sim.state().arms[n].effort == 0.0) for n in sim.arm_names)
    for _ in range(100):                                                   # 2.5 s after the recovery
        apply()
        sim.step(25)
    new = [(e.arm, e.reason) for e in sim.events[2:]]
    st = sim.state()
    assert sim.failed and len(sim.recoveries) == 1                         # the run has failed all the same
    if resumes:
        assert new == []
        assert not any(st.arms[n].stopped for n in sim.arm_names)
        assert all(np.abs(st.arms[n].effort).max() > 1.0 for n in sim.arm_names)   # motors on
        assert np.linalg.norm(st.object_position - st.target_position) < 0.02
        assert np.degrees(2 * np.arcsin(np.hypot(*st.object_quat[1:3]))) < 0.5      # level again (0.05 deg)
    else:
        assert new[0] == ('left_arm', 'torque_limit') and sim.events[2].joint == 'panda_joint6'
        assert all(st.arms[n].stopped for n in sim.arm_names)


def test_error_recovery_is_refused_when_nothing_is_stopped(robot):
    from dual_arm_sim.simulation import RecoveryError

    braked = DualArmSimulation(load_config(), hold_scenario(SYMMETRIC_POSE, 1.0), start_braked=True)
    with pytest.raises(RecoveryError, match='start-up brakes'):
        braked.recover()
    sim = DualArmSimulation(load_config(), hold_scenario(SYMMETRIC_POSE, 1.0))
    with pytest.raises(RecoveryError, match='no arm is stopped'):
        sim.recover()
    assert sim.recoveries == []

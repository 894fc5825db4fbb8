"""A commanded torque above a limit trips the reflex on that arm and joint; the brakes hold."""
import dataclasses

import numpy as np
import pytest

import capacity_core
from dual_arm_sim.reflex import Reflex
from dual_arm_sim.simulation import DualArmSimulation

from simutil import hold_scenario


@pytest.mark.parametrize('arm_name', ['left_arm', 'right_arm'])
def test_overload_trips_reflex_on_the_limiting_joint(config, robot, constant, arm_name):
    # one arm's reflex on its own: no supervisor, brakes that hold (the pair's honest behaviour,
    # both arms stopping and finite brakes, is tested in test_honest_physics)
    hw = dataclasses.replace(config.hardware, supervisor=False, brake_torque=(np.inf,) * 7)
    sim = DualArmSimulation(dataclasses.replace(config, hardware=hw), hold_scenario(duration=3.0))
    for name, f in constant(sim).items():
        sim.set_force_setpoint(name, f)
    sim.step(500)
    assert not sim.events
    # ask this arm for 5 % more than its capacity: the limiting joint must trip (far beyond it, another
    # joint may be the first over its limit)
    q = sim.state().arms[arm_name].position
    cap = capacity_core.arm_capacity_along(robot, robot.model.createData(), q, (0.0, 0.0, 1.0))
    f = np.array([0.0, 0.0, 1.05 * cap.max_force])
    tau_pred = capacity_core.gravity_torque(robot, robot.model.createData(), q) + \
        capacity_core.task_jacobian(robot, robot.model.createData(), q).T @ f
    sim.set_force_setpoint(arm_name, f)
    t_set = sim.time
    events = sim.step(1)
    assert len(events) == 1 and sim.failed
    ev = events[0]
    j = robot.joint_names.index(ev.joint)
    assert ev.arm == arm_name
    assert ev.joint == robot.joint_names[cap.limiting_joint_max]
    assert ev.time == pytest.approx(t_set, abs=1e-9)
    assert abs(ev.demanded) > robot.tau_max[j] and np.sign(ev.limit) == np.sign(ev.demanded)
    assert abs(ev.limit) == robot.tau_max[j]
    assert ev.demanded == pytest.approx(tau_pred[j], abs=1.0)   # = g + J^T f (+ tiny impedance)
    # brakes hold: the stopped arm stays put, its motors are off; the other arm carries on
    q_trip = sim.state().arms[arm_name].position
    traj = sim.run(1.0, record_rate=100.0)
    assert np.abs(traj.q[arm_name] - q_trip).max() < 2e-3
    assert np.all(traj.effort[arm_name] == 0.0)       # motors off from the tripping cycle on
    assert events[0].reason == 'torque_limit'
    assert np.abs(traj.commanded[arm_name][0]).max() > 87.0   # the demand that tripped...
    assert np.all(traj.commanded[arm_name][1:] == 0.0)        # ...then no controller output
    other = next(n for n in sim.arm_names if n != arm_name)
    assert not sim.state().arms[other].stopped and sim.state().arms[arm_name].stopped
    assert len(sim.events) == 1                       # one reflex per arm, never repeated
    for name, arm in sim.built.arms.items():          # applied torques never above the limits
        assert np.all(np.abs(traj.effort[name]) <= arm.tau_max)
    with pytest.raises(RuntimeError):
        sim.reflexes[arm_name].release(sim.data)      # no silent recovery


def test_reflex_threshold_and_nan(config, default_scenario):
    sim = DualArmSimulation(config, default_scenario)
    arm = sim.built.arms['left_arm']
    tau = arm.tau_max.copy()                          # exactly at the limit: allowed
    assert Reflex(sim.model, arm).check(sim.data, tau, 0.0) is None
    tau[4] = -12.0001
    ev = Reflex(sim.model, arm).check(sim.data, tau, 1.5)
    assert (ev.joint, ev.limit, ev.time) == ('panda_joint5', -12.0, 1.5)
    tau = np.zeros(7)
    tau[2] = np.nan
    ev = Reflex(sim.model, arm).check(sim.data, tau, 0.0)
    assert ev is not None and ev.joint == 'panda_joint3'


def test_braked_start_holds_until_released(config, constant):
    sim = DualArmSimulation(config, hold_scenario(duration=2.0), start_braked=True)
    q0 = {n: a.position for n, a in sim.state().arms.items()}
    sim.step(200)
    st = sim.state()
    assert not sim.released and not sim.events
    for n in sim.arm_names:
        assert np.abs(st.arms[n].position - q0[n]).max() < 2e-3
        assert np.all(st.arms[n].effort == 0.0)
    for name, f in constant(sim).items():
        sim.set_force_setpoint(name, f)
    sim.release_brakes()
    assert sim.release_time == pytest.approx(0.2)
    sim.step(500)
    assert not sim.events and sim.scenario_time == pytest.approx(0.5)


@pytest.mark.parametrize('arm_name', ['left_arm', 'right_arm'])
def test_the_supervisor_stops_the_other_arm_in_the_same_step(config, robot, constant, arm_name):
    """Either arm's reflex, whatever its place in the step's loop, leaves the other arm no motor torque from
    that very step (with the second arm in the loop tripping, the first one's torques were applied one more
    step, about 1 Nm, before this was fixed)."""
    sim = DualArmSimulation(config, hold_scenario(duration=3.0))
    assert config.hardware.supervisor
    for name, f in constant(sim).items():
        sim.set_force_setpoint(name, f)
    sim.step(500)
    assert not sim.events
    other = next(n for n in sim.arm_names if n != arm_name)
    other_ids = sim.built.arms[other].actuator_ids
    assert np.abs(sim.data.ctrl[other_ids]).max() > 0.1          # the other arm's motors are working
    q = sim.state().arms[arm_name].position
    cap = capacity_core.arm_capacity_along(robot, robot.model.createData(), q, (0.0, 0.0, 1.0))
    sim.set_force_setpoint(arm_name, np.array([0.0, 0.0, 1.2 * cap.max_force]))
    events = sim.step(1)
    assert [e.arm for e in events] == [arm_name, other] and events[1].reason == 'supervisor'
    assert np.all(sim.data.ctrl[other_ids] == 0.0)                # applied in the step of the trip: nothing
    assert np.all(sim.data.ctrl[sim.built.arms[arm_name].actuator_ids] == 0.0)
    assert np.all(sim.state().arms[other].effort == 0.0)

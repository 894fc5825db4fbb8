"""The simulated joint torque sensors (dual_arm_sim.torque_sensor): what a Panda's tau_J would read.

Oracle: Newton on the object held still by the brakes. The hand wrenches read from each arm's link-side
torques (pinocchio's model of the arm: J^T w = tau_J - g(q)) plus the operator's force (published by the
simulation) must hold the object's weight, and the motors, which are off, must not be what is measured.
"""
import numpy as np
import pinocchio as pin
import pytest

import capacity_core
from dual_arm_sim.simulation import DualArmSimulation

pytestmark = pytest.mark.slow


@pytest.fixture(scope='module')
def braked():
    sim = DualArmSimulation(start_braked=True)
    sim.step(300)                       # the brakes settle in ~0.1 s
    return sim


def test_the_hands_measured_through_the_sensors_hold_the_weight(braked):
    sim = braked
    robot = capacity_core.load_robot('panda')
    data = robot.create_data()
    st = sim.state()
    total = np.zeros(3)
    for name, arm in st.arms.items():
        assert np.all(arm.effort == 0.0)                          # motors off on the brakes ...
        assert np.abs(arm.measured_torque).max() > 5.0            # ... the sensors see what the brakes hold
        J = pin.computeFrameJacobian(robot.model, data, arm.position, robot.tip_frame_id, pin.LOCAL_WORLD_ALIGNED)
        g = capacity_core.gravity_torque(robot, data, arm.position)
        w, _ = capacity_core.measured_hand_wrench(J, arm.measured_torque, g, 0.5)
        # the least squares is exact: 7 sensors, one wrench explains them all
        np.testing.assert_allclose(J.T @ w, arm.measured_torque - g, atol=1e-6)
        world_R_base = sim.built.arms[name].base_rotation
        total += world_R_base @ w[:3]
    mass = sim.model.body_subtreemass[sim.built.object_body]
    np.testing.assert_allclose(total + st.operator_force, [0.0, 0.0, mass * 9.81], atol=0.05)
    assert abs(st.operator_force[2]) < 0.02 * mass * 9.81      # the arms carry it; the operator barely


def test_released_arms_measure_their_motors_less_what_the_drive_loses(adaptive):
    """Once the motors hold the arms (the load-sharing law's setpoints), the sensors read the motor torque minus
    friction and rotor inertia: within the joints' Coulomb and viscous friction of it, and not equal to it."""
    sim = DualArmSimulation(start_braked=True)
    sim.step(50)
    sim.release_brakes()
    for _ in range(20):
        for name, w in adaptive(sim).items():
            sim.set_force_setpoint(name, w)
        sim.step(25)
    hw = sim.hardware
    for arm in sim.state().arms.values():
        assert not arm.stopped
        drive = np.asarray(hw.friction_coulomb) + np.asarray(hw.friction_viscous) * np.abs(arm.velocity)
        gap = np.abs(arm.measured_torque - arm.effort)
        assert np.all(gap <= drive + 0.05), (gap, drive)
        assert gap.max() > 1e-6

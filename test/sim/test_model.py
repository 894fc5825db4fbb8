"""The assembled MuJoCo model agrees with pinocchio (capacity_core's Panda) arm by arm."""
import dataclasses

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import capacity_core
from dual_arm_sim.kinematics import gravity_torque, tcp_jacobian
from dual_arm_sim.model import JOINT_NAMES, build_model, urdf_effort_limits

TOL = 1e-9


def _model_variants(config):
    """The configured layout, and one with yawed, offset bases (exercises the base transform)."""
    arms = tuple(dataclasses.replace(a, base_yaw=a.base_yaw + (0.7 if i == 0 else -1.1),
                                     base_position=tuple(np.add(a.base_position, (0.1, -0.2, 0.05))))
                 for i, a in enumerate(config.model.arms))
    return {'configured': config.model, 'yawed': dataclasses.replace(config.model, arms=arms)}


@pytest.mark.parametrize('variant', ['configured', 'yawed'])
@pytest.mark.parametrize('arm_name', ['left_arm', 'right_arm'])
def test_gravity_pose_jacobian_match_pinocchio(config, robot, variant, arm_name):
    built = build_model(_model_variants(config)[variant])
    m, d = built.model, mujoco.MjData(built.model)
    arm = built.arms[arm_name]
    pdata = robot.model.createData()
    rng = np.random.default_rng(1234)
    jacp, jacr, jacs = (np.zeros((3, m.nv)) for _ in range(3))
    R, b = arm.base_rotation, arm.base_position
    for _ in range(25):
        q = capacity_core.random_configuration(robot, rng)
        d.qpos[:] = m.qpos0
        d.qpos[arm.qpos_adr] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        # gravity torques (upright base: gravity is -z in both frames)
        np.testing.assert_allclose(gravity_torque(m, d, arm, jacs),
                                   capacity_core.gravity_torque(robot, pdata, q), atol=TOL, rtol=0)
        # TCP pose, expressed in the arm's base frame
        pin.forwardKinematics(robot.model, pdata, q)
        pin.updateFramePlacements(robot.model, pdata)
        tip = pdata.oMf[robot.tip_frame_id]
        np.testing.assert_allclose(R.T @ (d.xpos[arm.tcp_body] - b), tip.translation, atol=TOL, rtol=0)
        np.testing.assert_allclose(R.T @ d.xmat[arm.tcp_body].reshape(3, 3), tip.rotation,
                                   atol=TOL, rtol=0)
        # 6-D Jacobian at the TCP, world-aligned axes (pinocchio LOCAL_WORLD_ALIGNED in the base)
        J6 = pin.computeFrameJacobian(robot.model, pdata, q, robot.tip_frame_id,
                                      pin.LOCAL_WORLD_ALIGNED)
        J = tcp_jacobian(m, d, arm, jacp, jacr)
        np.testing.assert_allclose(R.T @ J[:3], J6[:3], atol=TOL, rtol=0)
        np.testing.assert_allclose(R.T @ J[3:], J6[3:], atol=TOL, rtol=0)
        np.testing.assert_allclose(R.T @ J[:3], capacity_core.task_jacobian(robot, pdata, q),
                                   atol=TOL, rtol=0)


def test_model_structure(config, robot):
    built = build_model(config.model)
    m = built.model
    assert m.opt.timestep == 0.001
    assert m.nu == 14
    limits = urdf_effort_limits(robot.urdf_path)
    np.testing.assert_array_equal(limits, robot.tau_max)
    # the brakes' default holding torque is the joints' rated torque: the URDF's figure
    from dual_arm_sim.hardware import RATED_TORQUE
    np.testing.assert_array_equal(np.array(RATED_TORQUE), limits)
    for name, arm in built.arms.items():
        assert [m.joint(j).name for j in arm.joint_ids] == [arm.prefix + n for n in JOINT_NAMES]
        np.testing.assert_array_equal(m.actuator_ctrlrange[arm.actuator_ids, 1], limits)
        np.testing.assert_array_equal(m.actuator_ctrlrange[arm.actuator_ids, 0], -limits)
        assert np.all(m.actuator_ctrllimited[arm.actuator_ids])
        assert np.all(m.dof_armature[arm.dof_adr] == config.model.armature)
        assert m.eq_type[arm.weld_eq] == mujoco.mjtEq.mjEQ_WELD and m.eq_active0[arm.weld_eq]
        assert not np.any(m.eq_active0[arm.brake_eqs])
        np.testing.assert_allclose(m.eq_data[arm.weld_eq, 3:6], arm.grasp_position)
    assert m.body_mass[built.object_body] == config.model.obj.mass
    # no finger joints: the arm alone has 7 dofs, the object 6
    assert m.nv == 7 * len(built.arms) + 6


def test_no_contacts_and_grasps_closed_at_start(config, default_scenario):
    from dual_arm_sim.simulation import DualArmSimulation
    sim = DualArmSimulation(config, default_scenario)
    assert sim.data.ncon == 0
    for arm in sim.built.arms.values():
        assert np.linalg.norm(sim.data.efc_pos[sim.data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY]) < 1e-9
        assert arm.tcp_body >= 0

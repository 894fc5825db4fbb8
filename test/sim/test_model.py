"""The assembled MuJoCo model agrees with pinocchio (capacity_core's Panda) arm by arm."""
import dataclasses

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import capacity_core
from dual_arm_sim.controller import ArmController, ReferenceController, ground_truth_estimate
from dual_arm_sim.kinematics import gravity_torque, quat_to_mat, tcp_jacobian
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


def _random_state(sim, rng):
    d = sim.data
    for arm in sim.built.arms.values():
        d.qpos[arm.qpos_adr] += rng.normal(0, 0.05, 7)
        d.qvel[arm.dof_adr] = rng.normal(0, 0.3, 7)
    o = sim.built.object_qpos_adr
    d.qpos[o:o + 3] += rng.normal(0, 0.01, 3)
    quat = d.qpos[o + 3:o + 7] + rng.normal(0, 0.05, 4)
    d.qpos[o + 3:o + 7] = quat / np.linalg.norm(quat)
    d.qvel[sim.built.object_dof_adr:sim.built.object_dof_adr + 6] = rng.normal(0, 0.2, 6)
    mujoco.mj_forward(sim.model, d)


def test_compiled_torque_law_matches_numpy_reference(config, default_scenario):
    from dual_arm_sim.simulation import DualArmSimulation
    sim = DualArmSimulation(config, default_scenario)
    rng = np.random.default_rng(7)
    for _ in range(20):
        _random_state(sim, rng)
        # an estimate that is not the truth: the kernel must use it, not MuJoCo's object state
        est = ground_truth_estimate(sim.data, sim.built.object_body, sim.built.object_dof_adr)
        est[:3] += rng.normal(0, 0.01, 3)
        est[12:] += rng.normal(0, 0.1, 6)
        for name, arm in sim.built.arms.items():
            f = rng.normal(0, 40, 6)                       # force and moment
            args = (sim.model, arm, config.controller, config.q_posture[name],
                    sim.built.object_body, sim.built.object_dof_adr)
            fast = ArmController(*args, n_arms=2).compute(sim.data, f, est)
            ref = ReferenceController(*args, n_arms=2).compute(sim.data, f, est)
            np.testing.assert_allclose(fast.tau, ref.tau, atol=1e-9, rtol=0)
            np.testing.assert_allclose(fast.tracking_error, ref.tracking_error, atol=1e-12, rtol=0)
            np.testing.assert_allclose(fast.orientation_error, ref.orientation_error, atol=1e-9,
                                       rtol=0)


def test_setpoint_and_posture_terms(config, default_scenario):
    """tau = g + J^T f exactly when the impedance terms vanish; the posture term makes no TCP
    wrench (it lies in the null space of J^T's left inverse)."""
    from dual_arm_sim.simulation import DualArmSimulation
    sim = DualArmSimulation(config, default_scenario)
    rng = np.random.default_rng(3)
    _random_state(sim, rng)
    m, d = sim.model, sim.data
    for name, arm in sim.built.arms.items():
        f = np.array([3.0, -5.0, 40.0])
        only_f = dataclasses.replace(config.controller, kp=0.0, dp=0.0, kr=0.0, dr=0.0, k_level=0.0, d_level=0.0,
                                     kn=(0.0,) * 7, dn=(0.0,) * 7)
        ctrl = ArmController(m, arm, only_f, config.q_posture[name], sim.built.object_body,
                             sim.built.object_dof_adr)
        jacp, jacr, jacs = (np.zeros((3, m.nv)) for _ in range(3))
        J = tcp_jacobian(m, d, arm, jacp, jacr)
        g = gravity_torque(m, d, arm, jacs)
        np.testing.assert_allclose(ctrl.compute(d, f).tau, g + J[:3].T @ f, atol=1e-10, rtol=0)
        posture = dataclasses.replace(only_f, kn=config.controller.kn, dn=config.controller.dn)
        ctrl = ArmController(m, arm, posture, config.q_posture[name], sim.built.object_body,
                             sim.built.object_dof_adr)
        tau_null = ctrl.compute(d, np.zeros(3)).tau - g
        assert np.linalg.norm(tau_null) > 1e-3            # the posture term is active...
        wrench = np.linalg.solve(J @ J.T, J @ tau_null)   # ...and makes no TCP wrench
        assert np.linalg.norm(wrench) < 1e-4             # N / Nm (Tikhonov 1e-9 leaks ~1e-6)
        tau0 = np.asarray(config.controller.kn) * (config.q_posture[name] - d.qpos[arm.qpos_adr]) \
            - np.asarray(config.controller.dn) * d.qvel[arm.dof_adr]
        tau0 *= min(1.0, config.controller.null_torque_max / np.linalg.norm(tau0))
        assert np.linalg.norm(np.linalg.solve(J @ J.T, J @ tau0)) > 0.1   # unprojected: it would

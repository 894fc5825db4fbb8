"""capacity_core.kinematics: Jacobian, dynamics terms, joint name mapping."""

import numpy as np
import pinocchio as pin
import pytest

import capacity_core as cc


@pytest.mark.parametrize("name", ["panda", "ur5", "planar4r"])
def test_task_jacobian_is_tip_velocity(robots, name):
    """J dq equals the finite-difference velocity of the tip position (world frame)."""
    robot = robots[name]
    data = robot.create_data()
    rng = np.random.default_rng(3)
    axes = list(robot.task_axes)

    def tip(q):
        pin.framesForwardKinematics(robot.model, data, q)
        return data.oMf[robot.tip_frame_id].translation.copy()

    for _ in range(5):
        q = cc.random_configuration(robot, rng)
        dq = rng.standard_normal(robot.n)
        h = 1e-6
        fd = (tip(q + h * dq) - tip(q - h * dq)) / (2 * h)
        J = cc.task_jacobian(robot, data, q)
        assert J.shape == (robot.m, robot.n)
        np.testing.assert_allclose(J @ dq, fd[axes], rtol=1e-6, atol=1e-8)
        if robot.m == 2:  # the planar arm does not move along y
            np.testing.assert_allclose(fd[1], 0.0, atol=1e-9)


def test_dynamics_terms(ur5):
    data = ur5.create_data()
    rng = np.random.default_rng(4)
    q = cc.random_configuration(ur5, rng)
    dq, ddq = rng.standard_normal(6), rng.standard_normal(6)
    g = cc.gravity_torque(ur5, data, q)
    M = cc.mass_matrix(ur5, data, q)
    C = cc.coriolis_matrix(ur5, data, q, dq)
    np.testing.assert_allclose(M, M.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(M) > 0)
    rnea = pin.rnea(ur5.model, ur5.create_data(), q, dq, ddq)
    np.testing.assert_allclose(M @ ddq + C @ dq + g, rnea, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(g, pin.rnea(ur5.model, ur5.create_data(), q, np.zeros(6), np.zeros(6)), atol=1e-12)
    # residual bias composition (Eq. residual_constraints)
    fn = np.array([1.0, -2.0, 3.0])
    J = cc.task_jacobian(ur5, data, q)
    np.testing.assert_allclose(cc.residual_bias(ur5, data, q), g, atol=1e-12)
    np.testing.assert_allclose(cc.residual_bias(ur5, data, q, dq, ddq, fn), rnea + J.T @ fn, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(cc.residual_bias(ur5, data, q, ddq=ddq), M @ ddq + g, rtol=1e-9, atol=1e-9)
    # without gravity: the other terms only (the capacity node's include_gravity: false)
    np.testing.assert_array_equal(cc.residual_bias(ur5, data, q, include_gravity=False), np.zeros(6))
    np.testing.assert_allclose(cc.residual_bias(ur5, data, q, dq, ddq, fn, include_gravity=False),
                               M @ ddq + C @ dq + J.T @ fn, rtol=1e-9, atol=1e-9)


def test_kinematics_bad_input(panda):
    data = panda.create_data()
    with pytest.raises(cc.InputShapeError, match=r"q must have shape \(7,\)"):
        cc.task_jacobian(panda, data, np.zeros(9))
    with pytest.raises(cc.NonFiniteInputError, match="q contains"):
        cc.gravity_torque(panda, data, np.r_[np.zeros(6), np.inf])
    with pytest.raises(cc.InputShapeError, match="f_nominal"):
        cc.residual_bias(panda, data, np.zeros(7), f_nominal=np.zeros(6))
    with pytest.raises(cc.InputShapeError, match="dq"):
        cc.coriolis_matrix(panda, data, np.zeros(7), np.zeros(3))


def test_joint_positions_from_names(panda):
    names = list(panda.joint_names)[::-1] + ["panda_finger_joint1", "panda_finger_joint2"]
    values = list(range(7))[::-1] + [0.04, 0.04]
    q = cc.joint_positions_from_names(panda, names, values)
    np.testing.assert_array_equal(q, np.arange(7.0))
    with pytest.raises(ValueError, match="unknown joint.*elbow"):
        cc.joint_positions_from_names(panda, names + ["elbow"], values + [0.0])
    q2 = cc.joint_positions_from_names(panda, names + ["elbow"], values + [0.0], ignore_unknown=True)
    np.testing.assert_array_equal(q2, q)
    with pytest.raises(ValueError, match="missing joint.*panda_joint3"):
        cc.joint_positions_from_names(panda, [n for n in names if n != "panda_joint3"], values[:-1])
    with pytest.raises(ValueError, match="panda_joint2.*not finite"):
        cc.joint_positions_from_names(panda, panda.joint_names, [0, float("nan"), 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="7 names but 6 positions"):
        cc.joint_positions_from_names(panda, panda.joint_names, [0] * 6)
    with pytest.raises(ValueError, match="given twice"):
        cc.joint_positions_from_names(panda, ["panda_joint1"] * 7, [0] * 7)

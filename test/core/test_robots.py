"""capacity_core.robots: built-in models and URDF loading."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

import capacity_core as cc
from capacity_core import robots as robots_mod


def test_panda(panda):
    assert panda.name == "panda"
    assert panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert panda.model.nq == 7 and panda.n == 7 and panda.m == 3
    assert panda.tip_frame == "panda_hand_tcp"
    assert panda.model.frames[panda.tip_frame_id].name == "panda_hand_tcp"
    np.testing.assert_array_equal(panda.tau_max, [87, 87, 87, 87, 12, 12, 12])
    np.testing.assert_array_equal(panda.tau_min, -panda.tau_max)
    assert panda.locked_joints == ("panda_finger_joint1", "panda_finger_joint2")
    assert panda.urdf_path.endswith("panda.urdf")


def test_panda_fingers_keep_their_mass(panda):
    full = pin.buildModelFromUrdf(panda.urdf_path)
    np.testing.assert_allclose(
        sum(i.mass for i in panda.model.inertias), sum(i.mass for i in full.inertias), rtol=1e-12
    )


def test_ur5(ur5):
    assert ur5.n == 6 and ur5.tip_frame == "tool0"
    assert ur5.joint_names[0] == "shoulder_pan_joint" and ur5.joint_names[-1] == "wrist_3_joint"
    np.testing.assert_array_equal(ur5.tau_max, [150, 150, 150, 28, 28, 28])


def test_planar4r(planar4r):
    assert planar4r.n == 4 and planar4r.task_axes == (0, 2) and planar4r.urdf_path is None
    np.testing.assert_array_equal(planar4r.tau_max, robots_mod.PLANAR_4R_TAU_MAX)
    # stretched along x, the tip is at the sum of the link lengths
    data = planar4r.create_data()
    pin.framesForwardKinematics(planar4r.model, data, np.zeros(4))
    np.testing.assert_allclose(
        data.oMf[planar4r.tip_frame_id].translation, [sum(robots_mod.PLANAR_4R_LENGTHS), 0, 0], atol=1e-12
    )


def test_robot_model_is_frozen_and_limits_read_only(panda):
    with pytest.raises(dataclasses.FrozenInstanceError):
        panda.name = "x"
    with pytest.raises(ValueError):
        panda.tau_max[0] = 1.0


def test_unknown_robot_and_frame():
    with pytest.raises(ValueError, match="unknown robot 'kuka'"):
        cc.load_robot("kuka")
    with pytest.raises(cc.RobotModelError, match="tip frame 'nope' not found"):
        cc.load_robot("panda", tip_frame="nope")
    assert cc.load_robot("panda", tip_frame="panda_link8").tip_frame == "panda_link8"
    assert cc.load_robot("planar4r", tip_frame="tip").tip_frame == "tip"


def test_load_robot_from_urdf(tmp_path, panda):
    r = cc.load_robot_from_urdf(panda.urdf_path, "panda_hand_tcp", locked_joints=("panda_finger_joint1",))
    assert r.n == 8 and r.name == "panda"
    with pytest.raises(cc.RobotModelError, match="URDF file not found"):
        cc.load_robot_from_urdf(tmp_path / "missing.urdf", "tip")
    with pytest.raises(cc.RobotModelError, match="locked joint.*not_a_joint"):
        cc.load_robot_from_urdf(panda.urdf_path, "panda_hand_tcp", locked_joints=("not_a_joint",))
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/>")
    with pytest.raises(cc.RobotModelError, match="cannot parse URDF"):
        cc.load_robot_from_urdf(bad, "a")


def test_example_robot_data_dir_env_override(monkeypatch, tmp_path):
    real = cc.example_robot_data_dir()
    assert (real / "panda_description" / "urdf" / "panda.urdf").is_file()
    monkeypatch.setenv("EXAMPLE_ROBOT_DATA_DIR", str(real))
    assert cc.example_robot_data_dir() == real
    monkeypatch.setattr(robots_mod, "_candidate_roots", lambda: iter([tmp_path]))
    with pytest.raises(cc.RobotModelError, match="EXAMPLE_ROBOT_DATA_DIR"):
        cc.example_robot_data_dir()


def test_random_configuration_within_limits(ur5):
    rng = np.random.default_rng(0)
    q = cc.random_configuration(ur5, rng)
    assert np.all(q >= ur5.q_min) and np.all(q <= ur5.q_max)

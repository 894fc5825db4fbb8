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


# --- load_arm: any arm from a URDF string (robot_description), a joint prefix, the chain's joints ---------
def fr3_named_panda_urdf(panda, prefix="left_fr3_"):
    """The Panda's URDF with every joint and link renamed ``panda_*`` -> ``<prefix>*`` (franka_ros2's names)."""
    import re

    return re.sub(r'(name|link|joint)="panda_', rf'\1="{prefix}', open(panda.urdf_path).read())


def test_load_arm_of_a_prefixed_urdf_string_is_the_panda(panda):
    """The chain to <prefix>hand_tcp gives the 7 arm joints (fingers locked at 0); every capacity equals the
    built-in Panda's, and the LP oracle's on the Panda's own pinocchio model (gravity, J)."""
    from scipy.optimize import linprog

    arm = cc.load_arm(urdf_xml=fr3_named_panda_urdf(panda), joint_prefix="left_fr3_")
    assert arm.joint_names == tuple(f"left_fr3_joint{i}" for i in range(1, 8))
    assert arm.locked_joints == ("left_fr3_finger_joint1", "left_fr3_finger_joint2")
    assert arm.tip_frame == "left_fr3_hand_tcp"
    np.testing.assert_array_equal(arm.tau_max, panda.tau_max)
    rng = np.random.default_rng(11)
    da, dp = arm.create_data(), panda.create_data()
    for _ in range(20):
        q = cc.random_configuration(panda, rng)
        got = cc.arm_capacity_along(arm, da, q, (0.0, 0.0, 1.0))
        J = cc.task_jacobian(panda, dp, q)
        g = cc.gravity_torque(panda, dp, q)
        a = J[2]                                      # J^T z
        res = linprog([-1.0], A_ub=np.concatenate([a, -a])[:, None],
                      b_ub=np.concatenate([panda.tau_max - g, g - panda.tau_min]), bounds=[(None, None)],
                      method="highs")
        assert got.max_force == pytest.approx(-res.fun, abs=1e-6)


def test_load_arm_picks_one_arm_of_a_two_arm_description(panda):
    """A prefix selects its arm's chain; the other arm's joints are locked, not asked of the joint states."""
    left = fr3_named_panda_urdf(panda, "left_fr3_")
    right = fr3_named_panda_urdf(panda, "right_fr3_")
    body = lambda xml: xml[xml.index(">", xml.index("<robot")) + 1:xml.rindex("</robot>")]   # noqa: E731
    both = '<?xml version="1.0"?><robot name="pair"><link name="world"/>' + body(left) + body(right) + \
        '<joint name="w_l" type="fixed"><parent link="world"/><child link="left_fr3_link0"/></joint>' \
        '<joint name="w_r" type="fixed"><parent link="world"/><child link="right_fr3_link0"/>' \
        '<origin xyz="0 1 0"/></joint></robot>'
    arm = cc.load_arm(urdf_xml=both, joint_prefix="right_fr3_")
    assert arm.joint_names == tuple(f"right_fr3_joint{i}" for i in range(1, 8))
    assert set(arm.locked_joints) == {f"left_fr3_joint{i}" for i in range(1, 8)} | \
        {f"{s}_fr3_finger_joint{i}" for s in ("left", "right") for i in (1, 2)}
    q = np.array([0.1, -0.5, 0.2, -2.0, 0.1, 1.6, 0.7])
    assert cc.arm_capacity_along(arm, arm.create_data(), q, (0, 0, 1)).max_force == \
        pytest.approx(cc.arm_capacity_along(panda, panda.create_data(), q, (0, 0, 1)).max_force, abs=1e-9)


@pytest.mark.parametrize("kwargs, text", [
    ({"urdf_xml": "<robot"}, "cannot parse the URDF"),
    ({"urdf_xml": "   "}, "empty"),
    ({"tip_frame": "no_such_frame"}, "tip frame 'no_such_frame' not found"),
    ({"joint_prefix": "right_fr3_", "tip_frame": "left_fr3_hand_tcp"}, "matches no joint"),
    ({"joint_prefix": "fr3_"}, "no tip frame given"),
    ({"locked_joints": ("elbow",)}, "elbow"),
])
def test_load_arm_bad_input_is_one_line_naming_it(panda, kwargs, text, capfd):
    kwargs = {"urdf_xml": fr3_named_panda_urdf(panda), "joint_prefix": "left_fr3_", **kwargs}
    with pytest.raises(cc.RobotModelError) as err:
        cc.load_arm(**kwargs)
    assert text in str(err.value) and "\n" not in str(err.value)
    assert capfd.readouterr().err == ""    # urdfdom's own multi-line dump is captured, not printed


def test_fr3_is_refused_with_what_to_do_instead():
    with pytest.raises(cc.RobotModelError, match="no Franka Research 3 model: give its URDF"):
        cc.load_robot("fr3")


def test_params_file_sections_match_like_rcl():
    from node_runtime.params import params_file_section

    doc = {"/**": {"ros__parameters": {"a": 1, "b": 1}},
           "/**/left_arm/capacity_node": {"ros__parameters": {"b": 2}},
           "load_sharing_node": {"ros__parameters": {"c": 3}},
           "/cell_b/*/capacity_node": {"ros__parameters": {"d": 4}}}
    assert params_file_section(doc, "/left_arm/capacity_node") == {"a": 1, "b": 2}
    assert params_file_section(doc, "/cell_b/left_arm/capacity_node") == {"a": 1, "b": 2, "d": 4}
    assert params_file_section(doc, "/cell_b/right_arm/capacity_node") == {"a": 1, "b": 1, "d": 4}
    assert params_file_section(doc, "/load_sharing_node") == {"a": 1, "b": 1, "c": 3}
    assert params_file_section(doc, "/cell_b/load_sharing_node") == {"a": 1, "b": 1}

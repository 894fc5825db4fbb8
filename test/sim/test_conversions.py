"""Messages of the simulated robots <-> numpy (dual_arm_sim.conversions): round trips, field by field."""
import math

import numpy as np
import pytest

pytest.importorskip('rclpy')
pytest.importorskip('capacity_msgs')

from dual_arm_sim import conversions as conv  # noqa: E402
from dual_arm_sim.model import JOINT_NAMES  # noqa: E402
from dual_arm_sim.reflex import REASONS, ReflexEvent  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

RNG = np.random.default_rng(12)


@pytest.mark.parametrize('t_ns', [0, 1, 999_999_999, 1_000_000_000, 20_025_000_000, 2**40 + 7])
def test_stamps_round_trip(t_ns):
    msg = conv.stamp_msg(t_ns)
    assert 0 <= msg.nanosec < 1_000_000_000 and msg.sec == t_ns // 1_000_000_000
    assert conv.stamp_ns(msg) == t_ns
    assert conv.stamp_ns(conv.clock_msg(t_ns).clock) == t_ns


def test_joint_state_round_trip_and_name_order():
    q, qd, tau = RNG.normal(size=(3, 7))
    msg = conv.joint_state_msg(conv.stamp_msg(25_000_000), q, qd, tau)
    assert list(msg.name) == list(JOINT_NAMES)
    t, q2, qd2, tau2 = conv.joint_state_from_msg(msg)
    assert t == 25_000_000
    np.testing.assert_array_equal(q2, q)
    np.testing.assert_array_equal(qd2, qd)
    np.testing.assert_array_equal(tau2, tau)
    only_effort = conv.joint_state_msg(conv.stamp_msg(0), effort=tau)
    assert len(only_effort.position) == 0 and len(only_effort.velocity) == 0
    _, p, v, e = conv.joint_state_from_msg(only_effort)
    assert p.shape == (0,) and v.shape == (0,)
    np.testing.assert_array_equal(e, tau)
    # another publisher's order (reversed, with an extra finger joint): read back by name
    names = list(reversed(JOINT_NAMES)) + ['panda_finger_joint1']
    other = JointState(name=names, position=[float(v) for v in q[::-1]] + [0.04])
    np.testing.assert_array_equal(conv.joint_state_from_msg(other)[1], q)


@pytest.mark.parametrize('names, positions, words', [
    (JOINT_NAMES[:6], [0.0] * 6, 'missing joint(s) panda_joint7'),
    (JOINT_NAMES[:6] + ('panda_joint1',), [0.0] * 7, 'a joint is given twice'),
    (JOINT_NAMES, [0.0] * 6, '7 names but 6 positions'),
])
def test_posture_target_bad_input_names_the_problem(names, positions, words):
    with pytest.raises(ValueError, match=words.replace('(', r'\(').replace(')', r'\)')):
        conv.posture_target_from_msg(JointState(name=list(names), position=positions))


def test_posture_target_by_name():
    q = RNG.uniform(-1.0, 1.0, 7)
    msg = JointState(name=list(reversed(JOINT_NAMES)), position=[float(v) for v in q[::-1]])
    msg.header.stamp = conv.stamp_msg(100_000_000)
    t, q2 = conv.posture_target_from_msg(msg)
    assert t == 100_000_000
    np.testing.assert_array_equal(q2, q)


def test_wrench_vector_pose_round_trip():
    stamp = conv.stamp_msg(1_234_000_000)
    w = RNG.normal(size=6) * 50.0
    msg = conv.wrench_msg(stamp, 'left_panda_link0', w[:3], w[3:])
    assert msg.header.frame_id == 'left_panda_link0'
    t, w2 = conv.wrench_from_msg(msg)
    assert t == 1_234_000_000
    np.testing.assert_array_equal(w2, w)
    v = RNG.normal(size=3)
    t, v2 = conv.vector_from_msg(conv.vector_msg(stamp, 'world', v))
    np.testing.assert_array_equal(v2, v)
    p, quat = RNG.normal(size=3), RNG.normal(size=4)
    pm = conv.pose_msg(stamp, 'world', p, quat)
    assert (pm.pose.orientation.w, pm.pose.orientation.x) == (quat[0], quat[1])   # (w, x, y, z) order
    t, p2, q2 = conv.pose_from_msg(pm)
    assert t == 1_234_000_000 and pm.header.frame_id == 'world'
    np.testing.assert_array_equal(p2, p)
    np.testing.assert_array_equal(q2, quat)


@pytest.mark.parametrize('k', range(6))
def test_non_finite_wrench_is_refused(k):
    w = np.ones(6)
    w[k] = (math.nan, math.inf, -math.inf)[k % 3]
    with pytest.raises(ValueError, match='non-finite wrench'):
        conv.wrench_from_msg(conv.wrench_msg(conv.stamp_msg(0), '', w[:3], w[3:]))


@pytest.mark.parametrize('reason', REASONS)
def test_reflex_event_round_trip_stamped_at_its_control_cycle(reason):
    ev = ReflexEvent(time=0.025 + 0.001 * 7 + 1e-12, arm='left_arm', joint='panda_joint2', demanded=-93.6,
                     limit=-87.0, reason=reason)
    msg = conv.reflex_msg(ev, 1_000_000, 'left_panda_link0')
    assert conv.stamp_ns(msg.header.stamp) == 32_000_000 and msg.header.frame_id == 'left_panda_link0'
    back = conv.reflex_from_msg(msg)
    assert back == ReflexEvent(time=0.032, arm='left_arm', joint='panda_joint2', demanded=-93.6, limit=-87.0,
                               reason=reason)
    assert ev.describe() == {
        'torque_limit': 'panda_joint2 commanded -93.60 Nm exceeds the -87.00 Nm limit',
        'joint_position_limit': 'panda_joint2 at -93.6000 rad reached its -87.0000 rad position limit',
        'joint_velocity_limit': 'panda_joint2 at -93.600 rad/s exceeds its -87.000 rad/s velocity limit',
        'supervisor': 'the other arm stopped: the supervisor stops the pair'}[reason]


def test_the_reused_tf_message_carries_what_a_fresh_one_does():
    """The sim refills one TFMessage at every boundary (TfTree.moving_transforms, conversions.TfMessageBuffer):
    frames, stamp and transforms equal a TFMessage built from TfTree.moving_edges, at two different states."""
    import numpy as np

    from dual_arm_sim import conversions as conv
    from dual_arm_sim.config import load_config
    from dual_arm_sim.simulation import DualArmSimulation
    from dual_arm_sim.tf_tree import TfTree

    sim = DualArmSimulation(load_config())
    tree = TfTree(sim.model)
    buf = conv.TfMessageBuffer(tree.moving_frames)
    for k, duration in enumerate((0.01, 0.3)):
        sim.release_brakes()
        sim.run(duration)
        stamp = conv.stamp_msg(int(duration * 1e9))
        tree.moving_transforms(sim.data, buf.positions, buf.quats)
        reused, fresh = buf.fill(stamp), conv.tf_message(stamp, tree.moving_edges(sim.data))
        assert len(reused.transforms) == len(fresh.transforms) > 10
        for a, b in zip(reused.transforms, fresh.transforms):
            assert (a.header.frame_id, a.child_frame_id, a.header.stamp) == (b.header.frame_id, b.child_frame_id,
                                                                            b.header.stamp)
            ta, tb = a.transform, b.transform
            np.testing.assert_allclose([ta.translation.x, ta.translation.y, ta.translation.z, ta.rotation.w,
                                        ta.rotation.x, ta.rotation.y, ta.rotation.z],
                                       [tb.translation.x, tb.translation.y, tb.translation.z, tb.rotation.w,
                                        tb.rotation.x, tb.rotation.y, tb.rotation.z], atol=1e-12)

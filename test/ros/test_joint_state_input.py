"""capacity_ros.joint_state_input.ArmStateInput, directly (a real rclpy node in a private context, no
processes): name mapping, refused samples, velocities and their derivative, staleness."""
import re

import numpy as np
import pytest

from rosutil import BAD_JOINT_STATES, PANDA_JOINTS, READY, joint_state


@pytest.fixture
def arm(ros):
    import capacity_core
    from capacity_ros.diagnostics import StatusReporter
    from capacity_ros.joint_state_input import ArmStateInput

    robot = capacity_core.load_robot('panda')
    status = StatusReporter(ros.node, 'test: left_arm', hardware_id='left_arm')

    def make(**kwargs):
        return ArmStateInput(ros.node, robot, status, **kwargs), status
    return make


def test_any_joint_order_maps_to_the_model_order_and_keeps_the_stamp(ros, arm):
    from rclpy.time import Time

    arm_input, _ = arm()
    order = np.random.default_rng(2).permutation(7)
    msg = joint_state(ros.node, [PANDA_JOINTS[i] for i in order], READY[order], stamp=Time(seconds=12, nanoseconds=5))
    assert arm_input.accept(msg)
    np.testing.assert_array_equal(arm_input.q, READY)
    assert arm_input.stamp.nanoseconds == 12_000_000_005 and arm_input.stamp.to_msg() == msg.header.stamp
    assert arm_input.stamp.clock_type == ros.node.get_clock().clock_type
    assert arm_input.dq is None and arm_input.ddq is None and arm_input.rejected == 0


@pytest.mark.parametrize('kind', sorted(BAD_JOINT_STATES))
def test_a_bad_sample_is_refused_with_a_diagnostic_and_the_last_good_one_kept(ros, arm, kind):
    from diagnostic_msgs.msg import DiagnosticStatus

    arm_input, status = arm()
    good = joint_state(ros.node, PANDA_JOINTS, READY)
    assert arm_input.accept(good)
    assert arm_input.take_fresh()
    names, positions, joint = BAD_JOINT_STATES[kind]
    assert not arm_input.accept(joint_state(ros.node, names, positions))
    assert arm_input.rejected == 1
    assert status.level == DiagnosticStatus.WARN and status.message.startswith('rejected joint state: ')
    if joint:
        assert joint in status.message
    np.testing.assert_array_equal(arm_input.q, READY)
    assert arm_input.stamp.to_msg() == good.header.stamp
    assert not arm_input.take_fresh()          # a refused sample is not a new one


def test_velocities_are_mapped_and_differentiated_between_samples(ros, arm):
    from rclpy.time import Time

    arm_input, _ = arm(velocities=True)
    dq0 = np.linspace(-0.3, 0.3, 7)
    dq1 = dq0 + np.arange(7) * 0.01
    order = np.random.default_rng(4).permutation(7)
    names = [PANDA_JOINTS[i] for i in order]
    assert arm_input.accept(joint_state(ros.node, names, READY[order], stamp=Time(seconds=1),
                                        velocities=dq0[order]))
    np.testing.assert_array_equal(arm_input.dq, dq0)
    assert arm_input.ddq is None                                   # one sample: no derivative yet
    assert arm_input.accept(joint_state(ros.node, PANDA_JOINTS, READY, stamp=Time(seconds=1, nanoseconds=20_000_000),
                                        velocities=dq1))
    np.testing.assert_allclose(arm_input.ddq, (dq1 - dq0) / 0.02, rtol=1e-12)
    # the same stamp again: dt = 0, the derivative is kept, not divided by zero
    assert arm_input.accept(joint_state(ros.node, PANDA_JOINTS, READY, stamp=Time(seconds=1, nanoseconds=20_000_000),
                                        velocities=dq0))
    np.testing.assert_allclose(arm_input.ddq, (dq1 - dq0) / 0.02, rtol=1e-12)
    # velocities required: a sample without them is refused
    assert not arm_input.accept(joint_state(ros.node, PANDA_JOINTS, READY))
    assert arm_input.rejected == 1


def test_problem_none_yet_fresh_stale_and_future(ros, arm):
    from rclpy.duration import Duration

    arm_input, _ = arm()
    assert arm_input.age() is None and arm_input.problem(0.1) == 'no joint state received yet'
    now = ros.node.get_clock().now()
    arm_input.accept(joint_state(ros.node, PANDA_JOINTS, READY, stamp=now))
    assert arm_input.problem(1.0) == ''
    assert 0.0 <= arm_input.age() < 1.0
    arm_input.accept(joint_state(ros.node, PANDA_JOINTS, READY, stamp=now - Duration(seconds=5.0)))
    assert 5.0 <= arm_input.age() < 6.0
    old = re.fullmatch(r'joint state stale \((\S+) s old > 1 s; .*\)', arm_input.problem(1.0))
    assert old is not None and 5.0 <= float(old.group(1)) < 6.0, arm_input.problem(1.0)
    assert arm_input.problem(10.0) == ''
    # ahead of the node's clock: usable within clock_lag_tolerance (default 1 s), whatever the timeout
    arm_input.accept(joint_state(ros.node, PANDA_JOINTS, READY, stamp=now + Duration(seconds=0.5)))
    assert arm_input.problem(0.1) == ''
    arm_input.accept(joint_state(ros.node, PANDA_JOINTS, READY, stamp=now + Duration(seconds=5.0)))
    ahead = re.fullmatch(r'joint state stamped (\S+) s in the future \(> clock_lag_tolerance 1 s; .*\)',
                         arm_input.problem(10.0))
    assert ahead is not None and 4.0 < float(ahead.group(1)) <= 5.0, arm_input.problem(10.0)
    tolerant, _ = arm(clock_lag_tolerance=10.0)
    tolerant.accept(joint_state(ros.node, PANDA_JOINTS, READY, stamp=now + Duration(seconds=5.0)))
    assert tolerant.problem(0.1) == ''


class _SimClockNode:
    """The node's logger, and a ROS-time clock the test sets (as /clock would)."""

    def __init__(self, node):
        from rclpy.clock import ClockType

        self.node, self.clock_type, self.t_ns = node, ClockType.ROS_TIME, 0

    def get_logger(self):
        return self.node.get_logger()

    def get_clock(self):
        return self

    def now(self):
        from rclpy.time import Time

        return Time(nanoseconds=self.t_ns, clock_type=self.clock_type)


def test_a_clock_lagging_the_samples_keeps_them_and_a_step_back_drops_them(ros):
    import capacity_core
    from rclpy.time import Time

    from capacity_ros.diagnostics import StatusReporter
    from capacity_ros.joint_state_input import ArmStateInput

    sim = _SimClockNode(ros.node)
    arm_input = ArmStateInput(sim, capacity_core.load_robot('panda'),
                              StatusReporter(ros.node, 'test: left_arm', hardware_id='left_arm'))
    sim.t_ns = 10_000_000_000
    # the lockstep case: the sample of boundary 10.125 s arrives while /clock still says 10.0 s
    msg = joint_state(ros.node, PANDA_JOINTS, READY, stamp=Time(seconds=10, nanoseconds=125_000_000))
    assert arm_input.accept(msg) and arm_input.problem(0.1) == ''
    sim.t_ns = 10_150_000_000
    assert arm_input.problem(0.1) == ''
    sim.t_ns = 2_000_000_000          # the simulation restarted: the old sample is not "fresh" again
    assert arm_input.problem(0.1).startswith('the clock stepped back')
    assert arm_input.q is None and arm_input.stamp is None and not arm_input.take_fresh()
    assert arm_input.problem(0.1) == 'no joint state received yet'
    assert arm_input.accept(joint_state(ros.node, PANDA_JOINTS, READY, stamp=Time(seconds=2)))
    assert arm_input.problem(0.1) == ''


def test_take_fresh_is_true_once_per_accepted_sample(ros, arm):
    arm_input, _ = arm()
    assert not arm_input.take_fresh()
    arm_input.accept(joint_state(ros.node, PANDA_JOINTS, READY))
    arm_input.accept(joint_state(ros.node, PANDA_JOINTS, READY))
    assert arm_input.take_fresh() and not arm_input.take_fresh()

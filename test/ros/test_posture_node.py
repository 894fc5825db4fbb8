"""posture_node, started with `ros2 run`: targets in the null space that raise the objective, the
rate, bad joint states (no output, the node survives), bad parameters (exit 2 naming them)."""
import math

import numpy as np
import pytest

from rosutil import (BAD_JOINT_STATES, PANDA_JOINTS, bad_joint_states, diagnostics_matching, joint_state,
                     joint_state_publisher, run_with_parameters, start_posture_node, wait_rejected)

pytestmark = pytest.mark.slow

# fig3 pose 1, the left arm stretched (capacity ~50 N): its settled configuration
POSE1_LEFT = np.array([-0.78669, 0.72936, -0.22224, -1.12873, 0.15308, 1.84268, -0.20962])


def _optimizer():
    import capacity_core
    from capacity_core.posture import PostureOptimizer

    return PostureOptimizer(capacity_core.load_robot('panda'))


def test_targets_are_in_the_null_space_and_raise_the_objective(ros, processes):
    from sensor_msgs.msg import JointState

    # a generous staleness limit: this test is about the target, not about a loaded machine's delivery time
    start_posture_node(processes, 'left_arm', '-p', 'trigger:=joint_state', '-p', 'joint_state_timeout:=2.0')
    received = ros.collect(JointState, '/left_arm/posture_target', qos=100)
    pub = joint_state_publisher(ros, 'left_arm')
    opt = _optimizer()
    order = np.random.default_rng(5).permutation(7)
    msg = joint_state(ros.node, [PANDA_JOINTS[i] for i in order], POSE1_LEFT[order])   # any joint order
    pub.publish(msg)
    assert ros.spin_until(lambda: any(m.header.stamp == msg.header.stamp for m in received), 10.0), \
        processes.dump()
    out = next(m for m in received if m.header.stamp == msg.header.stamp)     # stamped with its sample
    target = np.array([dict(zip(out.name, out.position))[j] for j in PANDA_JOINTS])
    assert 0.0 < np.linalg.norm(target - POSE1_LEFT) <= 0.05 + 1e-6          # a bounded step
    drift = np.linalg.norm(opt.tip_placement(target).translation - opt.tip_placement(POSE1_LEFT).translation)
    assert drift < 1e-6
    assert opt.objective(target) > opt.objective(POSE1_LEFT)
    assert np.allclose(target, opt.step(POSE1_LEFT).q_target, atol=1e-9)   # the node runs the optimizer


def test_timer_rate_10_hz_under_sim_time(ros, processes):
    from rclpy.time import Time
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    start_posture_node(processes, 'right_arm', '-p', 'use_sim_time:=true')
    received = ros.collect(JointState, '/right_arm/posture_target', qos=100)
    clock_pub = ros.node.create_publisher(Clock, '/clock', 10)
    js_pub = ros.node.create_publisher(JointState, '/right_arm/joint_states', 10)
    ros.wait_for_subscribers(clock_pub)
    ros.wait_for_subscribers(js_pub)
    q = POSE1_LEFT.copy()

    def run(first, last):                 # a lockstep driver: a sample, then /clock, every 25 ms
        for k in range(first, last + 1):
            t = Time(nanoseconds=k * 25_000_000)
            js_pub.publish(joint_state(ros.node, PANDA_JOINTS, q, stamp=t))
            clock_pub.publish(Clock(clock=t.to_msg()))
            ros.spin_for(0.01)

    run(0, 80)                             # 2 s of sim time (discovery may cost the first ticks) ...
    run(81, 84)                            # ... and a barrier: once a target stamped after 2.0 s is in,
    assert ros.spin_until(lambda: received and Time.from_msg(received[-1].header.stamp).nanoseconds > 2 * 10**9,
                          10.0), processes.dump()       # every earlier one is (one publisher, in order)
    in_second = [m for m in received if 1 * 10**9 < Time.from_msg(m.header.stamp).nanoseconds <= 2 * 10**9]
    assert len(in_second) == pytest.approx(10, abs=1), (len(in_second), len(received), processes.dump())
    assert all(Time.from_msg(m.header.stamp).nanoseconds % 25_000_000 == 0 for m in received)


def test_bad_joint_states_give_no_output_and_the_node_keeps_running(ros, processes):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from sensor_msgs.msg import JointState

    node = start_posture_node(processes, 'left_arm', '-p', 'trigger:=joint_state', '-p', 'joint_state_timeout:=2.0')
    received = ros.collect(JointState, '/left_arm/posture_target', qos=100)
    diagnostics = ros.collect(DiagnosticArray, '/diagnostics')
    pub = joint_state_publisher(ros, 'left_arm')
    bad = bad_joint_states(ros.node)
    for k, (kind, msg) in enumerate(bad.items(), start=1):       # each one seen refused (the node's count)
        pub.publish(msg)
        assert wait_rejected(ros, diagnostics, k), (kind, processes.dump())
    rejected = diagnostics_matching(diagnostics, 'rejected joint state')
    assert len(rejected) >= len(bad) and all(s.level == DiagnosticStatus.WARN for s in rejected)
    for kind, (_, _, joint) in BAD_JOINT_STATES.items():       # the bad joint is named
        assert not joint or any(joint in s.message for s in rejected), kind
    assert node.poll() is None
    good = joint_state(ros.node, PANDA_JOINTS, POSE1_LEFT)
    pub.publish(good)                        # the barrier: once its target is in, any earlier one is
    assert ros.spin_until(lambda: any(m.header.stamp == good.header.stamp for m in received), 5.0)
    assert [m.header.stamp for m in received] == [good.header.stamp]   # nothing from a bad sample
    assert all(math.isfinite(v) for m in received for v in m.position)


def test_stale_joint_state_publishes_nothing(ros, processes):
    from rclpy.duration import Duration
    from sensor_msgs.msg import JointState

    from diagnostic_msgs.msg import DiagnosticArray

    start_posture_node(processes, 'left_arm', '-p', 'trigger:=joint_state')
    received = ros.collect(JointState, '/left_arm/posture_target', qos=100)
    diagnostics = ros.collect(DiagnosticArray, '/diagnostics')
    pub = joint_state_publisher(ros, 'left_arm')
    old = ros.node.get_clock().now() - Duration(seconds=5.0)
    pub.publish(joint_state(ros.node, PANDA_JOINTS, POSE1_LEFT, stamp=old))
    assert ros.spin_until(lambda: diagnostics_matching(diagnostics, 'stale'), 5.0), processes.dump()   # seen
    fresh = joint_state(ros.node, PANDA_JOINTS, POSE1_LEFT)
    pub.publish(fresh)                       # the barrier: its target proves the old one was processed
    assert ros.spin_until(lambda: received, 5.0), processes.dump()
    assert [m.header.stamp for m in received] == [fresh.header.stamp]   # nothing from the stale sample


@pytest.mark.parametrize('args, parameter', [
    (['-p', 'gain:=-1.0'], 'gain'),
    (['-p', 'max_step:=2.0'], 'max_step'),
    (['-p', 'rate_hz:=0.0'], 'rate_hz'),
    (['-p', 'direction:=[0.0,0.0,2.0]'], 'direction'),
    (['-p', 'trigger:=sometimes'], 'trigger'),
    (['-p', 'limit_margin:=0.1', '-p', 'limit_guard:=0.2'], 'limit_guard'),
    (['-p', 'robot:=ur5'], 'robot'),
    (['-p', 'tip_frame:=no_such_frame'], 'tip_frame'),
])
def test_invalid_parameters_exit_2_naming_the_parameter(args, parameter):
    code, out = run_with_parameters('posture_node', *args)
    assert code == 2, out
    assert f"'{parameter}'" in out

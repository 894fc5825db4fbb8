"""capacity_node, started with `ros2 run`: values, rate under sim time, bad input, the CLI."""
import numpy as np
import pytest
from rclpy.time import Time

from rosutil import (BAD_JOINT_STATES, PANDA_JOINTS, READY, bad_joint_states, diagnostic_value, diagnostics_matching,
                     joint_state, stamp_ns, wait_accepted,
                     joint_state_publisher, panda_capacity_oracle, publish_until, run_with_parameters,
                     start_capacity_node, stream_until_answered)

pytestmark = pytest.mark.slow


def _configs():
    rng = np.random.default_rng(7)
    lo = np.array([-2.8, -1.7, -2.8, -3.0, -2.8, 0.0, -2.8])
    hi = np.array([2.8, 1.7, 2.8, -0.1, 2.8, 3.7, 2.8])
    return [READY, np.array([0.3, 0.4, -0.2, -1.6, 0.1, 2.2, 0.0])] + [rng.uniform(lo, hi) for _ in range(3)]


def test_capacity_equals_core_and_lp_for_known_configurations(ros, processes):
    from capacity_msgs.msg import ArmCapacity

    start_capacity_node(processes, 'left_arm')
    received = ros.collect(ArmCapacity, '/left_arm/capacity')
    pub = joint_state_publisher(ros, 'left_arm')
    order = np.random.default_rng(3).permutation(7)
    for k, q in enumerate(_configs()):
        names = PANDA_JOINTS if k % 2 == 0 else [PANDA_JOINTS[i] for i in order]   # shuffled joint order
        values = q if k % 2 == 0 else q[order]
        cap = stream_until_answered(ros, pub, received, names, values)   # 100 Hz until one is answered
        assert cap is not None, processes.dump()
        (f_max, f_min), robot = panda_capacity_oracle(q)
        assert cap.max_force == pytest.approx(f_max, abs=1e-6)
        assert cap.min_force == pytest.approx(f_min, abs=1e-6)
        assert cap.arm == 'left_arm' and cap.header.frame_id == 'left_panda_link0'
        assert (cap.direction.x, cap.direction.y, cap.direction.z) == (0.0, 0.0, 1.0)
        assert cap.limiting_joint in PANDA_JOINTS
        assert 0.0 < cap.compute_time < 0.01
    assert 100.0 < received[0].max_force < 121.0   # ready pose: ~110.5 N (11.26 kg), joint 6 limits


@pytest.mark.parametrize('order', ['joint_state_first', 'clock_first'])
def test_rate_is_exactly_40_hz_under_sim_time_whatever_the_order(ros, processes, order):
    """100 Hz joint states stamped on the sim-time grid (every other tick's sample is stamped at the
    tick's own time), /clock at 200 Hz, each sample before or after the /clock of its time: the timer
    gives exactly one ArmCapacity per 25 ms tick, 40 per second of sim time, counted exactly."""
    from capacity_msgs.msg import ArmCapacity
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    start_capacity_node(processes, 'left_arm', '-p', 'use_sim_time:=true')
    received = ros.collect(ArmCapacity, '/left_arm/capacity', qos=1000)
    clock_pub = ros.node.create_publisher(Clock, '/clock', 10)
    js_pub = ros.node.create_publisher(JointState, '/left_arm/joint_states', 10)
    ros.wait_for_subscribers(clock_pub)
    ros.wait_for_subscribers(js_pub)
    step_ns = 5_000_000                   # /clock every 5 ms of sim time, a joint state every 10 ms
    counts = {}

    def run(first, last):
        for k in range(first, last + 1):
            t = Time(nanoseconds=k * step_ns)
            sample = joint_state(ros.node, PANDA_JOINTS, READY, stamp=t) if k % 2 == 0 else None
            if sample is not None and order == 'joint_state_first':
                js_pub.publish(sample)
            clock_pub.publish(Clock(clock=t.to_msg()))
            if sample is not None and order == 'clock_first':
                ros.spin_for(0.002)       # the tick of t (if any) runs before its own sample arrives
                js_pub.publish(sample)
            ros.spin_for(0.003)

    def answered(last_tick_ms):
        """Wait for the message of the tick at ``last_tick_ms`` (its stamp is the tick's own sample or, when
        the sample comes after the /clock, the one 10 ms before): sim time then stands still, and one
        publisher's messages arrive in order, so every message of earlier ticks (re-issues too) is in."""
        return ros.spin_until(lambda: received and stamp_ns(received[-1]) >= (last_tick_ms - 10) * 1_000_000, 10.0)

    run(0, 200)                           # sim time 0 .. 1.0 s: warm-up (discovery may cost the first ticks)
    assert answered(1000), processes.dump()
    run(201, 400)                         # 1.0 .. 2.0 s: ticks at 1025, 1050, ..., 2000 ms
    assert answered(2000), processes.dump()
    run(401, 600)                         # 2.0 .. 3.0 s
    run(601, 610)                         # the barrier: the tick at 3050 ms, after every tick counted
    assert answered(3050), processes.dump()
    for window in (2.0, 3.0):             # the messages stamped in (window - 1 s, window]: a re-issue counts
        counts[window] = sum((window - 1.0) * 1e9 < stamp_ns(m) <= window * 1e9 for m in received)
    assert counts == {2.0: 40, 3.0: 40}, (counts, processes.dump())
    stamps = [Time.from_msg(m.header.stamp).nanoseconds for m in received]
    assert len(set(stamps)) == len(stamps)          # never a second capacity from the same sample
    assert all(b > a for a, b in zip(stamps, stamps[1:]))


def test_bad_joint_states_are_rejected_and_the_node_survives(ros, processes):
    from capacity_msgs.msg import ArmCapacity
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    node = start_capacity_node(processes, 'left_arm')
    received = ros.collect(ArmCapacity, '/left_arm/capacity')
    diagnostics = ros.collect(DiagnosticArray, '/diagnostics')
    pub = joint_state_publisher(ros, 'left_arm')
    # the probe's /diagnostics reader matched before the first rejection: its report is not repeated once the
    # node's status moves on (a fresh-clone run under load missed it), while 'no joint state' repeats every 1 s
    assert ros.spin_until(lambda: diagnostics_matching(diagnostics, 'no joint state'), 10.0), processes.dump()
    bad = bad_joint_states(ros.node)
    for k, (kind, msg) in enumerate(bad.items(), start=1):       # each one is seen refused (counted) ...
        pub.publish(msg)
        assert ros.spin_until(lambda: any(diagnostic_value(s, 'rejected_samples') == str(k)
                                          for s in diagnostics_matching(diagnostics, 'rejected joint state')),
                              5.0), (kind, processes.dump())
    rejected = diagnostics_matching(diagnostics, 'rejected joint state')
    assert len(rejected) >= len(bad) and all(s.level == DiagnosticStatus.WARN for s in rejected), \
        [s.message for a in diagnostics for s in a.status]
    for kind, (_, _, joint) in BAD_JOINT_STATES.items():       # the bad joint is named
        assert not joint or any(joint in s.message for s in rejected), kind
    assert node.poll() is None
    good = joint_state(ros.node, PANDA_JOINTS, READY)
    pub.publish(good)             # ... and the barrier: the good sample after them is answered
    assert ros.spin_until(lambda: any(m.header.stamp == good.header.stamp for m in received), 5.0)
    assert {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in received} == \
        {good.header.stamp.sec * 10**9 + good.header.stamp.nanosec}   # nothing from a bad sample, ever


def test_no_or_stale_joint_state_publishes_nothing_and_warns(ros, processes):
    from capacity_msgs.msg import ArmCapacity
    from diagnostic_msgs.msg import DiagnosticArray

    start_capacity_node(processes, 'left_arm')
    received = ros.collect(ArmCapacity, '/left_arm/capacity')
    diagnostics = ros.collect(DiagnosticArray, '/diagnostics')
    assert ros.spin_until(lambda: diagnostics_matching(diagnostics, 'no joint state'), 10.0)
    pub = joint_state_publisher(ros, 'left_arm')
    # fresh samples until one is answered (the probe sees the node's reader before the reader has matched the
    # probe's writer: a single sample can be lost), then none
    sent = []

    def publish():
        sent.append(joint_state(ros.node, PANDA_JOINTS, READY))
        pub.publish(sent[-1])
    assert publish_until(ros, publish, lambda: received or None, 5.0), processes.dump()
    # Each tick that finds the sample older than joint_state_timeout (0.1 s) says so on /diagnostics (the
    # age changes the message), with the node's own count of capacities published: 8 stale ticks later
    # the count must not have moved.
    assert ros.spin_until(lambda: len(diagnostics_matching(diagnostics, 'stale')) >= 9, 5.0), processes.dump()
    first, later = diagnostics_matching(diagnostics, 'stale')[0:9:8]
    published = int(diagnostic_value(first, 'published'))
    assert published >= 1 and diagnostic_value(later, 'published') == str(published)
    assert ros.spin_until(lambda: len(received) >= published, 5.0)
    assert len(received) == published and {stamp_ns(m) for m in received} <= {stamp_ns(m) for m in sent}


def test_topic_echo_once_prints_the_capacity(ros, processes):
    start_capacity_node(processes, 'left_arm')
    pub = joint_state_publisher(ros, 'left_arm')
    ros.node.create_timer(0.01, lambda: pub.publish(joint_state(ros.node, PANDA_JOINTS, READY)))
    echo = processes.start('ros2', 'topic', 'echo', '/left_arm/capacity', '--once', name='echo')
    assert ros.spin_until(lambda: echo.poll() is not None, 30.0), processes.dump()
    out = processes.output(echo)
    assert echo.returncode == 0 and 'arm: left_arm' in out and 'max_force: ' in out, out
    (f_max, _), _ = panda_capacity_oracle(READY)
    printed = float(out.split('max_force: ')[1].split()[0])
    assert printed == pytest.approx(f_max, abs=1e-6)


@pytest.mark.parametrize('args, parameter', [
    (['-p', 'robot:=atlas'], 'robot'),
    (['-p', 'tip_frame:=no_such_frame'], 'tip_frame'),
    (['-p', 'tau_min:=[1.0,1.0,1.0,1.0,1.0,1.0,1.0]', '-p', 'tau_max:=[0.0,0.0,0.0,0.0,0.0,0.0,0.0]'], 'tau_min'),
    (['-p', 'direction:=[0.0,0.0,2.0]'], 'direction'),
])
def test_invalid_parameters_exit_nonzero_naming_the_parameter(args, parameter):
    code, out = run_with_parameters('capacity_node', *args)
    assert code == 2, out
    assert f"'{parameter}'" in out


def test_joint_state_trigger_publishes_one_capacity_per_sample(ros, processes):
    from capacity_msgs.msg import ArmCapacity

    start_capacity_node(processes, 'left_arm', '-p', 'trigger:=joint_state')
    received = ros.collect(ArmCapacity, '/left_arm/capacity', qos=100)
    pub = joint_state_publisher(ros, 'left_arm')
    warm_up = []                        # until one is answered: the capacity stream reaches the probe

    def answered(stamp):
        return any(m.header.stamp == stamp for m in received) or None

    def publish_warm_up():
        warm_up.append(joint_state(ros.node, PANDA_JOINTS, READY))
        pub.publish(warm_up[-1])

    assert publish_until(ros, publish_warm_up, lambda: any(answered(m.header.stamp) for m in warm_up) or None,
                         period=0.2), processes.dump()
    sent = []
    for q in _configs():
        msg = joint_state(ros.node, PANDA_JOINTS, q)
        sent.append((msg.header.stamp, q))
        pub.publish(msg)
        assert ros.spin_until(lambda: answered(msg.header.stamp), 5.0), processes.dump()
    # A timer would publish the last sample again without a new one; nothing the node says tells that no
    # timer exists, so give one 6 periods of the default 40 Hz, then a barrier sample: once it is
    # answered, whatever the node published before it is in.
    ros.spin_for(0.15)
    barrier = joint_state(ros.node, PANDA_JOINTS, READY)
    pub.publish(barrier)
    assert ros.spin_until(lambda: answered(barrier.header.stamp), 5.0), processes.dump()
    warm_stamps = [m.header.stamp for m in warm_up]
    assert [m.header.stamp for m in received if m.header.stamp not in warm_stamps] == \
        [stamp for stamp, _ in sent] + [barrier.header.stamp]
    received = [m for m in received if m.header.stamp not in warm_stamps]
    for m, (_, q) in zip(received, sent):
        (f_max, _), _ = panda_capacity_oracle(q)
        assert m.max_force == pytest.approx(f_max, abs=1e-6)


def test_sample_of_a_ticks_own_time_arriving_late_is_used_by_the_next_tick_only(ros, processes):
    """joint_states(t) after /clock(t) (no order between topics): the tick of t has already used the
    previous sample; no second capacity for t, the next tick uses the late sample."""
    from capacity_msgs.msg import ArmCapacity
    from diagnostic_msgs.msg import DiagnosticArray
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    start_capacity_node(processes, 'left_arm', '-p', 'use_sim_time:=true')
    received = ros.collect(ArmCapacity, '/left_arm/capacity', qos=100)
    diagnostics = ros.collect(DiagnosticArray, '/diagnostics')
    clock_pub = ros.node.create_publisher(Clock, '/clock', 10)
    js_pub = ros.node.create_publisher(JointState, '/left_arm/joint_states', 10)
    ros.wait_for_subscribers(clock_pub)
    ros.wait_for_subscribers(js_pub)
    q_late = np.array([0.3, 0.4, -0.2, -1.6, 0.1, 2.2, 0.0])
    for k in range(1, 9):                     # 0.2 s of ticks with the ready pose, in order
        t = Time(nanoseconds=k * 25_000_000)
        js_pub.publish(joint_state(ros.node, PANDA_JOINTS, READY, stamp=t))
        ros.spin_for(0.02)
        clock_pub.publish(Clock(clock=t.to_msg()))
        ros.spin_for(0.05)
    assert ros.spin_until(lambda: received and received[-1].header.stamp == t.to_msg(), 5.0), processes.dump()
    n = len(received)                         # (discovery may have cost the first ticks)
    late = Time(nanoseconds=9 * 25_000_000)
    clock_pub.publish(Clock(clock=late.to_msg()))          # the tick of 0.225 s runs first ...
    previous = Time(nanoseconds=8 * 25_000_000).to_msg()   # ... on the 0.2 s sample
    assert ros.spin_until(lambda: len(received) == n + 1, 5.0), processes.dump()
    assert received[-1].header.stamp == previous
    js_pub.publish(joint_state(ros.node, PANDA_JOINTS, q_late, stamp=late))   # ... then its sample
    # In timer mode nothing is published for an accepted sample but the node's own counter.
    assert wait_accepted(ros, diagnostics, 'capacity', 9), processes.dump()
    clock_pub.publish(Clock(clock=Time(nanoseconds=10 * 25_000_000).to_msg()))
    assert ros.spin_until(lambda: len(received) >= n + 2 and received[-1].header.stamp == late.to_msg(), 5.0), \
        processes.dump()
    (f_max, _), _ = panda_capacity_oracle(q_late)
    assert received[-1].max_force == pytest.approx(f_max, abs=1e-6)
    barrier = Time(nanoseconds=10 * 25_000_000 + 10_000_000).to_msg()   # a sample of 0.26 s, its own stamp
    js_pub.publish(joint_state(ros.node, PANDA_JOINTS, READY, stamp=Time.from_msg(barrier)))
    assert wait_accepted(ros, diagnostics, 'capacity', 10), processes.dump()
    clock_pub.publish(Clock(clock=Time(nanoseconds=11 * 25_000_000).to_msg()))   # the barrier tick
    assert ros.spin_until(lambda: received[-1].header.stamp == barrier, 5.0), processes.dump()
    # exactly one capacity per tick, in order: no re-issue of 0.225 s, the next tick on the late sample
    assert [m.header.stamp for m in received[n:]] == [previous, late.to_msg(), barrier]

"""Recording, reading, replaying and plotting bags, with messages published by the test itself."""
import subprocess

import numpy as np
import pytest
from rclpy.time import Time

from capacity_testing import REPO

pytestmark = pytest.mark.slow
ARMS = ('left_arm', 'right_arm')
JOINTS = [f'panda_joint{i}' for i in range(1, 8)]


def _publish_synthetic_run(ros, steps=80):
    """A 2 s 'run' at 40 Hz: clock, load shares, commanded torques, poses and one reflex."""
    from capacity_msgs.msg import LoadShare, ReflexEvent
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    # Every publisher keeps the whole run (reliable, depth >= steps) and the run ends once the recorder has
    # acknowledged all of it: a recorder starved of CPU for a while (3 test shards on 2 cores) is resent what it
    # missed (with writers keeping 10, the first 23 of 80 load shares were once missing from the bag).
    depth = steps + 10
    pubs = {
        'clock': ros.node.create_publisher(Clock, '/clock', depth),
        'share': ros.node.create_publisher(LoadShare, '/load_share', depth),
        'pose': ros.node.create_publisher(PoseStamped, '/object/pose', depth),
        'target': ros.node.create_publisher(PoseStamped, '/object/target_pose', depth),
        'reflex': ros.node.create_publisher(ReflexEvent, '/right_arm/reflex',
                                            QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)),
    }
    cmd = {arm: ros.node.create_publisher(JointState, f'/{arm}/commanded_torque', depth) for arm in ARMS}
    for pub in list(pubs.values()) + list(cmd.values()):
        ros.wait_for_subscribers(pub)
    sent = []
    for k in range(1, steps + 1):
        t = Time(nanoseconds=k * 25_000_000)
        stamp = t.to_msg()
        pubs['clock'].publish(Clock(clock=stamp))
        f_left = 40.0 + 30.0 * np.sin(k / 10.0)
        share = LoadShare(strategy='adaptive', arms=list(ARMS), demand=117.72, feasible=True, stale=False)
        share.header.stamp = stamp
        share.capacities = [f_left, 100.0]
        share.shares = [f_left / (f_left + 100.0), 100.0 / (f_left + 100.0)]
        share.setpoints = [s * 117.72 for s in share.shares]
        share.total_capacity = f_left + 100.0
        pubs['share'].publish(share)
        sent.append(share)
        for arm, scale in zip(ARMS, (0.5, 0.9)):
            js = JointState(name=JOINTS, effort=[scale * 87.0 * np.sin(k / 7.0)] * 4 + [scale * 12.0] * 3)
            js.header.stamp = stamp
            cmd[arm].publish(js)
        for pub, z in ((pubs['pose'], 0.30 + 0.001 * k / steps), (pubs['target'], 0.30)):
            pose = PoseStamped()
            pose.header.stamp = stamp
            pose.pose.position.z = z
            pub.publish(pose)
        if k == steps // 2:
            event = ReflexEvent(arm='right_arm', joint='panda_joint6', demanded=12.7, limit=12.0)
            event.header.stamp = stamp
            pubs['reflex'].publish(event)
        ros.spin_for(0.01)
    from rclpy.duration import Duration

    for pub in list(pubs.values()) + list(cmd.values()):
        assert pub.wait_for_all_acked(Duration(seconds=15.0)), f'{pub.topic_name}: not all acknowledged'
    ros.spin_for(0.5)
    return sent


def test_record_read_summarize_plot_and_replay(ros, processes, tmp_path):
    from capacity_msgs.msg import LoadShare

    from capacity_bringup.analysis import load_run, summarize
    from capacity_bringup.plot import plot_run

    bag = tmp_path / 'bag'
    recorder = processes.ros2_run('capacity_bringup', 'bag_recorder', '-p', f'output:={bag}',
                                  '-p', 'use_sim_time:=true')
    sent = _publish_synthetic_run(ros)
    assert processes.stop(recorder) == 0, processes.output(recorder)
    assert (bag / 'metadata.yaml').is_file()

    run = load_run(bag)
    assert run.arms == list(ARMS) and run.strategy == 'adaptive'
    assert len(run.share_t) == len(sent)
    np.testing.assert_allclose(run.capacities, [list(m.capacities) for m in sent])
    np.testing.assert_allclose(run.share_t, np.arange(1, len(sent) + 1) * 0.025)
    assert run.reflexes == [{'time': 1.0, 'arm': 'right_arm', 'joint': 'panda_joint6',
                             'demanded': 12.7, 'limit': 12.0, 'reason': 'torque_limit'}]
    limits = dict(zip(JOINTS, [87.0] * 4 + [12.0] * 3))
    summary = summarize(run, limits)
    assert summary['success'] is False                         # a reflex happened
    assert summary['peak_torque_ratio']['right_arm']['panda_joint5'] == pytest.approx(0.9)
    assert summary['peak_torque_ratio']['left_arm']['panda_joint1'] == pytest.approx(
        0.5 * max(abs(np.sin(np.arange(1, 81) / 7.0))))
    expected_margin = min(min(c - s for c, s in zip(m.capacities, m.setpoints)) for m in sent)
    assert summary['min_capacity_margin'] == pytest.approx(expected_margin)
    assert summary['max_object_error'] == pytest.approx(0.001)
    assert summary['duration'] == pytest.approx(2.0)

    png = plot_run(run, tmp_path / 'fig.png')
    assert png.stat().st_size > 20_000
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'

    # Replay: the recorded load shares come back on their topic, unchanged and in order.
    received = ros.collect(LoadShare, '/load_share')
    # start_delay: the wall time replay gives subscribers to match before its first message (its default 1 s was
    # too short once on a loaded machine: the probe got the shares only from the middle on)
    replay = processes.start('ros2', 'run', 'capacity_bringup', 'replay', str(bag), '--ros-args', '-p', 'rate:=4.0',
                             '-p', 'start_delay:=3.0', name='replay_bag')
    assert ros.spin_until(lambda: replay.poll() is not None and len(received) >= len(sent), 30.0), \
        processes.output(replay)
    assert replay.returncode == 0, processes.output(replay)
    assert [list(m.capacities) for m in received] == [list(m.capacities) for m in sent]


def test_plot_run_command_line(tmp_path):
    result = subprocess.run(['ros2', 'run', 'capacity_bringup', 'plot_run', str(tmp_path / 'missing')],
                            capture_output=True, text=True, timeout=60, cwd=REPO)
    assert result.returncode != 0

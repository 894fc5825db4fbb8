"""The workspace's Fast DDS profile (config/fastdds_localhost.xml, loaded by capacity_ws/setup.bash): a reliable
writer learns within a fraction of a second that another process has its first sample. With Fast DDS's default
3 s heartbeat that took up to 3 s, and the lockstep simulation's wait for its first joint states to be acknowledged
held the experiment's brake release 2.9-3.0 s (each run_experiment 16.6 s instead of 10.7 s)."""
import os
import subprocess
import sys
import time

from capacity_testing import REPO

READER = r'''
import rclpy, sys
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int32
rclpy.init()
node = Node('ack_probe_reader')
qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
node.create_subscription(Int32, 'ack_probe', lambda m: None, qos)
print('ready', flush=True)
try:
    rclpy.spin(node)
except Exception:
    pass
'''


def test_a_first_sample_is_acknowledged_by_another_process_within_half_a_second():
    import rclpy
    from rclpy.duration import Duration
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Int32

    assert os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(REPO / 'config' / 'fastdds_localhost.xml')
    reader = subprocess.Popen([sys.executable, '-c', READER], stdout=subprocess.PIPE, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        assert reader.stdout.readline().strip() == 'ready'
        node = Node('ack_probe_writer', context=ctx)
        pub = node.create_publisher(Int32, 'ack_probe', QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        deadline = time.monotonic() + 20.0
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert pub.get_subscription_count() == 1
        times = []
        for k in range(3):
            pub.publish(Int32(data=k))
            t0 = time.monotonic()
            assert pub.wait_for_all_acked(Duration(seconds=10.0))
            times.append(time.monotonic() - t0)
            time.sleep(0.05)
        assert max(times) < 0.5, times
        node.destroy_node()
    finally:
        reader.terminate()
        reader.wait(10)
        rclpy.try_shutdown(context=ctx)

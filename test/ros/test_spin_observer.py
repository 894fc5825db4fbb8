"""node_runtime.spin's observer batching (``wake_period``) and the bag recorder's log times: an observer woken at
most once per period still takes every message, in order; a message that starts with a stamp is logged at it."""
import math
import threading
import time

import pytest

from node_runtime.spin import spin_lean


def _wake_ups(taken):
    """How many of the spin's wake-ups took messages, from ``len(got)`` as each ``until()`` check saw it (the spin
    checks once per wake-up): counted, not guessed from the callbacks' time gaps, which a loaded machine stretches
    inside one batch."""
    return sum(1 for a, b in zip([0] + taken, taken) if b > a)


@pytest.mark.parametrize('wake_period', [0.05, 0.0])
def test_an_observer_takes_every_message_in_batches(context, wake_period):
    """60 messages, one every 5 ms: with a 50 ms wake period they arrive in batches, at most one wake-up per period
    of the sending plus one at each end (measured, idle: 0.32 s, 8 wake-ups taking 1, 9, 10, 9, 9, 10, 10, 2), none
    lost, in order; without one the node wakes for every message (60)."""
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Int32

    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    node, sender = Node('observer_probe', context=context), Node('sender_probe', context=context)
    got = []
    node.create_subscription(Int32, 'observed', lambda m: got.append((m.data, time.monotonic())), qos)
    pub = sender.create_publisher(Int32, 'observed', qos)
    deadline = time.monotonic() + 10.0
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.01)

    span = []

    def send():
        time.sleep(0.1)
        span.append(time.monotonic())
        for k in range(60):
            pub.publish(Int32(data=k))
            time.sleep(0.005)
        span.append(time.monotonic())

    thread = threading.Thread(target=send)
    thread.start()
    taken = []

    def until():
        taken.append(len(got))
        return len(got) >= 60 or time.monotonic() > deadline + 5.0

    spin_lean(node, until=until, wake_period=wake_period)
    thread.join()
    assert [k for k, _ in got] == list(range(60))
    wake_ups = _wake_ups(taken)
    if wake_period > 0.0:
        assert wake_ups <= math.ceil((span[1] - span[0]) / wake_period) + 2, (wake_ups, span[1] - span[0])
    else:
        assert wake_ups >= 20, wake_ups
    node.destroy_node()
    sender.destroy_node()


def test_the_stamp_a_cdr_message_starts_with():
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from tf2_msgs.msg import TFMessage
    from visualization_msgs.msg import MarkerArray

    from capacity_bringup.bag_recorder import _starts_with_stamp, cdr_stamp_ns
    from capacity_msgs.msg import LoadShare

    stamp = Time(sec=12, nanosec=345_678_901)
    for cls in (JointState, WrenchStamped, LoadShare):
        msg = cls()
        msg.header.stamp = stamp
        msg.header.frame_id = 'world'
        assert _starts_with_stamp(cls) and cdr_stamp_ns(serialize_message(msg)) == 12_345_678_901, cls
    assert _starts_with_stamp(Clock) and cdr_stamp_ns(serialize_message(Clock(clock=stamp))) == 12_345_678_901
    assert not _starts_with_stamp(TFMessage) and not _starts_with_stamp(MarkerArray)
    assert cdr_stamp_ns(b'\x00\x01\x00\x00') is None
    assert cdr_stamp_ns(serialize_message(Clock())) == 0     # a simulation's first /clock: a stamp like any

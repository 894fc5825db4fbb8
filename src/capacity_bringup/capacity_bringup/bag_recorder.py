"""bag_recorder: records every topic of a dual-arm run into a rosbag2 bag (MCAP), like `ros2 bag record`.

ros2 bag is not installable from PyPI, so the experiment records with this node. Subscriptions are
raw (the CDR bytes go straight into the bag) and reliable with a deep history, so nothing is lost
while the simulation runs faster than real time; the node wakes at most every ``wake_period`` (an observer off
the lockstep path, :func:`node_runtime.spin.spin_observer`). Timestamps: a message that starts with a header
(and ``/clock``) is logged at its own stamp, the time of its data (what ``replay`` paces by); any other at the node
clock when taken (sim time under ``use_sim_time``), never before the previous one. Started in a cell's
namespace (``-r __ns:=/cell_b``) it records that cell's topics
(``/cell_b/load_share`` ...), ``/clock`` and ``/diagnostics``. The bag is closed (metadata written) on shutdown, Ctrl-C
or SIGTERM (exit 0)::

    ros2 run capacity_bringup bag_recorder --ros-args -p output:=results/run1 -p use_sim_time:=true
"""
import struct

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from node_runtime.params import ParameterError, declare_parameters, warn_unknown_parameters
from node_runtime.compose import Component
from node_runtime.runtime import run_node
from node_runtime.spin import spin_observer, wake_period_parameter
from capacity_bringup.bag import TRANSIENT_LOCAL_TOPICS, BagWriter, experiment_topics, message_class

# A stamp this far from the recorder's clock is another clock's (the recorder's clock lags the data by its wake
# period times the real-time factor: ~0.1 s at 10x; wall vs sim time differ by decades).
STAMP_TOLERANCE_NS = 10 * 1_000_000_000
RECORD_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

PARAMETERS = {
    'output': ('', 'Directory of the new bag (must not exist)'),
    'arms': (['left_arm', 'right_arm'], 'Arm namespaces whose topics are recorded'),
    'record_markers': (False, 'Also record the force polytope markers (/<arm>/force_polytope, /pair/force_polytope)'),
    **wake_period_parameter(0.01),
}


class BagRecorder(Node):
    """Writes each received message of the experiment's topics into the bag."""

    def __init__(self, **kwargs):
        super().__init__('bag_recorder', **kwargs)
        p = declare_parameters(self, PARAMETERS, read_only=True)
        if not p['output']:
            raise ParameterError("parameter 'output' (bag directory) is required")
        # the cell of the recorder's namespace (/clock and /diagnostics are global): the nodes' relative names
        topics = experiment_topics(p['arms'], markers=p['record_markers'], namespace=self.get_namespace())
        try:
            self.bag = BagWriter(p['output'], topics)
        except Exception as err:   # rosbags raises its own errors (e.g. the path exists)
            raise ParameterError(f"parameter 'output': cannot create bag {p['output']}: {err}") from err
        self.last_stamp = 0
        for topic, msg_type in topics:
            qos = LATCHED_QOS if topic.rsplit('/', 1)[-1] in TRANSIENT_LOCAL_TOPICS else RECORD_QOS
            cls = message_class(msg_type)
            on_message = self.on_stamped if _starts_with_stamp(cls) else self.on_message
            self.create_subscription(cls, topic, lambda data, topic=topic, f=on_message: f(topic, data), qos,
                                     raw=True)
        self.get_logger().info(f"recording {len(topics)} topics into {p['output']}")
        warn_unknown_parameters(self)

    def on_message(self, topic, data):
        # Monotonic timestamps even before the first /clock arrives (sim time 0).
        self.last_stamp = max(self.last_stamp, self.get_clock().now().nanoseconds)
        self.bag.write(topic, self.last_stamp, data)

    def on_stamped(self, topic, data):
        """A message whose CDR starts with a builtin_interfaces/Time (its header's stamp, /clock's clock): logged at
        that stamp (0 too: a simulation's first), unless it is from another clock than the recorder's
        (STAMP_TOLERANCE away: a node on wall time in a sim-time recording would stretch the bag over decades, an
        unset stamp in a wall-time one), then at the node clock."""
        stamp = cdr_stamp_ns(data)
        now = self.get_clock().now().nanoseconds
        if stamp is None or abs(stamp - now) > STAMP_TOLERANCE_NS:
            self.on_message(topic, data)
        else:
            self.bag.write(topic, stamp, data)

    def close(self):
        """Finalise the bag (metadata.yaml); run_node calls it on every exit, Ctrl-C and SIGTERM too."""
        self.bag.close()
        self.get_logger().info(f'wrote {self.bag.count} messages to {self.bag.path}')


def _starts_with_stamp(cls):
    """Whether ``cls``'s first field is a std_msgs/Header or a builtin_interfaces/Time."""
    fields = list(cls.get_fields_and_field_types().values())
    return bool(fields) and fields[0] in ('std_msgs/Header', 'builtin_interfaces/Time')


def cdr_stamp_ns(data):
    """ns of the builtin_interfaces/Time a CDR message starts with (int32 sec, uint32 nanosec after the 4-byte
    encapsulation header, whose second byte says the byte order); None if too short."""
    if len(data) < 12:
        return None
    sec, nanosec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
    return sec * 1_000_000_000 + nanosec


COMPONENT = Component(BagRecorder, cleanup=BagRecorder.close)   # composable: node_runtime.compose


def main(args=None):
    # the lean spinner: rclpy's executor rebuilt a wait set of all 25 subscriptions (and their event handlers)
    # for every message, ~1 ms of CPU each: 18 s of a 20 s run's ~15k messages (cProfile, CAPACITY_PROFILE_DIR)
    run_node(BagRecorder, 'bag_recorder', args, spin=spin_observer, cleanup=BagRecorder.close)


if __name__ == '__main__':
    main()

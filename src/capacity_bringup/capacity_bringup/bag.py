"""rosbag2 bags of an experiment run, written and read with `rosbags` (no ROS bag tooling needed).

Bags are rosbag2 version 9 with MCAP storage (Jazzy's default), so a real `ros2 bag info/play`
reads them. Messages are stored as the raw CDR bytes received from rclpy; reading deserializes them
with the installed rclpy message classes.
"""
import importlib
from pathlib import Path

from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

__all__ = ['experiment_topics', 'message_class', 'BagWriter', 'read_bag', 'read_messages']

# Topics of a run, per arm and shared. QoS durability that differs from volatile is noted.
PER_ARM_TOPICS = (
    ('joint_states', 'sensor_msgs/msg/JointState'),
    ('capacity', 'capacity_msgs/msg/ArmCapacity'),
    ('force_setpoint', 'geometry_msgs/msg/WrenchStamped'),
    ('commanded_torque', 'sensor_msgs/msg/JointState'),
    ('tracking_error', 'geometry_msgs/msg/Vector3Stamped'),
    ('reflex', 'capacity_msgs/msg/ReflexEvent'),
    ('grasp_state', 'capacity_msgs/msg/GraspState'),
    ('robot_description', 'std_msgs/msg/String'),
)
SHARED_TOPICS = (
    ('/clock', 'rosgraph_msgs/msg/Clock'),
    ('/load_share', 'capacity_msgs/msg/LoadShare'),
    ('/object/pose', 'geometry_msgs/msg/PoseStamped'),
    ('/object/target_pose', 'geometry_msgs/msg/PoseStamped'),
    ('/object/operator_wrench', 'geometry_msgs/msg/WrenchStamped'),
    ('/object/mass_estimate', 'capacity_msgs/msg/MassEstimate'),
    ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray'),
    ('/tf', 'tf2_msgs/msg/TFMessage'),
    ('/tf_static', 'tf2_msgs/msg/TFMessage'),
)
TRANSIENT_LOCAL_TOPICS = ('reflex', 'mass_estimate', 'tf_static', 'robot_description')
# The markers (visualization_msgs/MarkerArray), recorded with ``markers=True``: per arm from
# `polytope_markers` (in the arm's namespace), the pair's from `pair_polytope_markers`.
PER_ARM_MARKER_TOPICS = (('force_polytope', 'visualization_msgs/msg/MarkerArray'),)
SHARED_MARKER_TOPICS = (('/pair/force_polytope', 'visualization_msgs/msg/MarkerArray'),)


#: Global by convention whatever the cell's namespace: the others are relative to it.
GLOBAL_TOPICS = ('/clock', '/diagnostics', '/tf', '/tf_static')


def experiment_topics(arms, markers=False, namespace='/'):
    """[(topic, type)] of every topic recorded in a run of the given arms; ``markers``: also the force
    polytope markers (``/<arm>/force_polytope``, ``/pair/force_polytope``), for Foxglove / RViz.
    ``namespace``: the cell's (e.g. ``/cell_b``): every topic but :data:`GLOBAL_TOPICS` lives in it,
    as the nodes' relative names resolve there (the default ``/``: the root namespace's names)."""
    prefix = '/' + namespace.strip('/') if namespace.strip('/') else ''
    per_arm = PER_ARM_TOPICS + (PER_ARM_MARKER_TOPICS if markers else ())
    topics = list(SHARED_TOPICS) + (list(SHARED_MARKER_TOPICS) if markers else [])
    for arm in arms:
        topics += [(f'/{arm}/{name}', msg_type) for name, msg_type in per_arm]
    return [(topic if topic in GLOBAL_TOPICS else prefix + topic, msg_type) for topic, msg_type in topics]


def message_class(msg_type):
    """'pkg/msg/Name' -> the rclpy message class."""
    package, kind, name = msg_type.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def _typestore():
    """Jazzy's types plus this project's messages (read from the installed .msg files)."""
    from ament_index_python.packages import get_package_share_directory

    store = get_typestore(Stores.ROS2_JAZZY)
    msg_dir = Path(get_package_share_directory('capacity_msgs')) / 'msg'
    types = {}
    for path in sorted(msg_dir.glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(), f'capacity_msgs/msg/{path.stem}'))
    store.register(types)
    return store


def offered_qos(topic):
    """The QoS the run's publishers offer on ``topic`` (reliable, keep last 10; /<arm>/reflex transient
    local), as rosbag2 records it: a real ``ros2 bag play`` then re-offers a latched reflex as latched."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    latched = topic.rsplit('/', 1)[-1] in TRANSIENT_LOCAL_TOPICS
    default = QosTime(0, 0)      # rosbag2's "default" (unbounded) deadline, lifespan and lease
    return Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE,
               QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
               default, default, QosLiveliness.AUTOMATIC, default, False)


class BagWriter:
    """Writes raw CDR messages of known topics into a new bag directory (the metadata names the
    offered QoS of every topic and the ROS distribution, jazzy)."""

    def __init__(self, path, topics):
        self.path = Path(path)
        self.writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        store = _typestore()
        self.connections = {topic: self.writer.add_connection(topic, msg_type, typestore=store,
                                                              offered_qos_profiles=[offered_qos(topic)])
                            for topic, msg_type in topics}
        self.count = 0

    def write(self, topic, timestamp_ns, data):
        self.writer.write(self.connections[topic], int(timestamp_ns), bytes(data))
        self.count += 1

    def close(self):
        self.writer.close()
        meta = self.path / 'metadata.yaml'      # rosbags names itself; the bag is a Jazzy one
        text = meta.read_text()
        if 'ros_distro: rosbags' in text:
            meta.write_text(text.replace('ros_distro: rosbags', 'ros_distro: jazzy'))


def read_messages(path, topics=None):
    """Yield (topic, timestamp_ns, message) of a bag, in time order; ``topics`` filters: a collection of topic
    names or a predicate ``topics(name) -> bool`` (messages of other topics are not deserialised)."""
    from rclpy.serialization import deserialize_message

    keep = (lambda t: True) if topics is None else topics if callable(topics) else set(topics).__contains__
    with Reader(Path(path)) as reader:
        connections = [c for c in reader.connections if keep(c.topic)]
        classes = {c.id: message_class(c.msgtype) for c in connections}
        for connection, timestamp, data in reader.messages(connections=connections):
            yield connection.topic, timestamp, deserialize_message(data, classes[connection.id])


def read_bag(path, topics=None):
    """{topic: [(timestamp_ns, message), ...]} of a bag; ``topics`` as :func:`read_messages`'."""
    out = {}
    for topic, timestamp, msg in read_messages(path, topics):
        out.setdefault(topic, []).append((timestamp, msg))
    return out

"""Shared helpers of the fallback ``ros2`` CLI: the graph node, message types, errors."""
import importlib
import os
import signal
import sys
import threading
import time

# Discovery (config/fastdds_localhost.xml): a new participant (this command) finds each running one, then its
# endpoints, then its nodes' names (ros_discovery_info), over 0.15 s to ~1.5 s, in steps, on this machine idle or
# loaded (5 running nodes, 25 calls idle: all found by 0.15 s in 8, the last at 1.47 s; the gaps between finds reach
# 1.0 s). A list verb therefore spins DISCOVERY_WAIT_S, as the real tool without its daemon spins --spin-time:
# ending once the graph had been still for 0.5 s listed all 5 nodes in 20 of those 25 calls, for 0.7 s in 24, and
# then saved nothing. A verb that names a node or topic ends once it is found (FIND_WAIT_S at most).
DISCOVERY_WAIT_S = 1.5
# ... and under load that is not enough (a CI run, 3 test shards on 2 cores: a node's name was still missing after
# 1.5 s): a list verb goes on spinning while the graph still changes, until it has been still for DISCOVERY_STILL_S,
# at most DISCOVERY_EXTRA_S more; on a graph that stopped changing before its end it ends at DISCOVERY_WAIT_S.
DISCOVERY_STILL_S = 0.5
DISCOVERY_EXTRA_S = 2.0
FIND_WAIT_S = 3.0       # a verb that names a node or service waits this long for it, and ends when it is there
CLOSE_LIMIT_S = 10.0    # the graph node's teardown (destroy, rclpy shutdown) may take this long, then the CLI exits


class CliError(Exception):
    """A user error: main() prints its message as one line on stderr and exits with ``code``."""

    def __init__(self, message, code=1):
        super().__init__(message)
        self.code = code


def fail(message):
    print(message, file=sys.stderr)
    return 1


def interrupts():
    """Ctrl-C in Jazzy's rclpy raises ExternalShutdownException as well as KeyboardInterrupt."""
    from rclpy.executors import ExternalShutdownException

    return (KeyboardInterrupt, ExternalShutdownException)


def ros_environment():
    """``os.environ`` with the ROS wheels' library path, as ros_wheels_bootstrapper's .pth sets it by
    re-executing Python; None when it is set already, or there is no bootstrapper (a ROS 2 install)."""
    try:
        from ros_wheels_bootstrapper import get_ros_paths
    except ImportError:
        return None
    wanted = get_ros_paths()
    if set(wanted.split(os.pathsep)) <= set(os.environ.get('LD_LIBRARY_PATH', '').split(os.pathsep)):
        return None
    return {**os.environ, 'LD_LIBRARY_PATH': wanted, '_ROS_WHEELS_BOOTSTRAP_COMPLETE': '1'}


def ensure_ros_libraries():
    """Re-execute this command with the ROS libraries' path if it is not set (the dynamic loader reads it
    at process start only): what a verb calls before it imports rclpy. Signals are held across the exec."""
    env = ros_environment()
    if env is not None:
        sys.stdout.flush()
        signal.pthread_sigmask(signal.SIG_BLOCK, (signal.SIGINT, signal.SIGTERM))
        os.execve(sys.executable, sys.orig_argv, env)


def _exit_hung(code):
    sys.stdout.flush()
    print(f'ros2: the graph node\'s teardown hung for {CLOSE_LIMIT_S:g} s; exiting', file=sys.stderr, flush=True)
    os._exit(code)


class Graph:
    """A private, hidden rclpy node (no parameter services, no rosout) used to look at the ROS graph."""

    def __init__(self, name):
        ensure_ros_libraries()
        import rclpy
        from rclpy.node import Node

        self.rclpy = rclpy
        rclpy.init(args=None)
        self.node = Node(name, start_parameter_services=False, enable_rosout=False)
        self.own_name = name

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(1 if exc_type is not None and not issubclass(exc_type, KeyboardInterrupt) else 0)
        return False

    def spin_until(self, predicate, seconds=None, period=0.05, every=None, on_wait=None):
        """Spin the node until ``predicate()`` is truthy and return its value, or ``seconds`` pass
        (None: for ever, until the context shuts down), then return ``predicate()``.

        ``on_wait()`` (optional) is called before the first wait and then every ``every`` s while waiting.
        """
        deadline = None if seconds is None else time.monotonic() + seconds
        next_call = time.monotonic()
        while self.rclpy.ok():
            value = predicate()
            if value:
                return value
            now = time.monotonic()
            if deadline is not None and now >= deadline:
                break
            if on_wait is not None and now >= next_call:
                on_wait()
                next_call = now + (every or 1.0)
            timeout = period if deadline is None else min(period, max(0.0, deadline - now))
            self.rclpy.spin_once(self.node, timeout_sec=timeout)
        return predicate()

    def spin_for(self, seconds):
        self.spin_until(lambda: False, seconds)

    def discover(self, seconds):
        """A list verb's wait: ``seconds``, then on while the graph (nodes, topics, services) changed in the last
        DISCOVERY_STILL_S, DISCOVERY_EXTRA_S at most."""
        start = time.monotonic()
        seen, changed = None, start

        def settled():
            nonlocal seen, changed
            now = time.monotonic()
            graph = self.snapshot()
            if graph != seen:
                seen, changed = graph, now
            return now - start >= seconds and now - changed >= DISCOVERY_STILL_S

        self.spin_until(settled, seconds + DISCOVERY_EXTRA_S, period=0.05)

    def snapshot(self):
        """What a list verb lists: nodes, topics and services with their types."""
        node = self.node
        return (frozenset(node.get_node_names_and_namespaces()),
                frozenset((n, tuple(ts)) for n, ts in node.get_topic_names_and_types()),
                frozenset((n, tuple(ts)) for n, ts in node.get_service_names_and_types()))

    def wait_for(self, predicate, seconds):
        return self.spin_until(predicate, seconds)

    def topic_types(self):
        return dict(self.node.get_topic_names_and_types())

    def node_names(self, include_hidden=False):
        """Full names ('/ns/name') of the nodes in the graph, without this one."""
        names = set()
        for name, namespace in self.node.get_node_names_and_namespaces():
            if name == self.own_name or (name.startswith('_') and not include_hidden):
                continue
            names.add(namespace.rstrip('/') + '/' + name)
        return names

    def wait_for_node(self, full_name, seconds=FIND_WAIT_S):
        if not self.wait_for(lambda: full_name in self.node_names(include_hidden=True), seconds):
            raise CliError('Node not found')

    def call(self, srv_type, service, request, timeout=5.0):
        """Call a service and return its response; CliError if it is not there or does not answer."""
        client = self.node.create_client(srv_type, service)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise CliError(f'Wait for service timed out waiting for {service}')
            future = client.call_async(request)
            self.rclpy.spin_until_future_complete(self.node, future, timeout_sec=timeout)
            if not future.done():
                raise CliError(f'Service call to {service} timed out after {timeout} s')
            if future.exception() is not None:
                raise CliError(f'Service call to {service} failed: {future.exception()}')
            return future.result()
        finally:
            self.node.destroy_client(client)

    def close(self, code_if_hung=0):
        """Destroy the node and shut rclpy down. The verb's output is complete by now: a teardown that hangs (seen
        once in CI under load: a finished `lifecycle list` still running after 60 s) ends the CLI after
        CLOSE_LIMIT_S with one line on stderr and ``code_if_hung``, instead of hanging its caller."""
        watchdog = threading.Timer(CLOSE_LIMIT_S, _exit_hung, (code_if_hung,))
        watchdog.daemon = True
        watchdog.start()
        try:
            self.node.destroy_node()
            self.rclpy.try_shutdown()
        finally:
            watchdog.cancel()


def add_spin_time(parser, finds=False):
    """The graph verbs' ``--spin-time`` (as ros2cli's, without its daemon). ``finds``: the verb names a
    node, and waits at most this long for it (ending once it is there)."""
    if finds:
        parser.add_argument('--spin-time', type=float, default=FIND_WAIT_S,
                            help=f'Spin time in seconds to wait for the node (at most; default: {FIND_WAIT_S})')
    else:
        parser.add_argument('--spin-time', type=float, default=DISCOVERY_WAIT_S,
                            help=f'Spin time in seconds to wait for discovery (default: {DISCOVERY_WAIT_S})')


def normalize_name(name):
    """'foo' -> '/foo' (node and topic names on the command line are absolute)."""
    return name if name.startswith('/') else '/' + name


def split_type(type_name, kinds=('msg',)):
    """'pkg/msg/Name' or 'pkg/Name' -> (pkg, kind, Name); CliError if malformed."""
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], kinds[0], parts[1]]
    if len(parts) != 3 or not all(parts) or parts[1] not in kinds:
        raise CliError(f"The passed message type '{type_name}' is invalid")
    return parts


def interface_class(type_name, kinds=('msg',)):
    """'pkg/msg/Name' (or 'pkg/Name') -> the Python class; CliError if it does not exist."""
    package, kind, name = split_type(type_name, kinds)
    try:
        module = importlib.import_module(f'{package}.{kind}')
        cls = getattr(module, name)
    except (ImportError, AttributeError, ValueError):
        raise CliError(f"The passed message type '{type_name}' is invalid") from None
    if kind == 'msg' and not hasattr(cls, 'get_fields_and_field_types'):
        raise CliError(f"The passed message type '{type_name}' is invalid")
    if kind == 'srv' and not hasattr(cls, 'Request'):
        raise CliError(f"The passed service type '{type_name}' is invalid")
    return cls


def message_class(type_name):
    return interface_class(type_name, ('msg',))


def _abbreviated_array(value, slot):
    """What ``--no-arr`` prints for an array field, as rosidl_runtime_py does."""
    from ros2_interface import type_string
    import rosidl_parser.definition as d

    element = type_string(slot.value_type)
    if isinstance(slot, d.AbstractSequence):
        return f'<sequence type: {element}, length: {len(value)}>'
    return f'<array type: {element}[{len(value)}]>'


def to_plain(msg, truncate=128, no_arr=False):
    """Message -> nested dict/list of plain values, like rosidl_runtime_py.message_to_ordereddict
    (``no_arr``: array fields abbreviated to their type and length)."""
    if hasattr(msg, 'get_fields_and_field_types'):
        out = {}
        for field, slot in zip(msg.get_fields_and_field_types(), type(msg).SLOT_TYPES):
            value = getattr(msg, field)
            if no_arr and hasattr(slot, 'value_type') and not isinstance(value, str):
                out[field] = _abbreviated_array(value, slot)
            else:
                out[field] = to_plain(value, truncate, no_arr)
        return out
    if isinstance(msg, (list, tuple)) or type(msg).__name__ in ('ndarray', 'array'):
        items = [to_plain(v, truncate) for v in list(msg)]
        if truncate and len(items) > truncate:
            items = items[:truncate] + ['...']
        return items
    if isinstance(msg, bytes):
        return list(msg)
    if hasattr(msg, 'item'):  # numpy scalar
        return msg.item()
    return msg


def to_yaml(msg, no_arr=False):
    import yaml

    return yaml.dump(to_plain(msg, no_arr=no_arr), default_flow_style=False, sort_keys=False, allow_unicode=True,
                     width=10**6)


def qos_for_topic(graph, topic):
    """Like the real tool: match the publishers' durability and reliability."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    infos = graph.node.get_publishers_info_by_topic(topic)
    qos = QoSProfile(depth=10)
    if infos and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos):
        qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    if any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos):
        qos.reliability = ReliabilityPolicy.BEST_EFFORT
    return qos


def resolve_type(graph, topic, given_type, wait_s):
    if given_type:
        return given_type
    types = graph.wait_for(lambda: graph.topic_types().get(topic), wait_s)
    if not types:
        return None
    return types[0]

"""``ros2 topic list/echo/hz/pub/info``."""
import contextlib
import time

import ros2_daemon
from ros2_common import (FIND_WAIT_S, CliError, Graph, add_spin_time, interrupts, message_class, normalize_name,
                         qos_for_topic, resolve_type, to_plain, to_yaml)


@contextlib.contextmanager
def _stop_quietly():
    """Ctrl-C ends the command cleanly (exit 0), as in the real tool."""
    try:
        yield
    except interrupts():
        pass


def cmd_topic_list(args):
    snap = ros2_daemon.graph_snapshot(args)
    if snap is not None:
        topics = {name: types for name, types in snap['topics']}
    else:
        with Graph('_ros2cli_topic_list') as graph:
            graph.discover(args.spin_time)
            topics = graph.topic_types()
    for name, types in sorted(topics.items()):
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


def cmd_topic_echo(args):
    with Graph('_ros2cli_topic_echo') as graph, _stop_quietly():
        type_name = resolve_type(graph, args.topic, args.type, args.timeout or FIND_WAIT_S)
        if type_name is None:
            raise CliError(f'Could not determine the type for the passed topic {args.topic}')
        msg_class = message_class(type_name)
        fields = args.field.split('.') if args.field else []
        _check_field(msg_class, fields, args.field)
        received = []

        def on_message(msg):
            for field in fields:
                msg = getattr(msg, field)
            if hasattr(msg, 'get_fields_and_field_types'):
                print(to_yaml(msg, no_arr=args.no_arr), end='')
            else:    # a field of a primitive type, as the real tool prints it
                print(to_plain(msg) if isinstance(msg, (list, tuple)) or hasattr(msg, 'tolist') else msg)
            print('---', flush=True)
            received.append(1)

        graph.node.create_subscription(msg_class, args.topic, on_message, qos_for_topic(graph, args.topic))
        done = graph.spin_until(lambda: args.once and received, args.timeout, period=0.1)
        if not done and args.timeout is not None and graph.rclpy.ok():
            raise CliError(f'No message received on {args.topic} within {args.timeout} s')
    return 0


def _check_field(msg_class, fields, given):
    """CliError unless ``fields`` (``--field a.b``) name a chain of fields of ``msg_class``."""
    cls = msg_class
    for field in fields:
        if cls is None or field not in cls.get_fields_and_field_types():
            raise CliError(f"Invalid field value '{given}'")
        slot = dict(zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES))[field]
        cls = None
        if hasattr(slot, 'namespaces') and not hasattr(slot, 'value_type'):
            from ros2_interface import slot_class
            cls = slot_class(slot)


def cmd_topic_hz(args):
    import statistics

    with Graph('_ros2cli_topic_hz') as graph, _stop_quietly():
        type_name = resolve_type(graph, args.topic, None, FIND_WAIT_S)
        if type_name is None:
            print(f'WARNING: topic [{args.topic}] does not appear to be published yet', flush=True)
            type_name = resolve_type(graph, args.topic, None, 3600.0)
            if type_name is None:
                return 1
        stamps = []
        graph.node.create_subscription(
            message_class(type_name), args.topic, lambda _msg: stamps.append(time.monotonic()),
            qos_for_topic(graph, args.topic), raw=True)
        started = []

        def report():
            if not started:          # the first call is before the first wait: nothing to say yet
                started.append(1)
                return
            del stamps[:-(args.window + 1)]
            if len(stamps) < 2:
                print('no new messages', flush=True)
                return
            periods = [b - a for a, b in zip(stamps[:-1], stamps[1:])]
            mean = statistics.fmean(periods)
            std = statistics.pstdev(periods)
            print(f'average rate: {1.0 / mean:.3f}\n\tmin: {min(periods):.3f}s max: {max(periods):.3f}s '
                  f'std dev: {std:.5f}s window: {len(periods) + 1}', flush=True)

        graph.spin_until(lambda: False, None, every=1.0, on_wait=report)
    return 0


def cmd_topic_info(args):
    with Graph('_ros2cli_topic_info') as graph:
        # The whole discovery wait, so that the counts include every endpoint, not just the first.
        graph.discover(args.spin_time)
        types = graph.wait_for(lambda: graph.topic_types().get(args.topic), FIND_WAIT_S)
        if not types:
            raise CliError(f"Unknown topic '{args.topic}'")
        end = '\n\n' if args.verbose else '\n'
        print(f"Type: {types[0] if len(types) == 1 else types}", end=end)
        print(f'Publisher count: {graph.node.count_publishers(args.topic)}', end=end)
        if args.verbose:
            for info in graph.node.get_publishers_info_by_topic(args.topic):
                print(info, end=end)
        print(f'Subscription count: {graph.node.count_subscribers(args.topic)}', end=end)
        if args.verbose:
            for info in graph.node.get_subscriptions_info_by_topic(args.topic):
                print(info, end=end)
    return 0


def _pub_qos(args):
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSPresetProfiles, QoSProfile,
                           ReliabilityPolicy)

    if args.qos_profile:
        base = QoSPresetProfiles.get_from_short_key(args.qos_profile)
        qos = QoSProfile(history=base.history, depth=base.depth, reliability=base.reliability,
                         durability=base.durability)
    else:
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    if args.qos_depth is not None:
        qos.depth = args.qos_depth
    if args.qos_history:
        qos.history = HistoryPolicy.get_from_short_key(args.qos_history)
    if args.qos_reliability:
        qos.reliability = ReliabilityPolicy.get_from_short_key(args.qos_reliability)
    if args.qos_durability:
        qos.durability = DurabilityPolicy.get_from_short_key(args.qos_durability)
    return qos


def cmd_topic_pub(args):
    import yaml

    from ros2_interface import fill_message

    msg_class = message_class(args.message_type)
    try:
        values = yaml.safe_load(args.values)
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        detail = getattr(err, 'problem', None) or ' '.join(str(err).split())
        if mark is not None:
            detail += f' (line {mark.line + 1}, column {mark.column + 1})'
        raise CliError(f'The passed value is not valid YAML: {detail}') from None
    if values is not None and not isinstance(values, dict):
        raise CliError('The passed value needs to be a dictionary in YAML format')
    if args.rate <= 0.0:
        raise CliError(f'--rate must be > 0, got {args.rate}')
    times = 1 if args.once else args.times
    if times < 0:
        raise CliError(f'--times must be >= 0, got {times}')
    wait_subs = args.wait_matching_subscriptions
    if wait_subs is None:
        wait_subs = 1 if args.once else 0

    with Graph(args.node_name or '_ros2cli_topic_pub') as graph, _stop_quietly():
        def stamped():
            return fill_message(msg_class, values, now=lambda: graph.node.get_clock().now().to_msg())

        msg = stamped()    # bad values fail here, before anything is published
        restamp = _mentions_now(values)   # like the real tool: `now` / `auto` stamps are taken per message
        publisher = graph.node.create_publisher(msg_class, args.topic, _pub_qos(args))
        print('publisher: beginning loop', flush=True)
        if wait_subs:
            graph.spin_until(lambda: publisher.get_subscription_count() >= wait_subs, None, every=1.0,
                             on_wait=lambda: print(f'Waiting for at least {wait_subs} matching subscription(s)...',
                                                   flush=True))
        period = 1.0 / args.rate
        count = 0
        next_time = time.monotonic()
        while graph.rclpy.ok() and (times == 0 or count < times):
            delay = next_time - time.monotonic()
            if delay > 0.0:
                time.sleep(delay)
                continue
            count += 1
            if restamp:
                msg = stamped()
            if args.print and count % args.print == 0:
                print(f'publishing #{count}: {msg!r}\n', flush=True)
            publisher.publish(msg)
            next_time += period
            if next_time < time.monotonic() - period:   # fell behind (suspended): do not burst
                next_time = time.monotonic()
        # Let reliable readers get (and acknowledge) the last sample before the writer goes away.
        from rclpy.duration import Duration
        publisher.wait_for_all_acked(Duration(seconds=max(args.keep_alive, 1.0)))
        if args.keep_alive > 0.0:
            time.sleep(args.keep_alive)
    return 0


def _mentions_now(values):
    """True if the YAML values hold ``now`` or ``auto`` anywhere (a Time or Header to stamp)."""
    if isinstance(values, dict):
        return any(_mentions_now(v) for v in values.values())
    if isinstance(values, list):
        return any(_mentions_now(v) for v in values)
    return values in ('now', 'auto')


def add_parser(verbs):
    topic = verbs.add_parser('topic', help='Various topic related sub-commands')
    sub = topic.add_subparsers(dest='topic_verb', metavar='Commands')

    lst = sub.add_parser('list', help='Output a list of available topics')
    lst.add_argument('-t', '--show-types', action='store_true')
    add_spin_time(lst)
    ros2_daemon.add_no_daemon(lst)
    lst.set_defaults(func=cmd_topic_list)

    echo = sub.add_parser('echo', help='Output messages from a topic')
    echo.add_argument('topic')
    echo.add_argument('type', nargs='?', default=None)
    echo.add_argument('--once', action='store_true', help='Print the first message received and then exit')
    echo.add_argument('--timeout', type=float, default=None, help='Give up after this many seconds')
    echo.add_argument('--no-arr', action='store_true', help="Don't print array fields of messages")
    echo.add_argument('--field', default=None,
                      help="Echo a selected field of a message. Use '.' to select sub-fields. For example, to echo "
                           "the position field of a nav_msgs/msg/Odometry message: 'ros2 topic echo /odom --field "
                           "pose.pose.position'")
    echo.set_defaults(func=cmd_topic_echo)

    hz = sub.add_parser('hz', help='Print the average receiving rate to screen')
    hz.add_argument('topic')
    hz.add_argument('-w', '--window', type=int, default=10000)
    hz.set_defaults(func=cmd_topic_hz)

    info = sub.add_parser('info', help='Print information about a topic')
    info.add_argument('topic', metavar='topic_name')
    info.add_argument('-v', '--verbose', action='store_true',
                      help="Prints detailed information like the node name, node namespace, topic type, "
                           "GUID and QoS Profile of the publishers and subscribers to this topic")
    add_spin_time(info)
    info.set_defaults(func=cmd_topic_info)

    pub = sub.add_parser('pub', help='Publish a message to a topic')
    pub.add_argument('topic', metavar='topic_name', help="Name of the ROS topic to publish to (e.g. '/chatter')")
    pub.add_argument('message_type', help="Type of the ROS message (e.g. 'std_msgs/msg/String')")
    pub.add_argument('values', nargs='?', default='{}',
                     help='Values to fill the message with in YAML format (e.g. "data: Hello World"), '
                          'otherwise the message will be published with default values')
    pub.add_argument('-r', '--rate', type=float, default=1.0, help='Publishing rate in Hz (default: 1)')
    pub.add_argument('-p', '--print', type=int, default=1,
                     help='Only print every N-th published message (default: 1, 0: never)')
    group = pub.add_mutually_exclusive_group()
    group.add_argument('-1', '--once', action='store_true', help='Publish one message and exit')
    group.add_argument('-t', '--times', type=int, default=0,
                       help='Publish this number of times and then exit (default: 0, forever)')
    pub.add_argument('-w', '--wait-matching-subscriptions', type=int, default=None,
                     help='Wait until finding the specified number of matching subscriptions '
                          '(default: 1 with --once, else 0)')
    pub.add_argument('--keep-alive', type=float, default=0.1,
                     help='Keep publishing node alive for N seconds after the last msg (default: 0.1)')
    pub.add_argument('-n', '--node-name', default=None, help='Name of the created publishing node')
    pub.add_argument('--qos-profile', choices=['system_default', 'sensor_data', 'services_default',
                                               'parameters', 'parameter_events', 'action_status_default'],
                     default=None, help='Quality of service preset profile to publish with')
    pub.add_argument('--qos-depth', type=int, default=None, help='Queue size setting to publish with')
    pub.add_argument('--qos-history', choices=['system_default', 'keep_last', 'keep_all'], default=None)
    pub.add_argument('--qos-reliability', choices=['system_default', 'reliable', 'best_effort'], default=None,
                     help='Quality of service reliability setting to publish with (default: reliable)')
    pub.add_argument('--qos-durability', choices=['system_default', 'transient_local', 'volatile'], default=None,
                     help='Quality of service durability setting to publish with (default: volatile)')
    pub.set_defaults(func=cmd_topic_pub)
    return topic


def normalize_args(args):
    if getattr(args, 'topic', None):
        args.topic = normalize_name(args.topic)

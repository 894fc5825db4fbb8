"""``ros2 node list`` and ``ros2 node info``."""
import time

import ros2_daemon
from ros2_common import CliError, Graph, add_spin_time, normalize_name

ENDPOINTS_QUIET_S = 0.1   # a found node's endpoint lists unchanged this long: all of them are in

_ACTION_MARK = '/_action/'


def cmd_node_list(args):
    snap = ros2_daemon.graph_snapshot(args)
    if snap is not None:
        names = sorted(ros2_daemon.full_names(snap, include_hidden=args.all))
    else:
        with Graph('_ros2cli_node_list') as graph:
            graph.discover(args.spin_time)
            names = sorted(graph.node_names(include_hidden=args.all))
    if args.count_nodes:
        print(len(names))
    else:
        for full in names:
            print(full)
    return 0


def _section(title, names_and_types):
    print(f'  {title}:')
    for name, types in sorted(names_and_types):
        if _ACTION_MARK not in name:
            print(f"    {name}: {', '.join(types)}")


def cmd_node_info(args):
    full = normalize_name(args.node_name)
    namespace, _, name = full.rpartition('/')
    namespace = namespace or '/'
    with Graph('_ros2cli_node_info') as graph:
        if not graph.wait_for(lambda: full in graph.node_names(include_hidden=True), args.spin_time):
            raise CliError(f'Unable to find node \'{full}\'')
        node = graph.node

        def endpoints():
            return [sorted(get(name, namespace)) for get in (
                node.get_subscriber_names_and_types_by_node, node.get_publisher_names_and_types_by_node,
                node.get_service_names_and_types_by_node, node.get_client_names_and_types_by_node)]

        # the node's endpoints are discovered with it, or just after: until they have been still for a moment
        state = {'last': endpoints(), 'since': time.monotonic()}

        def still():
            now, current = time.monotonic(), endpoints()
            if current != state['last']:
                state['last'], state['since'] = current, now
            return now - state['since'] >= ENDPOINTS_QUIET_S

        graph.spin_until(still, 3 * ENDPOINTS_QUIET_S, period=0.02)
        print(full)
        for title, names_and_types in zip(('Subscribers', 'Publishers', 'Service Servers', 'Service Clients'),
                                          state['last']):
            _section(title, names_and_types)
        print('  Action Servers:')
        print('  Action Clients:')
    return 0


def add_parser(verbs):
    node = verbs.add_parser('node', help='Various node related sub-commands')
    sub = node.add_subparsers(dest='node_verb', metavar='Commands')

    lst = sub.add_parser('list', help='Output a list of available nodes')
    lst.add_argument('-a', '--all', action='store_true', help='Display all nodes even hidden ones')
    lst.add_argument('-c', '--count-nodes', action='store_true', help='Only display the number of nodes discovered')
    add_spin_time(lst)
    ros2_daemon.add_no_daemon(lst)
    lst.set_defaults(func=cmd_node_list)

    info = sub.add_parser('info', help='Output information about a node')
    info.add_argument('node_name', help='Node name to request information')
    add_spin_time(info, finds=True)
    info.set_defaults(func=cmd_node_info)
    return node

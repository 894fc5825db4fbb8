"""``ros2 lifecycle nodes/list/get/set``: managed (lifecycle) nodes, through their lifecycle_msgs services
(``<node>/get_state``, ``<node>/change_state``, ``<node>/get_available_transitions``, ``<node>/get_transition_graph``).

As ros2lifecycle: a lifecycle node is one that offers ``<node>/get_state`` of type lifecycle_msgs/srv/GetState;
``set`` takes a transition available from the node's current state, by label (configure, activate, ...) or by id.
"""
import sys

from ros2_common import CliError, Graph, add_spin_time, normalize_name

GET_STATE_TYPE = 'lifecycle_msgs/srv/GetState'


def _is_hidden(name):
    """A hidden name, as rclpy / ros2cli have it: one of its tokens starts with '_'."""
    return any(token.startswith('_') for token in name.split('/'))


def lifecycle_nodes(graph, include_hidden=False):
    """Full names of the graph's nodes that offer <node>/get_state of type lifecycle_msgs/srv/GetState."""
    with_state = {name[:-len('/get_state')] for name, types in graph.node.get_service_names_and_types()
                  if name.endswith('/get_state') and GET_STATE_TYPE in types
                  and (include_hidden or not _is_hidden(name))}
    return sorted(with_state & graph.node_names(include_hidden=include_hidden))


def _wait_for_lifecycle_node(graph, full_name, args):
    """Spin until ``full_name`` offers its lifecycle services, at most --spin-time; CliError if it does not."""
    include_hidden = getattr(args, 'include_hidden_nodes', False)
    if not graph.spin_until(lambda: full_name in lifecycle_nodes(graph, include_hidden), args.spin_time):
        raise CliError('Node not found')


def _call(graph, node_name, service, srv_type, request):
    try:
        return graph.call(srv_type, f'{node_name}/{service}', request)
    except CliError as err:
        raise CliError(f"Exception while calling service of node '{node_name}': {err}") from None


def get_state(graph, node_name):
    from lifecycle_msgs.srv import GetState

    return _call(graph, node_name, 'get_state', GetState, GetState.Request()).current_state


def get_transitions(graph, node_name, every=False):
    """The transitions available from the node's current state (``every``: the whole transition graph)."""
    from lifecycle_msgs.srv import GetAvailableTransitions

    service = 'get_transition_graph' if every else 'get_available_transitions'
    return list(_call(graph, node_name, service, GetAvailableTransitions,
                      GetAvailableTransitions.Request()).available_transitions)


def cmd_lifecycle_nodes(args):
    with Graph('_ros2cli_lifecycle_nodes') as graph:
        graph.discover(args.spin_time)
        names = lifecycle_nodes(graph, include_hidden=args.all)
        if args.count_nodes:
            print(len(names))
        else:
            for name in names:
                print(name)
    return 0


def cmd_lifecycle_get(args):
    with Graph('_ros2cli_lifecycle_get') as graph:
        if args.node_name:
            node_name = normalize_name(args.node_name)
            _wait_for_lifecycle_node(graph, node_name, args)
            state = get_state(graph, node_name)
            print(f'{state.label} [{state.id}]')
            return 0
        # no node: every lifecycle node's state, each after its name (a node that does not answer: on stderr)
        graph.discover(args.spin_time)
        for node_name in lifecycle_nodes(graph, include_hidden=args.include_hidden_nodes):
            try:
                state = get_state(graph, node_name)
            except CliError as err:
                print(err, file=sys.stderr)
                continue
            print(f'{node_name}: {state.label} [{state.id}]')
    return 0


def _print_transitions(transitions):
    for t in transitions:
        print(f'- {t.transition.label} [{t.transition.id}]\n'
              f'\tStart: {t.start_state.label}\n'
              f'\tGoal: {t.goal_state.label}')


def cmd_lifecycle_list(args):
    node_name = normalize_name(args.node_name)
    with Graph('_ros2cli_lifecycle_list') as graph:
        _wait_for_lifecycle_node(graph, node_name, args)
        _print_transitions(get_transitions(graph, node_name, every=args.all))
    return 0


def cmd_lifecycle_set(args):
    from lifecycle_msgs.srv import ChangeState

    node_name = normalize_name(args.node_name)
    with Graph('_ros2cli_lifecycle_set') as graph:
        _wait_for_lifecycle_node(graph, node_name, args)
        available = [t.transition for t in get_transitions(graph, node_name)]
        # by label first, then by id (as ros2lifecycle)
        transition = next((t for t in available if t.label == args.transition), None)
        if transition is None:
            transition = next((t for t in available if str(t.id) == args.transition), None)
        if transition is None:
            listed = ', '.join(f'{t.label} [{t.id}]' for t in available) or 'none'
            # the real tool's message, on one line (it lists them one a line)
            raise CliError(f'Unknown transition requested, available ones are: {listed}')
        response = _call(graph, node_name, 'change_state', ChangeState, ChangeState.Request(transition=transition))
        if not response.success:   # the node's callback refused (the real tool exits 0 here; scripts want to know)
            raise CliError('Transitioning failed')
        print('Transitioning successful')
    return 0


def _add_node_name(parser, help_text='Name of the ROS node', optional=False):
    parser.add_argument('node_name', help=help_text, **({'nargs': '?'} if optional else {}))
    parser.add_argument('--include-hidden-nodes', action='store_true', help='Consider hidden nodes as well')


def add_parser(verbs):
    lifecycle = verbs.add_parser('lifecycle', help='Various lifecycle related sub-commands')
    sub = lifecycle.add_subparsers(dest='lifecycle_verb', metavar='Commands')

    get = sub.add_parser('get', help='Get lifecycle state for one or more nodes')
    _add_node_name(get, 'Name of the ROS node. If no name is provided, then get the state for all nodes.',
                   optional=True)
    add_spin_time(get)
    get.set_defaults(func=cmd_lifecycle_get)

    lst = sub.add_parser('list', help='Output a list of available transitions')
    _add_node_name(lst)
    lst.add_argument('-a', '--all', action='store_true', help='Display all existing transitions')
    add_spin_time(lst, finds=True)
    lst.set_defaults(func=cmd_lifecycle_list)

    nodes = sub.add_parser('nodes', help='Output a list of nodes with lifecycle')
    nodes.add_argument('-a', '--all', action='store_true', help='Display all nodes even hidden ones')
    nodes.add_argument('-c', '--count-nodes', action='store_true', help='Only display the number of nodes discovered')
    add_spin_time(nodes)
    nodes.set_defaults(func=cmd_lifecycle_nodes)

    st = sub.add_parser('set', help='Trigger lifecycle state transition')
    _add_node_name(st)
    st.add_argument('transition', help='The lifecycle transition (a label, e.g. configure, or an id)')
    add_spin_time(st, finds=True)
    st.set_defaults(func=cmd_lifecycle_set)
    return lifecycle

"""``ros2 service list`` and ``ros2 service call``."""
import time

import ros2_daemon
from ros2_common import CliError, Graph, add_spin_time, interface_class, normalize_name


def cmd_service_list(args):
    snap = ros2_daemon.graph_snapshot(args)
    if snap is not None:
        services = snap['services']
    else:
        with Graph('_ros2cli_service_list') as graph:
            graph.discover(args.spin_time)
            own = f'/{graph.own_name}/'
            services = [(n, t) for n, t in graph.node.get_service_names_and_types() if not n.startswith(own)]
    # as ros2cli: a hidden service (a token of its name starts with '_', e.g. another ros2 call's) only on request
    services = sorted((n, t) for n, t in services
                      if args.include_hidden_services or not any(tok.startswith('_') for tok in n.split('/')))
    if args.count_services:
        print(len(services))
        return 0
    for name, types in services:
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


def cmd_service_call(args):
    import yaml

    from ros2_interface import fill_message

    srv_class = interface_class(args.service_type, ('srv',))
    try:
        values = yaml.safe_load(args.values)
    except yaml.YAMLError as err:
        raise CliError(f'The passed value is not valid YAML: {" ".join(str(err).split())}') from None
    if values is not None and not isinstance(values, dict):
        raise CliError('The passed value needs to be a dictionary in YAML format')
    if args.rate is not None and not args.rate > 0.0:
        raise CliError(f'--rate must be > 0, got {args.rate}')
    with Graph('_ros2cli_service_call') as graph:
        request = fill_message(srv_class.Request, values, now=lambda: graph.node.get_clock().now().to_msg())
        client = graph.node.create_client(srv_class, args.service_name)
        if not client.service_is_ready():
            print('waiting for service to become available...', flush=True)
            graph.spin_until(client.service_is_ready, None)
            if not graph.rclpy.ok():
                return 0
        while graph.rclpy.ok():
            started = time.monotonic()
            print(f'requester: making request: {request!r}\n', flush=True)
            future = client.call_async(request)
            graph.rclpy.spin_until_future_complete(graph.node, future)
            if not future.done():
                return 0
            if future.exception() is not None:
                raise CliError(f'Service call to {args.service_name} failed: {future.exception()}')
            print(f'response:\n{future.result()!r}\n', flush=True)
            if args.rate is None:
                break
            graph.spin_for(max(0.0, started + 1.0 / args.rate - time.monotonic()))
    return 0


def add_parser(verbs):
    service = verbs.add_parser('service', help='Various service related sub-commands')
    sub = service.add_subparsers(dest='service_verb', metavar='Commands')

    lst = sub.add_parser('list', help='Output a list of available services')
    lst.add_argument('-t', '--show-types', action='store_true', help='Additionally show the service type')
    lst.add_argument('-c', '--count-services', action='store_true',
                     help='Only display the number of services discovered')
    lst.add_argument('--include-hidden-services', action='store_true', help='Add hidden services to the output')
    add_spin_time(lst)
    ros2_daemon.add_no_daemon(lst)
    lst.set_defaults(func=cmd_service_list)

    call = sub.add_parser('call', help='Call a service')
    call.add_argument('service_name', help="Name of the ROS service to call to (e.g. '/add_two_ints')")
    call.add_argument('service_type', help="Type of the ROS service (e.g. 'std_srvs/srv/Empty')")
    call.add_argument('values', nargs='?', default='{}',
                      help='Values to fill the service request with in YAML format (e.g. "{a: 1, b: 2}"), '
                           'otherwise the service request will be published with default values')
    call.add_argument('-r', '--rate', type=float, default=None,
                      help='Repeat the call at a specific rate in Hz')
    call.set_defaults(func=cmd_service_call)
    return service


def normalize_args(args):
    if getattr(args, 'service_name', None):
        args.service_name = normalize_name(args.service_name)

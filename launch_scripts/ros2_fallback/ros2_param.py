"""``ros2 param list/get/set/describe/dump/load`` through the standard rcl_interfaces parameter services."""
import contextlib
import re

from ros2_common import CliError, Graph, add_spin_time, normalize_name

TYPE_NAMES = {0: 'not set', 1: 'boolean', 2: 'integer', 3: 'double', 4: 'string', 5: 'byte array',
              6: 'boolean array', 7: 'integer array', 8: 'double array', 9: 'string array'}
_GET_LABELS = {1: ('Boolean value is:', 'bool_value'), 2: ('Integer value is:', 'integer_value'),
               3: ('Double value is:', 'double_value'), 4: ('String value is:', 'string_value'),
               5: ('Byte values are:', 'byte_array_value'), 6: ('Boolean values are:', 'bool_array_value'),
               7: ('Integer values are:', 'integer_array_value'), 8: ('Double values are:', 'double_array_value'),
               9: ('String values are:', 'string_array_value')}
_FIELDS = {t: f for t, (_, f) in _GET_LABELS.items()}


def plain_value(pvalue):
    """rcl_interfaces/ParameterValue -> a Python value (None if not set)."""
    field = _FIELDS.get(pvalue.type)
    if field is None:
        return None
    value = getattr(pvalue, field)
    if pvalue.type >= 5:
        value = [v[0] if isinstance(v, bytes) else v for v in value]
    return value


def parameter_value(string_value):
    """The command line's value -> ParameterValue, YAML-parsed like ros2param.api.get_parameter_value."""
    import yaml

    try:
        parsed = yaml.safe_load(string_value)
    except yaml.YAMLError:
        parsed = string_value
    return python_parameter_value(parsed, string_value)


def python_parameter_value(parsed, as_string=None):
    """A YAML-parsed value -> ParameterValue (anything else: the string ``as_string`` or ``str(parsed)``)."""
    from rcl_interfaces.msg import ParameterType, ParameterValue

    value = ParameterValue()
    if isinstance(parsed, bool):
        value.type, value.bool_value = ParameterType.PARAMETER_BOOL, parsed
    elif isinstance(parsed, int):
        value.type, value.integer_value = ParameterType.PARAMETER_INTEGER, parsed
    elif isinstance(parsed, float):
        value.type, value.double_value = ParameterType.PARAMETER_DOUBLE, parsed
    elif isinstance(parsed, list) and all(isinstance(v, bool) for v in parsed):
        value.type, value.bool_array_value = ParameterType.PARAMETER_BOOL_ARRAY, parsed
    elif isinstance(parsed, list) and all(isinstance(v, int) and not isinstance(v, bool) for v in parsed):
        value.type, value.integer_array_value = ParameterType.PARAMETER_INTEGER_ARRAY, parsed
    elif isinstance(parsed, list) and all(isinstance(v, float) for v in parsed):
        value.type, value.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, parsed
    elif isinstance(parsed, list) and all(isinstance(v, str) for v in parsed):
        value.type, value.string_array_value = ParameterType.PARAMETER_STRING_ARRAY, parsed
    else:
        value.type = ParameterType.PARAMETER_STRING
        value.string_value = as_string if as_string is not None else str(parsed)
    return value


class _Params:
    """Parameter service calls on one node."""

    def __init__(self, graph, node_name):
        self.graph, self.node = graph, node_name

    def _call(self, name, srv_type, request):
        return self.graph.call(srv_type, f'{self.node}/{name}', request)

    def list(self):
        from rcl_interfaces.srv import ListParameters

        return sorted(self._call('list_parameters', ListParameters, ListParameters.Request(depth=0)).result.names)

    def get(self, names):
        from rcl_interfaces.srv import GetParameters

        return list(self._call('get_parameters', GetParameters, GetParameters.Request(names=names)).values)

    def describe(self, names):
        from rcl_interfaces.srv import DescribeParameters

        request = DescribeParameters.Request(names=names)
        return list(self._call('describe_parameters', DescribeParameters, request).descriptors)

    def set(self, name, value):
        return self.set_all([(name, value)])[0]

    def set_all(self, names_and_values):
        """One SetParameters call; its results, one per parameter (each set or refused on its own)."""
        from rcl_interfaces.msg import Parameter
        from rcl_interfaces.srv import SetParameters

        request = SetParameters.Request(parameters=[Parameter(name=n, value=v) for n, v in names_and_values])
        return list(self._call('set_parameters', SetParameters, request).results)


@contextlib.contextmanager
def _node_parameters(args, graph_name):
    """The parameter services of ``args.node_name`` once that node is in the graph (its graph closed after)."""
    with Graph(graph_name) as graph:
        node_name = normalize_name(args.node_name)
        graph.wait_for_node(node_name)
        yield _Params(graph, node_name)


def cmd_param_list(args):
    with Graph('_ros2cli_param_list') as graph:
        if args.node_name:
            node_name = normalize_name(args.node_name)
            graph.wait_for_node(node_name)
            nodes = [node_name]
        else:
            graph.discover(args.spin_time)
            services = {name for name, _ in graph.node.get_service_names_and_types()}
            nodes = sorted(n for n in graph.node_names() if f'{n}/list_parameters' in services)
        pattern = re.compile(args.filter) if args.filter else None
        for node_name in nodes:
            params = _Params(graph, node_name)
            names = [n for n in params.list()
                     if (pattern is None or pattern.match(n)) and
                     (not args.param_prefixes or any(n.startswith(p) for p in args.param_prefixes))]
            types = {}
            if args.param_type and names:
                types = {n: TYPE_NAMES.get(d.type, d.type) for n, d in zip(names, params.describe(names))}
            if not args.node_name:
                print(f'{node_name}:')
            for name in names:
                print(f'  {name} (type: {types[name]})' if args.param_type else f'  {name}')
    return 0


def cmd_param_get(args):
    with _node_parameters(args, '_ros2cli_param_get') as params:
        values = params.get([args.parameter_name])
        if not values:
            raise CliError(f"Parameter not set: node {params.node} has no parameter '{args.parameter_name}'")
        pvalue = values[0]
        if pvalue.type == 0:
            print('Parameter not set.')
            return 0
        if pvalue.type not in _GET_LABELS:
            raise CliError(f"Unknown parameter type '{pvalue.type}'")
        label = _GET_LABELS[pvalue.type][0]
        value = plain_value(pvalue)
        print(value if args.hide_type else f'{label} {value}')
    return 0


def cmd_param_set(args):
    with _node_parameters(args, '_ros2cli_param_set') as params:
        result = params.set(args.parameter_name, parameter_value(args.value))
        if result.successful:
            print('Set parameter successful' + (f': {result.reason}' if result.reason else ''))
            return 0
        reason = result.reason
        if 'undeclared' in reason:
            reason = f"node {params.node} has no parameter '{args.parameter_name}'"
        raise CliError('Setting parameter failed' + (f': {reason}' if reason else ''))


def _print_descriptor(descriptor):
    print('Parameter name:', descriptor.name)
    print('  Type:', TYPE_NAMES.get(descriptor.type, descriptor.type))
    if descriptor.description:
        print('  Description:', descriptor.description)
    if (descriptor.additional_constraints or descriptor.read_only or descriptor.dynamic_typing
            or descriptor.integer_range or descriptor.floating_point_range):
        print('  Constraints:')
        if descriptor.read_only:
            print('    Read only: true')
        if descriptor.dynamic_typing:
            print('    Dynamic typing: true')
        if descriptor.additional_constraints:
            print('    Additional constraints:', descriptor.additional_constraints)
        for ranges in (descriptor.integer_range, descriptor.floating_point_range):
            for r in ranges:
                print('    Min value:', r.from_value)
                print('    Max value:', r.to_value)
                if r.step:
                    print('    Step:', r.step)


def cmd_param_describe(args):
    with _node_parameters(args, '_ros2cli_param_describe') as params:
        descriptors = params.describe(args.parameter_names)
        if not descriptors:
            missing = [n for n in args.parameter_names if n not in set(params.list())]
            raise CliError(f"Parameter not found: node {params.node} has no parameter "
                           f"{', '.join(repr(n) for n in missing or args.parameter_names)}")
        for descriptor in descriptors:
            _print_descriptor(descriptor)
    return 0


def cmd_param_dump(args):
    import yaml

    with _node_parameters(args, '_ros2cli_param_dump') as params:
        names = params.list()
        tree = {}
        for name, pvalue in zip(names, params.get(names) if names else []):
            if pvalue.type == 0:
                continue
            *parents, leaf = name.split('.')
            node = tree
            for part in parents:
                node = node.setdefault(part, {})
            node[leaf] = plain_value(pvalue)
        print(yaml.dump({params.node: {'ros__parameters': tree}}, default_flow_style=False, width=10**6), end='')
    return 0


def _flatten(tree, prefix=''):
    """{'a': {'b': 1}} -> [('a.b', 1)], as parameter files nest dotted names."""
    out = []
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out += _flatten(value, name + '.')
        else:
            out.append((name, value))
    return out


def cmd_param_load(args):
    import yaml

    try:
        with open(args.parameter_file) as f:
            document = yaml.safe_load(f)
    except OSError as err:
        raise CliError(f"Parameter file '{args.parameter_file}': {err.strerror}") from None
    except yaml.YAMLError as err:
        raise CliError(f"Parameter file '{args.parameter_file}' is not valid YAML: "
                       f"{' '.join(str(err).split())}") from None
    if not isinstance(document, dict):
        raise CliError(f"Parameter file '{args.parameter_file}' is not a ROS 2 parameters file")
    node_name = normalize_name(args.node_name)
    keys = [k for k in ('/**',) if args.use_wildcard and k in document]
    keys += [k for k in (node_name, node_name[1:]) if k in document]
    if not keys:
        raise CliError(f'Param file does not contain parameters for {node_name}, only for nodes: '
                       f"{', '.join(str(k) for k in document)}")
    with _node_parameters(args, '_ros2cli_param_load') as params:
        for key in keys:
            section = document[key]
            if not isinstance(section, dict) or not isinstance(section.get('ros__parameters'), dict):
                raise CliError(f"Invalid structure of parameter file for node {key}: expected "
                               f"'{key}: ros__parameters: {{name: value, ...}}'")
            names_and_values = [(n, python_parameter_value(v)) for n, v in _flatten(section['ros__parameters'])]
            for (name, _), result in zip(names_and_values, params.set_all(names_and_values)):
                line = f"Set parameter {name} {'successful' if result.successful else 'failed'}"
                print(line + (f': {result.reason}' if result.reason else ''))
    return 0


def add_parser(verbs):
    param = verbs.add_parser('param', help='Various param related sub-commands')
    sub = param.add_subparsers(dest='param_verb', metavar='Commands')

    lst = sub.add_parser('list', help='Output a list of available parameters')
    lst.add_argument('node_name', nargs='?', default=None, help='Name of the ROS node (default: all nodes)')
    lst.add_argument('--param-prefixes', nargs='+', default=[], help='Only list parameters with these prefixes')
    lst.add_argument('--param-type', action='store_true', help='Print parameter types with parameter names')
    lst.add_argument('--filter', default=None, help='Only list parameters matching this regular expression')
    add_spin_time(lst)
    lst.set_defaults(func=cmd_param_list)

    get = sub.add_parser('get', help='Get parameter')
    get.add_argument('node_name', help='Name of the ROS node')
    get.add_argument('parameter_name', help='Name of the parameter')
    get.add_argument('--hide-type', action='store_true', help='Hide the type information')
    get.set_defaults(func=cmd_param_get)

    st = sub.add_parser('set', help='Set parameter')
    st.add_argument('node_name', help='Name of the ROS node')
    st.add_argument('parameter_name', help='Name of the parameter')
    st.add_argument('value', help='Value of the parameter (YAML)')
    st.set_defaults(func=cmd_param_set)

    describe = sub.add_parser('describe', help='Show descriptive information about declared parameters')
    describe.add_argument('node_name', help='Name of the ROS node')
    describe.add_argument('parameter_names', nargs='+', help='Names of the parameters')
    describe.set_defaults(func=cmd_param_describe)

    load = sub.add_parser('load', help='Load parameter file for a node')
    load.add_argument('node_name', help='Name of the ROS node')
    load.add_argument('parameter_file', help='Parameter file')
    load.add_argument('--no-use-wildcard', dest='use_wildcard', action='store_false',
                      help="Do not load parameters in the '/**' namespace into the node")
    load.set_defaults(func=cmd_param_load)

    dump = sub.add_parser('dump', help='Show all of the parameters of a node in a YAML file format')
    dump.add_argument('node_name', help='Name of the ROS node')
    dump.set_defaults(func=cmd_param_dump)
    return param

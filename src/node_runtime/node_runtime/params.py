"""Declaring a node's parameters from one table: ``{name: (default, description[, constraints])}``.

``constraints`` (optional) is a dict of:

``'range': (lo, hi)``
    Inclusive bounds of a number, put into the descriptor (``floating_point_range`` /
    ``integer_range``): rclpy then refuses a value outside them, at start-up (here: a
    :class:`ParameterError`) and on ``ros2 param set`` (the reason is printed). NaN is outside every
    range (rclpy's check is ``lo < value < hi`` or equal to a bound), and ``inf`` is outside unless
    ``hi`` is ``inf``.
``'choices': (...)``
    The allowed values (ROS descriptors cannot express a set: checked here, listed in the
    descriptor's ``additional_constraints``; :func:`choice_problem` checks a new value at run time).
``'dynamic': True``
    The node applies a new value at run time (through its on-set parameters callback). With
    ``declare_parameters(..., read_only=True)`` every other parameter is ``read_only`` in its
    descriptor, so ``ros2 param set`` refuses it instead of accepting a value the node ignores.

A default of ``None`` declares a dynamically typed parameter that is unset unless given (e.g.
optional lists, whose element type ROS cannot infer from an empty default). A float parameter is a
ROS double that also accepts an integer (``-p duration:=20`` at start-up, ``ros2 param set ... 8``
at run time), converted to float. Things a range cannot express (unit vectors, list lengths,
shares summing to 1, ...) stay checks in the node that raise :class:`ParameterError` naming the
parameter.
"""
import math
import re

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.parameter import Parameter

from node_runtime._rclpy_private import parameter_overrides

__all__ = ['ParameterError', 'choice_problem', 'declare_parameters', 'describe_range', 'params_file_section',
           'warn_unknown_parameters']

_KEYS = {'range', 'choices', 'dynamic'}


class ParameterError(ValueError):
    """A parameter value the node cannot run with; the message names the parameter."""


def _entry(table, name):
    entry = table[name]
    default, description = entry[0], entry[1]
    constraints = dict(entry[2]) if len(entry) > 2 else {}
    unknown = set(constraints) - _KEYS
    if unknown:
        raise TypeError(f'parameter table entry {name!r}: unknown constraint keys {sorted(unknown)}')
    return default, description, constraints


def describe_range(lo, hi):
    return f'[{lo:g}, {hi:g}]'


def _descriptor(name, default, description, constraints, read_only):
    descriptor = ParameterDescriptor(description=description, dynamic_typing=default is None,
                                     read_only=read_only and not constraints.get('dynamic', False))
    if 'range' in constraints:
        lo, hi = constraints['range']
        if isinstance(default, float):
            descriptor.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        elif isinstance(default, int) and not isinstance(default, bool):
            descriptor.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            raise TypeError(f"parameter table entry {name!r}: 'range' needs a float or int default")
    if 'choices' in constraints:
        descriptor.additional_constraints = 'one of: ' + ', '.join(map(str, constraints['choices']))
    return descriptor


def choice_problem(table, name, value):
    """Why ``value`` is not an allowed choice of ``table[name]`` ('' if it is, or has no choices)."""
    _, _, constraints = _entry(table, name)
    choices = constraints.get('choices')
    if choices is not None and value not in choices:
        return f"parameter '{name}' must be one of {', '.join(map(repr, choices))}, got {value!r}"
    return ''


def declare_parameters(node, table, read_only=False):
    """Declare every entry of ``table`` on ``node`` and return ``{name: value}``.

    ``read_only``: parameters without ``'dynamic': True`` are read-only (the node reads them once).
    Any value outside its range or choices, or of the wrong type, is a :class:`ParameterError`
    naming the parameter.
    """
    overrides = parameter_overrides(node)
    floats = set()
    values = {}
    for name in table:
        default, description, constraints = _entry(table, name)
        descriptor = _descriptor(name, default, description, constraints, read_only)
        is_float = isinstance(default, float)
        kwargs = {}
        given = overrides.get(name)
        if is_float:
            floats.add(name)
            if given is not None and given.type_ == Parameter.Type.INTEGER:
                default, kwargs = float(given.value), {'ignore_override': True}   # -p x:=20 for a double
        try:
            value = node.declare_parameter(name, default, descriptor, **kwargs).value
        except InvalidParameterTypeException as err:   # e.g. a string given for a list of numbers
            raise ParameterError(f"parameter '{name}' has the wrong type: {err}") from err
        except InvalidParameterValueException as err:  # outside the descriptor's range (NaN too)
            lo, hi = constraints.get('range', (math.nan, math.nan))
            got = given.value if given is not None else default
            raise ParameterError(f"parameter '{name}' must be within {describe_range(lo, hi)}, got {got!r}") from err
        problem = choice_problem(table, name, value)
        if problem:
            raise ParameterError(problem)
        values[name] = value
    if floats:
        node.add_pre_set_parameters_callback(lambda params: [_as_float(p) if p.name in floats else p for p in params])
    return values


def _as_float(param):
    """``ros2 param set node x 8`` for a double parameter: the integer as a double (then range-checked)."""
    if param.type_ == Parameter.Type.INTEGER:
        return Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
    return param


def warn_unknown_parameters(node, moved=None):
    """Warn about values given to the node (params file, ``-p``) for parameters it does not have.

    Call it once the node has declared everything (its table, ``use_sim_time``, QoS overrides ...).
    ``moved``: {former parameter: where its setting lives now}, said for such a name (an old params file).
    Returns the unknown names.
    """
    unknown = sorted(name for name in parameter_overrides(node) if not node.has_parameter(name))
    if unknown:
        node.get_logger().warning(f'unknown parameters ignored (misspelt? not parameters of {node.get_name()}): '
                                  + ', '.join(unknown))
    for name in sorted(set(unknown) & set(moved or ())):
        node.get_logger().warning(f"'{name}' is no longer a parameter of {node.get_name()}: {moved[name]}")
    return unknown



def _key_pattern(key):
    """rcl's node-name matching of a parameters-file key: ``/**`` any number of namespace tokens (none
    too), ``*`` one token; a key without a leading ``/`` is in the root namespace."""
    key = '/' + str(key).lstrip('/')
    out = ''
    for token in key.strip('/').split('/'):
        if token == '**':
            out += r'(/[^/]+)*'
        else:
            out += '/' + re.escape(token).replace(r'\*', '[^/]+')
    return re.compile(out + '$')


def params_file_section(document, node):
    """The ``ros__parameters`` a ROS 2 parameters file (the parsed YAML ``document``) gives the node of
    fully qualified name ``node`` (``/cell_b/left_arm/capacity_node``): every matching section
    (``/**``, ``/**/left_arm/capacity_node``, the exact name ...) merged in file order, later ones
    winning, as rcl applies them. For tools that read our params files without starting the node."""
    merged = {}
    for key, section in (document or {}).items():
        if _key_pattern(key).match(node) and isinstance(section, dict):
            merged.update(section.get('ros__parameters') or {})
    return merged

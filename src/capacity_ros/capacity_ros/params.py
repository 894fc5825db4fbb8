"""Declaring a node's parameters from one table of (default, description)."""
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException

__all__ = ['ParameterError', 'declare_parameters']


class ParameterError(ValueError):
    """A parameter value the node cannot run with; the message names the parameter."""


def declare_parameters(node, table):
    """Declare every ``name: (default, description)`` of ``table`` on ``node`` and return their values.

    A default of ``None`` declares a dynamically typed parameter that is unset unless given
    (e.g. optional lists, whose element type ROS cannot infer from an empty default).
    A float parameter also accepts an integer (``-p duration:=20``), converted to float; any other
    type is a :class:`ParameterError` naming the parameter.
    """
    values = {}
    for name, (default, description) in table.items():
        is_float = isinstance(default, float)
        descriptor = ParameterDescriptor(description=description, dynamic_typing=default is None or is_float)
        try:
            value = node.declare_parameter(name, default, descriptor).value
        except InvalidParameterTypeException as err:   # e.g. a string given for a list of numbers
            raise ParameterError(f"parameter '{name}' has the wrong type: {err}") from err
        if is_float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"parameter '{name}' must be a number, got {value!r}")
            value = float(value)
        values[name] = value
    return values

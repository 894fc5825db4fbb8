"""Declaring a node's parameters from one table of (default, description)."""
from rcl_interfaces.msg import ParameterDescriptor

__all__ = ['ParameterError', 'declare_parameters']


class ParameterError(ValueError):
    """A parameter value the node cannot run with; the message names the parameter."""


def declare_parameters(node, table):
    """Declare every ``name: (default, description)`` of ``table`` on ``node`` and return their values.

    A default of ``None`` declares a dynamically typed parameter that is unset unless given
    (e.g. optional lists, whose element type ROS cannot infer from an empty default).
    """
    values = {}
    for name, (default, description) in table.items():
        descriptor = ParameterDescriptor(description=description, dynamic_typing=default is None)
        values[name] = node.declare_parameter(name, default, descriptor).value
    return values

"""Several nodes in one process (``ros2 run capacity_bringup compose``), as rclcpp_components' container does
for C++ nodes: each node keeps its own name, namespace, parameters and remappings (its ``--ros-args``, applied
to it alone), and all of them are spun by one lean loop (:func:`node_runtime.spin.spin_lean` over their
subscriptions and timers; one executor serves their services).

Why: on the 2-core target every delivery to another process wakes a middleware thread there, which takes a
core from the lockstep chain. A default experiment with the capacity chain in one process and the recorder and
marker nodes in another ran at 2.44-3.09x real time against 1.71-2.03x with a process per node, on 21-27 CPU s
against 36-38 (2026-12-24, alternating runs): the simulation's publishing time halved, as each message reaches
two processes instead of five. The nodes of one process share one thread: a group is for nodes whose work is
short callbacks (the chain's ticks, the observers' drawing), not for two that each need a core.

Usage: ``compose MODULE [--ros-args ARGS... --] [MODULE [--ros-args ARGS... --] ...]``: each MODULE defines
``COMPONENT`` (:class:`Component`); the ``--`` closes one node's arguments. Exit codes and Ctrl-C are
:func:`node_runtime.runtime.run_node`'s; a node's bad ``--ros-args`` is one line naming the node, exit 2.
"""
import dataclasses
import sys
from typing import Callable, Optional

from node_runtime.params import ParameterError

__all__ = ['Component', 'NodeGroup', 'spin_group', 'parse_members', 'main']


@dataclasses.dataclass(frozen=True)
class Component:
    """What the container needs of a node module: ``make(**node_kwargs)`` builds the node (rclpy.node.Node
    keywords: the container passes ``cli_args`` and ``use_global_arguments=False``); ``cleanup(node)`` as
    run_node's; ``error(node)``: an exception that ends the process (a configuration problem found after
    discovery), or None."""

    make: Callable
    cleanup: Optional[Callable] = None
    error: Optional[Callable] = None

    def spin(self, node, executor=None):
        """The node alone (its own process, run_node's ``spin``): spun lean until its ``error``, then raised."""
        spin_group(NodeGroup([(node, self)]), executor=executor)


class NodeGroup:
    """The nodes of one process, in start order, as :func:`spin_lean` and ``run_node`` see one node: the
    context, every subscription and timer, destroy (in reverse order), cleanup (each node's own)."""

    def __init__(self, members):
        self.members = list(members)          # [(node, Component)]
        self.nodes = [node for node, _ in self.members]
        self.context = self.nodes[0].context

    @property
    def subscriptions(self):
        return [s for node in self.nodes for s in node.subscriptions]

    @property
    def timers(self):
        return [t for node in self.nodes for t in node.timers]

    def wake_period(self):
        """The group's observer batching: the shortest of its nodes' ``wake_period``; 0 if one has none (a node on
        the control path wakes for every message)."""
        periods = [node.get_parameter('wake_period').value if node.has_parameter('wake_period') else 0.0
                   for node in self.nodes]
        return min(periods)

    def error(self):
        for node, component in self.members:
            err = component.error(node) if component.error is not None else None
            if err is not None:
                return err
        return None

    def destroy_node(self):
        for node in reversed(self.nodes):
            node.destroy_node()

    def cleanup(self):
        """Every node's cleanup, each one run even if another's raised (the first error is raised after)."""
        first = None
        for node, component in reversed(self.members):
            if component.cleanup is not None:
                try:
                    component.cleanup(node)
                except Exception as err:   # noqa: BLE001 - the other nodes' cleanups still run
                    first = first or err
        if first is not None:
            raise first


def spin_group(group, executor=None):
    """Spin every node of ``group`` in this thread until the context shuts down or a node's ``error``."""
    from node_runtime.spin import spin_lean

    spin_lean(group, until=lambda: group.error() is not None, executor=executor, wake_period=group.wake_period())
    err = group.error()
    if err is not None:
        raise err


def parse_members(argv):
    """[(module, [ros args])] of the container's arguments (see the module doc); ValueError on a malformed list."""
    members, k = [], 0
    while k < len(argv):
        module = argv[k]
        if module.startswith('-'):
            raise ValueError(f"expected a node module (e.g. capacity_ros.capacity_node), got '{module}'")
        k += 1
        args = []
        if k < len(argv) and argv[k] == '--ros-args':
            k += 1
            while k < len(argv) and argv[k] != '--':
                args.append(argv[k])
                k += 1
            k += 1   # the closing '--'
        members.append((module, args))
    if not members:
        raise ValueError('no node module given')
    return members


def _build(members, components):
    """The NodeGroup of ``members``; a node that cannot be built destroys the ones built before it."""
    from node_runtime._rclpy_private import RCLError
    from node_runtime.runtime import ros_args_error

    built = []
    try:
        for (module, args), component in zip(members, components):
            try:
                node = component.make(cli_args=['--ros-args', *args], use_global_arguments=False)
            except RCLError as err:
                line = ros_args_error(err)
                if line is None:
                    raise
                raise ParameterError(f'{module}: {line}') from None
            built.append((node, component))
    except BaseException:
        for node, _ in reversed(built):
            node.destroy_node()
        raise
    return NodeGroup(built)


def main(argv=None):
    from node_runtime.runtime import EXIT_BAD_INPUT, run_node
    from node_runtime.signals import import_held

    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] in (['-h'], ['--help']):
        print(__doc__)
        return 0
    try:
        members = parse_members(argv)
    except ValueError as err:
        print(f'compose: {err}\nusage: compose MODULE [--ros-args ARGS... --] [MODULE ...]', file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
    components = []
    for module, _ in members:
        try:
            component = getattr(import_held(module), 'COMPONENT', None)
        except ModuleNotFoundError as err:
            print(f'compose: no node module {module} ({err})', file=sys.stderr)
            sys.exit(EXIT_BAD_INPUT)
        if not isinstance(component, Component):
            print(f'compose: {module} defines no COMPONENT (node_runtime.compose.Component): not composable',
                  file=sys.stderr)
            sys.exit(EXIT_BAD_INPUT)
        components.append(component)
    # no global ROS arguments: each node's own are its cli_args
    run_node(lambda: _build(members, components), 'compose', [sys.argv[0]], spin=spin_group,
             cleanup=NodeGroup.cleanup)

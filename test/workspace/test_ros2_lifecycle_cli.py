"""`ros2 lifecycle nodes/list/get/set` of the fallback CLI (launch_scripts/ros2_fallback/ros2_lifecycle.py)
against rclpy LifecycleNodes of the test's own, spun in a thread of this process for the whole module.

Two managed nodes: ``steady`` is only ever read (it stays unconfigured), ``moving`` is walked through its
states by one test. A hidden managed node and a plain node check what `nodes` lists. Calls that do not
depend on each other run side by side (ros2_concurrently). Every wait has a deadline.
"""
import os
import threading
from types import SimpleNamespace

import pytest

from capacity_testing import RosProbe
from test_ros2_fallback import assert_one_line_error, ros2, ros2_concurrently

UNIQUE = f'lifecycle_{os.getpid()}'
STEADY = f'/{UNIQUE}_steady'
MOVING = f'/{UNIQUE}_moving'
HIDDEN = f'/_{UNIQUE}_hidden'
PLAIN = f'/{UNIQUE}_plain'
CONFIGURED_TOPIC = f'/{UNIQUE}/configured'
NO_NODE = f'/{UNIQUE}_no_such_node'


def _managed_node(name, context):
    """A LifecycleNode that records its transition callbacks; on_configure creates a publisher, on_cleanup
    refuses (FAILURE) while ``refuse_cleanup`` is set."""
    from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
    from std_msgs.msg import String

    class Managed(LifecycleNode):
        def __init__(self):
            super().__init__(name, context=context)
            self.calls = []
            self.publisher = None
            self.refuse_cleanup = False

        def on_configure(self, state):
            self.calls.append('configure')
            self.publisher = self.create_publisher(String, CONFIGURED_TOPIC, 10)
            return TransitionCallbackReturn.SUCCESS

        def on_activate(self, state):
            self.calls.append('activate')
            return TransitionCallbackReturn.SUCCESS

        def on_cleanup(self, state):
            self.calls.append('cleanup')
            return TransitionCallbackReturn.FAILURE if self.refuse_cleanup else TransitionCallbackReturn.SUCCESS

    return Managed()


@pytest.fixture(scope='module')
def nodes():
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    context = rclpy.Context()
    rclpy.init(context=context)
    ours = SimpleNamespace(steady=_managed_node(STEADY[1:], context), moving=_managed_node(MOVING[1:], context),
                           hidden=_managed_node(HIDDEN[1:], context), plain=Node(PLAIN[1:], context=context))
    executor = SingleThreadedExecutor(context=context)
    for node in vars(ours).values():
        executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, name='lifecycle-nodes', daemon=True)
    spinner.start()
    probe = RosProbe(f'{UNIQUE}_probe')
    try:
        # up once another participant sees every managed node's get_state service
        def announced():
            services = {name for name, _ in probe.node.get_service_names_and_types()}
            return all(f'{n}/get_state' in services for n in (STEADY, MOVING, HIDDEN))
        assert probe.spin_until(announced, 20.0), 'the lifecycle nodes were not discovered'
        yield ours
    finally:
        probe.close()
        executor.shutdown()
        spinner.join(5.0)
        for node in vars(ours).values():
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def _transition_lines(*transitions):
    """What `list` prints for (label, id, start, goal) tuples, line by line."""
    lines = []
    for label, tid, start, goal in transitions:
        lines += [f'- {label} [{tid}]', f'\tStart: {start}', f'\tGoal: {goal}']
    return lines


def test_nodes_get_and_list_read_an_unconfigured_node(nodes):
    listed, every, count, state, state_relative, states, transitions, graph, hidden, hidden_included = \
        ros2_concurrently(('lifecycle', 'nodes'), ('lifecycle', 'nodes', '-a'), ('lifecycle', 'nodes', '-c'),
                          ('lifecycle', 'get', STEADY), ('lifecycle', 'get', STEADY[1:]), ('lifecycle', 'get'),
                          ('lifecycle', 'list', STEADY), ('lifecycle', 'list', STEADY, '-a'),
                          ('lifecycle', 'get', HIDDEN), ('lifecycle', 'get', '--include-hidden-nodes', HIDDEN))
    # nodes: the managed ones only (not the plain node, not this CLI's own), hidden ones with -a; sorted
    for result in (listed, every, count, state, state_relative, states, transitions, graph, hidden_included):
        assert result.returncode == 0 and 'Traceback' not in result.stderr, result.stderr
    names = listed.stdout.splitlines()
    assert STEADY in names and MOVING in names and HIDDEN not in names and PLAIN not in names, listed.stdout
    assert names == sorted(names) and not [n for n in names if '_ros2cli_' in n]
    assert HIDDEN in every.stdout.splitlines() and set(names) < set(every.stdout.splitlines()), every.stdout
    assert count.stdout == f'{len(names)}\n'

    # get: `label [id]`; with no node, every managed node's, each after its name
    assert state.stdout == state_relative.stdout == 'unconfigured [1]\n'
    assert f'{STEADY}: unconfigured [1]' in states.stdout.splitlines(), states.stdout
    assert_one_line_error(hidden, 'Node not found', code=1)      # as the real tool: hidden unless asked for
    assert hidden_included.stdout == 'unconfigured [1]\n'

    # list: the transitions from the current state; -a: the whole graph (rcl_lifecycle's default one)
    assert transitions.stdout.splitlines() == _transition_lines(('configure', 1, 'unconfigured', 'configuring'),
                                                                ('shutdown', 5, 'unconfigured', 'shuttingdown'))
    graph_lines = graph.stdout.splitlines()
    assert len(graph_lines) == 3 * 25 and graph_lines[:6] == _transition_lines(
        ('configure', 1, 'unconfigured', 'configuring'), ('transition_success', 10, 'configuring', 'inactive'))
    assert _transition_lines(('shutdown', 7, 'active', 'shuttingdown'))[0] in graph_lines
    assert nodes.steady.calls == []


def test_bad_input_fails_with_one_line(nodes):
    unavailable, unknown, unavailable_id, no_node_get, no_node_set, no_node_list, sub_verb = ros2_concurrently(
        ('lifecycle', 'set', STEADY, 'activate'), ('lifecycle', 'set', STEADY, 'frobnicate'),
        ('lifecycle', 'set', STEADY, '3'),
        ('lifecycle', 'get', NO_NODE, '--spin-time', '0.5'),
        ('lifecycle', 'set', NO_NODE, 'configure', '--spin-time', '0.5'),
        ('lifecycle', 'list', NO_NODE, '--spin-time', '0.5'), ('lifecycle', 'frobnicate'))
    # a transition not available from the node's state (by label or id), or no transition at all: as ros2lifecycle
    # says it, on one line
    for result in (unavailable, unknown, unavailable_id):
        assert_one_line_error(result, 'Unknown transition requested, available ones are: configure [1], shutdown [5]',
                              code=1)
    for result in (no_node_get, no_node_set, no_node_list):
        assert_one_line_error(result, 'Node not found', code=1)
    assert_one_line_error(sub_verb, "unknown sub-verb 'frobnicate'; the sub-verbs are: get, list, nodes, set", code=2)
    assert nodes.steady.calls == []   # nothing reached the node's callbacks


def test_set_walks_a_node_through_its_states(nodes):
    moving = nodes.moving
    configured = ros2('lifecycle', 'set', MOVING, 'configure')
    assert configured.returncode == 0 and configured.stdout == 'Transitioning successful\n', configured.stderr
    # the node's on_configure ran (the service answers after it) and made its publisher
    assert moving.calls == ['configure'] and moving.publisher is not None
    assert moving.count_publishers(CONFIGURED_TOPIC) == 1

    state, transitions = ros2_concurrently(('lifecycle', 'get', MOVING), ('lifecycle', 'list', MOVING))
    assert state.stdout == 'inactive [2]\n', state.stderr
    assert transitions.stdout.splitlines() == _transition_lines(('cleanup', 2, 'inactive', 'cleaningup'),
                                                                ('activate', 3, 'inactive', 'activating'),
                                                                ('shutdown', 6, 'inactive', 'shuttingdown'))

    # the node refuses: one line, non-zero (the real tool exits 0 here), and it stays inactive
    moving.refuse_cleanup = True
    assert_one_line_error(ros2('lifecycle', 'set', MOVING, 'cleanup'), 'Transitioning failed', code=1)
    assert moving.calls == ['configure', 'cleanup']

    activated = ros2('lifecycle', 'set', MOVING, '3')   # by id: activate, from inactive only
    assert activated.returncode == 0 and activated.stdout == 'Transitioning successful\n', activated.stderr
    assert moving.calls == ['configure', 'cleanup', 'activate']
    state, cleanup = ros2_concurrently(('lifecycle', 'get', MOVING), ('lifecycle', 'set', MOVING, 'cleanup'))
    assert state.stdout == 'active [3]\n', state.stderr
    assert_one_line_error(cleanup, 'Unknown transition requested, available ones are: deactivate [4], shutdown [7]',
                          code=1)

"""Contract of node_runtime._rclpy_private: the installed rclpy is the pinned one, and every private
entity the workspace uses still behaves as the module relies on. An rclpy upgrade fails here."""
import re
import time

import pytest

from capacity_testing import REPO
from node_runtime import _rclpy_private as private


def _node(context, name, **kwargs):
    from rclpy.node import Node

    return Node(name, context=context, **kwargs)


def test_installed_rclpy_is_the_pinned_version_and_the_requirements_pin_it():
    text = (REPO / 'launch_scripts' / 'requirements.txt').read_text()
    pin = re.search(r'^ros-jazzy-rclpy(?:\[[^\]]*\])?==(\S+)', text, re.M)
    assert pin is not None, 'launch_scripts/requirements.txt does not pin ros-jazzy-rclpy'
    assert pin.group(1) == private.PINNED_RCLPY
    assert private.rclpy_version() == private.PINNED_RCLPY, (
        f'rclpy {private.rclpy_version()} is installed, node_runtime/_rclpy_private.py was written for '
        f'{private.PINNED_RCLPY}: re-check its private API, then bump PINNED_RCLPY')


def test_rcl_error_is_what_init_raises_on_bad_ros_args():
    import rclpy

    ctx = rclpy.Context()
    with pytest.raises(private.RCLError, match="Couldn't parse parameter override rule"):
        rclpy.init(args=['--ros-args', '-p', 'rate_hz:='], context=ctx)
    rclpy.try_shutdown(context=ctx)


def test_parameter_overrides_are_the_values_given_before_declaration(tmp_path):
    import rclpy
    from rclpy.parameter import Parameter

    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    from_file: [1.0, 2.0]\n    other_node_only: 1\n'
                      'someone_else:\n  ros__parameters:\n    not_mine: true\n')
    ctx = rclpy.Context()
    rclpy.init(args=['--ros-args', '--params-file', str(params), '-p', 'rate_hz:=20', '-p', 'name:=x'],
               context=ctx)
    try:
        node = _node(ctx, 'contract_overrides')
        got = private.parameter_overrides(node)
        assert set(got) == {'from_file', 'other_node_only', 'rate_hz', 'name'}
        assert got['rate_hz'].type_ == Parameter.Type.INTEGER and got['rate_hz'].value == 20
        assert got['from_file'].type_ == Parameter.Type.DOUBLE_ARRAY and list(got['from_file'].value) == [1.0, 2.0]
        assert got['name'].value == 'x'
        assert not node.has_parameter('rate_hz')          # given, not declared
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def _spin_wait_set(ws, subs, timers, until, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready_subs, ready_timers = ws.wait(subs, timers, 0.1e9)
        for s in ready_subs:
            private.take_all(s)
        for t in ready_timers:
            private.call_timer_if_ready(t)
        if until():
            return True
    return until()


def test_wait_set_and_take_all_deliver_every_message_to_both_callback_kinds(context):
    from std_msgs.msg import Int32

    node = _node(context, 'contract_take')
    only, with_info = [], []
    sub1 = node.create_subscription(Int32, 'contract_topic', only.append, 100)
    sub2 = node.create_subscription(Int32, 'contract_topic', lambda m, info: with_info.append((m, info)), 100)
    pub = node.create_publisher(Int32, 'contract_topic', 100)
    ws = private.LeanWaitSet(context)
    # nothing published yet: the wait times out with nothing ready
    t0 = time.monotonic()
    assert ws.wait([sub1, sub2], [], 0.05e9) == ([], [])
    assert time.monotonic() - t0 >= 0.04
    deadline = time.monotonic() + 10.0
    while pub.get_subscription_count() < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    for k in range(5):
        pub.publish(Int32(data=k))
    assert _spin_wait_set(ws, [sub1, sub2], [], lambda: len(only) == 5 and len(with_info) == 5)
    assert [m.data for m in only] == [0, 1, 2, 3, 4]
    assert [m.data for m, _ in with_info] == [0, 1, 2, 3, 4]
    assert all(info['source_timestamp'] > 0 for _, info in with_info)   # rclpy's MessageInfo dict
    assert private.take_all(sub1) == 0                                  # all taken: none left
    node.destroy_node()


def test_timer_is_called_once_per_period_and_not_before(context):
    node = _node(context, 'contract_timer')
    calls = []
    created = time.monotonic()
    timer = node.create_timer(0.05, lambda: calls.append(time.monotonic()))
    assert private.call_timer_if_ready(timer) is False                  # not due yet
    ws = private.LeanWaitSet(context)
    assert _spin_wait_set(ws, [], [timer], lambda: len(calls) == 4)
    # once per period and never before its time: the k-th call (0-based) not before k + 1 periods after the
    # timer was made (a fixed-rate timer: after a late call the next one may follow sooner, on schedule;
    # measured once under load: gaps 50.1, 62.5, 37.4 ms)
    due = [c - created - (k + 1) * 0.05 for k, c in enumerate(calls)]
    assert all(d >= -0.002 for d in due), due
    assert private.call_timer_if_ready(timer) is False                  # just called: not due
    node.destroy_node()

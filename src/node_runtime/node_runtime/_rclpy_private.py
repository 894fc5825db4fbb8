"""Every use of rclpy's private API in the workspace, in one place.

Written for, and pinned to, **rclpy 7.1.6** (ROS 2 Jazzy; the wheel ``ros-jazzy-rclpy==7.1.6`` of
``launch_scripts/requirements.txt``). ``test/ros/test_rclpy_private.py`` asserts that the installed
rclpy is that version and exercises each entity below, so an rclpy upgrade fails there, loudly, and
nowhere else: re-check each item against the new rclpy's ``executors.py`` / ``node.py`` and bump
:data:`PINNED_RCLPY` with the requirements pin.

What is private, and why no public API replaces it (measured: ``test/benchmarks/bench_spinners.py``):

- :data:`RCLError` (``rclpy_implementation.RCLError``): what ``rclpy.init`` raises on unusable
  ``--ros-args``; rclpy exports no public name for it.
- :func:`parameter_overrides` (``Node._parameter_overrides``): the values given to the node (params
  files, ``-p``) before it declares them; rclpy 7.1 has no accessor. Public alternatives are a
  second node with ``automatically_declare_parameters_from_overrides`` (a duplicate node name in
  the graph) or re-parsing rcl's arguments (``--params-file`` wildcards, node-name matching).
- :class:`LeanWaitSet`, :func:`take_all`, :func:`call_timer_if_ready` (``_rclpy.WaitSet``,
  ``Subscription.handle.take_message``, ``Subscription._callback_type``, ``Timer.handle.call_timer``):
  the lean spinner's wait on a few subscriptions and timers, doing what
  ``Executor._take_subscription`` / ``_take_timer`` do. rclpy's executor rebuilds a wait set of every
  entity of the node for each callback. The public ways to shrink that set (the nodes without their
  default QoS event handlers and type-description service, ``rclpy.spin``) were measured against it
  (capacity_node, 3 runs, 2 cores at load average 7-10): node CPU per ArmCapacity relative to
  ``rclpy.spin`` 0.89 / 0.81 / 0.81 (public) against 0.71 / 0.83 / 0.81 (lean), latency p50 3.9 / 3.2 /
  5.2 ms against 0.75 / 2.8 / 1.9 ms. Not a clear CPU win, a latency win in every run; the public way
  also loses the incompatible-QoS warnings (the default handlers) and runs timers before messages (the
  lean spinner takes the samples first, so a tick sees the samples that arrived with its /clock). Kept;
  re-measure on an idle machine (``test/benchmarks/bench_spinners.py --rate 200 --repeat 5``).
"""
from rclpy.impl.implementation_singleton import rclpy_implementation as _impl
from rclpy.subscription import Subscription

__all__ = ['PINNED_RCLPY', 'RCLError', 'LeanWaitSet', 'call_timer_if_ready', 'parameter_overrides',
           'rclpy_version', 'take_all']

PINNED_RCLPY = '7.1.6'

RCLError = _impl.RCLError


def rclpy_version():
    """The installed rclpy's version: the pip wheel's (whose ``share/rclpy/package.xml`` says 7.1.5 for the
    7.1.6 wheel), else, in a ROS 2 install without the wheel, its ``package.xml`` in the ament index."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version('ros-jazzy-rclpy')
    except PackageNotFoundError:
        import xml.etree.ElementTree as ET

        from ament_index_python.packages import get_package_share_directory

        return ET.parse(get_package_share_directory('rclpy') + '/package.xml').getroot().findtext('version')


def parameter_overrides(node):
    """``{name: rclpy.parameter.Parameter}`` given to ``node`` (params files, ``-p``), declared or not.

    A different rclpy without the attribute degrades to ``{}`` (the unknown-name warning and the
    ``-p x:=20`` int-to-double conversion are then lost, nothing else).
    """
    return getattr(node, '_parameter_overrides', {}) or {}


def take_all(sub):
    """Run ``sub``'s callback for every message that has arrived (as the executor would); returns how many."""
    n = 0
    message_only = sub._callback_type is Subscription.CallbackType.MessageOnly
    with sub.handle:
        while True:
            info = sub.handle.take_message(sub.msg_type, sub.raw)
            if info is None:
                return n
            if message_only:
                sub.callback(info[0])
            else:
                sub.callback(*info)
            n += 1


def call_timer_if_ready(timer):
    """If ``timer`` is due, mark it called and run its callback (as the executor would); True if it ran."""
    with timer.handle:
        if not timer.handle.is_timer_ready():
            return False
        timer.handle.call_timer()
    timer.callback()
    return True


class LeanWaitSet:
    """A wait set of a few subscriptions and timers of one context (nothing else of the node)."""

    def __init__(self, context):
        self.context = context
        self._size = None
        self._wait_set = None

    def wait(self, subscriptions, timers, timeout_ns):
        """Wait up to ``timeout_ns`` (>= 0) for one of them; returns (ready subscriptions, timers that may be due).

        A timer is listed when the wait set says so or its handle reports it ready (a ready timer
        the wait missed); :func:`call_timer_if_ready` decides.
        """
        size = (len(subscriptions), len(timers))
        if size != self._size:
            self._wait_set = _impl.WaitSet(size[0], 0, size[1], 0, 0, 0, self.context.handle)
            self._size = size
        ws = self._wait_set
        with self.context.handle:
            ws.clear_entities()
            for s in subscriptions:
                ws.add_subscription(s.handle)
            for t in timers:
                ws.add_timer(t.handle)
            ws.wait(max(0, int(timeout_ns)))
        ready_subs = set(ws.get_ready_entities('subscription'))
        ready_timers = set(ws.get_ready_entities('timer'))
        return ([s for s in subscriptions if s.handle.pointer in ready_subs],
                [t for t in timers if t.handle.pointer in ready_timers or t.handle.is_timer_ready()])

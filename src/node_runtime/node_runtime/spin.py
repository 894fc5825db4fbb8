"""A lean replacement of ``rclpy.spin(node)`` for nodes whose work is a few subscriptions and timers.

rclpy's Python executor rebuilds a wait set of every entity of the node (7 parameter/type
services, the QoS event handlers of each publisher and subscription, ...) for every callback it
runs: ~0.3-0.5 ms of CPU per message on the 2-core target, more than the capacity computation
itself, and at 40 Hz x 3 callbacks per node it is what the lockstep simulation waits for.
``spin_lean`` waits on the node's subscriptions and timers only, takes every message that has
arrived and runs the callbacks the way the executor does (the same ``take_message`` /
``call_timer`` calls; messages first, then the timers that are due, so a tick triggered by a
/clock message sees the samples that arrived with it), and lets a SingleThreadedExecutor serve
everything else (services, event handlers, guard conditions) every ``serve_period`` s.

rclpy's EventsExecutor (rclpy.experimental, rclpy 7.1) would be the other way to cut the cost,
but it does not drive ROS-time timers under ``use_sim_time`` (the tick never fires; it spins
at 100 % CPU), so it cannot run these nodes.

The wait, take and timer calls are rclpy private API: they live in :mod:`node_runtime._rclpy_private`
(pinned to rclpy 7.1.6, with a contract test), this module uses public API only.
"""
import time

from rclpy.callback_groups import CallbackGroup
from rclpy.executors import (ExternalShutdownException, ShutdownException, SingleThreadedExecutor,
                             TimeoutException)

from node_runtime._rclpy_private import LeanWaitSet, call_timer_if_ready, take_all

__all__ = ['spin', 'spin_lean', 'spin_observer', 'wake_period_parameter', 'serve_ready', 'new_executor', 'nodes_of',
           'release_executor', 'InputWait', 'take_over']


class _Lean(CallbackGroup):
    """The callback group of the subscriptions and timers this module runs itself: never the executor's. Left
    in the executor's wait set, every message that arrived made each serve run up to ``max_callbacks`` callbacks
    through the executor (its full wait set rebuilt each time: ~3 ms with the recorder's 25 subscriptions),
    which is what the lean path exists to avoid (cProfile of a run: 14 of the recorder's 18 CPU s)."""

    def can_execute(self, entity):
        return False

    def beginning_execution(self, entity):
        return False

    def ending_execution(self, entity):
        pass


_LEAN = _Lean()


def take_over(entities):
    """Take ``entities`` (subscriptions, timers) out of every executor's hands: this module runs their callbacks
    (the executor skips an entity whose callback group says it cannot execute)."""
    for entity in entities:
        entity.callback_group = _LEAN


def new_executor(node):
    """A SingleThreadedExecutor serving ``node`` (``run_node`` builds it before rclpy's signal handlers are
    installed: a Ctrl-C then shuts the context down from rclpy's thread, and an executor being built on it
    fails half-way, its ``__del__`` printing a traceback; seen in CI)."""
    executor = SingleThreadedExecutor(context=node.context)
    for member in nodes_of(node):
        executor.add_node(member)
    return executor


def nodes_of(node):
    """The rclpy nodes of ``node``: itself, or a :class:`node_runtime.compose.NodeGroup`'s."""
    return getattr(node, 'nodes', None) or [node]


def release_executor(executor, node):
    """Take ``node`` (or a group's nodes) out of ``executor`` and shut it down."""
    for member in nodes_of(node):
        executor.remove_node(member)
    executor.shutdown(timeout_sec=0.0)


def spin(node, executor=None):
    """``rclpy.spin(node)`` on ``executor`` (default: one of its own, shut down after)."""
    own = executor is None
    executor = new_executor(node) if own else executor
    try:
        while node.context.ok():
            executor.spin_once()
    finally:
        if own:
            release_executor(executor, node)


def spin_lean(node, until=None, serve_period=0.25, executor=None, wake_period=0.0):
    """Spin ``node`` until its context shuts down or ``until()`` is true (checked every wake-up); ``executor``
    serves the rest (default: one of its own, shut down after).

    ``wake_period`` (s of wall time, 0: none): wake at most once per period and take everything that arrived
    meanwhile, for an observer off the control path (the bag recorder: 10 ms halves its CPU in a default run,
    0.61-0.69 -> 0.32-0.34 s; the marker nodes' 10 Hz work is not the wake-ups, 2 ms saved nothing there). Every
    sample still arrives (the readers' histories hold what a period brings). It did not change the lockstep
    experiment's real-time factor, which the serial sim -> capacity -> split chain bounds (measured A/B).

    Callbacks must be plain functions (no coroutines), as in this package's nodes.
    """
    context = node.context
    own = executor is None
    executor = new_executor(node) if own else executor
    wait_set = LeanWaitSet(context)
    next_serve = 0.0
    woke = -wake_period
    try:
        while context.ok() and not (until is not None and until()):
            if wake_period > 0.0:
                pause = woke + wake_period - time.monotonic()
                if pause > 0.0:
                    time.sleep(pause)
            now = time.monotonic()
            if now >= next_serve:
                next_serve = now + serve_period
                if not serve_ready(executor, context):
                    return
            subs = list(node.subscriptions)  # a node may create more while it runs: taken over here each time
            timers = [t for t in node.timers if not t.is_canceled()]
            take_over(subs)
            take_over(timers)
            ready_subs, ready_timers = wait_set.wait(subs, timers, (next_serve - time.monotonic()) * 1e9)
            if not context.ok():
                return
            if ready_subs or ready_timers:
                woke = time.monotonic()  # the period runs from a take: after an idle wait, not at once again
            for s in ready_subs:
                take_all(s)
            for t in ready_timers:
                call_timer_if_ready(t)
    finally:
        if own:
            release_executor(executor, node)


def spin_observer(node, executor=None):
    """:func:`spin_lean` with the node's ``wake_period`` parameter (an observer's batching, see there)."""
    return spin_lean(node, executor=executor, wake_period=node.get_parameter('wake_period').value)


def wake_period_parameter(default):
    """An observer node's parameter table entry (``**wake_period_parameter(s)`` in its PARAMETERS), read by
    :func:`spin_observer`; ``default`` s. A node with sim-time timers keeps it below the sim's chunk in wall time
    (a timer fires at most once per wake-up)."""
    return {'wake_period': (
        float(default), 's of wall time: wake at most once per period and take what arrived meanwhile (an observer '
        'off the control path leaves the CPU to the nodes a lockstep simulation waits for; nothing is dropped: the '
        'history holds a period of messages); 0: wake for every message', {'range': (0.0, 1.0)})}


def serve_ready(executor, context, max_callbacks=16):
    """Run what is ready of the node's other entities (services, QoS events, ...; up to ``max_callbacks``),
    stopping at the first wait that finds nothing: when idle that is one wait, not ``max_callbacks``
    (~0.2 ms each: the executor's wait set holds every entity of the node). False once the context is down."""
    for _ in range(max_callbacks):
        try:
            handler, _, _ = executor.wait_for_ready_callbacks(timeout_sec=0.0)
        except TimeoutException:
            return True
        except (ShutdownException, ExternalShutdownException):
            return False
        handler()
        if handler.exception() is not None:
            raise handler.exception()
        if not context.ok():
            return False
    return True


class InputWait:
    """Waits for and takes the messages of a few subscriptions only, without the executor.

    For a node whose hot path is waiting for its next inputs (the simulation's lockstep wait for the
    setpoints): rclpy's Python executor rebuilds a wait set of every entity of the node (publishers'
    event handlers, parameter services, ...) for each message, ~0.3-0.5 ms of CPU per message on the
    2-core target. This waits on ``subscriptions`` alone and runs their callbacks as the executor would
    (the lean spinner's wait and take, :mod:`node_runtime._rclpy_private`); an executor must still serve
    everything else of the node (:func:`serve_ready`).
    """

    def __init__(self, node, subscriptions):
        self.subs = list(subscriptions)
        take_over(self.subs)
        self.wait_set = LeanWaitSet(node.context)

    def take(self) -> int:
        """Run the callback of every message that has arrived; returns how many."""
        return sum(take_all(sub) for sub in self.subs)

    def wait(self, timeout: float) -> int:
        """Take what has arrived; if nothing, wait up to ``timeout`` s for a message and take it."""
        n = self.take()
        if n or timeout <= 0.0:
            return n
        self.wait_set.wait(self.subs, [], int(timeout * 1e9))
        return self.take()

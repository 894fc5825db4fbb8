"""Lifecycle nodes of the suite (``rclpy.lifecycle.LifecycleNode``, rclpy 7.1): what they need beyond rclpy's.

rclpy 7.1's ``change_state`` service looks a transition given by *label* up safely (an unknown one answers
``success: false``), but one given by *id* that the current state does not offer raises rcl's error out of the
service callback, which stops the node's spin: any client (a lifecycle manager, a script) could stop a node
with one bad request. :func:`guard_change_state` makes that request answer ``success: false`` with a warning,
as the label path does. It also swallows an exception raised by a transition callback without a word (the
transition just fails): :func:`logged_transition` logs it first.
"""
import functools
import traceback

from rclpy.lifecycle import TransitionCallbackReturn

from node_runtime._rclpy_private import RCLError

__all__ = ['guard_change_state', 'logged_transition']


def logged_transition(method):
    """Decorator for a lifecycle node's ``on_configure`` ... ``on_shutdown``: an exception is logged (its
    traceback at ERROR) and the transition returns ERROR, as rclpy would have, silently."""
    @functools.wraps(method)
    def wrapper(self, state):
        try:
            return method(self, state)
        except Exception:   # noqa: BLE001 - rclpy turns any exception into ERROR; this one says which
            self.get_logger().error(f'lifecycle: {method.__name__} failed:\n{traceback.format_exc()}')
            return TransitionCallbackReturn.ERROR
    return wrapper


def guard_change_state(node):
    """Wrap ``node``'s ``~/change_state`` service callback so that a transition the current state does not offer
    is refused (``success: false``, a warning naming it) instead of raising; returns the service."""
    for service in node.services:
        if service.srv_name == node.get_fully_qualified_name() + '/change_state':
            break
    else:
        raise ValueError(f'{node.get_fully_qualified_name()} has no change_state service (not a lifecycle node, '
                         'or built without its communication interface)')
    callback = service.callback

    def guarded(request, response):
        try:
            return callback(request, response)
        except RCLError as err:
            why = ' '.join(str(err).split()) or 'not available'
            node.get_logger().warning(f'lifecycle: transition {request.transition.id} refused: not available from '
                                      f'the current state ({why})')
            response.success = False
            return response

    service.callback = guarded
    return service

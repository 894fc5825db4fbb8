"""Shared rclpy runtime for every node of the workspace (the application's nodes and the simulated robot).

- :mod:`node_runtime.runtime`: ``run_node`` (clean exit 0 on Ctrl-C/SIGTERM, one line and exit 2 on bad
  arguments or parameters).
- :mod:`node_runtime.signals`: ``interrupt_on_sigterm`` for command-line tools (no rclpy import).
- :mod:`node_runtime.params`: parameters declared with descriptions, ranges, choices and ``read_only``.
- :mod:`node_runtime.spin`: the lean spinner, and `InputWait` (a wait on a few subscriptions only, for the simulation's
  lockstep inputs).
- :mod:`node_runtime.stamps`: ``builtin_interfaces/Time`` to and from nanoseconds and seconds (the one conversion).
- :mod:`node_runtime.lifecycle`: ``guard_change_state`` (a transition the state does not offer is refused, not
  raised out of the spin).
- :mod:`node_runtime._rclpy_private`: the one module that uses rclpy's private API (pinned to rclpy 7.1.6
  by ``test/ros/test_rclpy_private.py``).
"""

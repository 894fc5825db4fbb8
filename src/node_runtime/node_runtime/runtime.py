"""The one `main()` of every node of the suite (Jazzy style, see ros2/examples), and the exit rules
every entry point of the suite follows:

- Ctrl-C (SIGINT) or SIGTERM: a clean stop, no traceback, exit code 0 (as ``ros2 run``,
  ``ros2 bag record`` and the project's fallback ``ros2`` do);
- bad input (a parameter, a ``--params-file``, a ``--ros-args`` rule, a file given on the command
  line): one line naming it, exit code 2.
"""
import faulthandler
import gc
import os
import re
import sys
import time

import rclpy
import rclpy.node
import rclpy.signals
import rclpy.utilities
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from node_runtime._rclpy_private import RCLError
from node_runtime.spin import new_executor, release_executor, spin as spin_default
from node_runtime.params import ParameterError
from node_runtime.signals import StopSignals, ignore_while_exiting

__all__ = ['run_node', 'ros_args_error', 'EXIT_INTERRUPTED', 'EXIT_BAD_INPUT']

EXIT_INTERRUPTED = 0   # Ctrl-C / SIGTERM
EXIT_BAD_INPUT = 2
TEARDOWN_LIMIT = 30.0   # s: longest the node's teardown may take before it is cut short (exit 1)


_RCL_TAIL = re.compile(r',? at /\S+:\d+')


def ros_args_error(err):
    """One line for an RCLError raised by ``rclpy.init`` on unusable ``--ros-args``, naming the
    file or rule (None when ``err`` is not about the arguments)."""
    text = str(err)
    m = re.search(r"Couldn't parse params file: '--params-file (.*?)'\. Error: (.*)", text, re.S)
    if m:
        path, why = m.group(1), ' '.join(_RCL_TAIL.sub('', m.group(2)).split())
        if not os.path.exists(path):
            return f'--params-file {path}: no such file'
        if os.path.isdir(path) or not os.access(path, os.R_OK):
            return f'--params-file {path}: not a readable file'
        return (f'--params-file {path}: not a ROS 2 parameters file ({why}; expected '
                '"<node name>: ros__parameters: {name: value, ...}")')
    m = re.search(r"Couldn't parse parameter override rule: '-p (.*?)'\.(?: Error: (.*))?", text, re.S)
    if m:
        rule = m.group(1)
        name, sep, value = rule.partition(':=')
        if sep and name and not value.strip():
            return (f"-p {rule}: parameter '{name}' has an empty value (give one, e.g. "
                    f"-p {name}:=1.0; an empty string is -p {name}:=\"''\")")
        return f'-p {rule}: not a parameter rule (expected -p name:=value)'
    m = re.search(r"Couldn't parse (.*?): '(.*?)'\.", text, re.S)
    if m:
        return f"--ros-args: cannot parse the {m.group(1)} '{m.group(2)}'"
    if 'rcl_init' in text or 'failed to initialize rcl' in text:
        return 'cannot initialise ROS: ' + ' '.join(_RCL_TAIL.sub('', text).split())
    return None


def run_node(make_node, name, args=None, spin=None, cleanup=None):
    """Init rclpy, build the node, spin it until Ctrl-C, shut down cleanly; exit 2 on a ParameterError
    or unusable ``--ros-args`` (e.g. a missing or malformed ``--params-file``), one line naming it.

    Parameters
    ----------
    make_node : callable () -> rclpy.node.Node
        or a :class:`node_runtime.compose.NodeGroup` (several nodes of one process, spun and destroyed together).
    name : str
        Logger name for start-up errors.
    spin : callable (node, executor=...) -> None
        How to run the node (default :func:`node_runtime.spin.spin`, ``rclpy.spin``); may raise ParameterError
        later (e.g. a configuration problem found after discovery). A returned int is the exit code.
        ``executor``: a SingleThreadedExecutor serving the node, built before rclpy's signal handlers are
        installed (so a Ctrl-C cannot cut its construction short) and shut down by ``run_node``.
    cleanup : callable (node) -> None, optional
        Called before the node is destroyed (e.g. to close a bag); after Ctrl-C / SIGTERM, when
        the context is already shut down, after it is destroyed (only non-ROS work then).
    """
    # A crash in native code (rcl, rmw, numba, MuJoCo) prints every thread's Python stack on stderr
    # before the process dies, so a node's log says where it was (cheap: a signal handler only).
    if not faulthandler.is_enabled():
        faulthandler.enable()
    # Ctrl-C / SIGTERM while ROS starts and the node is built only sets stop.requested: rclpy's handlers
    # (which shut the context down, and then chain to StopSignals') are installed once the node is
    # built, so construction finishes on a valid context (its log lines reach /rosout) and the node is
    # then stopped and destroyed in order.
    if spin is None:
        spin = spin_default
    stop = StopSignals()
    # rcl logs its own '[ERROR] [rcl]: Failed to parse global arguments' before raising: quiet it
    # during init, so that bad arguments give the one line below (logging is configured, with any
    # --log-level of the arguments, by the init itself).
    quiet = rclpy.logging.get_logger_level('rcl')
    rclpy.logging.set_logger_level('rcl', rclpy.logging.LoggingSeverity.FATAL)
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        if rclpy.logging.get_logger_level('rcl') == rclpy.logging.LoggingSeverity.FATAL:
            rclpy.logging.set_logger_level('rcl', quiet)
    except RCLError as err:
        line = ros_args_error(err)
        if line is None:
            raise
        rclpy.logging.get_logger(name).fatal(line)
        sys.exit(EXIT_BAD_INPUT)
    node = executor = None
    code = 0
    try:
        node = make_node()
        executor = new_executor(node)
        # What start-up built (modules, numba's and LLVM's object graphs, the robot model) lives as long as the node:
        # out of the collector's generations, a full collection during the run scans only what the run allocated
        # (one took 0.31 s mid-run in the observers' process, 85 ms in the sim's, on the lockstep path)
        gc.freeze()
        if not stop.requested:
            rclpy.signals.install_signal_handlers(SignalHandlerOptions.ALL)
            stop.phase = 'running'
            if not stop.requested:   # not in the instant before the phase changed
                code = _profiled(spin, name)(node, executor=executor) or 0
    except ParameterError as err:
        rclpy.logging.get_logger(name).fatal(str(err))
        code = EXIT_BAD_INPUT
        if node is None:
            _watch_teardown()
            _destroy_half_built(err)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = EXIT_INTERRUPTED
    except RCLError:
        if rclpy.ok():
            raise
        # Ctrl-C / SIGTERM shut the context down while a callback was publishing: a clean stop.
        code = EXIT_INTERRUPTED
    except (RuntimeError, TypeError):
        if not stop.requested:
            raise
        # the stop signal's KeyboardInterrupt raised inside a pybind11 call (rclpy converting a taken message's
        # arguments) comes out as pybind's RuntimeError / TypeError: still the clean stop it was (seen in CI)
        code = EXIT_INTERRUPTED
    finally:
        stop.phase = 'stopping'
        _watch_teardown()
        if executor is not None:
            release_executor(executor, node)
        if node is not None:
            # After a stop signal the context may still look ok: rclpy's handler shuts it down from a thread of its
            # own, which may not have run yet (a composed recorder's last log line once failed on /rosout).
            if rclpy.ok() and stop.requested is None:
                if cleanup is not None:
                    try:
                        _run_unwatched(cleanup, node)
                    except RCLError:
                        if rclpy.ok():
                            raise
                        # Ctrl-C / SIGTERM arrived during the cleanup: its ROS work is moot now.
                node.destroy_node()
            else:
                # Stopped by Ctrl-C / SIGTERM: the context is gone or going (rclpy's thread shuts it down), so is
                # the node's /rosout (its logger would print 'Failed to publish log message to rosout'): destroy
                # the node first, then let cleanup do its non-ROS work (close a bag, log).
                node.destroy_node()
                if cleanup is not None:
                    _run_unwatched(cleanup, node)
        _shut_down_ros()
        faulthandler.cancel_dump_traceback_later()
        ignore_while_exiting()
    if code:
        sys.exit(code)


def _profiled(spin, name):
    """``spin`` itself, or, with ``CAPACITY_PROFILE_DIR`` set (a developer's tool: where a node's CPU goes),
    ``spin`` under cProfile (the thread's CPU time) writing ``<dir>/<name>-<pid>.prof`` when it returns or is
    interrupted."""
    directory = os.environ.get('CAPACITY_PROFILE_DIR')
    if not directory:
        return spin

    def profiled(node, executor):
        import cProfile

        profile = cProfile.Profile(time.thread_time)   # CPU of this (the spinning) thread, not wall time
        try:
            return profile.runcall(spin, node, executor=executor)
        finally:
            os.makedirs(directory, exist_ok=True)
            profile.dump_stats(os.path.join(directory, f'{name}-{os.getpid()}.prof'))
    return profiled


def _watch_teardown():
    """A middleware teardown that never returns (Fast DDS can deadlock deleting an endpoint, rarely: seen once in
    CI, a node exiting on a bad parameter hung for minutes) must not leave the process hanging: after
    ``TEARDOWN_LIMIT`` the faulthandler's own thread (it needs no GIL, which a hung native call may hold) prints
    every thread's stack on stderr and exits 1."""
    faulthandler.dump_traceback_later(TEARDOWN_LIMIT, exit=True)


def _run_unwatched(cleanup, node):
    """The node's own cleanup (e.g. closing a long bag) takes what it takes: not bounded by the watchdog."""
    faulthandler.cancel_dump_traceback_later()
    try:
        cleanup(node)
    finally:
        _watch_teardown()


def _destroy_half_built(err):
    """Destroy the node whose constructor raised ``err`` (after ``Node.__init__`` made its DDS entities), in
    rclpy's order (its endpoints, then the node), instead of leaving it to the garbage collector when ``err`` is
    dropped: rclpy destroys a node's objects expressly because the collector's order can hang the middleware
    (ros2/rclpy#456)."""
    tb = err.__traceback__
    while tb is not None:
        candidate = tb.tb_frame.f_locals.get('self')
        if isinstance(candidate, rclpy.node.Node) and getattr(candidate, 'handle', None) is not None:
            try:
                candidate.destroy_node()
            except Exception:   # noqa: BLE001 - a half-built node may lack what destroy_node expects
                pass
            return
        tb = tb.tb_next


def _shut_down_ros():
    """Tear ROS down in order while the interpreter is whole, as ``rclpy.shutdown()`` does and more:
    shut the context down, join rclpy's signal-handling thread, destroy the context (the DDS
    participant and its threads). ``rclpy.try_shutdown()`` alone leaves the last two to the
    interpreter's finalisation and C++ static destructors, where their order is not ours."""
    context = rclpy.utilities.get_default_context()
    rclpy.try_shutdown()
    rclpy.signals.uninstall_signal_handlers()   # back to StopSignals, still 'stopping'
    context.destroy()

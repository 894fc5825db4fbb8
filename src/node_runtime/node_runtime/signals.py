"""Signal handling of the suite's entry points, without importing rclpy (command-line tools load fast).

Ctrl-C (SIGINT) and SIGTERM are a clean stop, exit code 0, no traceback, at any moment of a process's
life. Three phases:

- start-up (interpreter, imports: numpy, pinocchio, rclpy and MuJoCo take ~1 s): nothing needs cleaning
  up, so :func:`exit_on_interrupt` ends the process at once. The executables install it first thing
  (:func:`run_main`, their console_scripts target), and the fallback ``ros2 run`` blocks both signals
  across its ``exec`` of such an executable, so that one arriving before that line is held, then acted
  on (not turned into a KeyboardInterrupt traceback, nor lost);
- ROS set-up and running: :class:`StopSignals` (``node_runtime.runtime.run_node``);
- non-node tools: :func:`interrupt_on_sigterm`.
"""
import gc
import importlib
import os
import signal
import sys

__all__ = ['STOP_SIGNALS', 'StopSignals', 'exit_on_interrupt', 'ignore_while_exiting', 'interrupt_on_sigterm',
           'stop_requested', 'run_main', 'run_tool', 'skip_the_final_collection', 'import_held']

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _exit_now(signum, frame):
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:   # a flush interrupted by this very signal: what is lost was not written yet
            pass
    os._exit(0)


def _install(handler):
    """``handler`` for SIGTERM, and for SIGINT unless it is ignored (a background job of a shell without
    job control, as rclpy's own handlers leave it); then unblock both (held by the fallback ``ros2 run``
    across its exec), so that one sent earlier is acted on now."""
    signal.signal(signal.SIGTERM, handler)
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, handler)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


def exit_on_interrupt():
    """Until the entry point takes over: Ctrl-C / SIGTERM end the process at once, exit code 0."""
    _install(_exit_now)


def ignore_while_exiting():
    """Ignore SIGINT / SIGTERM for the rest of the process, once it is stopping: the interpreter's
    finalisation resets every Python handler to the default (a Ctrl-C then would end it as killed by
    SIGINT) but leaves an ignored signal ignored."""
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)


def skip_the_final_collection():
    """Let the interpreter's exit skip collecting the objects alive now: its module teardown collects every
    generation, which costs a process that loaded a numba kernel ~0.5 s of CPU (numba's and LLVM's object graphs;
    measured 2.14 -> 1.60 CPU s for an import and one kernel load), every node of every run. ``gc.freeze`` moves
    them to the permanent generation, which no collection visits; the exit is otherwise the usual one (atexit
    handlers, streams flushed, objects freed by reference count). Called by :func:`run_main` and :func:`run_tool`
    as their entry point returns or raises (the ROS context is destroyed by then, and the nodes' bags closed)."""
    gc.disable()
    gc.freeze()


def import_held(module_name):
    """Import ``module_name`` with SIGINT / SIGTERM held (blocked), then release them: a process a library starts
    during its import inherits the mask, so a Ctrl-C to the process group does not interrupt that child's
    interpreter start-up (mujoco's import runs glfw's library probe, a ``python -c``: its KeyboardInterrupt
    traceback landed on the shared stderr, seen in a fresh-clone run). A signal sent meanwhile is acted on as the
    import returns."""
    signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        return importlib.import_module(module_name)
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


def run_main(module_name):
    """The console_scripts target of an executable that handles the signals itself (a node's
    ``run_node``, an orchestrator): :func:`exit_on_interrupt`, then import ``module_name`` (the heavy
    imports, signals held: :func:`import_held`) and return its ``main()``."""
    exit_on_interrupt()
    try:
        return import_held(module_name).main()
    finally:
        skip_the_final_collection()


def run_tool(module_name):
    """Like :func:`run_main` for a command-line tool without handlers of its own: once its module is imported,
    Ctrl-C and SIGTERM raise KeyboardInterrupt (:func:`interrupt_on_sigterm`); one that reaches the top is the
    suite's clean stop: ``<tool>: interrupted`` on stderr, exit code 0, no traceback (a tool that catches it to
    write what it has done so far returns 0 itself)."""
    exit_on_interrupt()
    main = import_held(module_name).main
    interrupt_on_sigterm()
    try:
        return main()
    except KeyboardInterrupt:
        try:
            print(f'{os.path.basename(sys.argv[0])}: interrupted', file=sys.stderr, flush=True)
        except KeyboardInterrupt:   # a second Ctrl-C while saying so
            pass
        return 0
    finally:
        skip_the_final_collection()


class StopSignals:
    """SIGINT / SIGTERM for a process that runs ROS: installed before ``rclpy.init`` (whose own handlers,
    which shut the context down, then chain to this one, so it must not be replaced afterwards), it acts
    by phase:

    - ``'starting'`` (init, building the node): the signal is remembered (:attr:`requested`); rclpy has
      shut the context down, and the caller stops once construction returns or fails. No exception is
      thrown into half-built objects (an executor interrupted in its ``__init__`` later fails in
      ``__del__``);
    - ``'running'``: KeyboardInterrupt, as Python's default handler (rclpy's spin expects it);
    - ``'stopping'``: remembered only (a second Ctrl-C does not interrupt the cleanup).
    """

    def __init__(self):
        global _ACTIVE
        self.phase = 'starting'
        self.requested = None
        _install(self._on_signal)
        _ACTIVE = self

    def _on_signal(self, signum, frame):
        if self.requested is None:
            self.requested = signal.Signals(signum).name
            if self.phase == 'running':
                raise KeyboardInterrupt(self.requested)


_ACTIVE = None   # the StopSignals of this process (run_node's), if any


def stop_requested():
    """The name of the SIGINT / SIGTERM received while the node is being built (None if none): what a
    constructor that waits (for a robot_description on its topic) polls to give up at once."""
    return _ACTIVE.requested if _ACTIVE is not None else None


def interrupt_on_sigterm():
    """Make SIGTERM raise KeyboardInterrupt like SIGINT does (for entry points without rclpy's
    signal handlers), so one ``except KeyboardInterrupt`` stops cleanly on either."""
    def _raise(signum, frame):
        raise KeyboardInterrupt(signal.Signals(signum).name)

    signal.signal(signal.SIGTERM, _raise)
    if signal.getsignal(signal.SIGINT) in (signal.SIG_IGN, _exit_now):   # a shell's background job; start-up
        signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)

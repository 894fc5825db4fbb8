"""The experiment's process supervisor: child processes, each in its own process group, stopped like Ctrl-C.

:class:`Supervisor` starts the processes of one run (each with its log file in the run's log folder and
in its own session, so a stop reaches everything it spawned), reports the ones that failed with the
last error line of their logs, measures their CPU time, and stops them in stages: some first, the rest
at once, some last (e.g. the simulation first, the bag recorder last).

:func:`stop_process_groups` is the stop itself: SIGINT to every group at once, then, for a process that
has not exited within the timeout, SIGABRT (its faulthandler writes where it hangs into its log) and
SIGKILL. :data:`INTERRUPTS` turns the orchestrator's own SIGINT / SIGTERM into KeyboardInterrupt, except
inside :meth:`Interrupts.deferred` sections (starting a child and recording it, reading a bag), and
:data:`SUPERVISORS` holds every supervisor of the process, so that an interrupt stops all of their children.
"""
import contextlib
import os
import signal
import subprocess
import time
from pathlib import Path

__all__ = ['Interrupts', 'INTERRUPTS', 'SUPERVISORS', 'Supervisor', 'stop_every_supervised', 'stop_process_groups',
           'stop_process_group', 'last_error_line']


class Interrupts:
    """SIGINT and SIGTERM raise KeyboardInterrupt in the orchestrator (rclpy's handlers are off in
    its monitor node), except inside :meth:`deferred` sections, which finish first (e.g. starting a
    child and recording its pid, so that no child escapes the stop)."""

    def __init__(self):
        self.depth = 0
        self.pending = None
        self.received = None    # the name of the first signal received (a pybind11 call may turn its
        #                         KeyboardInterrupt into a RuntimeError / TypeError: this says what it was)

    def install(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)

    @staticmethod
    def ignore():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)

    def _on_signal(self, signum, frame):
        self.received = self.received or signal.Signals(signum).name
        if self.depth:
            self.pending = signum
            return
        raise KeyboardInterrupt(signal.Signals(signum).name)

    @contextlib.contextmanager
    def deferred(self):
        self.depth += 1
        try:
            yield
        finally:
            self.depth -= 1
            if not self.depth and self.pending is not None:
                signum, self.pending = self.pending, None
                raise KeyboardInterrupt(signal.Signals(signum).name)


INTERRUPTS = Interrupts()
SUPERVISORS = []   # every Supervisor of this process, so that an interrupt stops all of their processes


def stop_every_supervised():
    """Stop every process of every supervisor (Ctrl-C, or an error: nothing of a run is left running), the
    orchestrator's own SIGINT / SIGTERM ignored from now on so the stop finishes."""
    INTERRUPTS.ignore()
    for run in SUPERVISORS:
        run.stop_all()


def stop_process_groups(procs, timeout=10.0):
    """Stop processes started with ``start_new_session=True`` like Ctrl-C (SIGINT to each group, all
    at once), SIGKILL after ``timeout`` s; also kills what is left of a group whose leader exited.
    ``procs``: {name: Popen}; returns {name: exit code}."""
    for proc in procs.values():
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGINT)
    deadline = time.monotonic() + timeout
    for proc in procs.values():
        try:
            proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            # Hung on Ctrl-C: SIGABRT first, so the node's faulthandler (node_runtime.run_node) writes
            # where every thread is into its log, then SIGKILL.
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGABRT)
            try:
                proc.wait(2.0)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, signal.SIGKILL)   # leftovers of the group (none with the fallback ros2)
    return {name: proc.returncode for name, proc in procs.items()}


def stop_process_group(proc, timeout=10.0):
    """Stop one process started with ``start_new_session=True`` like Ctrl-C (SIGINT to its group),
    SIGKILL after ``timeout`` s; returns its exit code."""
    return stop_process_groups({'p': proc}, timeout)['p']


def last_error_line(log_path):
    """The last FATAL/ERROR line of a node's log (else its last line), for a one-line cause."""
    try:
        lines = [ln.strip() for ln in Path(log_path).read_text(errors='replace').splitlines() if ln.strip()]
    except OSError:
        return ''
    errors = [ln for ln in lines if ln.startswith(('[FATAL]', '[ERROR]')) or 'Error' in ln or 'error:' in ln]
    return (errors or lines or [''])[-1]


class Supervisor:
    """The processes of one run, each in its own process group with its log ``<name>.log`` in ``log_dir``.

    ``first`` / ``last``: the names :meth:`stop_all` stops before / after all the others."""

    def __init__(self, log_dir, first=(), last=(), interrupts=INTERRUPTS):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.first, self.last = tuple(first), tuple(last)
        self.interrupts = interrupts
        self.procs = {}
        SUPERVISORS.append(self)

    def start(self, name, cmd, env=None):
        """Start ``cmd`` (a list) as ``name``, stdout and stderr into its log; ``env``: variables
        added to this process's environment. A stop signal waits until the child is recorded."""
        with self.interrupts.deferred(), open(self.log_dir / f'{name}.log', 'w') as log:
            self.procs[name] = subprocess.Popen([str(a) for a in cmd], stdout=log, stderr=subprocess.STDOUT,
                                                start_new_session=True, env={**os.environ, **(env or {})})
        return self.procs[name]

    def failed(self):
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None and p.returncode != 0}

    def causes(self, codes=None):
        """'name (exit c): its last error line' of each failed process, for the one-line error."""
        codes = self.failed() if codes is None else codes
        return '; '.join(f'{n} (exit {c}): {last_error_line(self.log_dir / f"{n}.log")}' for n, c in codes.items())

    def stop(self, name, timeout=10.0):
        return stop_process_group(self.procs[name], timeout)

    def cpu_seconds(self):
        """{name: CPU s (user + system) so far} of each running process (Linux /proc; the fallback ``ros2 run``
        execs the node, so the pid is the node's): where a run's CPU goes, for the speed report."""
        tick = os.sysconf('SC_CLK_TCK')
        used = {}
        for name, proc in self.procs.items():
            try:
                fields = Path(f'/proc/{proc.pid}/stat').read_text().rsplit(')', 1)[1].split()
            except (OSError, IndexError):
                continue
            used[name] = round((int(fields[11]) + int(fields[12])) / tick, 2)
        return used

    def stop_all(self, timeout=10.0):
        """Stop the ``first`` processes, then all the others at once, the ``last`` ones at the end
        (e.g. a recorder that records until then); returns {name: exit code}."""
        first = [n for n in self.procs if n in self.first]
        last = [n for n in self.procs if n in self.last]
        rest = [n for n in self.procs if n not in first + last]
        codes = {}
        for names in (first, rest, last):
            codes.update(stop_process_groups({n: self.procs[n] for n in names}, timeout))
        return codes

"""The orchestrator's stop: Ctrl-C to each process group; a process that does not stop within the
timeout gets SIGABRT first, so its faulthandler (node_runtime.run_node enables it in every node)
writes where it hangs into its log, then SIGKILL if even that does not end it."""
import signal
import subprocess
import sys

from capacity_bringup.processes import stop_process_groups

STUBBORN = ('import faulthandler, signal, time; faulthandler.enable(); {ignore}'
            'print("up", flush=True); time.sleep(60)')


def _start(ignore):
    proc = subprocess.Popen([sys.executable, '-c', STUBBORN.format(ignore=ignore)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    assert proc.stdout.readline().strip() == 'up'
    return proc


def test_a_process_stopping_on_ctrl_c_exits_with_its_own_code():
    proc = _start('')
    # Python's default Ctrl-C: KeyboardInterrupt, and the process ends as killed by SIGINT
    assert stop_process_groups({'polite': proc}, timeout=10.0) == {'polite': -signal.SIGINT}
    assert 'KeyboardInterrupt' in proc.stdout.read()


def test_a_process_hung_on_ctrl_c_is_aborted_with_its_stack_then_reported():
    proc = _start('signal.signal(signal.SIGINT, signal.SIG_IGN); ')
    assert stop_process_groups({'stubborn': proc}, timeout=1.0) == {'stubborn': -6}
    out = proc.stdout.read()
    assert 'Fatal Python error: Aborted' in out and 'time.sleep' not in out and 'File "<string>", line 1' in out


def test_a_process_ignoring_abort_too_is_killed():
    proc = _start('signal.signal(signal.SIGINT, signal.SIG_IGN); signal.signal(signal.SIGABRT, signal.SIG_IGN); ')
    assert stop_process_groups({'deaf': proc}, timeout=0.5) == {'deaf': -9}

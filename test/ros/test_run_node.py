"""run_node tears ROS down in order before the interpreter finalises: the context shut down, rclpy's
signal-handling thread joined (its handlers uninstalled), the context destroyed. Left to Python's
finalisation and C++ static destructors (what ``rclpy.try_shutdown()`` alone does), that teardown runs
in an order nobody controls; a node that hung there after its FATAL line is what made CI fail once
(cap_rate_nan: killed at 90 s)."""
import subprocess
import sys

import pytest

CHILD = r'''
import rclpy, rclpy.signals, rclpy.utilities
from rclpy.node import Node
from node_runtime.runtime import run_node
from node_runtime.params import ParameterError

def bad_parameter():
    Node('run_node_probe')
    raise ParameterError("parameter 'x' must be positive, got -1")

def spin_once_and_return(node):
    return 0

context = rclpy.utilities.get_default_context()
make = bad_parameter if '{case}' == 'bad_parameter' else (lambda: Node('run_node_probe'))
try:
    run_node(make, 'run_node_probe', args=[], spin=spin_once_and_return)
    code = 0
except SystemExit as stop:
    code = stop.code
print('exit', code)
print('handlers', rclpy.signals.get_current_signal_handlers_options().name)
try:
    with context.handle:
        print('context usable')
except Exception as err:
    print('context', type(err).__name__)
'''


@pytest.mark.parametrize('case, code', [('bad_parameter', 2), ('clean_return', 0)])
def test_run_node_joins_signal_thread_and_destroys_context(case, code):
    out = subprocess.run([sys.executable, '-c', CHILD.replace('{case}', case)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    lines = out.stdout.split('\n')
    assert f'exit {code}' in lines, out.stdout
    assert 'handlers NO' in lines, out.stdout          # the deferred signal thread is joined
    assert 'context InvalidHandle' in lines, out.stdout  # destroyed, not left to finalisation


HELD = r'''
import os, signal, time
from rclpy.node import Node
from node_runtime.runtime import run_node
from node_runtime.signals import signals_held

def spin(node):
    with signals_held():                    # as node_runtime.spin.new_executor builds an executor
        os.kill(os.getpid(), signal.{sig})
        deadline = time.monotonic() + 0.5
        while time.monotonic() < deadline:  # the Python handler runs between these bytecodes
            pass
        print('held block finished', flush=True)
    print('went on after the stop signal', flush=True)

run_node(lambda: Node('held_probe'), 'held_probe', args=[], spin=spin)
print('exit 0', flush=True)
'''


@pytest.mark.parametrize('sig', ['SIGTERM', 'SIGINT'])
def test_a_stop_signal_inside_signals_held_waits_for_the_block_then_stops(sig):
    """CI once had SIGTERM reach bag_recorder while rclpy.spin built its executor: the KeyboardInterrupt cut
    Executor.__init__ short and its __del__ printed a traceback. The block finishes, then the node stops
    (exit 0), and nothing after the block runs."""
    out = subprocess.run([sys.executable, '-c', HELD.replace('{sig}', sig)], capture_output=True, text=True,
                         timeout=60)
    text = out.stdout + out.stderr
    assert out.returncode == 0 and 'Traceback' not in text and 'Exception ignored' not in text, text
    lines = out.stdout.split('\n')
    assert 'held block finished' in lines and 'went on after the stop signal' not in lines, text

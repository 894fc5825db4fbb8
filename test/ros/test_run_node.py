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

def spin_once_and_return(node, executor):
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


STOP_WHILE_THE_EXECUTOR_IS_BUILT = r'''
import os, signal, time
import rclpy.executors
from rclpy.node import Node
from node_runtime.runtime import run_node

build = rclpy.executors.SingleThreadedExecutor.__init__

def interrupted_build(self, *args, **kwargs):
    os.kill(os.getpid(), signal.{sig})   # the stop signal arrives as the executor is being built
    time.sleep(0.2)                      # rclpy's handler thread (if installed) shuts the context down now
    build(self, *args, **kwargs)

rclpy.executors.SingleThreadedExecutor.__init__ = interrupted_build
run_node(lambda: Node('stop_probe'), 'stop_probe', args=[], spin=lambda node, executor: print('spun', flush=True))
print('stopped', flush=True)
'''


@pytest.mark.parametrize('sig', ['SIGTERM', 'SIGINT'])
def test_a_stop_signal_while_the_executor_is_built_is_a_clean_stop(sig):
    """CI once had SIGTERM reach bag_recorder just as its spin built the executor: rclpy's handler shut the context
    down (or the KeyboardInterrupt struck), the executor's construction failed half-way and its __del__ printed a
    traceback. run_node builds the executor before rclpy's handlers exist: the signal is remembered, the executor
    completes, the node is stopped before it spins, exit 0."""
    out = subprocess.run([sys.executable, '-c', STOP_WHILE_THE_EXECUTOR_IS_BUILT.replace('{sig}', sig)],
                         capture_output=True, text=True, timeout=60)
    text = out.stdout + out.stderr
    assert out.returncode == 0 and 'Traceback' not in text and 'Exception ignored' not in text, text
    lines = out.stdout.split('\n')
    assert 'stopped' in lines and 'spun' not in lines, text

"""run_node tears ROS down in order before the interpreter finalises: the context shut down, rclpy's
signal-handling thread joined (its handlers uninstalled), the context destroyed. Left to Python's
finalisation and C++ static destructors (what ``rclpy.try_shutdown()`` alone does), that teardown runs
in an order nobody controls; a node that hung there after its FATAL line is what made CI fail once
(cap_rate_nan: killed at 90 s)."""
import subprocess
import sys
import time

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


HALF_BUILT = r'''
import time
import rclpy.node
from node_runtime import runtime
from node_runtime.params import ParameterError
from std_msgs.msg import String

built = []

class HalfBuilt(rclpy.node.Node):
    def __init__(self):
        super().__init__('half_built_probe')
        self.create_publisher(String, 'probe', 1)
        built.append(self)
        raise ParameterError("parameter 'x' must be positive, got -1")

make = HalfBuilt
if '{case}' == 'hung_teardown':   # a node that ran and returned; its destruction never does
    runtime.TEARDOWN_LIMIT = 1.0
    rclpy.node.Node.destroy_node = lambda self: time.sleep(60)
    make = lambda: built.append(rclpy.node.Node('hung_probe')) or built[-1]
try:
    runtime.run_node(make, 'half_built_probe', args=[], spin=lambda node, executor: 0)
except SystemExit as stop:
    print('exit', stop.code)
try:
    with built[0].handle:
        print('node alive')
except Exception as err:
    print('node', type(err).__name__)
'''


def test_a_node_whose_constructor_raised_is_destroyed_before_exit_2():
    """The node's constructor raised after rclpy made its DDS entities: run_node destroys it in rclpy's order
    (endpoints, then node) instead of leaving it to the garbage collector. Twice in CI a node exiting on a bad
    parameter hung after its FATAL line (cap_rate_nan, sim_grasp_outside)."""
    out = subprocess.run([sys.executable, '-c', HALF_BUILT.replace('{case}', 'plain')], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout.split('\n')[:2] == ['exit 2', 'node InvalidHandle'], out.stdout + out.stderr
    assert "parameter 'x' must be positive" in out.stderr


def test_a_teardown_that_never_returns_is_cut_short_with_every_stack():
    """A middleware teardown that hangs does not hang the process: after TEARDOWN_LIMIT the faulthandler's thread
    prints where every thread is and exits 1 (here destroy_node sleeps 60 s; the limit is set to 1 s)."""
    started = time.monotonic()
    out = subprocess.run([sys.executable, '-c', HALF_BUILT.replace('{case}', 'hung_teardown')], capture_output=True,
                         text=True, timeout=60)
    took = time.monotonic() - started
    assert out.returncode == 1, out.stdout + out.stderr
    assert took < 30.0, took
    assert 'Timeout (0:00:01)!' in out.stderr and 'destroy_node' in out.stderr.replace('<lambda>', 'destroy_node'), \
        out.stderr
    assert 'exit' not in out.stdout, out.stdout

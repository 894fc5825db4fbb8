"""A node that crashes in native code says where: run_node enables faulthandler, so a SIGSEGV prints
the Python stack of every thread on stderr before the process dies (what a user sends in a bug report)."""
import os
import re
import select
import signal
import subprocess
import time

from capacity_testing import REPO


def test_a_segfaulting_node_prints_its_python_stack():
    proc = subprocess.Popen(['ros2', 'run', 'capacity_ros', 'capacity_node', '--ros-args', '-r', '__ns:=/left_arm',
                             '--params-file', str(REPO / 'config' / 'capacity.yaml')],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    started = "tip 'panda_hand_tcp'"       # in its start-up line: it spins now
    try:
        deadline = time.monotonic() + 60.0
        seen = ''
        while started not in seen and time.monotonic() < deadline and proc.poll() is None:
            # never block past the deadline on a silent node: read what is there, if anything
            ready, _, _ = select.select([proc.stdout], [], [], 0.1)
            if ready:
                line = proc.stdout.readline()
                if not line:
                    break
                seen += line
        assert started in seen, seen
        os.killpg(proc.pid, signal.SIGSEGV)
        out, _ = proc.communicate(timeout=30.0)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    text = seen + out
    assert proc.returncode == -signal.SIGSEGV, (proc.returncode, text)
    assert 'Fatal Python error: Segmentation fault' in text, text
    # the stack of the node's own code (in __init__ or spinning, wherever the signal found it)
    assert re.search(r'File ".*/capacity_ros/(lib/capacity_ros/)?capacity_node(\.py)?", line \d+', text), text

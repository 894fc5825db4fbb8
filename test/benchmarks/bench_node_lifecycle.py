#!/usr/bin/env python3
"""What a node costs to start and to stop: wall time and CPU from ``ros2 run`` to its first log line (built,
spinning), and from Ctrl-C (SIGINT to its process group) to its exit, per executable of a run.

Every experiment starts and stops eight processes, and the test suite does so a few hundred times: these costs
are most of a short run's CPU. The peer, measured in the same run: a bare rclpy node (``rclpy.init``, one node,
``rclpy.spin``) started with ``python -c``, what any Python ROS 2 node pays at least.

Usage: source capacity_ws/setup.bash; python test/benchmarks/bench_node_lifecycle.py [--repeat 3]
Prints medians per executable: start wall / CPU, stop wall, total CPU (user + system of the process, from
``wait4``). Each run in a private loopback-only ROS domain.
"""
import argparse
import os
import select
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / 'config'
BARE = ("import rclpy\nfrom rclpy.executors import ExternalShutdownException\nrclpy.init()\n"
        "node = rclpy.create_node('bare')\nnode.get_logger().info('up')\n"
        "try:\n    rclpy.spin(node)\nexcept (KeyboardInterrupt, ExternalShutdownException):\n    pass\n"
        "node.destroy_node()\nrclpy.try_shutdown()\n")


def executables(tmp):
    obj = str(CONFIG / 'object.yaml')
    return {
        'bare rclpy node (peer)': [sys.executable, '-c', BARE],
        'capacity_node': ['ros2', 'run', 'capacity_ros', 'capacity_node', '--ros-args', '-r', '__ns:=/left_arm',
                          '--params-file', str(CONFIG / 'capacity.yaml'), '-p', 'use_sim_time:=true'],
        'load_sharing_node': ['ros2', 'run', 'capacity_ros', 'load_sharing_node', '--ros-args', '--params-file',
                              str(CONFIG / 'load_sharing.yaml'), '-p', f'object_description:={obj}',
                              '-p', 'use_sim_time:=true'],
        'polytope_markers': ['ros2', 'run', 'capacity_ros', 'polytope_markers', '--ros-args', '-r',
                             '__ns:=/left_arm', '--params-file', str(CONFIG / 'polytope_markers.yaml')],
        'pair_polytope_markers': ['ros2', 'run', 'capacity_ros', 'pair_polytope_markers', '--ros-args', '-p',
                                  f'object_description:={obj}'],
        'bag_recorder': ['ros2', 'run', 'capacity_bringup', 'bag_recorder', '--ros-args', '-p',
                         f'output:={tmp}/bag'],
        'dual_panda_sim': ['ros2', 'run', 'dual_arm_sim', 'dual_panda_sim', '--ros-args', '-p', 'duration:=0'],
    }


def measure(cmd, env, settle=1.0, timeout=60.0):
    """(start wall s, start CPU s, stop wall s, total CPU s) of one start, first log line, Ctrl-C, exit."""
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, cwd=REPO,
                            start_new_session=True)
    ready = None
    buf = b''
    while ready is None and time.monotonic() - t0 < timeout:
        if select.select([proc.stdout], [], [], 0.5)[0]:
            chunk = os.read(proc.stdout.fileno(), 65536)
            if not chunk:
                break
            buf += chunk
            if b'[INFO]' in buf:
                ready = time.monotonic() - t0
    if ready is None:
        os.killpg(proc.pid, signal.SIGKILL)
        raise RuntimeError(f'{cmd[:4]} printed no INFO line in {timeout} s: {buf[-500:]!r}')
    fields = Path(f'/proc/{proc.pid}/stat').read_text().rsplit(')', 1)[1].split()
    start_cpu = (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    time.sleep(settle)
    t1 = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    while select.select([proc.stdout], [], [], 5.0)[0] and os.read(proc.stdout.fileno(), 65536):
        pass
    _, status, usage = os.wait4(proc.pid, 0)
    stop = time.monotonic() - t1
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise RuntimeError(f'{cmd[:4]} exited {proc.returncode} on Ctrl-C')
    return ready, start_cpu, stop, usage.ru_utime + usage.ru_stime


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeat', type=int, default=3)
    args = parser.parse_args(argv)
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DOMAIN_ID': str(200 + os.getpid() % 30),
           'MUJOCO_GL': 'disable', 'PYTHONUNBUFFERED': '1'}
    with tempfile.TemporaryDirectory() as tmp:
        table = {name: [] for name in executables(tmp)}
        for k in range(args.repeat):       # alternating, so a change of the machine's speed hits every row
            for name, cmd in executables(tmp).items():
                table[name].append(measure(cmd, env))
                subprocess.run(['rm', '-rf', f'{tmp}/bag'])
    print(f'| executable (median of {args.repeat}) | start wall [s] | start CPU [s] | Ctrl-C to exit [s] | '
          'total CPU [s] |')
    print('|---|---|---|---|---|')
    for name, rows in table.items():
        cols = [statistics.median(r[i] for r in rows) for i in range(4)]
        print(f'| {name} | ' + ' | '.join(f'{c:.2f}' for c in cols) + ' |')


if __name__ == '__main__':
    main()

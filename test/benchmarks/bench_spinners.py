#!/usr/bin/env python3
"""capacity_node under four spinners: node CPU per ArmCapacity, latency, compute time.

Is the private lean spinner (``node_runtime.spin.spin_lean``, rclpy internals) still worth it, or
does public API get the same? The real ``CapacityNode`` runs (``rate_hz`` 1000, wall clock) in a
child process under each variant, a probe publishes 1 kHz Panda JointStates (the probe of
``bench_capacity_node.py``), and this process measures, over the same window per variant:

- node CPU (user + system, /proc/<pid>/stat) per second and per received ArmCapacity;
- latency JointState publish -> ArmCapacity receive (p50 / p99, matched by stamp);
- ``ArmCapacity.compute_time`` p50 / p99 (the capacity computation alone).

Variants (all public API except ``lean``):

``rclpy``          ``rclpy.spin(node)``: the executor waits on every entity of the node.
``public``         the same node without its default QoS event handlers (what
                   ``event_callbacks=...(use_default_callbacks=False)`` gives) and without the type
                   description service (``-p start_type_description_service:=false``);
                   parameter services kept (``ros2 param`` works); ``rclpy.spin``.
``public-noparam`` ``public`` and ``start_parameter_services=False`` (no ``ros2 param`` any more).
``lean``           ``spin_lean`` (private rclpy API, node_runtime._rclpy_private).

Ratios are against ``rclpy`` measured in the same run (the machine is shared: absolute numbers move).

Usage: source capacity_ws/setup.bash; python test/benchmarks/bench_spinners.py [--seconds 8] [--repeat 2] [--rate 1000]
(``--rate``: of the JointStates and of the node's timer; below saturation the CPU per message is the spinner's cost.)
"""
import argparse
import os
import signal
import statistics
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_capacity_node import PROBE  # noqa: E402

VARIANTS = ('rclpy', 'public', 'public-noparam', 'lean')

NODE = r'''
import sys, rclpy
from capacity_ros.capacity_node import CapacityNode
from node_runtime.runtime import run_node
variant = sys.argv[1]

def make():
    kwargs = {}
    if variant == 'public-noparam':
        kwargs['start_parameter_services'] = False
    node = CapacityNode(**kwargs)
    if variant in ('public', 'public-noparam'):
        for entity in list(node.publishers) + list(node.subscriptions):
            for handler in list(entity.event_handlers):
                node.remove_waitable(handler)
                handler.destroy()
    return node

if variant == 'lean':
    from node_runtime.spin import spin_lean
    run_node(make, 'capacity_node', sys.argv[1:], spin=spin_lean)
else:
    run_node(make, 'capacity_node', sys.argv[1:], spin=rclpy.spin)
'''


def env():
    return {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'PYTHONUNBUFFERED': '1',
            'ROS_DOMAIN_ID': os.environ.get('BENCH_ROS_DOMAIN_ID', '86')}


def cpu_seconds(pid):
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def run_once(seconds, variant, rate):
    os.environ.update(env())
    import rclpy
    from capacity_msgs.msg import ArmCapacity
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from node_runtime.spin import spin_lean

    ros_args = ['--ros-args', '-r', '__ns:=/left_arm', '-p', f'rate_hz:={rate:g}', '-p', 'robot:=panda',
                '-p', 'base_frame:=left_panda_link0', '-p', 'joint_state_timeout:=0.1']
    if variant.startswith('public'):   # rclpy 7.1 has no constructor argument for it, only this parameter
        ros_args += ['-p', 'start_type_description_service:=false']
    node_proc = subprocess.Popen([sys.executable, '-c', NODE, variant] + ros_args, env=env(),
                                 stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, start_new_session=True)
    rclpy.init()
    node = Node('bench_spinner_listener')
    first_rx, rx, compute = {}, [], []

    def on_capacity(msg):
        t = time.time_ns()
        rx.append(t)
        compute.append(msg.compute_time)
        first_rx.setdefault(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, t)

    node.create_subscription(ArmCapacity, '/left_arm/capacity', on_capacity,
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    probe = None
    try:
        deadline = time.monotonic() + 30
        while node.count_publishers('/left_arm/capacity') < 1:
            if time.monotonic() > deadline or node_proc.poll() is not None:
                raise SystemExit(f'{variant}: the node did not start (exit code {node_proc.poll()})')
            rclpy.spin_once(node, timeout_sec=0.05)
        probe = subprocess.Popen([sys.executable, '-c', PROBE.replace('period = 1e-3', f'period = {1.0 / rate!r}'),
                                  str(seconds + 2.0)], env=env(),
                                 stdout=subprocess.PIPE, text=True)
        while not rx and probe.poll() is None:
            rclpy.spin_once(node, timeout_sec=0.05)
        t_start = time.monotonic() + 1.0
        spin_lean(node, until=lambda: time.monotonic() >= t_start)
        i0, w0, c0 = len(rx), time.time_ns(), cpu_seconds(node_proc.pid)
        t_end = time.monotonic() + seconds
        spin_lean(node, until=lambda: time.monotonic() >= t_end)
        i1, w1, c1 = len(rx), time.time_ns(), cpu_seconds(node_proc.pid)
        probe.wait(timeout=30)
    finally:
        if probe is not None and probe.poll() is None:
            probe.kill()
        os.killpg(node_proc.pid, signal.SIGINT)
        try:
            node_proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(node_proc.pid, signal.SIGKILL)
        node.destroy_node()
        rclpy.try_shutdown()
    wall = (w1 - w0) * 1e-9
    lat = sorted((t - s) * 1e-6 for s, t in first_rx.items() if w0 <= t <= w1)
    comp = sorted(compute[i0:i1])

    def pct(v, q):
        return v[min(len(v) - 1, int(q * len(v)))]
    n = max(1, i1 - i0)
    return {'rate': (i1 - i0) / wall, 'cpu': (c1 - c0) / wall, 'cpu_per_msg_us': (c1 - c0) / n * 1e6,
            'p50': pct(lat, 0.5), 'p99': pct(lat, 0.99),
            'compute_p50_us': pct(comp, 0.5) * 1e6, 'compute_p99_us': pct(comp, 0.99) * 1e6}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=8.0)
    ap.add_argument('--repeat', type=int, default=2)
    ap.add_argument('--variants', default=','.join(VARIANTS))
    ap.add_argument('--rate', type=float, default=1000.0, help='Hz of the JointStates and of the node (rate_hz)')
    args = ap.parse_args(argv)
    variants = args.variants.split(',')
    load0 = '/'.join(f'{v:.2f}' for v in os.getloadavg())
    runs = {v: [] for v in variants}
    for _ in range(args.repeat):            # interleaved, so load changes hit every variant alike
        for v in variants:
            out = subprocess.run([sys.executable, __file__, '--_child', str(args.seconds), v, str(args.rate)],
                                 capture_output=True, text=True, env=env(), timeout=args.seconds + 120)
            if out.returncode != 0:
                raise SystemExit(f'{v} failed:\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}')
            runs[v].append(eval(out.stdout.strip().splitlines()[-1]))   # noqa: S307 (our own child's dict)
    print(f'## capacity_node at rate_hz {args.rate:g} with {args.rate:g} Hz JointStates, per spinner\n')
    print(f"{os.cpu_count()} cores; load average before/after {load0} / "
          f"{'/'.join(f'{v:.2f}' for v in os.getloadavg())}; {args.repeat} x {args.seconds:g} s per variant, "
          'medians; CPU ratio against rclpy\n')
    print('| spinner | ArmCapacity/s | node CPU [core] | CPU per ArmCapacity [us] | ratio | latency p50 / p99 [ms] '
          '| compute p50 / p99 [us] |\n|---|---|---|---|---|---|---|')
    med = {v: {k: statistics.median(r[k] for r in runs[v]) for k in runs[v][0]} for v in variants}
    ref = med.get('rclpy', med[variants[0]])['cpu_per_msg_us']
    for v in variants:
        m = med[v]
        print(f"| {v} | {m['rate']:.0f} | {m['cpu']:.2f} | {m['cpu_per_msg_us']:.0f} | "
              f"{m['cpu_per_msg_us'] / ref:.2f} | {m['p50']:.2f} / {m['p99']:.2f} | "
              f"{m['compute_p50_us']:.0f} / {m['compute_p99_us']:.0f} |")
    return 0


if __name__ == '__main__':
    if len(sys.argv) > 1 and sys.argv[1] == '--_child':
        print(run_once(float(sys.argv[2]), sys.argv[3], float(sys.argv[4])))
        sys.exit(0)
    sys.exit(main())

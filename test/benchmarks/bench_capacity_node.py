#!/usr/bin/env python3
"""capacity_node at rate_hz = 1000: achieved ArmCapacity rate and JointState -> ArmCapacity latency.

Starts the real node (``ros2 run capacity_ros capacity_node --ros-args -r __ns:=/left_arm -p
rate_hz:=1000``, wall clock) in a private ROS domain (loopback only). A probe process publishes
Panda JointStates at 1 kHz (random configurations, each stamped with the wall time of its
publish); this process subscribes to ``/left_arm/capacity`` and, since the node stamps each
ArmCapacity with the joint state it used, the latency of a sample is (receive time of the first
ArmCapacity carrying its stamp) - (its stamp): publish -> DDS -> node (wait for the next tick,
compute, publish) -> DDS -> probe, i.e. an upper bound of "JointState arriving to the ArmCapacity
computed from it". The node's own compute time (ArmCapacity.compute_time) is reported too.

Target: >= 990 Hz sustained, p99 latency <= 1 ms. Note the tick is a timer
independent of the joint states: a sample waits 0..1 ms (uniform) for the next 1 kHz tick.

Usage: source capacity_ws/setup.bash; python test/benchmarks/bench_capacity_node.py
       [--seconds 10] [--repeat 3] [--spin lean|rclpy]
``--spin rclpy`` runs the same node under ``rclpy.spin`` (the Python executor; the "before").
"""
import argparse
import os
import platform
import signal
import statistics
import subprocess
import sys
import time

PROBE = r'''
import sys, time, numpy as np, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from builtin_interfaces.msg import Time
rclpy.init()
node = Node('bench_joint_state_probe')
pub = node.create_publisher(JointState, '/left_arm/joint_states',
                            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
while pub.get_subscription_count() < 1:
    time.sleep(0.01)
time.sleep(0.5)
rng = np.random.default_rng(0)
lo = np.array([-2.8, -1.7, -2.8, -3.0, -2.8, 0.0, -2.8]); hi = -lo; hi[3] = -0.1; hi[5] = 3.7
names = [f'panda_joint{i}' for i in range(1, 8)]
period = 1e-3
seconds = float(sys.argv[1])
t_next = time.monotonic()
end = t_next + seconds
n = 0
while t_next < end:
    now = time.monotonic()
    if t_next - now > 0.0002:
        time.sleep(t_next - now - 0.0002)
    while time.monotonic() < t_next:
        pass
    msg = JointState()
    msg.name = names
    msg.position = rng.uniform(lo, hi).tolist()
    ns = time.time_ns()
    msg.header.stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
    pub.publish(msg)
    n += 1
    t_next += period
print(n, flush=True)
node.destroy_node(); rclpy.try_shutdown()
'''

NODE_RCLPY = ("import rclpy, capacity_ros.capacity_node as m; from node_runtime.runtime import run_node; "
              "run_node(m.CapacityNode, 'capacity_node', None, spin=rclpy.spin)")


def env():
    return {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'PYTHONUNBUFFERED': '1',
            'ROS_DOMAIN_ID': os.environ.get('BENCH_ROS_DOMAIN_ID', '85')}


def run_once(seconds, spin):
    os.environ.update(env())
    import rclpy
    from capacity_msgs.msg import ArmCapacity
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    ros_args = ['--ros-args', '-r', '__ns:=/left_arm', '-p', 'rate_hz:=1000.0', '-p', 'robot:=panda',
                '-p', 'base_frame:=left_panda_link0', '-p', 'joint_state_timeout:=0.1',
                '-p', f"trigger:={os.environ.get('BENCH_TRIGGER', 'timer')}"]
    cmd = (['ros2', 'run', 'capacity_ros', 'capacity_node'] if spin == 'lean'
           else [sys.executable, '-c', NODE_RCLPY]) + ros_args
    node_proc = subprocess.Popen(cmd, env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                                 start_new_session=True)
    rclpy.init()
    node = Node('bench_capacity_listener')
    first_rx = {}      # stamp ns -> first receive time ns
    rx_times = []
    compute = []

    def on_capacity(msg):
        t = time.time_ns()
        rx_times.append(t)
        compute.append(msg.compute_time)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        first_rx.setdefault(stamp, t)

    node.create_subscription(ArmCapacity, '/left_arm/capacity', on_capacity,
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    probe = None
    try:
        deadline = time.monotonic() + 30
        while node.count_publishers('/left_arm/capacity') < 1 and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        probe = subprocess.Popen([sys.executable, '-c', PROBE, str(seconds + 2.0)], env=env(),
                                 stdout=subprocess.PIPE, text=True)
        # measure over the middle `seconds` (skip the probe's start-up and the first second)
        while not rx_times and probe.poll() is None:
            rclpy.spin_once(node, timeout_sec=0.05)
        # the listener takes messages outside rclpy's Python executor (its ~0.3 ms per message
        # would otherwise be part of the measured latency)
        from node_runtime.spin import spin_lean
        t_start = time.monotonic() + 1.0
        spin_lean(node, until=lambda: time.monotonic() >= t_start)
        i0 = len(rx_times)
        w0 = time.time_ns()
        t_end = time.monotonic() + seconds
        spin_lean(node, until=lambda: time.monotonic() >= t_end)
        w1 = time.time_ns()
        i1 = len(rx_times)
        win_rx = [t for t in rx_times[i0:i1]]
        rate = len(win_rx) / ((w1 - w0) * 1e-9)
        lat = sorted((t - s) * 1e-6 for s, t in first_rx.items() if w0 <= t <= w1)
        probe.wait(timeout=30)
        comp = sorted(compute[i0:i1])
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

    def pct(v, q):
        return v[min(len(v) - 1, int(q * len(v)))]
    return {'rate': rate, 'p50': pct(lat, 0.5), 'p99': pct(lat, 0.99), 'max': lat[-1], 'samples': len(lat),
            'compute_p50_us': pct(comp, 0.5) * 1e6, 'compute_p99_us': pct(comp, 0.99) * 1e6}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=10.0)
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('--spin', choices=('lean', 'rclpy'), default='lean')
    ap.add_argument('--trigger', choices=('timer', 'joint_state'), default='timer',
                    help="capacity_node's trigger parameter (timer: the 1 kHz tick; joint_state: on arrival)")
    args = ap.parse_args(argv)
    os.environ['BENCH_TRIGGER'] = args.trigger
    load0 = '/'.join(f'{v:.2f}' for v in os.getloadavg())
    runs = []
    for _ in range(args.repeat):   # each run in a fresh process: rclpy init/shutdown once per process
        out = subprocess.run([sys.executable, __file__, '--_child', str(args.seconds), args.spin],
                             capture_output=True, text=True, env=env(), timeout=args.seconds + 120)
        if out.returncode != 0:
            raise SystemExit(f'run failed:\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}')
        runs.append(eval(out.stdout.strip().splitlines()[-1]))   # noqa: S307 (our own child's dict)
    cpu = next((line.split(':', 1)[1].strip() for line in open('/proc/cpuinfo') if line.startswith('model name')), '')
    print(f'## capacity_node, rate_hz 1000, 1 kHz JointStates ({args.spin} spin, trigger {args.trigger})\n')
    print(f"Machine: {cpu or platform.processor()}, {os.cpu_count()} cores; load average before/after "
          f"{load0} / {'/'.join(f'{v:.2f}' for v in os.getloadavg())}; {args.repeat} runs of {args.seconds:g} s, "
          'median [min-max]\n')
    print('| metric | value | target |\n|---|---|---|')

    def row(name, key, fmt, target):
        v = [r[key] for r in runs]
        print(f'| {name} | {fmt.format(statistics.median(v))} [{fmt.format(min(v))}-{fmt.format(max(v))}] | {target} |')
    row('ArmCapacity rate [Hz]', 'rate', '{:.1f}', '>= 990')
    row('latency JointState publish -> ArmCapacity receive, p50 [ms]', 'p50', '{:.3f}', '')
    row('latency p99 [ms]', 'p99', '{:.3f}', '<= 1')
    row('latency max [ms]', 'max', '{:.2f}', '')
    row('node compute_time p50 [us]', 'compute_p50_us', '{:.0f}', '')
    row('node compute_time p99 [us]', 'compute_p99_us', '{:.0f}', '')
    return 0


if __name__ == '__main__':
    if len(sys.argv) > 1 and sys.argv[1] == '--_child':
        print(run_once(float(sys.argv[2]), sys.argv[3]))
        sys.exit(0)
    sys.exit(main())

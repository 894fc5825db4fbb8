#!/usr/bin/env python3
"""What one rclpy publish costs the publisher, by subscriber processes and CPU contention (loopback, Fast DDS SHM).

A publisher process sends bursts of ``--topics`` Vector3Stamped messages (one per topic, reliable, the experiment's
QoS) every 1 ms, ``--bursts`` times, to 0, 1 and 2 subscriber processes (raw, reliable, depth 1000, rclpy's
``spin_once``), first on an idle machine, then beside ``--hogs`` busy-looping processes (the 2-core target when the
chain and its observers run). Prints the publisher's CPU per publish (its process, middleware threads included) and
the wall time spent inside ``publish()``, and each subscriber's CPU per message received, as a markdown table.

Why: the experiment's lockstep boundary publishes ~25 cross-process messages (session note 2026-12-25): inside a run
the simulation's publishes took 60-490 us of wall each, against ~25 us of CPU idle here.

Usage: source capacity_ws/setup.bash; python test/benchmarks/bench_publish.py [--bursts 800] [--topics 10] [--hogs 2]
"""
import argparse
import json
import os
import subprocess
import sys
import time

DOMAIN = os.environ.get('BENCH_ROS_DOMAIN_ID', '84')


def _env():
    return {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DOMAIN_ID': DOMAIN}


def subscriber(topics, seconds):
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    rclpy.init()
    node = rclpy.create_node(f'bench_publish_sub_{os.getpid()}')
    count = [0]
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    for k in range(topics):
        node.create_subscription(Vector3Stamped, f'/bench_publish/t{k}', lambda _: count.__setitem__(0, count[0] + 1),
                                 qos, raw=True)
    c0, end = time.process_time(), time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps({'received': count[0], 'cpu': time.process_time() - c0}), flush=True)
    node.destroy_node()
    rclpy.shutdown()


def publisher(topics, subscribers, bursts):
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    rclpy.init()
    node = rclpy.create_node('bench_publish_pub')
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pubs = [node.create_publisher(Vector3Stamped, f'/bench_publish/t{k}', qos) for k in range(topics)]
    deadline = time.monotonic() + 15.0
    while any(p.get_subscription_count() < subscribers for p in pubs) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    msg, inside = Vector3Stamped(), 0.0
    c0 = time.process_time()
    for _ in range(bursts):
        for p in pubs:
            t = time.perf_counter()
            p.publish(msg)
            inside += time.perf_counter() - t
        time.sleep(0.001)
    n = bursts * topics
    print(json.dumps({'cpu_us': (time.process_time() - c0) / n * 1e6, 'wall_us': inside / n * 1e6}), flush=True)
    node.destroy_node()
    rclpy.shutdown()


def one_case(subscribers, hogs, topics, bursts):
    me = [sys.executable, __file__]
    hog_procs = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(hogs)]
    try:
        subs = [subprocess.Popen(me + ['--role', 'sub', '--topics', str(topics), '--seconds', str(6 + bursts * 0.003)],
                                 stdout=subprocess.PIPE, text=True, env=_env()) for _ in range(subscribers)]
        time.sleep(1.5)
        pub = subprocess.run(me + ['--role', 'pub', '--topics', str(topics), '--subscribers', str(subscribers),
                                   '--bursts', str(bursts)], capture_output=True, text=True, env=_env(), timeout=300)
        results = [json.loads(s.communicate(timeout=300)[0].strip().splitlines()[-1]) for s in subs]
    finally:
        for h in hog_procs:
            h.kill()
            h.wait()
    row = json.loads(pub.stdout.strip().splitlines()[-1])
    got = [r['received'] for r in results]
    row['sub_us'] = [r['cpu'] / max(r['received'], 1) * 1e6 for r in results]
    row['complete'] = all(g == topics * bursts for g in got)
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--role', choices=('bench', 'pub', 'sub'), default='bench', help=argparse.SUPPRESS)
    ap.add_argument('--topics', type=int, default=10)
    ap.add_argument('--subscribers', type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument('--seconds', type=float, default=10.0, help=argparse.SUPPRESS)
    ap.add_argument('--bursts', type=int, default=800, help='bursts of one message per topic, 1 ms apart')
    ap.add_argument('--hogs', type=int, default=2, help='busy processes of the contended cases')
    args = ap.parse_args(argv)
    if args.role == 'sub':
        return subscriber(args.topics, args.seconds)
    if args.role == 'pub':
        return publisher(args.topics, args.subscribers, args.bursts)
    print(f'Machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}, load {os.getloadavg()[0]:.2f}; '
          f'{args.topics} topics x {args.bursts} bursts, Vector3Stamped, reliable\n')
    print('| subscriber processes | busy processes beside | publisher CPU per publish [us] | wall in publish() [us] '
          '| subscriber CPU per message [us] | every message received |')
    print('|---|---|---|---|---|---|')
    for hogs in (0, args.hogs):
        for subscribers in (0, 1, 2):
            r = one_case(subscribers, hogs, args.topics, args.bursts)
            subs = ', '.join(f'{v:.0f}' for v in r['sub_us']) or '-'
            print(f"| {subscribers} | {hogs} | {r['cpu_us']:.1f} | {r['wall_us']:.1f} | {subs} | {r['complete']} |",
                  flush=True)


if __name__ == '__main__':
    main()

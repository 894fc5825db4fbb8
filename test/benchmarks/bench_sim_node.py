#!/usr/bin/env python3
"""Real-time factor of the whole simulation node with the capacity chain running beside it.

Starts the real processes with ``ros2 run`` in a private ROS domain (loopback only): both
``capacity_node`` s (config/capacity.yaml, use_sim_time) and the ``load_sharing_node``
(config/load_sharing.yaml), then ``dual_panda_sim`` for the default 20 s scenario (2 Pandas +
12 kg object, 1 kHz physics and torque loops) in

* lockstep (the deterministic mode the experiment uses), and
* free run at each ``--rtf`` (0 = as fast as possible), where it also reports how far the
  capacity chain fell behind (setpoint age in sim time when applied, from the node's log).

``--experiment`` also times ``ros2 run capacity_bringup run_experiment --strategy adaptive`` (the same
lockstep run plus the bag recorder of every topic, end to end incl. start-up and the bag read-back).

The RTF is the node's own report: scenario sim time / wall time from the brake release to the
end (the start-up, i.e. model build, discovery and the braked wait for the first split, is
excluded and printed separately). For the ratio it also runs the sim core alone
(test/benchmarks/bench_sim.py's core benchmark, no ROS). Prints a markdown table with the
machine and its load.

Usage: source capacity_ws/setup.bash; python test/benchmarks/bench_sim_node.py [--repeat 3]
       [--rtf 0 --rtf 10] [--experiment] [--no-core] [--duration 20]
The machine is shared: every number is the median of ``--repeat`` runs (min-max in brackets).
"""
import argparse
import os
import platform
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))

DONE_RE = re.compile(r'done at t=([0-9.]+) s sim time in ([0-9.]+) s wall')
RUN_RE = re.compile(r'after the brake release: ([0-9.]+) s sim in ([0-9.]+) s wall \(RTF ([0-9.]+)\); '
                    r'physics\+control ([0-9.]+) s, publishing ([0-9.]+) s, waiting for setpoints '
                    r'([0-9.]+) s; setpoint age when applied: mean ([0-9.]+) ms, max ([0-9.]+) ms')


def _env():
    return {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'PYTHONUNBUFFERED': '1',
            'ROS_DOMAIN_ID': os.environ.get('BENCH_ROS_DOMAIN_ID', '83')}


class Procs:
    def __init__(self, logs):
        self.logs, self.procs = Path(logs), []

    def start(self, name, *args):
        log = open(self.logs / f'{name}.log', 'w')
        p = subprocess.Popen(['ros2', 'run', *args], stdout=log, stderr=subprocess.STDOUT, env=_env(),
                             cwd=REPO, start_new_session=True)
        self.procs.append(p)
        return p

    def stop(self):
        for p in self.procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
        for p in self.procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def run_node(lockstep, rtf, duration, extra=(), compose=False):
    """One run of the sim node beside the capacity chain (``compose``: the chain's three nodes in one process,
    node_runtime.compose, as run_experiment runs them); returns a dict of the node's report."""
    cfg = REPO / 'config'
    logs = Path(tempfile.mkdtemp(prefix='bench-sim-node-'))
    procs = Procs(logs)
    chain = [('capacity_ros', 'capacity_node', ['-r', f'__ns:=/{arm}', '--params-file', str(cfg / 'capacity.yaml'),
                                                '-p', 'use_sim_time:=true']) for arm in ('left_arm', 'right_arm')]
    chain.append(('capacity_ros', 'load_sharing_node', ['--params-file', str(cfg / 'load_sharing.yaml'),
                                                        '-p', 'use_sim_time:=true']))
    try:
        if compose:
            procs.start('chain', 'capacity_bringup', 'compose',
                        *[a for pkg, exe, args in chain for a in (f'{pkg}.{exe}', '--ros-args', *args, '--')])
        else:
            for k, (pkg, exe, args) in enumerate(chain):
                procs.start(f'{exe}_{k}', pkg, exe, '--ros-args', *args)
        t0 = time.monotonic()
        sim = procs.start('sim', 'dual_arm_sim', 'dual_panda_sim', '--ros-args',
                          '-p', f'lockstep:={"true" if lockstep else "false"}',
                          '-p', f'real_time_factor:={rtf}', '-p', f'duration:={duration}',
                          '-p', 'lockstep_timeout:=10.0', '-p', f'run_stats_file:={logs / "sim_stats.json"}', *extra)
        sim.wait(timeout=900)
        total = time.monotonic() - t0
    finally:
        procs.stop()
    text = (logs / 'sim.log').read_text()
    m, r = DONE_RE.search(text), RUN_RE.search(text)
    if sim.returncode != 0 or not m or not r:
        raise RuntimeError(f'sim exited {sim.returncode} without its report (logs in {logs}):\n{text[-3000:]}')
    sim_t, _wall = float(m.group(1)), float(m.group(2))
    return {'rtf': float(r.group(3)), 'sim_s': float(r.group(1)), 'wall_s': float(r.group(2)),
            'physics_s': float(r.group(4)), 'publish_s': float(r.group(5)), 'wait_s': float(r.group(6)),
            'age_mean_ms': float(r.group(7)), 'age_max_ms': float(r.group(8)),
            'process_s': total, 'lockstep_timeouts': _timeouts(logs / 'sim_stats.json'),
            'reflex': 'REFLEX' in text, 'logs': str(logs), 'sim_t': sim_t}


def run_experiment(duration, compose=True):
    out = Path(tempfile.mkdtemp(prefix='bench-experiment-')) / 'out'
    args = ['ros2', 'run', 'capacity_bringup', 'run_experiment', '--strategy', 'adaptive', '--out', str(out),
            '--compose' if compose else '--no-compose']
    if duration is not None:
        args += ['--duration', str(duration)]
    t0 = time.monotonic()
    result = subprocess.run(args, env=_env(), cwd=REPO, capture_output=True, text=True, timeout=900)
    total = time.monotonic() - t0
    if result.returncode != 0:
        raise RuntimeError(f'run_experiment failed:\n{result.stdout[-2000:]}\n{result.stderr[-2000:]}')
    text = (out / 'logs' / 'adaptive' / 'dual_panda_sim.log').read_text()
    r = RUN_RE.search(text)
    return {'rtf': float(r.group(3)), 'wall_s': float(r.group(2)), 'wait_s': float(r.group(6)),
            'process_s': total,
            'lockstep_timeouts': _timeouts(out / 'logs' / 'adaptive' / 'dual_panda_sim.run_stats.json'),
            'success': '| adaptive | yes |' in result.stdout, 'logs': str(out)}


def _timeouts(stats_file):
    """The sim's lockstep timeouts from its run statistics file (every one counted; its warning is throttled)."""
    import json

    return int(json.loads(Path(stats_file).read_text())['lockstep_timeouts'])


def machine():
    cpu = ''
    try:
        cpu = next(line.split(':', 1)[1].strip() for line in open('/proc/cpuinfo') if line.startswith('model name'))
    except (OSError, StopIteration):
        pass
    return f'{cpu or platform.processor()}, {os.cpu_count()} cores, Python {platform.python_version()}'


def load():
    return '/'.join(f'{v:.2f}' for v in os.getloadavg())


def med(values, fmt='{:.1f}'):
    values = list(values)
    if len(values) == 1:
        return fmt.format(values[0])
    return f'{fmt.format(statistics.median(values))} [{fmt.format(min(values))}-{fmt.format(max(values))}]'


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('--rtf', type=float, action='append', help='free-run real_time_factor(s) (default 0 and 10)')
    ap.add_argument('--duration', type=float, default=20.0, help='s of sim time (default: the 20 s scenario)')
    ap.add_argument('--experiment', action='store_true', help='also time run_experiment --strategy adaptive')
    ap.add_argument('--no-core', action='store_true', help='skip the sim-core-only benchmark')
    ap.add_argument('--no-lockstep', action='store_true')
    args = ap.parse_args(argv)
    rtfs = args.rtf if args.rtf is not None else [0.0, 10.0]
    load0 = load()
    rows = []
    core = None
    if not args.no_core:
        from bench_sim import bench_core
        core = bench_core(args.repeat)['physics + control only']
    modes = ([('lockstep', True, 0.0, False), ('lockstep, the chain in one process', True, 0.0, True)]
             if not args.no_lockstep else []) + \
        [(f'free run, real_time_factor {r:g}' + (' (as fast as possible)' if r == 0 else ''), False, r, False)
         for r in rtfs]
    runs = {name: [] for name, *_ in modes}
    for _ in range(args.repeat):     # alternating: the machine's drift hits every mode alike
        for name, lockstep, rtf, compose in modes:
            runs[name].append(run_node(lockstep, rtf, args.duration, compose=compose))
    for name, *_ in modes:
        rows.append((name, runs[name]))
        print(f'# {name}: ' + ', '.join(f"{r['rtf']:.2f}x" for r in runs[name]), file=sys.stderr, flush=True)
    exp = {}
    if args.experiment:
        for _ in range(args.repeat):
            for compose in (True, False):
                exp.setdefault(compose, []).append(run_experiment(args.duration, compose))

    print(f'## dual_panda_sim real-time factor, {args.duration:g} s default scenario\n')
    print(f'Machine: {machine()}; load average before/after: {load0} / {load()}; '
          f'{args.repeat} runs each, median [min-max].\n')
    print('| mode | RTF (sim s / wall s after the brake release) | wall [s] | physics+control [s] '
          '| publishing [s] | waiting for setpoints [s] | setpoint age applied, mean / max [ms sim] '
          '| lockstep timeouts | start-up + run + exit [s] |')
    print('|---|---|---|---|---|---|---|---|---|')
    for name, runs in rows:
        print(f"| node, {name} | {med([r['rtf'] for r in runs], '{:.2f}')}x "
              f"| {med([r['wall_s'] for r in runs], '{:.2f}')} "
              f"| {med([r['physics_s'] for r in runs], '{:.2f}')} | {med([r['publish_s'] for r in runs], '{:.2f}')} "
              f"| {med([r['wait_s'] for r in runs], '{:.2f}')} "
              f"| {med([r['age_mean_ms'] for r in runs])} / {med([r['age_max_ms'] for r in runs])} "
              f"| {sum(r['lockstep_timeouts'] for r in runs)} | {med([r['process_s'] for r in runs])} |")
    for compose, runs in exp.items():
        print(f"| run_experiment --strategy adaptive {'--compose' if compose else '--no-compose'} (lockstep + bag "
              f"recorder + markers) | {med([r['rtf'] for r in runs], '{:.2f}')}x "
              f"| {med([r['wall_s'] for r in runs], '{:.2f}')} | | | {med([r['wait_s'] for r in runs], '{:.2f}')} | "
              f"| {sum(r['lockstep_timeouts'] for r in runs)} | {med([r['process_s'] for r in runs])} (whole "
              f"experiment, success {all(r['success'] for r in runs)}) |")
    if core:
        print(f"| sim core alone (bench_sim.py: physics + control, no ROS) | {med(core, '{:.1f}')}x | | | | | | | |")
        best = max(statistics.median(r['rtf'] for r in runs) for _n, runs in rows) if rows else None
        if rows:
            lock = dict(rows).get('lockstep')
            if lock:
                print("\nlockstep node / sim core: "
                      f"{statistics.median(r['rtf'] for r in lock) / statistics.median(core):.2f}")
            print(f'best node RTF (median): {best:.2f}x; target >= 10x')
    print('\nlogs: ' + ', '.join(r['logs'] for _n, runs in rows for r in runs[:1]))
    return 0


if __name__ == '__main__':
    sys.exit(main())

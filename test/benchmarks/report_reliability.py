#!/usr/bin/env python3
"""The randomised-scenario table of the reliability tests: seeded random operator paths, each
classified ahead of time by the pair's capacity along the path, then run with the adaptive split.

Default: the pure-Python simulation with the in-process 40 Hz adaptive law (test/sim/simutil.py's
SetpointLaw), about 0.5 s per path. ``--ros``: also (or instead, with ``--ros-only``) the full ROS
pipeline for each path — ``ros2 run capacity_bringup run_experiment --strategy adaptive --scenario
<path>`` (MuJoCo node in lockstep, both capacity nodes, the load-sharing node, the bag recorder;
private ROS domain, loopback only) — whose columns come from its summary.json and bag
(reflex events, peak torque ratio, max object error, LoadShare.feasible). About 30-60 s per path.

Usage: source capacity_ws/setup.bash; python test/benchmarks/report_reliability.py
       [--count 24] [--seed 0] [--ros [--ros-count N]] [--write-scenarios DIR]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / 'test' / 'reliability'))

from reliability_util import COVER_HEADROOM, format_table, run_random, verdict  # noqa: E402


def run_ros(rs, workdir):
    """One path through the real nodes; returns a dict of the table's run columns."""
    from capacity_bringup.analysis import load_run

    scenario = Path(workdir) / f'random_{rs.seed:03d}.yaml'
    rs.write(str(scenario))
    out = Path(workdir) / f'run_{rs.seed:03d}'
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    env.setdefault('ROS_DOMAIN_ID', '73')
    t0 = time.monotonic()
    proc = subprocess.run(['ros2', 'run', 'capacity_bringup', 'run_experiment', '--strategy', 'adaptive',
                           '--scenario', str(scenario), '--out', str(out)],
                          capture_output=True, text=True, env=env, cwd=REPO, timeout=900)
    if proc.returncode != 0:
        return {'error': (proc.stdout + proc.stderr)[-500:]}
    summary = json.loads((out / 'summary.json').read_text())['adaptive']
    series = load_run(out / 'adaptive')
    fresh = ~series.stale
    return {
        'reflex': ', '.join(f"{e['arm']} {e['joint']} t={e['time']:.3f}" for e in summary['reflex_events']) or 'none',
        'peak': max(max(j.values()) for j in summary['peak_torque_ratio'].values()),
        'error': summary['max_object_error'],
        'infeasible_shares': int((~series.feasible[fresh]).sum()),
        'wall': time.monotonic() - t0,
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--count', type=int, default=24, help='number of paths (seeds seed..seed+count-1)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--ros', action='store_true', help='also run each path through the ROS pipeline')
    parser.add_argument('--ros-count', type=int, default=None, help='only the first N paths through ROS')
    parser.add_argument('--write-scenarios', metavar='DIR', help='write the scenario YAML files here')
    args = parser.parse_args()

    import capacity_core
    from dual_arm_sim.config import load_config
    from capacity_bringup.random_scenarios import classify, random_scenarios

    config = load_config()
    robot = capacity_core.load_robot('panda')
    t0 = time.monotonic()
    rows = []
    for rs in random_scenarios(args.count, args.seed, config):
        rows.append((rs, classify(config, rs.scenario), run_random(config, rs, robot)))
        if args.write_scenarios:
            os.makedirs(args.write_scenarios, exist_ok=True)
            rs.write(os.path.join(args.write_scenarios, f'random_{rs.seed:03d}.yaml'))
    wall = time.monotonic() - t0
    print(f'## Random operator paths, adaptive split, 12 kg (G = {rows[0][1].weight:.2f} N), '
          f'pure-Python simulation ({wall:.1f} s wall)\n')
    print(format_table(rows))
    kinds = [verdict(pc) for _, pc, _ in rows]
    covered_ok = all(not r.reflexes and r.peak_ratio <= 1.0 for (_, pc, r), k in zip(rows, kinds) if k == 'covered')
    detected = all(r.reflexes == [] or not pc.predicted_feasible or k == 'marginal'
                   for (_, pc, r), k in zip(rows, kinds))
    print(f'\ncovered (pair >= {1 + COVER_HEADROOM:.2f} G along the path): {kinds.count("covered")}, '
          f'all without reflex and within limits: {covered_ok}; marginal (1-{1 + COVER_HEADROOM:.2f} G): '
          f'{kinds.count("marginal")}; predicted infeasible: {kinds.count("INFEASIBLE")}; '
          f'every reflex predicted: {detected}')
    if args.ros:
        n = len(rows) if args.ros_count is None else min(args.ros_count, len(rows))
        print(f'\n## The first {n} paths through the ROS pipeline (run_experiment, lockstep)\n')
        print('| seed | predicted | reflex | peak torque ratio | max object error [m] | '
              'LoadShare infeasible (fresh) | wall [s] |\n|---|---|---|---|---|---|---|')
        with tempfile.TemporaryDirectory(prefix='reliability-ros-') as workdir:
            for rs, pc, _ in rows[:n]:
                r = run_ros(rs, workdir)
                if 'error' in r and 'reflex' not in r:
                    print(f'| {rs.seed} | {verdict(pc)} | run failed: {r["error"]!r} | | | | |')
                    continue
                print(f'| {rs.seed} | {verdict(pc)} | {r["reflex"]} | {r["peak"]:.3f} | {r["error"]:.4f} | '
                      f'{r["infeasible_shares"]} | {r["wall"]:.0f} |', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())

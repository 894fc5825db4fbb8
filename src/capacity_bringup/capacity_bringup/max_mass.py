"""max_mass: the largest object mass each strategy carries through a scenario, with the real chain.

Bisection over ``--mass`` (the simulated object and the load-sharing node's model alike): each
probe is a full ``run_experiment`` run (MuJoCo robots, capacity nodes, load-sharing node, lockstep),
judged by its summary's ``success`` (no reflex, torques within limits, the object on target and
level). Writes ``max_mass.json``, ``max_mass.md`` and ``max_mass.png`` into ``--out``.

    ros2 run capacity_bringup max_mass [--strategy all] [--lo 6] [--hi 30] [--tol 0.25] [--duration S]
                                   [--scenario FILE] [--out DIR] [-- extra run_experiment args]
"""
import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from capacity_core.load_sharing import ADAPTIVE, CONSTANT, OPTIMAL
from dual_arm_sim.config import repo_root

STRATEGIES = (CONSTANT, ADAPTIVE, OPTIMAL)   # the order of the table (capacity_core names them)


def parse_args(argv):
    parser = argparse.ArgumentParser(prog='max_mass', description=__doc__.split('\n\n')[0])
    parser.add_argument('--strategy', choices=STRATEGIES + ('all',), default='all')
    parser.add_argument('--lo', type=float, default=6.0, help='kg, a mass every strategy is expected to carry')
    parser.add_argument('--hi', type=float, default=30.0, help='kg, a mass no strategy carries')
    parser.add_argument('--tol', type=float, default=0.25, help='kg, bisection stops when hi - lo <= tol')
    parser.add_argument('--duration', type=float, default=None, help="s of sim time (default: the scenario's)")
    parser.add_argument('--scenario', type=Path, default=None)
    parser.add_argument('--out', type=Path, default=None, help='default: results/max_mass-<date-time>')
    parser.add_argument('extra', nargs='*', help='more run_experiment arguments (after --)')
    args = parser.parse_args(argv)
    if not (0.0 < args.lo < args.hi < float('inf')) or not args.tol > 0.0:
        parser.error(f'need 0 < --lo < --hi and --tol > 0, got lo {args.lo}, hi {args.hi}, tol {args.tol}')
    if args.scenario is not None and not args.scenario.is_file():
        parser.error(f'--scenario {args.scenario}: no such file')
    if args.out is None:
        args.out = Path(repo_root()) / 'results' / time.strftime('max_mass-%Y%m%d-%H%M%S')
    return args


def probe(strategy, mass, args):
    """Run the chain at ``mass``; returns its summary (dict)."""
    out = args.out / 'runs' / f'{strategy}_{mass:.3f}'
    # --force: the probe is the measurement, even where run_experiment predicts the run fails
    # no marker nodes unless asked for (`-- --markers`): nobody watches a probe, and they are 3 of its 8 processes
    unwatched = [] if any(a in ('--markers', '--no-markers') for a in args.extra) else ['--no-markers']
    # nor a figure per probe (max_mass reads the summary; max_mass.png is its figure), unless asked for
    unwatched += [] if any(a in ('--figures', '--no-figures') for a in args.extra) else ['--no-figures']
    cmd = ['ros2', 'run', 'capacity_bringup', 'run_experiment', '--strategy', strategy, '--mass', f'{mass}',
           '--force', '--out', str(out), *unwatched, *args.extra]
    if args.duration is not None:
        cmd += ['--duration', f'{args.duration}']
    if args.scenario is not None:
        cmd += ['--scenario', str(args.scenario)]
    result = subprocess.run(cmd, capture_output=True, text=True)
    summary = out / 'summary.json'
    if result.returncode != 0 or not summary.is_file():
        raise RuntimeError(f'run_experiment failed at {mass} kg ({strategy}): {result.stderr.strip()[-500:]}')
    return json.loads(summary.read_text())[strategy]


def bisect(strategy, args, log):
    """Largest carried mass in [lo, hi] to within tol (kg); probes are logged."""
    lo, hi = args.lo, args.hi
    for mass, expect in ((lo, True), (hi, False)):
        ok = probe(strategy, mass, args)['success']
        log.append((strategy, mass, ok))
        print(f'[{strategy}] {mass:6.2f} kg: {"carried" if ok else "not carried"}', flush=True)
        if ok != expect:
            return (lo if ok else float('nan')) if expect else float('inf')
    while hi - lo > args.tol:
        mid = 0.5 * (lo + hi)
        ok = probe(strategy, mid, args)['success']
        log.append((strategy, mid, ok))
        print(f'[{strategy}] {mid:6.2f} kg: {"carried" if ok else "not carried"}', flush=True)
        lo, hi = (mid, hi) if ok else (lo, mid)
    return lo


def write(args, results, log):
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'max_mass.json').write_text(json.dumps({'max_mass': results, 'probes': log}, indent=2) + '\n')
    base = results.get('constant')
    lines = ['# Largest mass carried through the scenario (real chain, bisection)', '',
             '| strategy | max mass [kg] | vs 0.5 rule |', '|---|---|---|']
    for s, m in results.items():
        ratio = f'{m / base:.2f}x' if base and base == base and base > 0 else '-'
        lines.append(f'| {s} | {m:.2f} (± {args.tol / 2:.2f}) | {ratio} |')
    (args.out / 'max_mass.md').write_text('\n'.join(lines) + '\n')
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    for k, s in enumerate(results):
        probes = [(m, ok) for st, m, ok in log if st == s]
        ax.scatter([m for m, ok in probes], [k] * len(probes), c=['tab:green' if ok else 'tab:red' for _, ok in probes],
                   s=25, zorder=3)
        ax.barh(k, results[s], color='tab:blue', alpha=0.3)
    ax.set_yticks(range(len(results)), list(results))
    ax.set_xlabel('object mass [kg] (green: carried, red: not)')
    ax.set_title('max_mass per strategy')
    fig.tight_layout()
    fig.savefig(args.out / 'max_mass.png', dpi=120)
    plt.close(fig)
    return '\n'.join(lines)


def main(argv=None):
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    args = parse_args(sys.argv[1:] if argv is None else argv)
    strategies = STRATEGIES if args.strategy == 'all' else (args.strategy,)
    results, log = {}, []
    try:
        for strategy in strategies:
            results[strategy] = bisect(strategy, args, log)
    except RuntimeError as err:
        print(f'error: {err}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:         # the suite's Ctrl-C rule: a clean stop, exit 0, the probes so far written
        print('max_mass: interrupted', file=sys.stderr)
        return 0
    finally:
        if results:
            print(write(args, results, log))
    return 0


if __name__ == '__main__':
    sys.exit(main())

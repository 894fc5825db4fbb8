"""Capacity map throughput: object poses per second of the lambda-rule map, IK included.

    source capacity_ws/setup.bash
    python test/benchmarks/bench_capacity_map.py [--grid default|small|large] [--repeat 3] [--optimal]

Prints markdown: the machine (cores, load before/after), then poses/s, wall and CPU seconds
(CPU / wall = cores actually used; poses per CPU second does not depend on the load) of

* ``map_line`` alone, one thread, over the same blocks (the reference of the ratios);
* ``compute_map`` without Dask (the same blocks one after the other, plus assembling the Dataset),
  with the arms' collision check (the default) and without (``collisions=False``);
* ``compute_map`` on a LocalCluster of 1 and 2 workers, threads and processes (cluster already up
  and warm; its start-up time printed apart), and the 2-vs-1 speed-up;
* the whole command, ``capacity_map --no-plots`` (start-up, cluster, map, NetCDF), 1 and 2 workers.

Target: >= 20 k poses/s for the lambda-rule map on this 2-core machine. The machine is shared:
read the load figures next to the numbers.
"""
import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time


from capacity_maps import engine
from capacity_maps import grid as map_grid
from capacity_maps.map_cell import cell_from_config, map_line
from dual_arm_sim.config import load_config, repo_root

GRIDS = {   # overrides of config/capacity_map.yaml's grid
    'default': {},
    'small': {'x': '0.25:0.75:0.05', 'y': '-0.35:0.35:0.05', 'z': '0.0:0.5:0.05'},
    'large': {'x': '0.25:0.75:0.0125', 'y': '-0.35:0.35:0.0125', 'z': '0.0:0.5:0.0125'},
}


def _cpu():
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _timed(fn, repeat):
    """Best of ``repeat`` (wall s, CPU s of this process and its children)."""
    best = None
    for _ in range(repeat):
        c0, t0 = _cpu(), time.perf_counter()
        out = fn()
        wall, cpu = time.perf_counter() - t0, _cpu() - c0
        if best is None or wall < best[0]:
            best = (wall, cpu, out)
    return best


def _cluster_cpu(client):
    """CPU seconds used so far by the cluster's worker processes (psutil, via the workers)."""
    def used():
        import psutil
        t = psutil.Process().cpu_times()
        return t.user + t.system
    return sum(client.run(used).values())


def _row(name, n, wall, cpu, ref=None):
    ratio = f'{(n / wall) / ref:.2f}x' if ref else ''
    return (f'| {name} | {n / wall:,.0f} | {wall:.2f} | {cpu:.2f} | {cpu / wall:.2f} | '
            f'{n / cpu:,.0f} | {ratio} |')


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--grid', choices=tuple(GRIDS), default='default',
                   help='default: config/capacity_map.yaml (64 k poses, 0.025 m steps); small: '
                        '0.05 m steps (8.5 k); large: 0.0125 m steps (479 k)')
    p.add_argument('--repeat', type=int, default=3)
    p.add_argument('--optimal', action='store_true', help='also time the optimal strategy (LP per pose)')
    p.add_argument('--no-command', action='store_true', help='skip the whole-command timings')
    args = p.parse_args()

    cell = cell_from_config(load_config())
    mcfg = map_grid.load_map_config()
    overrides = {k: map_grid.parse_axis(v, k) for k, v in GRIDS[args.grid].items()}
    grid = map_grid.grid_from_config(mcfg['grid'], 'grid', overrides)
    block = int(mcfg.get('block_poses', 4000))
    blocks = [grid.poses(b) for b in grid.blocks(block)]
    n = grid.size
    strategies = ('adaptive',) + (('optimal',) if args.optimal else ())
    print(f'machine: {os.cpu_count()} logical cores ({len(os.sched_getaffinity(0))} usable), '
          f'{platform.processor() or platform.machine()}, python {platform.python_version()}, '
          f'load {os.getloadavg()[0]:.1f} (1 min) at start')
    print(f'grid: {grid.describe()} = {n} poses, {len(blocks)} tasks; strategies {strategies}\n')
    print('| what | poses/s | wall [s] | CPU [s] | CPU/wall | poses per CPU s | poses/s vs map_line '
          '1 thread |')
    print('|---|---|---|---|---|---|---|')

    map_line(cell, *blocks[0])                          # numba load / compile outside the timings
    wall, cpu, _ = _timed(lambda: [map_line(cell, pos, yaw, optimal=args.optimal)
                                   for pos, yaw in blocks], args.repeat)
    ref = n / wall
    print(_row('map_line, 1 thread, no Dask', n, wall, cpu), flush=True)
    wall, cpu, _ = _timed(lambda: engine.compute_map(cell, grid, strategies, progress=False,
                                                 block_poses=block), args.repeat)
    print(_row('compute_map, no Dask', n, wall, cpu, ref), flush=True)
    wall, cpu, _ = _timed(lambda: engine.compute_map(cell, grid, strategies, progress=False,
                                                 block_poses=block, collisions=False), args.repeat)
    print(_row('compute_map, no Dask, collisions not checked', n, wall, cpu, ref), flush=True)

    speed = {}
    warm = map_grid.MapGrid([0.4, 0.5], [0.0], [0.2], [0.0])
    for processes in (False, True):
        kind = 'processes' if processes else 'threads'
        for workers in (1, 2):
            t0 = time.perf_counter()
            with engine.open_client(workers, processes=processes) as client:
                start = time.perf_counter() - t0
                engine.compute_map(cell, warm, strategies, client=client, progress=False)
                c0 = _cluster_cpu(client) if processes else 0.0
                wall, cpu, _ = _timed(lambda: engine.compute_map(cell, grid, strategies, client=client,
                                                             progress=False, block_poses=block),
                                      args.repeat)
                if processes:       # the work runs in the worker processes: count their CPU
                    cpu += (_cluster_cpu(client) - c0) / args.repeat
            speed[kind, workers] = n / wall
            print(_row(f'compute_map, LocalCluster {workers} {kind} (start-up {start:.1f} s)',
                       n, wall, cpu, ref), flush=True)

    if not args.no_command:
        axes = GRIDS[args.grid]
        for workers in (1, 2):
            with tempfile.TemporaryDirectory() as out:
                cmd = ['ros2', 'run', 'capacity_maps', 'capacity_map', '--no-plots',
                       '--no-progress', '--workers', str(workers), '--out', out]
                for s in strategies:
                    cmd += ['--strategy', s]
                for k, v in axes.items():
                    cmd.append(f'--{k}={v}')
                wall, cpu, res = _timed(lambda: subprocess.run(cmd, capture_output=True, text=True,
                                                               cwd=repo_root()), 1)
                if res.returncode != 0:
                    sys.exit(f'capacity_map failed: {res.stderr.strip()}')
                speed['command', workers] = n / wall
                print(_row(f'whole command `capacity_map --no-plots --workers {workers}`', n, wall,
                           cpu, ref), flush=True)

    print()
    for kind in ('threads', 'processes', 'command'):
        if (kind, 2) in speed:
            print(f'speed-up 1 -> 2 workers ({kind}): {speed[kind, 2] / speed[kind, 1]:.2f}x')
    print(f'load {os.getloadavg()[0]:.1f} (1 min) at the end')


if __name__ == '__main__':
    main()

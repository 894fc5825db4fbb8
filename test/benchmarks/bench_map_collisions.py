"""Collision check of the capacity map (capacity_maps.map_collisions): poses per second.

    source capacity_ws/setup.bash
    python test/benchmarks/bench_map_collisions.py [--repeat 3] [--no-command]

Prints markdown: the machine (cores, load before/after), then

* the check alone on one thread (``collision_free`` per task block, as the Dask tasks run it) over
  the settled configurations of the default grid (``config/capacity_map.yaml``), for the sim's
  layout (bases 1 m apart) and with the bases 0.5 m and 0.3 m apart: reachable poses per second,
  exact (coal) pair checks per pose, poses where the arms touch;
* the whole command as README shows it (``capacity_map``: the map config's strategies, figures),
  with and without ``--no-collisions``, and the same with ``--strategy adaptive --no-plots``.

The machine is shared: read the load figures next to the numbers.
"""
import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

from capacity_maps import grid as map_grid
from capacity_maps.map_cell import cell_from_config, map_line
from capacity_maps.map_collisions import collision_free, load_arm_geometry
from dual_arm_sim.config import load_config, repo_root


def _command(extra, repeat=1):
    best = None
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as out:
            cmd = ['ros2', 'run', 'capacity_maps', 'capacity_map', '--no-progress',
                   '--out', out] + extra
            t0 = time.perf_counter()
            res = subprocess.run(cmd, capture_output=True, text=True, cwd=repo_root())
            wall = time.perf_counter() - t0
        if res.returncode != 0:
            sys.exit(f'capacity_map failed: {res.stderr.strip()}')
        best = wall if best is None else min(best, wall)
    return best, res.stdout


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--repeat', type=int, default=3)
    p.add_argument('--no-command', action='store_true', help='skip the whole-command timings')
    args = p.parse_args()

    cell = cell_from_config(load_config())
    mcfg = map_grid.load_map_config()
    grid = map_grid.grid_from_config(mcfg['grid'], 'grid')
    blocks = [grid.poses(b) for b in grid.blocks(int(mcfg.get('block_poses', 4000)))]
    t0 = time.perf_counter()
    geom = load_arm_geometry()
    load = time.perf_counter() - t0
    print(f'machine: {os.cpu_count()} logical cores ({len(os.sched_getaffinity(0))} usable), '
          f'{platform.processor() or platform.machine()}, python {platform.python_version()}, '
          f'load {os.getloadavg()[0]:.1f} (1 min) at start')
    print(f'grid: {grid.describe()} = {grid.size} poses, {len(blocks)} tasks; collision geometry '
          f'loaded in {load:.2f} s ({geom.n_geoms} shapes per arm)\n')
    print('| bases | reachable poses | check [s] | poses/s (1 thread) | exact checks per pose | '
          'poses where the arms touch |')
    print('|---|---|---|---|---|---|')
    for sep in (1.0, 0.5, 0.3):
        placed = cell.with_bases(np.array([[0.0, sep / 2, 0.0], [0.0, -sep / 2, 0.0]]),
                                 cell.base_yaw)
        lines = [map_line(placed, pos, yaw) for pos, yaw in blocks]
        n = int(sum(r.reachable.sum() for r in lines))
        best, exact, touch = None, 0, 0
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            out = [collision_free(geom, placed, r.q, r.reachable) for r in lines]
            wall = time.perf_counter() - t0
            best = wall if best is None else min(best, wall)
            exact = sum(e for _, e in out)
            touch = int(sum((r.reachable & ~f).sum() for r, (f, _) in zip(lines, out)))
        print(f'| {sep:.1f} m apart | {n} | {best:.2f} | {n / best:,.0f} | {exact / n:.2f} | '
              f'{touch} |', flush=True)

    if not args.no_command:
        print('\n| command | wall [s] | summary |')
        print('|---|---|---|')
        for extra in ([], ['--strategy', 'adaptive', '--no-plots']):
            for flag in ([], ['--no-collisions']):
                wall, out = _command(extra + flag)
                head = out.splitlines()[0] if out else ''
                print(f'| `capacity_map {" ".join(extra + flag)}` | {wall:.1f} | {head} |',
                      flush=True)
    print(f'\nload {os.getloadavg()[0]:.1f} (1 min) at the end')


if __name__ == '__main__':
    main()

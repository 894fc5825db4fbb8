"""Object poses per second of the capacity-map kernel (capacity_maps.map_cell.map_line).

Usage::

    source capacity_ws/setup.bash
    python test/benchmarks/bench_map_kernel.py [--reference-poses 150] [--optimal-poses 300]
        [--x 0.25:0.75:0.025] [--y -0.35:0.35:0.025] [--z 0:0.5:0.025] [--yaw -0.4:0.4:0.2]

The grid defaults are those of config/capacity_map.yaml (64k poses), walked like capacity_map:
lines along x in snake order through y, z and yaw, cut into blocks of whole lines (--block-poses).
Prints markdown: the machine (cores, load), numba load time, then poses/s of the lambda-rule map
(IK, capacities, masses) on 1 and 2 threads (the kernels release the GIL), CPU seconds per pose,
IK iterations, and in the same run map_line_reference (MuJoCo IK + pinocchio) and map_line with
optimal=True on a sample of the same lines, with the ratios.
"""

import argparse
import concurrent.futures
import os
import platform
import time

import numpy as np

from capacity_maps.map_cell import cell_from_config, map_line, map_line_reference
from dual_arm_sim.config import load_config


def _axis(text):
    lo, hi, step = (float(v) for v in text.split(':'))
    return np.round(lo + step * np.arange(int(np.floor((hi - lo) / step + 1e-9)) + 1), 10)


def _blocks(xs, ys, zs, yaws, block_poses):
    """Snake-ordered lines along x, grouped into blocks of whole lines: [(positions, yaws)]."""
    lines = []
    for iw, yaw in enumerate(yaws):
        for iz, z in enumerate(zs if iw % 2 == 0 else zs[::-1]):
            for iy, y in enumerate(ys if (iw * len(zs) + iz) % 2 == 0 else ys[::-1]):
                x = xs if len(lines) % 2 == 0 else xs[::-1]
                lines.append((np.c_[x, np.full(x.size, y), np.full(x.size, z)],
                              np.full(x.size, yaw)))
    per = max(1, block_poses // xs.size)
    return [(np.concatenate([p for p, _ in lines[k:k + per]]),
             np.concatenate([w for _, w in lines[k:k + per]])) for k in range(0, len(lines), per)]


def _run(cell, blocks, threads, **kw):
    t0, c0 = time.perf_counter(), time.process_time()
    if threads == 1:
        results = [map_line(cell, p, w, **kw) for p, w in blocks]
    else:
        with concurrent.futures.ThreadPoolExecutor(threads) as pool:
            results = list(pool.map(lambda b: map_line(cell, b[0], b[1], **kw), blocks))
    return results, time.perf_counter() - t0, time.process_time() - c0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--x', default='0.25:0.75:0.025')
    ap.add_argument('--y', default='-0.35:0.35:0.025')
    ap.add_argument('--z', default='0:0.5:0.025')
    ap.add_argument('--yaw', default='-0.4:0.4:0.2')
    ap.add_argument('--block-poses', type=int, default=4000)
    ap.add_argument('--reference-poses', type=int, default=150)
    ap.add_argument('--optimal-poses', type=int, default=300)
    ap.add_argument('--repeat', type=int, default=3, help='runs per thread count (best is printed)')
    args = ap.parse_args()

    cell = cell_from_config(load_config())
    xs, ys, zs, yaws = (_axis(a) for a in (args.x, args.y, args.z, args.yaw))
    blocks = _blocks(xs, ys, zs, yaws, args.block_poses)
    n = sum(p.shape[0] for p, _ in blocks)
    t0 = time.perf_counter()
    map_line(cell, blocks[0][0][:2], blocks[0][1][:2])
    load = time.perf_counter() - t0

    print('## capacity-map kernel (map_line)\n')
    print(f'- machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, '
          f'load average {", ".join(f"{v:.1f}" for v in os.getloadavg())} (before the run)')
    print(f'- grid: {xs.size} x {ys.size} x {zs.size} x {yaws.size} = {n} poses in '
          f'{len(blocks)} blocks; numba kernels loaded (or compiled) in {load:.2f} s\n')
    print('| run | poses/s (wall) | CPU s per 1k poses | reachable | IK iterations mean (p99) |')
    print('|---|---|---|---|---|')
    best = {}
    for threads in (1, 2):
        runs = [_run(cell, blocks, threads) for _ in range(args.repeat)]
        results, wall, cpu = min(runs, key=lambda r: r[1])
        best[threads] = n / wall
        reach = sum(int(r.reachable.sum()) for r in results)
        its = np.concatenate([r.iterations[r.iterations > 0] for r in results])
        print(f'| map_line, {threads} thread{"s" * (threads > 1)} | {n / wall:,.0f} | '
              f'{1e3 * cpu / n:.3f} | {reach / n:.1%} | {its.mean():.1f} ({np.percentile(its, 99):.0f}) |')
    # the same lines, a sample, for the slow paths
    sample = blocks[len(blocks) // 2]
    m = min(args.reference_poses, sample[0].shape[0])
    t0 = time.perf_counter()
    map_line_reference(cell, sample[0][:m], sample[1][:m])
    ref_rate = m / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    map_line(cell, sample[0][:m], sample[1][:m])
    kern_rate = m / (time.perf_counter() - t0)
    print(f'| map_line_reference, 1 thread ({m} poses) | {ref_rate:,.1f} | | | |')
    print(f'| map_line on those {m} poses | {kern_rate:,.0f} | | | |')
    k = min(args.optimal_poses, sample[0].shape[0])
    t0 = time.perf_counter()
    opt = map_line(cell, sample[0][:k], sample[1][:k], optimal=True)
    opt_rate = k / (time.perf_counter() - t0)
    print(f'| map_line optimal=True, 1 thread ({k} poses, {opt.reachable.mean():.0%} reachable) | '
          f'{opt_rate:,.0f} | | | |')
    print(f'\n- 2 threads / 1 thread: {best[2] / best[1]:.2f}x; map_line / map_line_reference: '
          f'{best[1] / ref_rate:,.0f}x (whole grid) and {kern_rate / ref_rate:,.0f}x (same poses); '
          f'optimal=True costs {best[1] / opt_rate:,.0f}x the lambda-rule map')
    print(f'- load average after: {", ".join(f"{v:.1f}" for v in os.getloadavg())}')


if __name__ == '__main__':
    main()

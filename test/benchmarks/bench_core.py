#!/usr/bin/env python3
"""Benchmark of capacity_core: reproduce Table I of Skuric et al. (ICRA 2021) here.

Not a test: prints markdown tables (machine, Table I per robot and method, ratios
against pycapacity 2.1.9 and pycddlib measured in the same run, batched
throughput, m = 1 capacity and numba compile time).

Usage::

    PYTHONPATH=src/capacity_core python test/benchmarks/bench_core.py [--configs 1000]
        [--seed 0] [--batch 100000] [--no-compile-time] [--no-baselines]
"""

import argparse
import gc
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

_SRC = Path(__file__).resolve().parents[2] / "src" / "capacity_core"
try:
    import capacity_core as cc
except ImportError:  # plain checkout
    sys.path.insert(0, str(_SRC))
    import capacity_core as cc

ROBOTS = (("planar4r", "4R planar"), ("ur5", "UR5"), ("panda", "Panda"))

#: Table I of the paper (Python, i7-8650U 1.9 GHz, 1000 configurations).
PAPER = {
    ("planar4r", "chiacchio"): "24 inv. 8×8, 2.7±0.1 (3.6) ms",
    ("planar4r", "sasaki"): "6 inv. 2×2, 0.93±0.1 (1.1) ms",
    ("planar4r", "vertex_search"): "4.2±1.4 (6) inv. 2×2, 0.64±0.1 (1.5) ms",
    ("ur5", "chiacchio"): "220 inv. 12×12, 14.2±0.9 (20) ms",
    ("ur5", "sasaki"): "20 inv. 3×3, 2.1±0.2 (3.4) ms",
    ("ur5", "vertex_search"): "2.8±2.5 (10) inv. 3×3, 1.5±0.2 (2.7) ms",
    ("panda", "chiacchio"): "364 inv. 14×14, 25±0.5 (27) ms",
    ("panda", "sasaki"): "35 inv. 3×3, 3.5±0.1 (5.4) ms",
    ("panda", "vertex_search"): "7.3±4.2 (20) inv. 4×4, 2.6±0.2 (4.3) ms",
}


def machine():
    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba
    import pinocchio
    import scipy

    versions = [
        f"python {platform.python_version()}",
        f"numpy {np.__version__}",
        f"numba {numba.__version__}",
        f"pinocchio {pinocchio.__version__}",
        f"scipy {scipy.__version__}",
    ]
    try:
        from importlib.metadata import version

        versions.append(f"pycapacity {version('pycapacity')}")
        versions.append(f"pycddlib {version('pycddlib-standalone')}")
    except Exception:
        pass
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    return cpu, os.cpu_count(), versions, load


def stats_us(samples_ns):
    a = np.asarray(samples_ns, float) / 1e3
    return a.mean(), a.std(), a.max(), float(np.median(a))


def fmt_time(mean, sd, mx):
    if mean >= 1000:
        return f"{mean / 1e3:.3g}±{sd / 1e3:.2g} ({mx / 1e3:.3g}) ms"
    return f"{mean:.3g}±{sd:.2g} ({mx:.3g}) µs"


def fmt_count(a):
    a = np.asarray(a)
    if a.min() == a.max():
        return f"{int(a[0])}"
    return f"{a.mean():.1f}±{a.std():.1f} ({int(a.max())})"


def timed(fn, items):
    """Per-call wall time [ns] of fn(*item) for every item, GC disabled."""
    out = []
    results = []
    pc = time.perf_counter_ns
    gc.disable()
    try:
        for it in items:
            t0 = pc()
            r = fn(*it)
            out.append(pc() - t0)
            results.append(r)
    finally:
        gc.enable()
    return out, results


def cdd_h_to_v(J, tau_min, tau_max, tau_bias):
    import cdd

    A = np.vstack([J.T, -J.T])
    b = np.concatenate([tau_max - tau_bias, tau_bias - tau_min])
    mat = cdd.matrix_from_array(np.hstack([b[:, None], -A]), rep_type=cdd.RepType.INEQUALITY)
    return np.asarray(cdd.copy_generators(cdd.polyhedron_from_matrix(mat)).array)[:, 1:]


def pycapacity_vertex_search(J, tau_min, tau_max, tau_bias):
    from pycapacity.algorithms import vertex_enumeration_vepoli2

    # pycapacity's order: A = J^T, max before min, bias b with J^T f = b - b_bias
    return vertex_enumeration_vepoli2(J.T, tau_max, tau_min, tau_bias)[0]


def configurations(robot, n, seed):
    rng = np.random.default_rng(seed)
    data = robot.create_data()
    qs = [cc.random_configuration(robot, rng) for _ in range(n)]
    Js = np.array([cc.task_jacobian(robot, data, q) for q in qs])
    G = np.array([cc.gravity_torque(robot, data, q) for q in qs])
    return qs, Js, G


def bench_robot(name, n_configs, seed, baselines):
    robot = cc.load_robot(name)
    qs, Js, G = configurations(robot, n_configs, seed)
    items = [(Js[i], robot.tau_min, robot.tau_max, G[i]) for i in range(n_configs)]
    rows = {}
    for method in cc.METHODS:
        def fn(J, lo, hi, b, _m=method):
            return cc.force_polytope(J, lo, hi, b, method=_m)

        fn(*items[0])
        t, res = timed(fn, items)
        rows[method] = dict(
            time=stats_us(t),
            inv=[r.n_inversions for r in res],
            size=res[0].matrix_size,
            nvert=[len(r.vertices) for r in res],
        )
    if baselines:
        for label, fn in (("pycddlib H→V", cdd_h_to_v), ("pycapacity 2.1.9 vertex search", pycapacity_vertex_search)):
            fn(*items[0])
            t, _ = timed(fn, items)
            rows[label] = dict(time=stats_us(t), inv=None, size=None, nvert=None)
    return robot, rows


def bench_batch(n, seed, n_threads=1):
    robot = cc.load_robot("panda")
    _, Js, G = configurations(robot, n, seed)
    cc.force_polytope_vertices_batch(Js[:10], robot.tau_min, robot.tau_max, G[:10])
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        batch = cc.force_polytope_vertices_batch(Js, robot.tau_min, robot.tau_max, G, n_threads=n_threads)
        best = min(best, time.perf_counter() - t0)
    return n / best, len(batch.vertices) / n


def bench_capacity(n, seed):
    robot = cc.load_robot("panda")
    data = robot.create_data()
    rng = np.random.default_rng(seed)
    qs = [cc.random_configuration(robot, rng) for _ in range(n)]
    cc.arm_capacity_along(robot, data, qs[0])
    t, _ = timed(lambda q: cc.arm_capacity_along(robot, data, q), [(q,) for q in qs])
    along = stats_us(t)
    # loop timing (no per-call timer overhead), best of 5
    loop = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for q in qs:
            cc.arm_capacity_along(robot, data, q)
        loop = min(loop, (time.perf_counter() - t0) / n * 1e6)
    _, Js, G = configurations(robot, n, seed)
    items = [(Js[i], (0.0, 0.0, 1.0), robot.tau_min, robot.tau_max, G[i]) for i in range(n)]
    t, _ = timed(cc.max_force_along, items)
    return along, loop, stats_us(t)


def compile_time():
    """Cold numba compile (empty cache dir) and warm cache load, in fresh processes."""
    code = "import time; t=time.perf_counter(); import capacity_core as cc; cc.warmup(); print(time.perf_counter()-t)"
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(_SRC), env.get("PYTHONPATH", "")])
    with tempfile.TemporaryDirectory() as tmp:
        env["NUMBA_CACHE_DIR"] = tmp
        out = []
        for _ in range(2):
            r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
            out.append(float(r.stdout.strip()))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--configs", type=int, default=1000, help="random configurations per robot (default 1000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--batch", type=int, default=100_000, help="Panda polytopes in the batched run")
    ap.add_argument("--no-compile-time", action="store_true", help="skip the cold numba compile measurement")
    ap.add_argument("--no-baselines", action="store_true", help="skip pycapacity and pycddlib")
    args = ap.parse_args(argv)

    cpu, cores, versions, load = machine()
    print("## Machine\n")
    print(f"- CPU: {cpu}, {cores} logical cores (load average before the run: {load})")
    print(f"- {', '.join(versions)}")
    print(f"- {args.configs} random configurations per robot (seed {args.seed}), uniform within joint limits,")
    print("  gravity bias g(q) (residual polytope), URDF effort limits; wall time per call of the public function.\n")
    cc.warmup()

    print("## Table I on this machine\n")
    print("| robot (n,m) | method | inversions mean±sd (max) | matrix size | time mean±sd (max) | median | vertices "
          "| paper (i7-8650U, Python) |")
    print("|---|---|---|---|---|---|---|---|")
    summary = []
    for name, label in ROBOTS:
        robot, rows = bench_robot(name, args.configs, args.seed, not args.no_baselines)
        nm = f"{label} ({robot.n},{robot.m})"
        for method, row in rows.items():
            mean, sd, mx, med = row["time"]
            inv = fmt_count(row["inv"]) if row["inv"] is not None else "–"
            size = f"{row['size']}×{row['size']}" if row["size"] is not None else "–"
            nv = np.asarray(row["nvert"]) if row["nvert"] is not None else None
            nvs = f"{nv.min()}–{int(np.median(nv))}–{nv.max()}" if nv is not None else "–"
            med_s = f"{med / 1e3:.3g} ms" if med >= 1000 else f"{med:.3g} µs"
            print(f"| {nm} | {method} | {inv} | {size} | {fmt_time(mean, sd, mx)} | {med_s} | {nvs} "
                  f"| {PAPER.get((name, method), '')} |")
        summary.append((nm, rows))
    print("\nThe proposed method's mean inversions for UR5 / Panda differ from Table I because of the benchmark"
          " setup (Table I is reproduced with equal torque limits on every joint, no gravity, the Panda flange):"
          " see `test/benchmarks/table1_inversions.py` and src/capacity_core/README.md.")

    print("\n## Speed-up of the proposed method (ratio of medians, same run)\n")
    print("| robot | proposed median | vs Sasaki | vs Chiacchio | vs pycddlib H→V | vs pycapacity 2.1.9 |")
    print("|---|---|---|---|---|---|")
    for nm, rows in summary:
        p = rows["vertex_search"]["time"][3]
        def ratio(key):
            return f"{rows[key]['time'][3] / p:.1f}×" if key in rows else "–"
        print(f"| {nm} | {p:.3g} µs | {ratio('sasaki')} | {ratio('chiacchio')} | {ratio('pycddlib H→V')} "
              f"| {ratio('pycapacity 2.1.9 vertex search')} |")

    rate, kv = bench_batch(args.batch, args.seed + 1)
    rate2, _ = bench_batch(args.batch, args.seed + 1, n_threads=2)
    along, loop, closed = bench_capacity(args.configs, args.seed + 2)
    print("\n## Batched polytopes and m = 1 capacity (Panda)\n")
    print("| quantity | value |")
    print("|---|---|")
    print(f"| `force_polytope_vertices_batch`, {args.batch} configurations | {rate:,.0f} polytopes/s "
          f"({1e6 / rate:.2f} µs each, {kv:.1f} vertices avg) |")
    print(f"| same, `n_threads=2` (shared machine: the other core may be busy) | {rate2:,.0f} polytopes/s |")
    print(f"| `arm_capacity_along` (pinocchio J + g + closed form), per call | {fmt_time(*along[:3])}, "
          f"median {along[3]:.3g} µs |")
    print(f"| `arm_capacity_along`, loop average (best of 5) | {loop:.3g} µs |")
    print(f"| `max_force_along` (given J, g), per call | {fmt_time(*closed[:3])}, median {closed[3]:.3g} µs |")
    if not args.no_compile_time:
        cold, warm = compile_time()
        print(f"| numba: cold compile of all kernels (empty `NUMBA_CACHE_DIR`) | {cold:.1f} s |")
        print(f"| numba: import + warm-cache load of all kernels | {warm:.2f} s |")


if __name__ == "__main__":
    main()

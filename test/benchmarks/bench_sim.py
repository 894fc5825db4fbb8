#!/usr/bin/env python3
"""Real-time factor of the dual-arm simulation over the default 20 s scenario.

Core (always): ``DualArmSimulation`` — 2 Pandas + 12 kg object at 1 kHz, both torque loops, the
operator and the reflex monitor — stepped for the scenario's 20 s, (a) alone, with the compiled
actuation (``_kernels.actuate``) and, in the same run, with the numpy code it replaced
(``actuation.actuate_reference``: the reference, printed as a ratio), and (b) with the 40 Hz adaptive
load sharing computed in-process from capacity_core (what the ROS chain does), recording at 100 Hz.
Target: >= 40x real time for the core (a), >= 10x for the node in lockstep (``--node``).

``--node``: also the ROS node ``dual_panda_sim`` with both capacity nodes and the load-sharing node
running beside it (real processes, private ROS domain, loopback only), in lockstep and in free run
(real_time_factor 0); the RTF is the node's own report (sim time / wall time after start-up).

``--object FILE``: the simulation with another object description (e.g. ``grasp: type: parallel_gripper``,
the contact grasp) instead of config/object.yaml's; with ``--before`` the revision REV keeps its own.

``--before REV``: also the physics + control RTF of the simulation package as it was at git revision
REV (its ``src/dual_arm_sim`` extracted with ``git archive``), alternating with the current one, each
in a fresh process: before/after in the same run, as a ratio per pair.

Usage: source capacity_ws/setup.bash; python test/benchmarks/bench_sim.py [--repeat 3] [--node] [--before REV]
       [--object FILE]
Timings are noisy on the shared 2-core machine: best of ``--repeat`` is printed with the median.
"""
import argparse
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]


REFERENCE = 'physics + control, numpy actuation (the old step)'
CORE = 'physics + control only'
CORE_TARGET = 40.0     # the simulation core's real-time factor to reach (the lockstep experiment's target is 10x)


def _config(object_path=None):
    from dual_arm_sim.config import load_config
    return load_config(None, object_path)


def bench_core(repeat, object_path=None):
    import capacity_core
    from dual_arm_sim.scenario import load_scenario
    from dual_arm_sim.actuation import actuate_reference
    from dual_arm_sim.simulation import DualArmSimulation

    config = _config(object_path)
    scenario = load_scenario(config.scenario_path)
    robot = capacity_core.load_robot('panda')
    pdata = robot.model.createData()

    def adaptive(sim):
        st = sim.state()
        caps = {n: capacity_core.arm_capacity_along(robot, pdata, st.arms[n].position,
                                                    (0.0, 0.0, 1.0)).max_force
                for n in sim.arm_names}
        total = sum(caps.values())
        return {n: np.array([0.0, 0.0, sim.weight * c / total]) for n, c in caps.items()}

    import logging
    results = {CORE: [], REFERENCE: [],
               'with 40 Hz adaptive split + 100 Hz recording': []}
    initial = adaptive(DualArmSimulation(config, scenario))
    for actuation in (None, actuate_reference):   # compile / load every kernel before timing
        DualArmSimulation(config, scenario, initial_setpoints=initial, actuation=actuation).step(2)
    for _ in range(repeat):
        # (a) setpoints of t = 0 held for the whole run: the right arm trips its reflex near
        # pose 4 (expected: its capacity drops); silence that log line here. Kernel and reference
        # alternate, so both see the same machine load.
        logging.getLogger('dual_arm_sim').setLevel(logging.CRITICAL)
        for name, actuation in ((CORE, None), (REFERENCE, actuate_reference)):
            sim = DualArmSimulation(config, scenario, initial_setpoints=initial, actuation=actuation)
            n = int(round(scenario.duration / sim.model.opt.timestep))
            t0 = time.perf_counter()
            for _k in range(0, n, 25):          # setpoints held (no updates): pure stepping cost
                sim.step(25)
            results[name].append(scenario.duration / (time.perf_counter() - t0))
        logging.getLogger('dual_arm_sim').setLevel(logging.WARNING)
        sim = DualArmSimulation(config, scenario)
        t0 = time.perf_counter()
        sim.run(scenario.duration, record_rate=100.0, setpoint_fn=adaptive)
        wall = time.perf_counter() - t0
        assert not sim.events or config.model.grasp_type != 'fixture', sim.events
        results['with 40 Hz adaptive split + 100 Hz recording'].append(scenario.duration / wall)
    return results


def physics_only_rtf(object_path=None):
    """One 20 s physics + control run of whatever dual_arm_sim is importable (any revision; ``object_path``
    only where it knows object descriptions with grasps)."""
    import logging

    from dual_arm_sim.config import load_config
    from dual_arm_sim.scenario import load_scenario
    from dual_arm_sim.simulation import DualArmSimulation
    logging.getLogger('dual_arm_sim').setLevel(logging.CRITICAL)
    config = load_config() if object_path is None else load_config(None, object_path)
    scenario = load_scenario(config.scenario_path)
    initial = {'left_arm': np.array([0.0, 0.0, 36.0]), 'right_arm': np.array([0.0, 0.0, 81.7])}
    DualArmSimulation(config, scenario, initial_setpoints=initial).step(2)      # kernels compiled/loaded
    sim = DualArmSimulation(config, scenario, initial_setpoints=initial)
    n = int(round(scenario.duration / sim.model.opt.timestep))
    t0 = time.perf_counter()
    for _k in range(0, n, 25):
        sim.step(25)
    return scenario.duration / (time.perf_counter() - t0)


def bench_before_after(rev, repeat, object_path=None):
    """(RTFs of rev, RTFs of the working tree [with ``object_path``]), alternating fresh processes."""
    old = Path(tempfile.mkdtemp(prefix='bench-sim-before-'))
    archive = subprocess.run(['git', 'archive', rev, 'src/dual_arm_sim/dual_arm_sim'], cwd=REPO, check=True,
                             capture_output=True).stdout
    subprocess.run(['tar', '-x', '-C', str(old)], input=archive, check=True)
    pkg = old / 'src' / 'dual_arm_sim'
    # the old package reads today's config/ (same object and grasps) without the sim.yaml keys it predates
    import shutil

    import yaml
    shutil.copytree(REPO / 'config', old / 'config')
    sim_yaml = yaml.safe_load((REPO / 'config' / 'sim.yaml').read_text())
    for key in ('gripper', 'grasp_monitor'):
        sim_yaml.pop(key, None)
    (old / 'config' / 'sim.yaml').write_text(yaml.safe_dump(sim_yaml))
    env_old = {**os.environ, 'PYTHONPATH': f'{pkg}{os.pathsep}{os.environ.get("PYTHONPATH", "")}',
               'CAPACITY_ROOT': str(old)}
    before, after = [], []
    new_args = [] if object_path is None else ['--object', str(object_path)]
    for _ in range(repeat):
        for env, out, extra in ((env_old, before, []), (dict(os.environ), after, new_args)):
            res = subprocess.run([sys.executable, __file__, '--physics-only-json', *extra], env=env, check=True,
                                 capture_output=True, text=True)
            out.append(json.loads(res.stdout.strip().splitlines()[-1])['rtf'])
    return before, after


def bench_node(lockstep, duration):
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'PYTHONUNBUFFERED': '1',
           'ROS_DOMAIN_ID': os.environ.get('BENCH_ROS_DOMAIN_ID', '61')}
    cfg = REPO / 'config'
    logs = Path(tempfile.mkdtemp(prefix='bench-sim-'))
    procs = []

    def start(name, *args):
        log = open(logs / f'{name}.log', 'w')
        p = subprocess.Popen(['ros2', 'run', *args], stdout=log, stderr=subprocess.STDOUT, env=env,
                             cwd=REPO, start_new_session=True)
        procs.append(p)
        return p

    try:
        for arm in ('left_arm', 'right_arm'):
            start(f'cap_{arm}', 'capacity_ros', 'capacity_node', '--ros-args', '-r',
                  f'__ns:=/{arm}', '--params-file', str(cfg / 'capacity.yaml'),
                  '-p', 'use_sim_time:=true')
        start('load_sharing', 'capacity_ros', 'load_sharing_node', '--ros-args', '--params-file',
              str(cfg / 'load_sharing.yaml'), '-p', 'use_sim_time:=true')
        sim = start('sim', 'dual_arm_sim', 'dual_panda_sim', '--ros-args',
                    '-p', f'lockstep:={"true" if lockstep else "false"}',
                    '-p', 'real_time_factor:=0.0', '-p', f'duration:={duration}')
        sim.wait(timeout=600)
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
    text = (logs / 'sim.log').read_text()
    m = re.search(r'real-time factor ([0-9.]+); physics\+control ([0-9.]+) s, publishing '
                  r'([0-9.]+) s\); reflex events: (.*)', text)
    if not m:
        raise RuntimeError(f'no RTF report from the node (logs in {logs}):\n{text[-3000:]}')
    return float(m.group(1)), float(m.group(2)), float(m.group(3)), m.group(4), logs


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('--node', action='store_true', help='also benchmark the ROS node')
    ap.add_argument('--duration', type=float, default=20.0, help='node runs: s of sim time')
    ap.add_argument('--before', metavar='REV', help='also time dual_arm_sim as of git revision REV (same run)')
    ap.add_argument('--object', type=Path, default=None, metavar='FILE',
                    help='object description (grasp type ...) instead of config/object.yaml')
    ap.add_argument('--physics-only-json', action='store_true', help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.physics_only_json:
        print(json.dumps({'rtf': physics_only_rtf(None if args.object is None else str(args.object))}))
        return 0
    obj = None if args.object is None else str(args.object)
    grasp = _config(obj).model.grasp
    print(f'dual_arm_sim core, default scenario (20 s), {os.cpu_count()} cores, grasp {grasp.type}'
          + (f' ({grasp.grip_force:g} N per pad, friction {grasp.friction:g})' if grasp.type != 'fixture' else '')
          + ':')
    print(f'  load average before: {"/".join(f"{v:.2f}" for v in os.getloadavg())}')
    results = bench_core(args.repeat, obj)
    for name, rtfs in results.items():
        target = f'  (target >= {CORE_TARGET:g}x)' if name == CORE else ''
        print(f'  {name:<52} RTF best {max(rtfs):5.1f}x  median {statistics.median(rtfs):5.1f}x{target}')
    ratios = [a / b for a, b in zip(results[CORE], results[REFERENCE])]
    print(f'  compiled actuation / numpy actuation, same run: {statistics.median(ratios):.2f}x '
          f'(per pair: {", ".join(f"{r:.2f}" for r in ratios)})')
    if args.before:
        before, after = bench_before_after(args.before, args.repeat, obj)
        print(f'  physics + control, dual_arm_sim at {args.before[:10]:<10}           RTF median '
              f'{statistics.median(before):5.1f}x ({", ".join(f"{v:.1f}" for v in before)})')
        print(f'  physics + control, working tree (fresh processes)     RTF median {statistics.median(after):5.1f}x '
              f'({", ".join(f"{v:.1f}" for v in after)})')
        print(f'  after / before, same run: {statistics.median([a / b for a, b in zip(after, before)]):.2f}x')
    print(f'  load average after: {"/".join(f"{v:.2f}" for v in os.getloadavg())}')
    if args.node:
        for lockstep in (True, False):
            rtf, phys, pub, events, logs = bench_node(lockstep, args.duration)
            mode = 'lockstep' if lockstep else 'free run (as fast as possible)'
            print(f'  node {mode:<43} RTF {rtf:5.1f}x  (physics {phys:.2f} s, publishing '
                  f'{pub:.2f} s; reflexes: {events}; logs {logs})')
    return 0


if __name__ == '__main__':
    sys.exit(main())

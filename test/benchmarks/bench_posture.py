#!/usr/bin/env python3
"""Capacity-aware redundancy: the arms' vertical capacities along a scenario with and without posture_node.

A Python-level run of the simulation (``DualArmSimulation``, honest physics, 12 kg) with the chain
computed in-process the way the nodes compute it: every 25 ms (the lockstep chunk) the capacities
(``capacity_core.arm_capacity_along`` at the arms' joint angles) and the setpoints of the paper's
lambda rule with the balancing hand moments (``load_sharing_node`` strategy adaptive); every
``1 / rate`` s (10 Hz: the posture node's default) the posture target of
``capacity_core.posture.PostureOptimizer`` (the node's own code) from the same joint angles,
applied at that chunk boundary (``set_posture_target``). Without posture: the controllers keep
the ``sim.yaml`` posture.

Prints, per scenario and mode: each arm's vertical capacity along the path (min, mean, at the end
of every held pose), the smallest pair capacity (sum of both arms) and the smallest arm capacity,
the smallest distance of any joint to its limit, reflex events, max object tilt and max position
error w.r.t. the operator's target after the first 0.5 s, and the wall time of a posture update.

Usage: source capacity_ws/setup.bash;
    python test/benchmarks/bench_posture.py [--scenario FILE ...] [--mass 12] [--rate 10] [--duration S]
"""
import argparse
import logging
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = (REPO / 'config' / 'scenarios' / 'fig3_four_poses.yaml',
             REPO / 'config' / 'scenarios' / 'far_reach.yaml')


class AdaptiveLaw:
    """lambda_i = F_i / sum F (the paper), forces lambda_i G up, balancing moments of capacity_core."""

    def __init__(self, robot, weight):
        import capacity_core

        self.cc = capacity_core
        self.robot, self.data = robot, robot.model.createData()
        self.weight = weight
        self.grasps = capacity_core.load_object_description(REPO / 'config' / 'object.yaml').grasps

    def capacities(self, sim, state):
        return {n: float(self.cc.arm_capacity_along(self.robot, self.data, state.arms[n].position,
                                                     (0.0, 0.0, 1.0)).max_force) for n in sim.arm_names}

    def setpoints(self, sim, state, caps):
        names = list(sim.arm_names)
        total = sum(caps.values())
        forces = np.array([[0.0, 0.0, caps[n] / total * self.weight] for n in names])
        rot = [sim.built.arms[n].base_rotation.T @ state.arms[n].tcp_rotation for n in names]
        moments = self.cc.balancing_moments(forces, rot, [self.grasps[n] for n in names])
        return {n: np.concatenate((forces[i], moments[i])) for i, n in enumerate(names)}


def run(scenario_path, posture, mass=12.0, rate=10.0, duration=None, optimizer_kwargs=None):
    """One run; returns a dict of the measured series and figures."""
    import capacity_core
    from capacity_core.posture import PostureOptimizer
    from dual_arm_sim.config import load_config
    from dual_arm_sim.scenario import load_scenario
    from dual_arm_sim.simulation import DualArmSimulation

    config = load_config().with_mass(mass)
    scenario = load_scenario(str(scenario_path))
    sim = DualArmSimulation(config, scenario)
    robot = capacity_core.load_robot('panda')
    law = AdaptiveLaw(robot, sim.weight)
    opt = {n: PostureOptimizer(robot, **(optimizer_kwargs or {})) for n in sim.arm_names}
    dt = sim.model.opt.timestep
    chunk = int(round(0.025 / dt))
    posture_every = max(1, int(round(1.0 / (rate * dt)))) if posture else None
    duration = scenario.duration if duration is None else duration
    n_steps = int(round(duration / dt))
    t, caps, dist, tilt, perr = [], {n: [] for n in sim.arm_names}, [], [], []
    step_times = []
    prev = {}
    q_lo, q_hi = robot.q_min, robot.q_max
    for k in range(0, n_steps + 1, chunk):
        st = sim.state()
        c = law.capacities(sim, st)
        t.append(st.time)
        for n in sim.arm_names:
            caps[n].append(c[n])
        dist.append(min(float(np.min(np.minimum(st.arms[n].position - q_lo, q_hi - st.arms[n].position)))
                        for n in sim.arm_names))
        tilt.append(sim.object_tilt())
        perr.append(float(np.linalg.norm(st.object_position - st.target_position)))
        if k >= n_steps or sim.failed:
            break
        for n, w in law.setpoints(sim, st, c).items():
            sim.set_force_setpoint(n, w)
        if posture and k % posture_every == 0:
            for n in sim.arm_names:
                t0 = time.perf_counter()
                target = opt[n].step(st.arms[n].position, prev.get(n)).q_target
                step_times.append(time.perf_counter() - t0)
                prev[n] = target
                sim.set_posture_target(n, target)
        sim.step(chunk)
    t = np.array(t)
    caps = {n: np.array(v) for n, v in caps.items()}
    pair = sum(caps.values())
    late = t >= 0.5
    pose_caps = []
    for name, _, end in scenario.pose_times():
        if end <= t[-1] + 1e-9:
            i = int(np.argmin(np.abs(t - end)))
            pose_caps.append((name, {n: float(caps[n][i]) for n in sim.arm_names}))
    return dict(t=t, caps=caps, pair=pair, pose_caps=pose_caps, events=[e.as_dict() for e in sim.events],
                weight=sim.weight, min_dist=float(np.min(dist)), max_tilt_deg=float(np.degrees(np.max(tilt))),
                max_pos_err=float(np.max(np.array(perr)[late])) if late.any() else float('nan'),
                step_time=np.array(step_times), q_final={n: sim.state().arms[n].position for n in sim.arm_names},
                end_time=float(t[-1]))


def report(name, mode, r):
    arms = list(r['caps'])
    lines = [f'  {mode:<16} ' + '  '.join(
        f'{a}: min {r["caps"][a].min():6.1f} mean {r["caps"][a].mean():6.1f} N' for a in arms)
        + f'  | pair min {r["pair"].min():6.1f} N ({r["pair"].min() / r["weight"]:.2f} G)'
        + f'  weakest arm {min(r["caps"][a].min() for a in arms):6.1f} N'
        + (f' (from t = 2 s: pair {r["pair"][r["t"] >= 2.0].min():6.1f} N, weakest arm '
           f'{min(r["caps"][a][r["t"] >= 2.0].min() for a in arms):6.1f} N)' if (r['t'] >= 2.0).any() else '')
        + f'  | closest joint limit {r["min_dist"]:.3f} rad'
        + f'  | tilt {r["max_tilt_deg"]:.2f} deg, pos err {1e3 * r["max_pos_err"]:.1f} mm'
        + '  | reflex: '
        + (r["events"][0]["arm"] + " " + r["events"][0]["reason"] + " " + str(r["events"][0]["joint"]) + " at t="
           + format(r["events"][0]["time"], ".3f") if r["events"] else "none")]
    lines.append('  ' + ' ' * 16 + ' at the held poses: ' + '; '.join(
        f'{p}: ' + '/'.join(f'{c[a]:.1f}' for a in arms) for p, c in r['pose_caps']) + f' N ({"/".join(arms)})')
    if r['step_time'].size:
        st = r['step_time'] * 1e3
        lines.append('  ' + ' ' * 16 + f' posture update: median {np.median(st):.2f} ms, max {st.max():.2f} ms '
                     f'({st.size} updates)')
    return '\n'.join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--scenario', type=Path, nargs='*', default=list(SCENARIOS))
    ap.add_argument('--mass', type=float, default=12.0)
    ap.add_argument('--rate', type=float, default=10.0, help='Hz, posture updates')
    ap.add_argument('--duration', type=float, default=None)
    args = ap.parse_args(argv)
    logging.getLogger('dual_arm_sim').setLevel(logging.CRITICAL)
    print(f'capacity-aware redundancy, {args.mass:g} kg (G = {args.mass * 9.81:.1f} N), adaptive lambda rule '
          f'with balancing moments, posture updates at {args.rate:g} Hz')
    for path in args.scenario:
        print(f'{path.name}:')
        for mode, posture in (('without posture', False), ('with posture', True)):
            t0 = time.perf_counter()
            r = run(path, posture, args.mass, args.rate, args.duration)
            print(report(path.name, mode, r) + f'\n  {"":16}  ({r["end_time"]:.2f} s sim in '
                  f'{time.perf_counter() - t0:.1f} s wall)', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""Helpers of the reliability tests and of test/benchmarks/report_reliability.py.

``run_random`` runs one random operator path (capacity_bringup.random_scenarios) in the pure-Python
simulation with the adaptive split of test/sim/simutil.SetpointLaw (capacity_core's residual
capacity along +z at the arms' current joint angles, lambda_i = f_i / sum f_j, at 40 Hz), and
records what the safety case needs: reflex events, peak |commanded torque| / limit, object error,
and the split's feasibility (capacity_core.load_sharing.split_load) at every 40 Hz update.
"""
import dataclasses
import sys
import types
from pathlib import Path

import numpy as np

TEST = Path(__file__).resolve().parents[1]
for sub in ('', 'sim', 'ros'):
    if str(TEST / sub) not in sys.path:
        sys.path.insert(0, str(TEST / sub))

from simutil import SetpointLaw  # noqa: E402

#: Fraction of G by which the predicted pair capacity must exceed G, along the whole path, for a
#: run to count as "covered" and be required to end without reflex. The prediction is capacity_core
#: at the IK-settled configurations; while the operator moves the object the simulated arms lag
#: behind that null-space fixed point (posture gains of a few Nm/rad), and on seeds 0..23 their
#: actual pair capacity was up to 8 % of G below the predicted one (seed 11: predicted min 1.14 G,
#: simulated 1.06 G). Paths between 1 G and 1.1 G are reported as "marginal" (run, not asserted).
COVER_HEADROOM = 0.10


@dataclasses.dataclass
class RunResult:
    seed: int
    reflexes: list                  # ReflexEvent of the run
    peak_ratio: float               # max over arms, joints and time of |commanded| / tau_max
    peak_joint: str                 # 'arm:joint' of it
    peak_applied_ratio: float       # the same for the torque the motors applied
    max_object_error: float         # m, |object - target| position
    split_infeasible_updates: int   # 40 Hz updates whose adaptive split was infeasible
    first_infeasible_update: float  # s, sim time of the first one (nan if none)
    duration: float                 # s simulated (less than the scenario when until_stopped ended it)
    capacity_log: list              # (t, {arm: capacity}) of the 40 Hz updates
    splits: list                    # (t, TickSplit) of the 40 Hz updates: what LoadShare would publish
    grasp_failures: dict            # {arm: failure} of the arms whose grasp failed (slip, overload, dropped); {}: held


class _ArmsAsTheLawReadsThem:
    """The simulation as one call of SetpointLaw sees it: ``state()`` gives each arm's joint positions and TCP
    rotation, the two fields the law reads of SimState (the same expressions as DualArmSimulation.state(), without
    its link torques, grasp readings and copies of the rest), taken once per call (the law asks twice, at the same
    instant); any other field raises AttributeError. Everything else is the simulation's own."""

    def __init__(self, sim):
        self._sim = sim
        self._state = None

    def __getattr__(self, name):
        return getattr(self._sim, name)

    def state(self):
        if self._state is None:
            d = self._sim.data
            self._state = types.SimpleNamespace(arms={
                name: types.SimpleNamespace(position=d.qpos[arm.qpos_adr].copy(),
                                            tcp_rotation=d.xmat[arm.tcp_body].reshape(3, 3).copy())
                for name, arm in self._sim.built.arms.items()})
        return self._state


def _all_stopped(sim):
    return all(r.tripped or r.holding for r in sim.reflexes.values())


def run_random(config, random_scenario, robot, duration=None, record_rate=200.0, strategy='adaptive',
               until_stopped=False):
    """Run a random scenario with the adaptive (or ``strategy``) law; returns a RunResult.

    The start of the real chain (dual_panda_sim in lockstep): the arms on their brakes for the first 25 ms
    boundary, then the law's first split from that state applied and the brakes released (``start_braked``; a
    start with the motors on at t = 0 overloaded the fixture at 0.021 s on 2 of 48 runs, which the chain never
    does). Then the loop of DualArmSimulation.run (the law every 25 ms of sim time, a sample every
    1 / ``record_rate`` s, the first at the release), with the physics stepped in blocks between those instants
    (``step(n)``: the same steps as n times ``step(1)``) and a sample holding only what the result needs (the
    commanded and applied torques, the object and its target). Times in the result (the law's log, the splits,
    the reflexes) are on the scenario's clock, which starts at the release. ``until_stopped``: end the run at the
    first sample where every arm is stopped (after a reflex: brakes on, motors off, no event can follow, nothing
    the law computes reaches the arms); what is kept is the start of the full run's record."""
    import dataclasses

    from capacity_core.load_sharing import split_load
    from dual_arm_sim.simulation import DualArmSimulation

    scenario = random_scenario.scenario
    law = SetpointLaw(robot, strategy)
    sim = DualArmSimulation(config, scenario, start_braked=True)
    dt = sim.model.opt.timestep
    sp_every = max(1, int(round(0.025 / dt)))

    def setpoints():
        for name, f in law(_ArmsAsTheLawReadsThem(sim)).items():
            sim.set_force_setpoint(name, f)

    sim.step(sp_every)           # the braked first boundary
    setpoints()
    sim.release_brakes()
    t0 = sim.release_time       # the scenario clock's zero
    duration = scenario.duration if duration is None else duration
    n_total = int(round(duration / dt))
    every = max(1, int(round(1.0 / (record_rate * dt))))
    block = int(np.gcd(every, sp_every))
    names = sim.arm_names
    adr = sim.built.object_qpos_adr
    # the arrays SimState.commanded / .effort copy (the last control cycle's; zero once an arm is stopped)
    commanded_now, applied_now = sim._tau_cmd, sim._tau_applied
    commanded, applied = {n: [] for n in names}, {n: [] for n in names}
    object_position, target_position = [], []
    k = 0
    while True:
        if k % sp_every == 0 and k < n_total:
            setpoints()
        if k % every == 0:
            for n in names:
                commanded[n].append(commanded_now[n].copy())
                applied[n].append(applied_now[n].copy())
            object_position.append(sim.data.qpos[adr:adr + 3].copy())
            target_position.append(np.array(sim.operator.target_pos, dtype=float))
            if until_stopped and k < n_total and _all_stopped(sim):
                break
        if k >= n_total:
            break
        n = min(block - k % block, n_total - k)
        sim.step(n)
        k += n
    peak, peak_joint, applied_peak = 0.0, '', 0.0
    for name, arm in sim.built.arms.items():
        ratio = np.abs(np.array(commanded[name])) / arm.tau_max
        i, j = np.unravel_index(np.argmax(ratio), ratio.shape)
        if ratio[i, j] > peak:
            peak, peak_joint = float(ratio[i, j]), f'{name}:panda_joint{j + 1}'
        applied_peak = max(applied_peak, float((np.abs(np.array(applied[name])) / arm.tau_max).max()))
    for ev in sim.events:        # the command that tripped a reflex is not recorded by run()
        if ev.reason != 'torque_limit':
            continue
        j = int(ev.joint[-1]) - 1
        r = abs(ev.demanded) / sim.built.arms[ev.arm].tau_max[j]
        if r > peak:
            peak, peak_joint = float(r), f'{ev.arm}:{ev.joint}'
    log = [(round(t - t0, 9), caps) for t, caps in law.log]        # on the scenario's clock
    infeasible = [t for t, caps in log if not split_load(list(caps.values()), sim.weight).feasible]
    err = np.linalg.norm(np.array(object_position) - np.array(target_position), axis=1)
    failures = {n: sim.grasp.failure_name(i) for i, n in enumerate(sim.arm_names)}
    return RunResult(seed=random_scenario.seed,
                     reflexes=[dataclasses.replace(e, time=round(e.time - t0, 9)) for e in sim.events],
                     peak_ratio=peak, peak_joint=peak_joint, peak_applied_ratio=applied_peak,
                     max_object_error=float(err.max()), split_infeasible_updates=len(infeasible),
                     first_infeasible_update=infeasible[0] if infeasible else float('nan'),
                     duration=k * dt, capacity_log=log,
                     splits=[(t, split) for (t, _), split in zip(log, law.splits)],
                     grasp_failures={n: f for n, f in failures.items() if f != 'none'})


def verdict(pc):
    """'covered' (must carry without reflex), 'INFEASIBLE' (detected ahead) or 'marginal'."""
    if pc.covers(COVER_HEADROOM):
        return 'covered'
    return 'INFEASIBLE' if not pc.predicted_feasible else 'marginal'


TABLE_HEAD = ('| seed | poses (x, y, z) [m] | min cap L / R [N] | min pair cap / G | predicted | '
              'reflex | peak torque ratio | max object error [m] |')


def table_row(rs, pc, result):
    poses = ' '.join(f'({p[0]:.2f},{p[1]:+.2f},{p[2]:.2f})' for p, _ in rs.poses)
    caps = ' / '.join(f'{c:.1f}' for c in pc.min_arm_capacity.values())
    pred = verdict(pc)
    if not pc.predicted_feasible:
        pred += f' from t={pc.first_infeasible:.2f} s'
    reflex = ', '.join(f'{e.arm} {e.joint or e.reason} t={e.time:.3f}' for e in result.reflexes) or 'none'
    stopped = ' (until the stop)' if result.duration < rs.scenario.duration - 1e-9 else ''
    return (f'| {rs.seed} | {poses} | {caps} | {pc.min_pair_ratio:.3f} | {pred} | {reflex} | '
            f'{result.peak_ratio:.3f} ({result.peak_joint}) | {result.max_object_error:.4f}{stopped} |')


def format_table(rows):
    """Markdown table of (RandomScenario, PathClass, RunResult) rows."""
    return '\n'.join([TABLE_HEAD, '|' + '---|' * 8] + [table_row(*r) for r in rows])

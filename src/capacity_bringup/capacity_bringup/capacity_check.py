"""Per-pose arm capacities of a scenario, at the joint configurations the arms settle in.

With the rigid grasps the object pose fixes each TCP pose; the one redundant degree of freedom
of each arm settles where the controller's null-space posture torque vanishes, which is what
:func:`dual_arm_sim.kinematics.solve_arm_ik` computes. Walking the operator's target path with
warm-started IK therefore predicts the simulated configurations (the tests check this against
the simulation), and ``capacity_core`` gives each arm's residual upward force capacity there.

Run ``python -m capacity_bringup.capacity_check [scenario.yaml] [--config sim.yaml] [--mass kg]``
to print the table.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from typing import Dict, List, Optional, Tuple

import mujoco
import numpy as np

from capacity_maps.grid import one_line
from capacity_maps.map_cell import law_settings
from dual_arm_sim.config import SimConfig, load_config
from dual_arm_sim.kinematics import place_object_and_arms
from dual_arm_sim.model import JOINT_NAMES, build_model
from dual_arm_sim.scenario import Scenario, ScenarioError, load_scenario

__all__ = ['PoseCapacity', 'PathCapacity', 'ScenarioCapacity', 'arm_capacity',
           'scenario_capacities', 'max_lift_with_moments', 'format_capacity_table', 'load_inputs', 'pose_at']


@dataclasses.dataclass(frozen=True)
class PoseCapacity:
    """Capacities at one held pose (the end of its hold interval)."""

    pose: str
    time: float
    q: Dict[str, np.ndarray]
    capacity: Dict[str, float]            # N, max upward force of each arm (capacity_core)
    limiting_joint: Dict[str, str]
    total: float                          # N, sum over arms
    weight: float                         # N, M g
    carriable: Dict[str, float] = dataclasses.field(default_factory=dict)   # strategy -> kg (pose_carriable)

    @property
    def half_infeasible(self) -> List[str]:
        """Arms that cannot carry half of the weight here."""
        return [a for a, c in self.capacity.items() if c < 0.5 * self.weight]


@dataclasses.dataclass(frozen=True)
class PathCapacity:
    """Capacities sampled along the whole target path."""

    t: np.ndarray
    capacity: Dict[str, np.ndarray]
    q: Dict[str, np.ndarray]

    @property
    def total(self) -> np.ndarray:
        return sum(self.capacity.values())


@dataclasses.dataclass(frozen=True)
class ScenarioCapacity:
    """Result of :func:`scenario_capacities`."""

    scenario: str
    weight: float
    poses: List[PoseCapacity]
    path: PathCapacity

    @property
    def min_total_ratio(self) -> float:
        """min over the path of (sum of capacities) / weight."""
        return float(np.min(self.path.total) / self.weight)

    def has_fig3_property(self, ratio: float = 1.15) -> bool:
        """Some pose has an arm below G/2 while the pair covers ``ratio`` G along the whole path."""
        return any(p.half_infeasible for p in self.poses) and self.min_total_ratio >= ratio


def arm_capacity(robot, pin_data, q: np.ndarray, direction=(0.0, 0.0, 1.0)) -> Tuple[float, str]:
    """Max force (N) along ``direction`` (arm base frame) and the limiting joint's name.

    Thin wrapper of ``capacity_core.arm_capacity_along`` (gravity-only residual capacity).
    """
    import capacity_core
    cap = capacity_core.arm_capacity_along(robot, pin_data, np.asarray(q, dtype=float),
                                           direction=tuple(direction))
    joint = cap.limiting_joint_max
    if isinstance(joint, (int, np.integer)):
        joint = robot.joint_names[int(joint)] if hasattr(robot, 'joint_names') \
            else JOINT_NAMES[int(joint)]
    return float(cap.max_force), str(joint)


def pose_carriable(robot, pin_data, qs, directions, grasps, grasp_set, mass, gravity=9.81,
                   law=None, grasp_margin=0.0) -> Dict[str, float]:
    """kg per strategy at one pose: the ``carriable_mass`` the load-sharing node's law (``capacity_core``
    ``split_tick``) reports for the arms at joint angles ``qs`` (gravity residual), with the object's grasps and
    grasp wrench set — the largest mass this kind of split carries within every torque limit and the grasp.
    ``law``: the node's settings (``capacity_maps.map_cell.law_settings``; default those of
    ``config/load_sharing.yaml``); ``grasp_margin``: the grasp's (``GraspSpec.margin``), the fraction of
    ``grasp_set`` kept free."""
    import pinocchio as pin

    import capacity_core
    from capacity_core.load_sharing import STRATEGIES, SplitSettings, TickInputs, split_tick

    J, lo, hi, rot, caps = [], [], [], [], []
    for q, d in zip(qs, directions):
        J.append(pin.computeFrameJacobian(robot.model, pin_data, q, robot.tip_frame_id, pin.LOCAL_WORLD_ALIGNED))
        g = capacity_core.gravity_torque(robot, pin_data, q)
        lo.append(robot.tau_min - g)
        hi.append(robot.tau_max - g)
        pin.updateFramePlacement(robot.model, pin_data, robot.tip_frame_id)
        rot.append(pin_data.oMf[robot.tip_frame_id].rotation.copy())
        caps.append(capacity_core.arm_capacity_along(robot, pin_data, q, tuple(d)).max_force)
    tick = TickInputs(capacities=np.array(caps), directions=np.asarray(directions, dtype=float),
                      tcp_rotations=np.array(rot), jacobians=tuple(J), residual_min=tuple(lo), residual_max=tuple(hi))
    law = law_settings() if law is None else law
    bounds = {k: law[k] for k in ('hand_force_bound', 'hand_moment_bound')}
    out = {}
    for strategy in STRATEGIES:
        settings = SplitSettings(strategy=strategy, mass=mass, demand=mass * gravity, grasps=tuple(grasps),
                                 object_grasps=tuple(grasps), grasp_set=grasp_set, bounds=bounds,
                                 grasp_margin=grasp_margin, torque_reserve=law['torque_reserve'])
        out[strategy] = float(split_tick(tick, settings).carriable_mass)
    return out


def scenario_capacities(config: SimConfig, scenario: Scenario, sample_dt: float = 0.05,
                        carriable: bool = True, until: Optional[float] = None) -> ScenarioCapacity:
    """Settled configurations and ``capacity_core`` capacities along ``scenario``.

    Parameters
    ----------
    config : the simulation configuration (base and grasp poses, postures, object mass)
    scenario : the operator's plan
    sample_dt : s between path samples (IK warm-started from the previous sample)
    carriable : also each pose's carriable mass per strategy (:func:`pose_carriable`, ``PoseCapacity.carriable``:
        the law of every strategy, LPs included, at each pose); False leaves it empty (the path's checks need
        only the capacities; it is about 60 % of the time of a 4-pose scenario)
    until : s on the scenario's clock where the path ends (a run shorter than the scenario: the poses whose hold
        ends later are left out); None: the whole scenario
    """
    import capacity_core
    built = build_model(config.model)
    data = mujoco.MjData(built.model)
    robot = capacity_core.load_robot('panda')
    pin_data = robot.model.createData()
    weight = config.model.obj.mass * float(-built.model.opt.gravity[2])
    # direction +z of the world, expressed in each (upright) base frame
    dirs = {n: a.base_rotation.T @ np.array([0.0, 0.0, 1.0]) for n, a in built.arms.items()}
    t_end = max(scenario.duration, scenario.times[-1]) if until is None else float(until)
    ts = np.arange(0.0, t_end + 1e-9, sample_dt)
    held = [(name, end) for name, _, end in scenario.pose_times() if end <= t_end + 1e-9]   # the poses on the path
    ts = np.unique(np.concatenate((ts, [end for _, end in held])))
    targets = scenario.sample(ts)
    q_prev = {n: np.asarray(config.q_posture[n], dtype=float) for n in built.arms}
    caps = {n: np.zeros(ts.size) for n in built.arms}
    qs = {n: np.zeros((ts.size, 7)) for n in built.arms}
    lim = {n: [''] * ts.size for n in built.arms}
    for k, row in enumerate(targets):
        res = place_object_and_arms(built, data, row[0:3], row[3:7], q_prev, config.q_posture,
                                    config.controller.kn, tol=1e-9)
        for n, (q, err) in res.items():
            if err > 1e-5:
                raise ValueError(f'scenario {scenario.name!r}: the grasp of {n} is unreachable at '
                                 f'{pose_at(scenario, ts[k])} (t = {ts[k]:.2f} s, IK error '
                                 f'{err:.2e} m): the arms cannot hold the object there')
            q_prev[n] = q
            qs[n][k] = q
            caps[n][k], lim[n][k] = arm_capacity(robot, pin_data, q, dirs[n])
    desc = capacity_core.load_object_description(config.object_path)
    grasp_set = capacity_core.grasp_wrench_set(desc.grasp)
    poses = []
    for name, end in held:
        k = int(np.argmin(np.abs(ts - end)))
        c = {n: float(caps[n][k]) for n in built.arms}
        masses = {} if not carriable else pose_carriable(
            robot, pin_data, [qs[n][k] for n in built.arms], [dirs[n] for n in built.arms],
            [desc.grasps[n] for n in built.arms], grasp_set, config.model.obj.mass, weight / config.model.obj.mass,
            grasp_margin=desc.grasp.margin)
        poses.append(PoseCapacity(pose=name, time=float(ts[k]),
                                  q={n: qs[n][k].copy() for n in built.arms}, capacity=c,
                                  limiting_joint={n: lim[n][k] for n in built.arms},
                                  total=float(sum(c.values())), weight=weight, carriable=masses))
    return ScenarioCapacity(scenario=scenario.name, weight=weight, poses=poses,
                            path=PathCapacity(t=ts, capacity=caps, q=qs))


def max_lift_with_moments(caps: ScenarioCapacity, samples, grasp_set) -> Tuple[float, int]:
    """Upper bound of what the optimal split lifts: per arm the largest vertical force of its residual
    wrench polytope whose wrench its grasp transmits (``grasp_set``, capacity_core.GraspWrenchSet), an LP,
    summed over the arms (equilibrium ignored, hence a bound); min over ``samples`` (path indices).
    Returns (N, index)."""
    import capacity_core
    import pinocchio as pin
    from scipy.optimize import linprog

    robot = capacity_core.load_robot('panda')
    data = robot.model.createData()
    c = -np.eye(6)[2]                                     # maximise f_z (arm base z = world z)
    best, where = float('inf'), int(samples[0])
    for k in samples:
        total = 0.0
        for arm, qs in caps.path.q.items():
            poly = capacity_core.arm_wrench_polytope(robot, data, qs[k])
            pin.updateFramePlacement(robot.model, data, robot.tip_frame_id)
            A_g, b_g = grasp_set.in_frame(data.oMf[robot.tip_frame_id].rotation)
            res = linprog(c, A_ub=np.vstack([poly.A, A_g]), b_ub=np.concatenate([poly.b, b_g]), method='highs',
                          bounds=[(None, None)] * 6)
            total += -res.fun if res.status == 0 else (float('inf') if res.status == 3 else 0.0)
        if total < best:
            best, where = total, int(k)
    return best, where


def pose_at(scenario: Scenario, t: float) -> str:
    """'pose P' when ``t`` is in P's hold interval (or at a waypoint of P), else 'the move from P
    to Q'."""
    times, names = scenario.times, scenario.pose_names
    for k, tk in enumerate(times):
        if abs(t - tk) < 1e-9:
            return f'pose {names[k]}'
    if t <= times[0]:
        return f'pose {names[0]}'
    if t >= times[-1]:
        return f'pose {names[-1]}'
    k = int(np.searchsorted(times, t, side='right')) - 1
    a, b = names[k], names[k + 1]
    return f'pose {a}' if a == b else f'the move from {a} to {b}'


def format_capacity_table(result: ScenarioCapacity) -> str:
    """Human-readable table of the per-pose capacities."""
    arms = list(result.poses[0].capacity) if result.poses else []
    lines = [f'scenario {result.scenario}: weight G = {result.weight:.1f} N, '
             f'G/2 = {0.5 * result.weight:.1f} N']
    strategies = list(result.poses[0].carriable) if result.poses else []
    head = f'{"pose":<10}{"t [s]":>7}' + ''.join(f'{a + " [N]":>22}' for a in arms) + \
        f'{"sum [N]":>10}{"sum/G":>7}' + ''.join(f'{s + " [kg]":>15}' for s in strategies) + '  arms < G/2'
    lines.append(head)
    for p in result.poses:
        cells = ''.join(f'{p.capacity[a]:>9.1f} ({p.limiting_joint[a]:>12})' for a in arms)
        masses = ''.join(f'{p.carriable[s]:>15.1f}' for s in strategies)
        lines.append(f'{p.pose:<10}{p.time:>7.2f}{cells}{p.total:>10.1f}'
                     f'{p.total / p.weight:>7.2f}{masses}  {", ".join(p.half_infeasible) or "-"}')
    if strategies:
        lines.append('carriable [kg]: what each strategy\'s split could carry at the pose (LoadShare.carriable_mass) '
                     'within the torque limits and the grasp wrench set')
    lines.append(f'along the whole path: min sum/G = {result.min_total_ratio:.2f}')
    return '\n'.join(lines)


def load_inputs(scenario_path: Optional[str] = None, config_path: Optional[str] = None,
                mass: Optional[float] = None, object_path: Optional[str] = None) -> Tuple[SimConfig, Scenario]:
    """The simulation config (with ``mass``; with the object description ``object_path`` instead of the
    one it names) and the scenario; a ValueError (one line naming the file) when either is missing,
    unreadable or malformed."""
    import yaml

    if mass is not None and not 0.0 < mass < float('inf'):
        raise ValueError(f'--mass {mass}: must be > 0 kg')
    try:
        config = load_config(config_path, object_path)
        if mass is not None:
            config = config.with_mass(mass)
    except (ValueError, OSError, yaml.YAMLError) as err:
        raise ValueError(f'sim config {config_path or "config/sim.yaml"}: {one_line(err)}') from err
    path = scenario_path or config.scenario_path
    try:
        scenario = load_scenario(path)
    except ScenarioError as err:        # its message starts with the file name
        raise ValueError(one_line(err)) from err
    except (ValueError, OSError, yaml.YAMLError) as err:
        raise ValueError(f'scenario {path}: {one_line(err)}') from err
    return config, scenario


def main(argv: Optional[List[str]] = None) -> int:
    """Bad input: one line on stderr, exit 2; Ctrl-C / SIGTERM: exit 0."""
    from node_runtime.signals import interrupt_on_sigterm

    interrupt_on_sigterm()
    parser = argparse.ArgumentParser(prog='capacity_check', description=__doc__.split('\n')[0])
    parser.add_argument('scenario', nargs='?', help='scenario YAML (default: the config\'s)')
    parser.add_argument('--config', help='sim.yaml (default: <repo>/config/sim.yaml)')
    parser.add_argument('--mass', type=float, help='object mass (kg)')
    try:
        args = parser.parse_args(argv)
        try:
            config, scenario = load_inputs(args.scenario, args.config, args.mass)
            result = scenario_capacities(config, scenario)
        except ValueError as err:      # also an unreachable pose
            print(f'capacity_check: error: {one_line(err)}', file=sys.stderr)
            return 2
        print(format_capacity_table(result))
    except KeyboardInterrupt:
        return 0
    return 0


if __name__ == '__main__':
    sys.exit(main())

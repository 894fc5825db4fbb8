"""Seeded random operator paths through the shared workspace, classified before they are run.

A random scenario is a sequence of object poses drawn in the box in front of both bases
(:data:`WORKSPACE`), held and moved between with the scenario's minimum-jerk profile. A pose is
kept only if both grasps are reachable there with joint-limit headroom (posture-regularised IK,
:func:`dual_arm_sim.kinematics.place_object_and_arms`), and the whole path only if the warm-started
IK of :func:`capacity_bringup.capacity_check.scenario_capacities` follows it to the end, at the
samples :func:`classify` takes (every :data:`CHECK_DT`); that result is kept with the path and is
what :func:`classify` classifies.

Each path is then *classified ahead of time* from ``capacity_core`` at the configurations the arms
settle in: the per-arm capacities along the path, the pair's total over the weight G = M g, and
whether the adaptive split of ``capacity_core.load_sharing.split_load`` is feasible at every
sample (what the load-sharing node publishes as ``LoadShare.feasible``). Paths the pair cannot
carry are kept, not redrawn: they must be *detected* ahead, not hidden.

    python -m capacity_bringup.random_scenarios [--count 20] [--seed 0] [--write DIR]

prints the classification table (and writes the scenario YAML files to DIR).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from typing import Dict, List, Optional, Sequence, Tuple

import mujoco
import numpy as np
import yaml

from .capacity_check import ScenarioCapacity, scenario_capacities
from dual_arm_sim.config import SimConfig, load_config
from dual_arm_sim.kinematics import place_object_and_arms
from dual_arm_sim.model import build_model, rpy_to_quat
from dual_arm_sim.scenario import Scenario, hold_and_move, scenario_from_dict, write_scenario

__all__ = ['WORKSPACE', 'RandomScenario', 'PathClass', 'random_scenario', 'random_scenarios',
           'classify', 'pose_reachable', 'format_table']

#: Where object poses are drawn (world frame, m and rad): in front of the bases (x), between them
#: (y), from just above the base plane up (z), a moderate yaw; level (the pair keeps a carried
#: load level: its controllers hold roll and pitch at 0, the operator guides position and yaw).
WORKSPACE = {
    'x': (0.25, 0.70),
    'y': (-0.30, 0.30),
    'z': (0.05, 0.45),
    'yaw': (-0.35, 0.35),
    'tilt': (0.0, 0.0),        # roll and pitch
}

#: rad: a reachable pose keeps every joint at least this far inside its range.
JOINT_HEADROOM = 0.05

#: s between the path samples of the generator's reachability check, and of :func:`classify` (the default)
CHECK_DT = 0.05


@dataclasses.dataclass(frozen=True)
class RandomScenario:
    """One random operator path: the seed, the scenario and its YAML mapping."""

    seed: int
    scenario: Scenario
    raw: dict                                  # the mapping scenario_from_dict built it from
    poses: Tuple[Tuple[np.ndarray, np.ndarray], ...]   # (position, rpy) per pose, in path order
    draws: int                                 # poses drawn (incl. rejected) to build it
    #: scenario_capacities of the path every CHECK_DT s, as the reachability check computed it (with the
    #: generator's configuration): classify(config, rs.scenario, capacities=rs.capacities) takes it
    capacities: Optional[ScenarioCapacity] = dataclasses.field(default=None, compare=False, repr=False)

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.raw, sort_keys=False)

    def write(self, path: str) -> str:
        return write_scenario(self.raw, path, f'Random operator path, seed {self.seed} '
                              '(capacity_bringup.random_scenarios; regenerate, do not edit)')


@dataclasses.dataclass(frozen=True)
class PathClass:
    """A path's classification from capacity_core, before any run.

    Attributes
    ----------
    min_arm_capacity : arm -> N, smallest capacity of that arm along the path
    min_pair_ratio : min over the path of (sum of the arms' capacities) / G
    predicted_feasible : the adaptive split (split_load) is feasible at every path sample
    infeasible_time : s of the path where it is not
    first_infeasible : s, first path sample where it is not (None if feasible)
    min_margin_ratio : min over the path and arms of (capacity - adaptive setpoint) / capacity,
        i.e. 1 - G / F_max: the fraction of capacity left to the torque law's other terms
    capacities : the full scenario_capacities result (per-arm capacity along the path)
    """

    min_arm_capacity: Dict[str, float]
    min_pair_ratio: float
    predicted_feasible: bool
    infeasible_time: float
    first_infeasible: Optional[float]
    min_margin_ratio: float
    weight: float
    capacities: ScenarioCapacity

    def covers(self, headroom: float = 0.0) -> bool:
        """The pair's capacity covers the weight with ``headroom`` (fraction of G) to spare."""
        return self.predicted_feasible and self.min_pair_ratio >= 1.0 + headroom


class _Kinematics:
    """The compiled model and scratch data for the reachability checks (built once)."""

    def __init__(self, config: SimConfig):
        self.config = config
        self.built = build_model(config.model)
        self.data = mujoco.MjData(self.built.model)
        m = self.built.model
        self.ranges = {n: m.jnt_range[a.joint_ids] for n, a in self.built.arms.items()}


def pose_reachable(kin: _Kinematics, position, rpy, tol: float = 1e-7,
                   headroom: float = JOINT_HEADROOM) -> bool:
    """Both grasps reachable at this object pose, every joint ``headroom`` inside its range."""
    cfg = kin.config
    res = place_object_and_arms(kin.built, kin.data, np.asarray(position, float),
                                rpy_to_quat(np.asarray(rpy, float)), cfg.q_posture, cfg.q_posture,
                                cfg.controller.kn, tol=1e-9)
    for name, (q, err) in res.items():
        lo, hi = kin.ranges[name][:, 0], kin.ranges[name][:, 1]
        if not err < tol or np.any(q < lo + headroom) or np.any(q > hi - headroom):
            return False
    return True


def _draw_pose(rng: np.random.Generator, workspace=WORKSPACE):
    pos = np.array([rng.uniform(*workspace['x']), rng.uniform(*workspace['y']),
                    rng.uniform(*workspace['z'])])
    rpy = np.array([rng.uniform(*workspace['tilt']), rng.uniform(*workspace['tilt']),
                    rng.uniform(*workspace['yaw'])])
    return np.round(pos, 3), np.round(rpy, 3)


def _scenario_dict(seed: int, poses, hold: float, move: float, first_hold: float) -> dict:
    return hold_and_move(poses, hold, move, first_hold, name=f'random_{seed:03d}',
                         description=f'seeded random operator path (seed {seed}) through the shared workspace')


def random_scenario(seed: int, config: Optional[SimConfig] = None, n_poses: int = 3,
                    hold: float = 1.0, move: float = 3.5, first_hold: float = 0.6,
                    workspace=WORKSPACE, max_draws: int = 200, _kin: Optional[_Kinematics] = None
                    ) -> RandomScenario:
    """A random path of ``n_poses`` reachable poses, deterministic in ``seed``.

    The first pose is held ``first_hold`` s (the settled start), then each next pose is reached in
    ``move`` s (minimum jerk) and held ``hold`` s. Raises RuntimeError if ``max_draws`` pose draws
    do not give a path whose warm-started IK follows it end to end.
    """
    config = config or load_config()
    kin = _kin or _Kinematics(config)
    rng = np.random.default_rng(seed)
    draws = 0
    while draws < max_draws:
        poses = []
        while len(poses) < n_poses and draws < max_draws:
            draws += 1
            pos, rpy = _draw_pose(rng, workspace)
            if pose_reachable(kin, pos, rpy):
                poses.append((pos, rpy))
        if len(poses) < n_poses:
            break
        raw = _scenario_dict(seed, poses, hold, move, first_hold)
        scenario = scenario_from_dict(raw, f'random seed {seed}')
        try:   # the path in between must be reachable too (warm-started, as the arms move)
            capacities = scenario_capacities(config, scenario, sample_dt=CHECK_DT, carriable=False)
        except ValueError:
            continue
        return RandomScenario(seed=seed, scenario=scenario, raw=raw, poses=tuple(poses),
                              draws=draws, capacities=capacities)
    raise RuntimeError(f'seed {seed}: no reachable path of {n_poses} poses in {max_draws} draws')


def random_scenarios(count: int, base_seed: int = 0, config: Optional[SimConfig] = None,
                     **kw) -> List[RandomScenario]:
    """``count`` random paths with seeds ``base_seed .. base_seed + count - 1``."""
    config = config or load_config()
    kin = _Kinematics(config)
    return [random_scenario(base_seed + k, config, _kin=kin, **kw) for k in range(count)]


def classify(config: SimConfig, scenario: Scenario, sample_dt: float = CHECK_DT,
             capacities: Optional[ScenarioCapacity] = None) -> PathClass:
    """Capacities along the path (capacity_core at the settled configurations) and the verdict
    of the adaptive split (capacity_core.load_sharing.split_load) at every sample.

    ``capacities``: ``scenario_capacities(config, scenario, sample_dt)`` if already computed (a
    RandomScenario's, when ``config`` is the generator's and ``sample_dt`` its CHECK_DT)."""
    from capacity_core.load_sharing import split_load

    if capacities is None:
        caps = scenario_capacities(config, scenario, sample_dt=sample_dt, carriable=False)
    else:
        weight = config.model.obj.mass * float(-build_model(config.model).model.opt.gravity[2])
        if capacities.scenario != scenario.name or capacities.weight != weight or \
                not np.allclose(np.diff(capacities.path.t[:2]), sample_dt):
            raise ValueError(f'capacities of {capacities.scenario!r} (G = {capacities.weight} N) are not those of '
                             f'{scenario.name!r} at G = {weight} N every {sample_dt} s')
        caps = capacities
    arms = list(caps.path.capacity)
    table = np.stack([caps.path.capacity[a] for a in arms], axis=1)    # (k, arms)
    feasible = np.array([split_load(row, caps.weight).feasible for row in table])
    t = caps.path.t
    dt = np.diff(t, append=t[-1])
    usable = np.maximum(table.sum(axis=1), 1e-12)
    margin = 1.0 - caps.weight / usable
    return PathClass(
        min_arm_capacity={a: float(caps.path.capacity[a].min()) for a in arms},
        min_pair_ratio=caps.min_total_ratio,
        predicted_feasible=bool(feasible.all()),
        infeasible_time=float(dt[~feasible].sum()),
        first_infeasible=None if feasible.all() else float(t[np.argmin(feasible)]),
        min_margin_ratio=float(margin.min()),
        weight=caps.weight,
        capacities=caps)


def format_table(rows: Sequence[Tuple[RandomScenario, PathClass]]) -> str:
    """The classification table of :func:`main`."""
    lines = [f'{"seed":>4}  {"poses (x, y, z) [m]":<62}{"min L [N]":>10}{"min R [N]":>10}'
             f'{"min pair/G":>11}  predicted']
    for rs, pc in rows:
        poses = ' '.join(f'({p[0]:.2f},{p[1]:+.2f},{p[2]:.2f})' for p, _ in rs.poses)
        verdict = 'feasible' if pc.predicted_feasible else \
            f'INFEASIBLE from t={pc.first_infeasible:.2f} s ({pc.infeasible_time:.2f} s)'
        mins = list(pc.min_arm_capacity.values())
        lines.append(f'{rs.seed:>4}  {poses:<62}{mins[0]:>10.1f}{mins[-1]:>10.1f}'
                     f'{pc.min_pair_ratio:>11.2f}  {verdict}')
    return '\n'.join(lines)


def main(argv: Optional[List[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--count', type=int, default=20)
    parser.add_argument('--seed', type=int, default=0, help='first seed')
    parser.add_argument('--poses', type=int, default=3, help='poses per path')
    parser.add_argument('--config', help='sim.yaml (default: <repo>/config/sim.yaml)')
    parser.add_argument('--write', metavar='DIR', help='write random_<seed>.yaml files here')
    args = parser.parse_args(argv)
    config = load_config(args.config)
    rows = []
    for rs in random_scenarios(args.count, args.seed, config, n_poses=args.poses):
        rows.append((rs, classify(config, rs.scenario, capacities=rs.capacities)))
        if args.write:
            os.makedirs(args.write, exist_ok=True)
            rs.write(os.path.join(args.write, f'random_{rs.seed:03d}.yaml'))
    print(format_table(rows))
    return 0


if __name__ == '__main__':
    sys.exit(main())

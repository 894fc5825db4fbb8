"""Random operator paths drawn from a capacity map: every point of the path inside the region where
a strategy carries M kg with a margin.

The region is taken on the map's multilinear interpolation over (x, y, z, yaw): a point is inside
when every grid pose its interpolation uses (the corners of its grid cell; of its face, edge or
node when it lies on one) is reachable, free of collisions between the arms (when the map checked
them: ``collision_free``) and carries ``M + margin`` there, so the interpolated mass
is >= M + margin at that point. A path is a sequence of level poses joined by the scenario's
minimum-jerk moves, which follow the straight segment in (x, y, z, yaw) (position linear, yaw
slerped about z); a segment is inside when the midpoint of every grid cell it crosses is (the
crossings are computed exactly, not sampled), so the check covers the whole path, not only its
waypoints. The margin is what the true mass between grid poses may lose against the interpolation,
plus what the moving pair needs beyond statics.

The paths are written as scenario YAML files (``dual_arm_sim.scenario.hold_and_move``,
the format of every scenario), for ``run_experiment --scenario FILE``.
"""

from __future__ import annotations

import dataclasses
import os
from typing import List, Sequence

import numpy as np

from dual_arm_sim.scenario import Scenario, hold_and_move, scenario_from_dict, write_scenario

from .grid import AXES, MapError, carriable_region

__all__ = ['MapRegion', 'MapPath', 'draw_path', 'draw_paths', 'write_paths']

_ON_NODE = 1e-9      # a coordinate this close to a grid value lies on its plane


class MapRegion:
    """Where ``strategy`` carries ``mass + margin`` kg on the map ``ds``, on its interpolation
    (grid poses: :func:`capacity_maps.grid.carriable_region`, reachable and collision-free)."""

    def __init__(self, ds, strategy: str, mass: float, margin: float = 0.0):
        if not margin >= 0.0:
            raise MapError(f'--margin {margin}: must be >= 0 kg')
        self.strategy, self.mass, self.margin = strategy, float(mass), float(margin)
        self.nodes = carriable_region(ds, strategy, mass, margin)        # (x, y, z, yaw) bool
        self.coords = [np.asarray(ds[a].values, float) for a in AXES]
        self.lo = np.array([c[0] for c in self.coords])
        self.hi = np.array([c[-1] for c in self.coords])

    @property
    def empty(self) -> bool:
        return not bool(self.nodes.any())

    def _support(self, p: np.ndarray):
        """Per axis the grid indices the interpolation at ``p`` uses; None outside the grid."""
        out = []
        for d, c in enumerate(self.coords):
            v = p[d]
            if v < c[0] - _ON_NODE or v > c[-1] + _ON_NODE:
                return None
            k = int(np.clip(np.searchsorted(c, v) - 1, 0, max(c.size - 2, 0)))
            if abs(v - c[k]) <= _ON_NODE:
                out.append((k,))
            elif c.size > 1 and abs(v - c[k + 1]) <= _ON_NODE:
                out.append((k + 1,))
            elif c.size > 1:
                out.append((k, k + 1))
            else:
                return None
        return out

    def contains(self, p) -> bool:
        """The interpolated mass at pose ``p`` = (x, y, z, yaw) is >= mass + margin."""
        sup = self._support(np.asarray(p, float))
        if sup is None:
            return False
        return bool(self.nodes[np.ix_(*sup)].all())

    def segment_inside(self, a, b) -> bool:
        """Every point of the straight segment from pose ``a`` to pose ``b`` is inside: the end
        points and the midpoint of every piece between two crossings of a grid plane."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        ts = [0.0, 1.0]
        for d, c in enumerate(self.coords):
            if abs(b[d] - a[d]) > _ON_NODE:
                t = (c - a[d]) / (b[d] - a[d])
                ts.extend(t[(t > 0.0) & (t < 1.0)])
        ts = np.unique(ts)
        checks = np.concatenate((ts, 0.5 * (ts[1:] + ts[:-1])))
        return all(self.contains(a + t * (b - a)) for t in checks)

    def draw(self, rng: np.random.Generator, decimals: int = 3) -> np.ndarray:
        """A uniformly random pose in the grid's box (rounded as the scenario file writes it)."""
        p = np.where(self.hi > self.lo, rng.uniform(self.lo, np.maximum(self.hi, self.lo)), self.lo)
        return np.round(p, decimals)


@dataclasses.dataclass(frozen=True)
class MapPath:
    """One drawn path: its seed, the poses (k, 4) = (x, y, z, yaw), draws used, the scenario and the
    YAML mapping it was built from."""

    seed: int
    poses: np.ndarray
    draws: int
    scenario: Scenario
    raw: dict

    def write(self, path: str) -> str:
        """The scenario YAML file ``path``."""
        return write_scenario(self.raw, path, f'Operator path inside a capacity-map region, seed {self.seed} '
                              '(capacity_maps.map_paths; regenerate, do not edit)')


def draw_path(region: MapRegion, seed: int, n_poses: int = 3, hold: float = 1.0, move: float = 3.5,
              first_hold: float = 0.6, max_draws: int = 2000) -> MapPath:
    """A path of ``n_poses`` poses inside ``region`` (every segment checked), deterministic in
    ``seed``; a MapError when ``max_draws`` candidate poses do not give one."""
    if n_poses < 1:
        raise MapError(f'paths poses {n_poses}: must be >= 1')
    if region.empty:
        raise MapError(f'--mass {region.mass:g} --margin {region.margin:g}: {region.strategy} carries '
                       f'{region.mass + region.margin:g} kg nowhere on the map')
    rng = np.random.default_rng(seed)
    poses: List[np.ndarray] = []
    draws = 0
    while len(poses) < n_poses:
        if draws >= max_draws:
            raise MapError(f'paths seed {seed}: no path of {n_poses} poses inside the region where '
                           f'{region.strategy} carries {region.mass + region.margin:g} kg in '
                           f'{max_draws} draws ({int(region.nodes.sum())} of {region.nodes.size} '
                           'grid poses are in it)')
        draws += 1
        p = region.draw(rng)
        if not region.contains(p):
            continue
        if poses and not region.segment_inside(poses[-1], p):
            continue
        poses.append(p)
    arr = np.array(poses)
    pose_pairs = [(p[:3].copy(), np.array([0.0, 0.0, p[3]])) for p in arr]
    raw = hold_and_move(pose_pairs, hold, move, first_hold, name=f'map_{region.strategy}_{region.mass:g}kg_{seed:03d}',
                        description=f'seeded random operator path (seed {seed}) inside the region where the '
                                    f'{region.strategy} strategy carries {region.mass:g} kg with '
                                    f'{region.margin:g} kg to spare (capacity_maps.map_paths)')
    scenario = scenario_from_dict(raw, f'map path seed {seed}')
    return MapPath(seed=seed, poses=arr, draws=draws, scenario=scenario, raw=raw)


def draw_paths(region: MapRegion, count: int, base_seed: int = 0, **kw) -> List[MapPath]:
    """``count`` paths with seeds ``base_seed .. base_seed + count - 1``."""
    return [draw_path(region, base_seed + k, **kw) for k in range(count)]


def write_paths(paths: Sequence[MapPath], out_dir: str) -> List[str]:
    """The scenario YAML files ``<out_dir>/<name>.yaml``."""
    os.makedirs(out_dir, exist_ok=True)
    return [p.write(os.path.join(out_dir, p.raw['name'] + '.yaml')) for p in paths]

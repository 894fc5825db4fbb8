"""The vocabulary of a capacity map, shared by every module of the package (imports none of them): the
strategies and axes, :class:`MapGrid` (the object poses and their walk), the map config
(``config/capacity_map.yaml``) and its checks, and the queries of a map dataset (usable poses, the
carriable region).
"""

from __future__ import annotations

import dataclasses
import os
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
import yaml
from capacity_core.load_sharing import ADAPTIVE, CONSTANT, OPTIMAL
from dual_arm_sim.config import repo_root

__all__ = ['MapError', 'MapGrid', 'STRATEGIES', 'VERTICAL_STRATEGIES', 'AXES', 'AXIS_UNITS', 'parse_axis',
           'axis_from_yaml', 'load_map_config', 'collision_options', 'grid_from_config', 'grid_overrides',
           'check_mass', 'check_strategies', 'usable_poses', 'carriable_region', 'reach_bound', 'check_reach',
           'one_line']

#: The carriable-mass strategies of the map (``mass_<strategy>``): the 0.5 split, the λ rule and
#: the wrench-optimal distribution (the names of :mod:`capacity_core.load_sharing`; the map's order
#: puts the paper's baseline first).
STRATEGIES = (CONSTANT, ADAPTIVE, OPTIMAL)
#: The strategies that also get the paper's vertical criterion (``mass_vertical_<strategy>``).
VERTICAL_STRATEGIES = (CONSTANT, ADAPTIVE)
AXES = ('x', 'y', 'z', 'yaw')
AXIS_UNITS = {'x': 'm', 'y': 'm', 'z': 'm', 'yaw': 'rad'}
#: Rounding of range coordinates (removes the float noise of min + k step).
_DECIMALS = 10


class MapError(ValueError):
    """Bad input to a capacity map (the message names the file or parameter)."""


# ------------------------------------------------------------------------------------- the grid --

def _range(lo: float, hi: float, step: float, where: str) -> np.ndarray:
    for name, v in (('min', lo), ('max', hi), ('step', step)):
        if not np.isfinite(v):
            raise MapError(f'{where}: {name} {v} is not a finite number')
    if not step > 0:
        raise MapError(f'{where}: step {step} must be > 0')
    if hi < lo:
        raise MapError(f'{where}: empty range (max {hi} < min {lo})')
    n = int(np.floor((hi - lo) / step + 1e-9)) + 1
    if n > 100_000:
        raise MapError(f'{where}: {n} values (min {lo}, max {hi}, step {step}): too many')
    return np.round(lo + step * np.arange(n), _DECIMALS)


def _values(values: Sequence[float], where: str) -> np.ndarray:
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.size == 0:
        raise MapError(f'{where}: empty (no values)')
    if not np.all(np.isfinite(v)):
        raise MapError(f'{where}: values {v.tolist()} must be finite')
    if np.any(np.diff(v) <= 0):
        raise MapError(f'{where}: values {v.tolist()} must be strictly increasing')
    return v


def parse_axis(text: str, name: str) -> np.ndarray:
    """Grid coordinates from a command-line value: ``min:max:step`` (both ends included when on
    the step), ``v1,v2,...`` or a single value."""
    where = f'--{name.replace("_", "-")} {text!r}'
    try:
        if ':' in text:
            parts = [float(p) for p in text.split(':')]
            if len(parts) != 3:
                raise MapError(f'{where}: expected min:max:step')
            return _range(*parts, where)
        return _values([float(p) for p in text.split(',')], where)
    except ValueError as err:
        if isinstance(err, MapError):
            raise
        raise MapError(f'{where}: not a number, min:max:step or a comma-separated list') from None


def axis_from_yaml(raw, where: str) -> np.ndarray:
    """Grid coordinates from a YAML mapping ``{min, max, step}`` or ``{values: [...]}``."""
    if not isinstance(raw, dict):
        raise MapError(f'{where}: expected {{min, max, step}} or {{values: [...]}}, got {raw!r}')
    try:
        if set(raw) == {'values'}:
            return _values([float(v) for v in raw['values']], where)
        if set(raw) == {'min', 'max', 'step'}:
            return _range(float(raw['min']), float(raw['max']), float(raw['step']), where)
    except (TypeError, ValueError) as err:
        if isinstance(err, MapError):
            raise
        raise MapError(f'{where}: not numbers ({raw!r})') from None
    raise MapError(f'{where}: expected the keys min, max, step or values, got {sorted(raw)}')


@dataclasses.dataclass(frozen=True)
class MapGrid:
    """Object poses of a map: coordinates x, y, z (m, world frame, centre of mass) and yaw (rad).

    Every coordinate array is 1-D, non-empty and strictly increasing.
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    yaw: np.ndarray

    def __post_init__(self):
        for name in AXES:
            object.__setattr__(self, name, _values(getattr(self, name), f'grid {name}'))

    @property
    def shape(self) -> Tuple[int, int, int, int]:
        return (self.x.size, self.y.size, self.z.size, self.yaw.size)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    def coords(self) -> Dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in AXES}

    def describe(self) -> str:
        """'x 0.25..0.75 m (21), y ...' for messages."""
        return ', '.join(f'{n} {v[0]:g}..{v[-1]:g} {AXIS_UNITS[n]} ({v.size})'
                         for n, v in self.coords().items())

    def lines(self) -> List[np.ndarray]:
        """The walk of the grid as lines along x: (nx, 4) index arrays (ix, iy, iz, iyaw).

        A boustrophedon: x reversed on every other line, y on every other (z, yaw) plane, z on
        every other yaw, so each pose of the walk is a grid neighbour of the one before (the IK
        warm start never jumps)."""
        nx, ny, nz, nw = self.shape
        ix = np.arange(nx)
        out = []
        for iw in range(nw):
            for kz in range(nz):
                iz = kz if iw % 2 == 0 else nz - 1 - kz
                plane = iw * nz + kz
                for ky in range(ny):
                    iy = ky if plane % 2 == 0 else ny - 1 - ky
                    xs = ix if len(out) % 2 == 0 else ix[::-1]
                    out.append(np.stack((xs, np.full(nx, iy), np.full(nx, iz), np.full(nx, iw)),
                                        axis=1))
        return out

    def blocks(self, block_poses: int) -> List[np.ndarray]:
        """The walk cut into tasks: runs of consecutive whole lines, at most ``block_poses`` poses
        each (at least one line); (k, 4) index arrays in walk order. Depends on the grid and
        ``block_poses`` only, never on the workers."""
        if block_poses < 1:
            raise MapError(f'block_poses {block_poses}: must be >= 1')
        per = max(1, block_poses // self.x.size)
        lines = self.lines()
        return [np.concatenate(lines[k:k + per]) for k in range(0, len(lines), per)]

    def poses(self, idx: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Positions (k, 3) m and yaws (k,) rad of grid indices ``idx`` (k, 4)."""
        pos = np.stack((self.x[idx[:, 0]], self.y[idx[:, 1]], self.z[idx[:, 2]]), axis=1)
        return pos, self.yaw[idx[:, 3]].copy()

    @classmethod
    def from_dataset(cls, ds) -> 'MapGrid':
        return cls(*(np.asarray(ds[n].values, dtype=float) for n in AXES))


# ----------------------------------------------------------------------------------- the config --

_MAP_KEYS = {'grid', 'mass', 'strategies', 'block_poses', 'slices', 'isosurface_yaw', 'paths',
             'placement', 'collisions'}


def load_map_config(path: Optional[str] = None) -> dict:
    """``config/capacity_map.yaml`` (or ``path``) as a dict, checked: known keys, a grid axis per
    coordinate, mass > 0, known strategies. A MapError naming the file otherwise."""
    path = path or os.path.join(repo_root(), 'config', 'capacity_map.yaml')
    try:
        with open(path, 'r', encoding='utf-8') as f:
            raw = yaml.safe_load(f)
    except FileNotFoundError:
        raise MapError(f'map config {path}: no such file') from None
    except IsADirectoryError:
        raise MapError(f'map config {path}: is a directory, not a file') from None
    except (OSError, yaml.YAMLError) as err:
        raise MapError(f'map config {path}: malformed YAML ({" ".join(str(err).split())})') from None
    if not isinstance(raw, dict):
        raise MapError(f'map config {path}: expected a mapping at the top level')
    unknown = set(raw) - _MAP_KEYS
    if unknown:
        raise MapError(f'map config {path}: unknown key(s) {sorted(unknown)}')
    check_mass(raw.get('mass', 12.0), f'map config {path}: mass')
    check_strategies(raw.get('strategies', list(STRATEGIES)), f'map config {path}: strategies')
    grid_from_config(raw.get('grid'), f'map config {path}: grid')
    for key in ('paths', 'placement', 'slices', 'collisions'):
        if not isinstance(raw.get(key, {}), dict):
            raise MapError(f'map config {path}: {key}: expected a mapping')
    collision_options(raw, where=f'map config {path}: collisions')
    raw['_path'] = path
    return raw


def collision_options(mcfg: Mapping, no_collisions: bool = False,
                      where: str = 'map config collisions') -> Tuple[bool, float]:
    """(check, margin m) of the map config's ``collisions: {check, margin}`` (defaults: True, 0),
    ``no_collisions`` (the ``--no-collisions`` flag) turning the check off."""
    raw = mcfg.get('collisions') or {}
    unknown = set(raw) - {'check', 'margin'}
    if unknown:
        raise MapError(f'{where}: unknown key(s) {sorted(unknown)} (keys: check, margin)')
    check = raw.get('check', True)
    if not isinstance(check, bool):
        raise MapError(f'{where}.check {check!r}: expected true or false')
    try:
        margin = float(raw.get('margin', 0.0))
    except (TypeError, ValueError):
        raise MapError(f'{where}.margin {raw.get("margin")!r}: not a number') from None
    if not 0.0 <= margin < float('inf'):
        raise MapError(f'{where}.margin {margin!r}: must be >= 0 m')
    return bool(check and not no_collisions), margin


def grid_from_config(raw, where: str = 'grid', overrides: Optional[Mapping[str, np.ndarray]] = None
                     ) -> MapGrid:
    """A :class:`MapGrid` from a YAML ``grid`` mapping, each axis replaced by ``overrides[name]``
    when given (already parsed command-line values)."""
    overrides = overrides or {}
    raw = raw or {}
    if not isinstance(raw, dict):
        raise MapError(f'{where}: expected a mapping with the axes {list(AXES)}')
    unknown = set(raw) - set(AXES)
    if unknown:
        raise MapError(f'{where}: unknown axis {sorted(unknown)} (axes: {", ".join(AXES)})')
    axes = {}
    for name in AXES:
        if overrides.get(name) is not None:
            axes[name] = overrides[name]
        elif name in raw:
            axes[name] = axis_from_yaml(raw[name], f'{where}.{name}')
        else:
            raise MapError(f'{where}.{name}: missing')
    return MapGrid(**axes)


def check_mass(mass, where: str = '--mass') -> float:
    try:
        m = float(mass)
    except (TypeError, ValueError):
        raise MapError(f'{where} {mass!r}: not a number') from None
    if not 0.0 < m < float('inf'):
        raise MapError(f'{where} {mass!r}: must be > 0 kg')
    return m


def check_strategies(strategies, where: str = '--strategy') -> Tuple[str, ...]:
    if isinstance(strategies, str):
        strategies = [strategies]
    if not isinstance(strategies, (list, tuple)) or not strategies:
        raise MapError(f'{where}: expected a non-empty list of {", ".join(STRATEGIES)}')
    bad = [s for s in strategies if s not in STRATEGIES]
    if bad:
        raise MapError(f'{where}: unknown strategy {bad[0]!r} (choose from {", ".join(STRATEGIES)})')
    return tuple(s for s in STRATEGIES if s in strategies)       # canonical order, no repeats



def usable_poses(ds) -> np.ndarray:
    """(x, y, z, yaw) bool: reachable and, when the map checked them, free of collisions
    between the arms."""
    ok = ds['reachable'].values.astype(bool)
    if 'collision_free' in ds:
        ok = ok & ds['collision_free'].values.astype(bool)
    return ok


def carriable_region(ds, strategy: str, mass: float, margin: float = 0.0) -> np.ndarray:
    """(x, y, z, yaw) bool: reachable, collision-free (when checked, :func:`usable_poses`) and
    ``strategy`` carries ``mass + margin`` kg there."""
    name = f'mass_{strategy}'
    if name not in ds:
        raise MapError(f'--strategy {strategy}: the map has no {name} (strategies in the map: '
                       f'{ds.attrs.get("strategies", "?")})')
    m = ds[name].values
    return usable_poses(ds) & (np.nan_to_num(m, nan=-np.inf) >= mass + margin)


def grid_overrides(args, names=AXES) -> Dict[str, np.ndarray]:
    """The grid axes given on the command line (``args.<axis>``, parsed by :func:`parse_axis`)."""
    return {n: parse_axis(getattr(args, n), n) for n in names if getattr(args, n) is not None}


def reach_bound(cell) -> float:
    """m: no TCP is farther than this from its arm's shoulder (joint 2's origin): the sum of the
    lengths of the chain's offsets after it (rotations keep lengths: an upper bound)."""
    jp = np.asarray(cell.joint_pos, float)
    return float(np.linalg.norm(jp[1:], axis=1).sum() + np.linalg.norm(cell.tip_pos))


def check_reach(cell, grid: MapGrid, what: str = 'the grid'):
    """MapError, before any IK, when no pose of ``grid`` can be reached: at every pose some arm's
    grasp lies beyond :func:`reach_bound` of its shoulder."""
    ix = np.stack(np.meshgrid(*(np.arange(n) for n in grid.shape), indexing='ij'), -1)
    pos, yaw = grid.poses(ix.reshape(-1, 4))
    c, s = np.cos(yaw), np.sin(yaw)
    bound = reach_bound(cell) + 1e-9
    possible = np.ones(len(yaw), bool)
    for i in range(len(cell.arms)):
        g = np.asarray(cell.grasp_pos[i], float)
        tcp = pos + np.stack((c * g[0] - s * g[1], s * g[0] + c * g[1], np.full_like(c, g[2])), 1)
        cb, sb = np.cos(cell.base_yaw[i]), np.sin(cell.base_yaw[i])
        j1 = np.asarray(cell.joint_pos[0], float)
        shoulder = np.asarray(cell.base_pos[i], float) + [cb * j1[0] - sb * j1[1],
                                                         sb * j1[0] + cb * j1[1], j1[2]]
        possible &= np.linalg.norm(tcp - shoulder, axis=1) <= bound
    if not possible.any():
        raise MapError(f'{what} ({grid.describe()}) lies outside the arms\' reach: at every pose '
                       f'a grasp is farther than {bound:.3f} m from its arm\'s shoulder')



def one_line(err) -> str:
    """An exception as one line for a command-line error: 'no such file', 'is a directory, not a file',
    'malformed YAML (...)', else its message with the whitespace folded."""
    if isinstance(err, FileNotFoundError):
        return 'no such file'
    if isinstance(err, IsADirectoryError):
        return 'is a directory, not a file'
    text = ' '.join(str(err).split())
    return f'malformed YAML ({text})' if type(err).__module__.startswith('yaml') else text

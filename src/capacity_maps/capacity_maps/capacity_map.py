"""Capacity maps: where the dual-arm pair can carry M kg, over a grid of object poses, on Dask.

For the cell of a sim config (:func:`capacity_maps.map_cell.cell_from_config`) and a grid of
level object poses (x, y, z of the centre of mass, world frame, and yaw), every pose is mapped by
:func:`capacity_maps.map_cell.map_line`: both arms' settled configurations (the posture-
regularised IK of ``capacity_check``, warm-started from the neighbouring pose; an IK that fails or
ends on a joint limit marks the pose unreachable), each arm's vertical capacity f_max, the λ-rule
shares and the pair's carriable mass per strategy. The grid is walked in lines along x, in snake
order through y, z and yaw (every pose a neighbour of the one before); a run of whole lines is
one Dask task, so the map does not depend on how many workers computed it. In the same task, the
arms are checked for collisions with each other at the settled configurations
(:mod:`capacity_maps.map_collisions`, the robot's collision meshes; ``--no-collisions`` skips
it): ``collision_free`` in the map, and the carriable region, the paths and the placement volumes
count only poses that are reachable *and* collision-free.

    capacity_map [--x 0.3:0.8:0.05 ...] [--mass 12] [--strategy adaptive] [--workers 2]
                 [--scheduler tcp://host:8786] [--no-collisions] [--out DIR]   # map.nc + figures
    capacity_map --paths 5 --mass 12 [--strategy adaptive] [--margin 1] [--map map.nc]
    capacity_map --placement [--separation 0.6:1.4:0.1] [--base-yaw -0.6:0.6:0.2]

Defaults come from ``config/capacity_map.yaml``. Bad input (an empty grid, a grid outside the
arms' reach, a mass <= 0, a missing or malformed file) is one line on stderr, exit 2.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import logging
import os
import subprocess
import sys
import time
from typing import Callable, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple

import numpy as np
import yaml
from capacity_core.load_sharing import ADAPTIVE, CONSTANT, OPTIMAL

__all__ = ['MapError', 'MapGrid', 'STRATEGIES', 'VERTICAL_STRATEGIES', 'parse_axis', 'axis_from_yaml',
           'load_map_config', 'grid_from_config', 'compute_map', 'compute_maps', 'local_client',
           'open_client', 'write_map', 'load_map', 'carriable_region', 'usable_poses',
           'collision_options', 'main']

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
    from dual_arm_sim.config import repo_root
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


# ------------------------------------------------------------------------------------ computing --

def _default_line_fn():
    from .map_cell import map_line
    return map_line


def _map_block(cell, positions: np.ndarray, yaws: np.ndarray, optimal: bool,
               line_fn: Callable, collisions=None) -> Dict[str, np.ndarray]:
    """One Dask task: ``line_fn`` along one block's walk, the result as plain arrays; with
    ``collisions`` = (ArmGeometry, margin m) also ``collision_free`` at the settled
    configurations, and ``_collision_seconds`` (this task's time in the check)."""
    res = line_fn(cell, positions, yaws, None, optimal=optimal)
    out = {}
    if collisions is not None:
        from .map_collisions import collision_free
        t0 = time.perf_counter()
        geom, margin = collisions
        out['collision_free'], _ = collision_free(geom, cell, res.q, res.reachable, margin)
        out['_collision_seconds'] = np.float64(time.perf_counter() - t0)
    out.update({'reachable': np.asarray(res.reachable, dtype=bool), 'q': np.asarray(res.q, float),
                'ik_error': np.asarray(res.ik_error, float), 'f_max': np.asarray(res.f_max, float),
                'share_adaptive': np.asarray(res.share_adaptive, float)})
    for s, v in res.mass.items():
        out[f'mass_{s}'] = np.asarray(v, float)
    for s, v in getattr(res, 'mass_vertical', {}).items():
        out[f'mass_vertical_{s}'] = np.asarray(v, float)
    return out


def _progress_bar(total: int, enabled: bool, desc: str):
    from tqdm import tqdm
    return tqdm(total=total, disable=not enabled, desc=desc, unit='pose', unit_scale=True,
                file=sys.stderr, dynamic_ncols=True, mininterval=0.5)


def _run_tasks(client, jobs: List[tuple], optimal: bool, line_fn: Callable, progress: bool,
               desc: str, collisions=None) -> List[Dict[str, np.ndarray]]:
    """``jobs``: (cell, positions, yaws) per task; results in the same order. On ``client`` (a
    dask.distributed Client) when given, else in this process one after the other.
    ``collisions``: (ArmGeometry, margin) or None, sent to the cluster once."""
    results: List[Optional[dict]] = [None] * len(jobs)
    total = sum(len(j[2]) for j in jobs)
    with _progress_bar(total, progress, desc) as bar:
        if client is None:
            for k, (cell, pos, yaw) in enumerate(jobs):
                results[k] = _map_block(cell, pos, yaw, optimal, line_fn, collisions)
                bar.update(len(yaw))
            return results
        from distributed import as_completed
        cells = {}
        for cell, _, _ in jobs:     # each distinct cell sent to the cluster once
            if id(cell) not in cells:
                cells[id(cell)] = client.scatter(cell, broadcast=True, hash=False)
        if collisions is not None:
            collisions = client.scatter(collisions, broadcast=True, hash=False)
        futures = {}
        for k, (cell, pos, yaw) in enumerate(jobs):
            fut = client.submit(_map_block, cells[id(cell)], pos, yaw, optimal, line_fn,
                                collisions, pure=False,
                                key=f'capacity-map-{k}-{os.getpid()}-{time.time_ns()}')
            futures[fut] = k
        for fut in as_completed(futures):
            k = futures[fut]
            results[k] = fut.result()
            bar.update(len(jobs[k][2]))
            fut.release()
    return results


def compute_maps(cells: Sequence, grid: MapGrid, strategies: Sequence[str] = STRATEGIES, *,
                 client=None, optimal: bool = False, progress: bool = True,
                 block_poses: int = 4000, line_fn: Optional[Callable] = None,
                 attrs: Optional[Mapping] = None, collisions=True,
                 collision_margin: float = 0.0) -> list:
    """:func:`compute_map` of several cells (e.g. base placements) as one Dask job."""
    strategies = check_strategies(list(strategies) + (['optimal'] if optimal else []))
    optimal = 'optimal' in strategies
    line_fn = line_fn or _default_line_fn()
    blocks = grid.blocks(block_poses)
    poses = [grid.poses(idx) for idx in blocks]
    jobs = [(cell, pos, yaw) for cell in cells for pos, yaw in poses]
    t0 = time.perf_counter()
    geom = None
    if collisions is True:
        from .map_collisions import load_arm_geometry
        geom = load_arm_geometry()
    elif collisions is not None and collisions is not False:
        geom = collisions                  # an ArmGeometry
    if not collision_margin >= 0.0:
        raise MapError(f'collision margin {collision_margin}: must be >= 0 m')
    results = _run_tasks(client, jobs, optimal, line_fn, progress,
                         'capacity map' if len(cells) == 1 else f'capacity maps ({len(cells)})',
                         None if geom is None else (geom, float(collision_margin)))
    elapsed = time.perf_counter() - t0
    attrs = {'versions': _versions(), **(attrs or {})}
    grasp_types = sorted({cell.grasp_type or 'any wrench' for cell in cells})
    attrs['grasp'] = ', '.join(grasp_types)      # the masses respect this grasp wrench set
    if geom is None:
        attrs['collision_check'] = 'none (collisions between the arms not checked)'
    else:
        attrs['collision_check'] = (
            'arm against arm at the settled configurations: every geometry of pinocchio\'s '
            f'collision model of {os.path.basename(geom.urdf_path)} ({geom.n_geoms} per arm, '
            'meshes as their convex hulls, solid) against every one of the other arm; bounding-'
            'sphere broad phase, coal GJK exact phase (capacity_maps.map_collisions); no '
            'floor (the sim has none), not the carried box')
        attrs['collision_margin'] = float(collision_margin)
        attrs['collision_margin_units'] = 'm'
        attrs['collision_seconds'] = float(sum(r.pop('_collision_seconds', 0.0) for r in results))
    out = []
    for c, cell in enumerate(cells):
        parts = results[c * len(blocks):(c + 1) * len(blocks)]
        out.append(_to_dataset(cell, grid, strategies, blocks, parts, elapsed, attrs))
    return out


def compute_map(cell, grid: MapGrid, strategies: Sequence[str] = STRATEGIES, *, client=None,
                optimal: bool = False, progress: bool = True, block_poses: int = 4000,
                line_fn: Optional[Callable] = None, attrs: Optional[Mapping] = None,
                collisions=True, collision_margin: float = 0.0):
    """The capacity map of ``cell`` over ``grid`` as an ``xarray.Dataset``.

    Parameters
    ----------
    cell : :class:`capacity_maps.map_cell.Cell`
    grid : the object poses
    strategies : subset of :data:`STRATEGIES`; 'optimal' (or ``optimal=True``) adds the
        wrench-optimal distribution (an LP per pose, slower)
    client : a ``distributed.Client`` (a LocalCluster's or any scheduler's); None: computed in this
        process, block after block (the same blocks, the same values)
    progress : show a progress bar (stderr)
    block_poses : most poses per Dask task (whole lines along x)
    line_fn : the line kernel (default :func:`capacity_maps.map_cell.map_line`)
    attrs : extra global attributes (str / numbers)
    collisions : True: check the arms for collisions with each other
        (:mod:`capacity_maps.map_collisions`, the URDF's collision model); an
        ``ArmGeometry``: with that geometry; False / None: not checked (no ``collision_free``)
    collision_margin : m, shapes closer than this count as touching

    Returns
    -------
    xarray.Dataset with dims (x, y, z, yaw[, arm][, joint]): ``reachable``, ``collision_free``
    (when checked; False where unreachable), ``ik_error`` (m),
    ``f_max`` (N), ``share_adaptive``, ``mass_<strategy>`` and ``mass_vertical_<strategy>`` (kg,
    NaN where unreachable), ``q`` (rad); units and descriptions on every variable and coordinate.
    """
    return compute_maps([cell], grid, strategies, client=client, optimal=optimal,
                        progress=progress, block_poses=block_poses, line_fn=line_fn,
                        attrs=attrs, collisions=collisions,
                        collision_margin=collision_margin)[0]


_VAR_ATTRS = {
    'reachable': ('1', 'both grasps reachable: the IK converged with every joint off its limits'),
    'collision_free': ('1', 'reachable and the two arms do not touch each other at the settled '
                            'configurations (robot collision meshes; False where unreachable)'),
    'ik_error': ('m', 'largest final IK pose error of the arms (position m + orientation rad)'),
    'f_max': ('N', "arm's maximum vertical (world +z) hand force at its settled configuration: "
                   'residual of its joint torque limits after gravity'),
    'share_adaptive': ('1', 'lambda_i = c_i / sum_j c_j (the paper\'s load share, as the load-sharing node '
                            'computes it: each capacity at the balancing moment the shares command)'),
    'q': ('rad', 'settled joint angles (posture-regularised IK, warm-started along the grid walk)'),
}
_MASS_DOC = {
    'constant': 'largest mass whose 0.5 / 0.5 split (vertical forces plus the equal split of the '
                'balancing couple) keeps every joint torque within its limits',
    'adaptive': 'largest mass whose lambda-rule split (vertical forces plus the equal split of the '
                'balancing couple) keeps every joint torque within its limits',
    'optimal': 'largest mass the wrench-optimal distribution carries (LP over both residual wrench '
               'polytopes, gripper bounds)',
}
_MASS_VERTICAL_DOC = {
    'constant': "the paper's vertical criterion for the 0.5 split: 0.5 M g <= f_i,max for every arm",
    'adaptive': "the paper's vertical criterion for the lambda rule: lambda_i M g <= f_i,max for "
                'every arm (LoadShare.carriable_mass)',
}
_COORD_ATTRS = {
    'x': ('m', 'object centre of mass x, world frame'),
    'y': ('m', 'object centre of mass y, world frame'),
    'z': ('m', 'object centre of mass z, world frame'),
    'yaw': ('rad', 'object yaw about world z (roll = pitch = 0: the pair keeps the load level)'),
    'arm': ('', 'arm name'),
    'joint': ('', 'joint name'),
}


def _versions() -> str:
    import importlib.metadata as md
    out = {'python': sys.version.split()[0]}
    for pkg in ('numpy', 'numba', 'xarray', 'dask', 'distributed', 'h5netcdf', 'h5py', 'mujoco',
                'pin', 'scikit-image', 'matplotlib'):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            pass
    from dual_arm_sim.config import repo_root
    try:
        out['git'] = subprocess.run(['git', 'rev-parse', 'HEAD'], cwd=repo_root(), text=True,
                                    capture_output=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return json.dumps(out)


def _to_dataset(cell, grid: MapGrid, strategies, blocks, parts, elapsed, attrs):
    import xarray as xr

    shape = grid.shape
    n_arm = len(cell.arms)
    arrays: Dict[str, np.ndarray] = {}
    for idx, part in zip(blocks, parts):
        flat = np.ravel_multi_index(tuple(idx.T), shape)
        for name, values in part.items():
            if name not in arrays:
                fill = False if values.dtype == bool else np.nan
                arrays[name] = np.full((grid.size,) + values.shape[1:], fill, dtype=values.dtype)
            arrays[name][flat] = values
    dims4 = list(AXES)
    data_vars = {}
    for name, values in arrays.items():
        extra = ['arm'] if values.ndim == 2 else ['arm', 'joint'] if values.ndim == 3 else []
        if name.startswith('mass_vertical_'):
            s = name[len('mass_vertical_'):]
            if s not in strategies:
                continue
            units, doc = 'kg', _MASS_VERTICAL_DOC.get(s, '')
        elif name.startswith('mass_'):
            s = name[len('mass_'):]
            if s not in strategies:
                continue
            units, doc = 'kg', _MASS_DOC.get(s, '')
        else:
            units, doc = _VAR_ATTRS[name]
        data_vars[name] = xr.Variable(dims4 + extra, values.reshape(shape + values.shape[1:]),
                                      attrs={'units': units, 'long_name': doc})
    coords = {n: xr.Variable(n, v, attrs={'units': AXIS_UNITS[n], 'long_name': _COORD_ATTRS[n][1]})
              for n, v in grid.coords().items()}
    coords['arm'] = xr.Variable('arm', np.array(cell.arms, dtype=str),
                                attrs={'long_name': _COORD_ATTRS['arm'][1]})
    if 'q' in arrays:
        coords['joint'] = xr.Variable('joint', np.array([f'panda_joint{k + 1}'
                                                         for k in range(arrays['q'].shape[-1])]),
                                      attrs={'long_name': _COORD_ATTRS['joint'][1]})
    base_pos = np.asarray(cell.base_pos, float)
    base_yaw = np.asarray(cell.base_yaw, float)
    ds_attrs = {
        'title': 'dual-arm capacity map (capacity_maps.capacity_map)',
        'strategies': ' '.join(strategies),
        'base_position': base_pos.reshape(-1),          # (arm, 3) flattened, m, world frame
        'base_position_units': 'm',
        'base_yaw': base_yaw,
        'base_yaw_units': 'rad',
        'grid_walk': 'lines along x, snake order through y, z and yaw; '
                     f'{len(blocks)} tasks of whole lines',
        'unreachable_fill': 'NaN (mass, f_max, share, q) where reachable is 0',
        'compute_seconds': float(elapsed),
        'created': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime()),
    }
    ds_attrs.update(attrs or {})
    ds = xr.Dataset(data_vars, coords=coords, attrs=ds_attrs)
    # Unreachable poses: NaN everywhere but the flag (whatever the kernel left there).
    bad = ~ds['reachable']
    for name in ds.data_vars:
        if name not in ('reachable', 'ik_error') and ds[name].dtype.kind == 'f':
            ds[name] = ds[name].where(~bad)
            ds[name].attrs.update(data_vars[name].attrs)
    return ds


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


# ---------------------------------------------------------------------------------------- Dask --

def local_client(workers: int, processes: bool = False):
    """A ``distributed.Client`` on a new LocalCluster of ``workers`` single-threaded workers.

    ``processes``: worker processes, else threads of this process; either way they talk TCP on
    127.0.0.1 only (the in-process transport would let the workers' HTTP servers listen on every
    interface). No dashboard; the scheduler's small HTTP server (health, metrics) listens on a free
    port of 127.0.0.1: nothing listens on another interface.
    """
    from distributed import Client, LocalCluster

    if workers < 1:
        raise MapError(f'--workers {workers}: must be >= 1')
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=processes,
                           host='127.0.0.1', protocol='tcp', scheduler_port=0,
                           dashboard_address=None, worker_dashboard_address=None,
                           scheduler_kwargs={'dashboard_address': '127.0.0.1:0'},
                           silence_logs=logging.ERROR)
    return Client(cluster)


@contextlib.contextmanager
def open_client(workers: int = 0, scheduler: Optional[str] = None, processes: bool = False
                ) -> Iterator:
    """The Client of an existing scheduler (``scheduler`` address) or of a new LocalCluster
    (``workers``; 0: one per core). Closed (and the cluster stopped) on exit."""
    if scheduler:
        from distributed import Client
        try:
            client = Client(scheduler, timeout=10)
        except (OSError, TimeoutError, ValueError) as err:
            raise MapError(f'--scheduler {scheduler}: cannot connect ({" ".join(str(err).split())})'
                           ) from None
        try:
            yield client
        finally:
            client.close()
        return
    workers = workers or len(os.sched_getaffinity(0))
    client = local_client(workers, processes)
    try:
        yield client
    finally:
        cluster = client.cluster
        client.close()
        cluster.close()


# ---------------------------------------------------------------------------------------- files --

def write_map(ds, path: str) -> str:
    """One NetCDF4 file (h5netcdf), zlib-compressed."""
    enc = {n: {'zlib': True, 'complevel': 4} for n in ds.data_vars}
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    ds.to_netcdf(path, engine='h5netcdf', encoding=enc)
    return path


def load_map(path: str):
    """A map written by :func:`write_map` (loaded into memory); MapError naming the file."""
    import xarray as xr
    if not os.path.isfile(path):
        raise MapError(f'--map {path}: no such file')
    try:
        with xr.open_dataset(path, engine='h5netcdf') as ds:
            ds = ds.load()
    except (OSError, ValueError) as err:
        raise MapError(f'--map {path}: not a capacity map NetCDF file '
                       f'({" ".join(str(err).split())})') from None
    missing = {'reachable', 'f_max'} - set(ds.data_vars)
    if missing or not all(a in ds.coords for a in AXES):
        raise MapError(f'--map {path}: not a capacity map (missing {sorted(missing) or "coordinates"})')
    ds['reachable'] = ds['reachable'].astype(bool)
    if 'collision_free' in ds:
        ds['collision_free'] = ds['collision_free'].astype(bool)
    return ds


# ----------------------------------------------------------------------------------------- CLI --

class _Parser(argparse.ArgumentParser):
    """Bad arguments: one line (no usage block), exit 2."""

    def error(self, message):
        self.exit(2, f'{self.prog}: error: {" ".join(message.split())} (see --help)\n')


_RANGE_OPTIONS = tuple(f'--{n}' for n in AXES) + ('--separation', '--base-yaw')


def _join_negative_ranges(argv: Sequence[str]) -> List[str]:
    """``--y -0.3:0.3:0.1`` as ``--y=-0.3:0.3:0.1`` (argparse takes a leading '-' for an option)."""
    out, k = [], 0
    while k < len(argv):
        a = argv[k]
        if a in _RANGE_OPTIONS and k + 1 < len(argv) and argv[k + 1][:1] == '-' \
                and argv[k + 1][1:2] in '0123456789.':
            out.append(f'{a}={argv[k + 1]}')
            k += 2
            continue
        out.append(a)
        k += 1
    return out


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog='capacity_map', description=__doc__.split('\n')[0])
    p.add_argument('--config', help='sim.yaml (default: <repo>/config/sim.yaml)')
    p.add_argument('--map-config', help='capacity_map.yaml (default: <repo>/config/capacity_map.yaml)')
    for name in AXES:
        p.add_argument(f'--{name}', metavar='MIN:MAX:STEP',
                       help=f'grid {name} ({AXIS_UNITS[name]}): min:max:step, v1,v2,... or one value')
    p.add_argument('--mass', type=float, help='object mass M (kg): contours, isosurface, paths, placement')
    p.add_argument('--strategy', action='append', choices=STRATEGIES + ('all',),
                   help='strategy to map (repeatable; default: the map config\'s; with --paths the '
                        'one whose region the paths stay in)')
    p.add_argument('--workers', type=int, default=0, help='LocalCluster workers (default: one per core)')
    p.add_argument('--processes', action='store_true',
                   help='LocalCluster of worker processes (default: worker threads of this process; '
                        'the kernels release the GIL, threads start at once and measured faster)')
    p.add_argument('--scheduler', help='address of an existing dask.distributed scheduler '
                                       '(tcp://host:port) instead of a LocalCluster')
    p.add_argument('--serial', action='store_true', help='no Dask: compute in this process')
    p.add_argument('--block-poses', type=int, help='most poses per Dask task')
    p.add_argument('--out', help='output folder (default: <repo>/results/capacity_map-<date-time>)')
    p.add_argument('--map', help='use this map file (NetCDF) instead of computing one: for --paths, '
                                 'or to redraw its figures (at --mass)')
    p.add_argument('--no-plots', action='store_true', help='write the map file only')
    p.add_argument('--no-collisions', action='store_true',
                   help='do not check the arms for collisions with each other (map config '
                        'collisions.check); the region, paths and placement then count every '
                        'reachable pose')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    p.add_argument('--paths', type=int, metavar='N', help='draw N random operator paths (scenario YAML)')
    p.add_argument('--margin', type=float, help='kg the strategy must carry above --mass along paths')
    p.add_argument('--seed', type=int, help='first seed of --paths')
    p.add_argument('--placement', action='store_true', help='base placement study')
    p.add_argument('--separation', metavar='MIN:MAX:STEP', help='placement: base separations (m)')
    p.add_argument('--base-yaw', metavar='MIN:MAX:STEP', help='placement: base yaws (rad, + toes in)')
    return p


def _strategies(args, default) -> Tuple[str, ...]:
    if not args.strategy:
        return check_strategies(default, 'map config strategies')
    if 'all' in args.strategy:
        return STRATEGIES
    return check_strategies(args.strategy)


def _load_cell(config_path: Optional[str]):
    from dual_arm_sim.config import load_config, default_config_path
    from capacity_bringup.capacity_check import _one_line
    from .map_cell import cell_from_config
    path = config_path or default_config_path()
    try:
        config = load_config(path)
        cell = cell_from_config(config)
    except (OSError, ValueError, TypeError, KeyError, yaml.YAMLError) as err:
        raise MapError(f'sim config {path}: {_one_line(err)}') from None
    return path, config, cell


def _file_text(path: str) -> str:
    try:
        with open(path, 'r', encoding='utf-8') as f:
            return f.read()
    except OSError:
        return ''


def _config_attrs(sim_path: str, config, map_config: dict) -> dict:
    return {'sim_config_path': os.path.abspath(sim_path),
            'sim_config_yaml': _file_text(sim_path),
            'object_path': os.path.abspath(config.object_path) if config.object_path else '',
            'object_yaml': _file_text(config.object_path) if config.object_path else '',
            'map_config_path': os.path.abspath(map_config['_path'])}


def _grid_overrides(args, names=AXES) -> Dict[str, np.ndarray]:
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


def _require_reachable(ds, grid: MapGrid, what: str = 'the grid'):
    if not bool(ds['reachable'].any()):
        raise MapError(f'{what} ({grid.describe()}) lies outside the arms\' reach: no pose of it '
                       'is reachable by both arms')


def run(args) -> int:
    """The command after argument parsing; MapError for bad input."""
    from dual_arm_sim.config import repo_root

    mcfg = load_map_config(args.map_config)
    mass = check_mass(args.mass if args.mass is not None else mcfg.get('mass', 12.0),
                      '--mass' if args.mass is not None else 'map config mass')
    block_poses = args.block_poses or int(mcfg.get('block_poses', 4000))
    if block_poses < 1:
        raise MapError(f'--block-poses {block_poses}: must be >= 1')
    if args.workers < 0:
        raise MapError(f'--workers {args.workers}: must be >= 0 (0: one per core)')
    if args.paths is not None and args.paths < 1:
        raise MapError(f'--paths {args.paths}: must be >= 1')
    sim_path, config, cell = _load_cell(args.config)
    out = args.out or os.path.join(repo_root(), 'results',
                                   'capacity_map-' + time.strftime('%Y%m%d-%H%M%S'))
    attrs = _config_attrs(sim_path, config, mcfg)
    progress = not args.no_progress

    if args.placement:
        from .placement import run_placement
        return run_placement(args, mcfg, cell, mass, out, attrs, block_poses, progress)

    if args.map:
        given = [f'--{n}' for n in AXES if getattr(args, n) is not None]
        if given:
            raise MapError(f'{given[0]}: not with --map (the grid is the map file\'s)')
        ds = load_map(args.map)
        if args.no_collisions:
            raise MapError('--no-collisions: not with --map (the map file says whether they were '
                           'checked)')
        if args.paths is None:          # the summary and the figures of an existing map
            print(format_summary(ds, mass))
            if not args.no_plots:
                from .map_plots import plot_map
                for f in plot_map(ds, mass, out, mcfg):
                    print(f'figure: {f}')
    else:
        grid = grid_from_config(mcfg.get('grid'), f'map config {mcfg["_path"]}: grid',
                                _grid_overrides(args))
        strategies = _strategies(args, mcfg.get('strategies', list(STRATEGIES)))
        if args.paths is not None:      # the paths need their strategy's mass only
            strategies = check_strategies(
                args.strategy or [mcfg.get('paths', {}).get('strategy', 'adaptive')])
        attrs['mass_requested'] = mass
        check_reach(cell, grid)
        ds = _compute(cell, grid, strategies, args, block_poses, progress, attrs, mcfg)
        _require_reachable(ds, grid)
        os.makedirs(out, exist_ok=True)
        path = write_map(ds, os.path.join(out, 'capacity_map.nc'))
        free = (f'{int(ds.collision_free.sum())} of them collision-free, ' if 'collision_free' in ds
                else 'collisions not checked, ')
        print(f'map: {path} ({grid.size} poses, {int(ds.reachable.sum())} reachable, {free}'
              f'{ds.attrs["compute_seconds"]:.1f} s, '
              f'{grid.size / max(ds.attrs["compute_seconds"], 1e-9):.0f} poses/s)')
        print(format_summary(ds, mass))
        if not args.no_plots:
            from .map_plots import plot_map
            for f in plot_map(ds, mass, out, mcfg):
                print(f'figure: {f}')
    if args.paths is not None:
        from .map_paths import run_paths
        return run_paths(args, mcfg, ds, mass, out)
    return 0


def _compute(cell, grid, strategies, args, block_poses, progress, attrs, mcfg):
    check, margin = collision_options(mcfg, args.no_collisions)
    kw = dict(progress=progress, block_poses=block_poses, collisions=check,
              collision_margin=margin)
    if args.serial:
        return compute_map(cell, grid, strategies, attrs=attrs, **kw)
    with open_client(args.workers, args.scheduler, processes=args.processes) as client:
        attrs = dict(attrs, dask_workers=len(client.scheduler_info()['workers']),
                     dask_scheduler=args.scheduler or 'LocalCluster')
        return compute_map(cell, grid, strategies, client=client, attrs=attrs, **kw)


def format_summary(ds, mass: float) -> str:
    """The pose counts (reachable; reachable and collision-free, when checked), then per
    strategy the carriable mass range over the usable poses (:func:`usable_poses`) and the
    fraction of them where ``mass`` is carried."""
    reach = ds['reachable'].values.astype(bool)
    use = usable_poses(ds)
    n_reach, n = int(reach.sum()), int(use.sum())
    checked = 'collision_free' in ds
    if checked:
        head = (f'{n_reach} of {reach.size} poses reachable, {n} of them collision-free '
                f'({n_reach - n} where the arms would touch)')
        where = 'reachable collision-free'
    else:
        head = (f'{n_reach} of {reach.size} poses reachable (collisions between the arms not '
                'checked)')
        where = 'reachable'
    lines = [head,
             f'{"strategy":<22}{"max [kg]":>10}{"median [kg]":>13}  where {mass:g} kg is carried']
    for name in ds.data_vars:
        if not name.startswith('mass_'):
            continue
        v = ds[name].values[use]
        frac = float(np.mean(v >= mass)) if n else 0.0
        top = f'{np.nanmax(v):>10.2f}{np.nanmedian(v):>13.2f}' if n else f'{"-":>10}{"-":>13}'
        line = f'{name[5:]:<22}{top}  {100 * frac:5.1f} % of the {n} {where} poses'
        if checked:
            vr = ds[name].values[reach]
            line += (f' ({100 * float(np.mean(vr >= mass)) if n_reach else 0.0:.1f} % of the '
                     f'{n_reach} reachable)')
        lines.append(line)
    return '\n'.join(lines)


def main(argv: Optional[List[str]] = None) -> int:
    """Bad input: one line on stderr, exit 2; Ctrl-C / SIGTERM: exit 0."""
    from node_runtime.signals import interrupt_on_sigterm

    interrupt_on_sigterm()
    os.environ.setdefault('MPLBACKEND', 'Agg')
    parser = _parser()
    try:
        try:
            args = parser.parse_args(_join_negative_ranges(sys.argv[1:] if argv is None else argv))
        except SystemExit as err:       # --help (0) or a bad argument (2, one line printed)
            return int(err.code or 0)
        try:
            return run(args)
        except MapError as err:
            print(f'capacity_map: error: {" ".join(str(err).split())}', file=sys.stderr)
            return 2
    except KeyboardInterrupt:
        print('capacity_map: interrupted', file=sys.stderr)
        return 0
    except BrokenPipeError:             # output piped into a reader that stopped (| head)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == '__main__':
    sys.exit(main())

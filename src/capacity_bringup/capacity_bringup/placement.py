"""Where to bolt the two bases: the workspace volume where M kg can be carried, per strategy, over a
grid of base separations and base yaws.

A placement keeps the bases' midpoint and the axis through them (from the sim config) and sets
their distance to the separation d; each base is then turned by the base yaw ψ toward the other
(ψ > 0 toes in). For every placement the capacity map of a fixed world-frame grid is computed (one
Dask job for all placements); a grid position (x, y, z) counts when the strategy carries M at
every yaw of the grid, and stands for one voxel dx dy dz of the (uniform) grid. The volume is the
count times the voxel.

Not checked: collisions between the arms or with the object (close bases score well until the
arms would touch), and the base yaw barely matters for a Panda: its first joint turns about the
base's vertical, so a base yaw is a joint-1 offset that changes only the posture target's pull and
joint 1's limits.
"""

from __future__ import annotations

import os
from typing import Sequence, Tuple

import numpy as np

from .capacity_map import (AXES, MapError, MapGrid, STRATEGIES, axis_from_yaml, check_strategies,
                           compute_maps, grid_from_config, open_client, parse_axis)

__all__ = ['placement_bases', 'placement_cells', 'voxel_volume', 'carried_volume',
           'placement_study', 'format_placement', 'run_placement']


def placement_bases(cell, separation: float, base_yaw: float) -> Tuple[np.ndarray, np.ndarray]:
    """Base positions (2, 3) m and yaws (2,) rad of one placement of a two-arm ``cell``."""
    pos = np.asarray(cell.base_pos, float)
    yaw0 = np.asarray(cell.base_yaw, float)
    if pos.shape[0] != 2:
        raise MapError(f'placement: needs a cell of two arms, got {pos.shape[0]}')
    if not separation > 0.0:
        raise MapError(f'--separation {separation}: must be > 0 m')
    mid = pos.mean(axis=0)
    axis = pos[0] - pos[1]
    norm = float(np.linalg.norm(axis))
    if norm == 0.0:
        raise MapError('placement: the two bases of the sim config coincide (no axis)')
    axis /= norm
    new_pos = np.stack((mid + 0.5 * separation * axis, mid - 0.5 * separation * axis))
    yaws = np.empty(2)
    for i, toward in ((0, -axis), (1, axis)):
        fwd = np.array([np.cos(yaw0[i]), np.sin(yaw0[i]), 0.0])
        side = np.sign(fwd[0] * toward[1] - fwd[1] * toward[0]) or 1.0     # turn toward the other
        yaws[i] = yaw0[i] + side * base_yaw
    return new_pos, yaws


def placement_cells(cell, separations: Sequence[float], base_yaws: Sequence[float]) -> list:
    """The cells of every placement, separation-major: ``cells[i * len(base_yaws) + j]``."""
    return [cell.with_bases(*placement_bases(cell, float(d), float(psi)))
            for d in separations for psi in base_yaws]


def voxel_volume(grid: MapGrid) -> float:
    """m^3 one grid position stands for (x, y, z uniform, at least two values each)."""
    out = 1.0
    for name in ('x', 'y', 'z'):
        c = getattr(grid, name)
        if c.size < 2:
            raise MapError(f'placement grid {name}: needs at least 2 values (a volume)')
        d = np.diff(c)
        if not np.allclose(d, d[0], rtol=1e-6, atol=1e-9):
            raise MapError(f'placement grid {name}: not uniform (steps {np.unique(d.round(9))})')
        out *= float(d[0])
    return out


def carried_volume(ds, strategy: str, mass: float, grid: MapGrid) -> float:
    """m^3: grid positions where ``strategy`` carries ``mass`` at every yaw, times the voxel."""
    m = np.nan_to_num(ds[f'mass_{strategy}'].values, nan=-np.inf)
    ok = (ds['reachable'].values & (m >= mass)).all(axis=3)
    return float(ok.sum()) * voxel_volume(grid)


def placement_study(cell, grid: MapGrid, separations, base_yaws, strategies, mass: float, *,
                    client=None, progress: bool = True, block_poses: int = 4000, attrs=None,
                    line_fn=None):
    """The study as an ``xarray.Dataset`` over (separation, base_yaw): ``volume_<strategy>`` and
    ``volume_reachable`` (m^3), the bases of every placement."""
    import xarray as xr

    strategies = check_strategies(list(strategies))
    separations = np.asarray(separations, float)
    base_yaws = np.asarray(base_yaws, float)
    voxel = voxel_volume(grid)
    cells = placement_cells(cell, separations, base_yaws)
    maps = compute_maps(cells, grid, strategies, client=client, progress=progress,
                        block_poses=block_poses, line_fn=line_fn)
    shape = (separations.size, base_yaws.size)
    data = {}
    for s in strategies:
        vol = np.array([carried_volume(ds, s, mass, grid) for ds in maps]).reshape(shape)
        data[f'volume_{s}'] = (('separation', 'base_yaw'), vol,
                               {'units': 'm3', 'long_name': f'volume of the grid where {s} carries '
                                                            f'{mass:g} kg at every yaw'})
    reach = np.array([float(ds['reachable'].values.all(axis=3).sum()) * voxel for ds in maps])
    data['volume_reachable'] = (('separation', 'base_yaw'), reach.reshape(shape),
                                {'units': 'm3', 'long_name': 'volume of the grid reachable by both '
                                                             'arms at every yaw'})
    data['base_position'] = (('separation', 'base_yaw', 'arm', 'xyz'),
                             np.array([c.base_pos for c in cells]).reshape(shape + (2, 3)),
                             {'units': 'm', 'long_name': 'base positions, world frame'})
    data['base_yaw_of_arm'] = (('separation', 'base_yaw', 'arm'),
                               np.array([c.base_yaw for c in cells]).reshape(shape + (2,)),
                               {'units': 'rad', 'long_name': 'base yaws about world z'})
    coords = {'separation': ('separation', separations,
                             {'units': 'm', 'long_name': 'distance between the two bases'}),
              'base_yaw': ('base_yaw', base_yaws,
                           {'units': 'rad', 'long_name': 'each base turned toward the other (+ toes in)'}),
              'arm': ('arm', np.array(cell.arms, dtype=str)),
              'xyz': ('xyz', np.array(['x', 'y', 'z']))}
    pl_attrs = {'title': 'base placement study (capacity_bringup.placement)', 'mass': float(mass),
                'mass_units': 'kg', 'strategies': ' '.join(strategies),
                'grid': grid.describe(), 'voxel_volume': voxel, 'voxel_volume_units': 'm3',
                'compute_seconds': float(maps[0].attrs['compute_seconds'])}
    pl_attrs.update(attrs or {})
    return xr.Dataset(data, coords=coords, attrs=pl_attrs)


def best_placement(pl, strategy: str) -> Tuple[float, float, float]:
    """(separation m, base yaw rad, volume m^3) of the largest volume for ``strategy``."""
    v = pl[f'volume_{strategy}'].values
    i, j = np.unravel_index(int(np.argmax(v)), v.shape)
    return float(pl.separation.values[i]), float(pl.base_yaw.values[j]), float(v[i, j])


def format_placement(pl) -> str:
    """The best placement per strategy, and the sim config's for comparison when on the grid."""
    lines = [f'placement study: {pl.separation.size} separations x {pl.base_yaw.size} base yaws, '
             f'grid {pl.attrs["grid"]}, {pl.attrs["mass"]:g} kg']
    for name in pl.data_vars:
        if not name.startswith('volume_') or name == 'volume_reachable':
            continue
        s = name[7:]
        d, psi, v = best_placement(pl, s)
        lines.append(f'best for {s}: separation {d:.3f} m, base yaw {psi:+.3f} rad: '
                     f'{v:.4f} m^3 ({1e3 * v:.1f} L) where {pl.attrs["mass"]:g} kg can be carried')
    return '\n'.join(lines)


def _axis(args_value, raw, name, where):
    if args_value is not None:
        return parse_axis(args_value, name)
    if raw is None:
        raise MapError(f'{where}.{name}: missing')
    return axis_from_yaml(raw, f'{where}.{name}')


def run_placement(args, mcfg, cell, mass, out, attrs, block_poses, progress) -> int:
    """``capacity_map --placement``: compute, write placement.nc and placement.png, print the best."""
    from .capacity_map import _grid_overrides
    from .map_plots import plot_placement

    cfg = mcfg.get('placement') or {}
    where = f'map config {mcfg["_path"]}: placement'
    unknown = set(cfg) - {'separation', 'base_yaw', 'strategies', 'grid'}
    if unknown:
        raise MapError(f'{where}: unknown key(s) {sorted(unknown)}')
    seps = _axis(args.separation, cfg.get('separation'), 'separation', where)
    yaws = _axis(args.base_yaw, cfg.get('base_yaw'), 'base_yaw', where)
    if np.any(seps <= 0):
        raise MapError(f'--separation: every separation must be > 0 m, got {seps.min():g}')
    grid = grid_from_config(cfg.get('grid'), f'{where}.grid', _grid_overrides(args, AXES))
    voxel_volume(grid)                                  # fail early on a grid without a volume
    if args.strategy:
        strategies = STRATEGIES if 'all' in args.strategy else check_strategies(args.strategy)
    else:
        strategies = check_strategies(cfg.get('strategies', ['constant', 'adaptive']),
                                      f'{where}.strategies')
    kw = dict(progress=progress, block_poses=block_poses, attrs=attrs)
    if args.serial:
        pl = placement_study(cell, grid, seps, yaws, strategies, mass, **kw)
    else:
        with open_client(args.workers, args.scheduler, processes=args.processes) as client:
            pl = placement_study(cell, grid, seps, yaws, strategies, mass, client=client, **kw)
    if not float(pl['volume_reachable'].max()) > 0.0:
        raise MapError(f'placement grid ({grid.describe()}) lies outside the arms\' reach at every '
                       'placement')
    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, 'placement.nc')
    pl.to_netcdf(path, engine='h5netcdf')
    print(f'placement: {path} ({pl.separation.size * pl.base_yaw.size} placements x {grid.size} '
          f'poses, {pl.attrs["compute_seconds"]:.1f} s)')
    print(format_placement(pl))
    if not args.no_plots:
        print(f'figure: {plot_placement(pl, os.path.join(out, "placement.png"))}')
    return 0

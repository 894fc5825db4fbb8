"""Where to bolt the two bases: the workspace volume where M kg can be carried, per strategy, over a
grid of base separations and base yaws.

A placement keeps the bases' midpoint and the axis through them (from the sim config) and sets
their distance to the separation d; each base is then turned by the base yaw ψ toward the other
(ψ > 0 toes in). For every placement the capacity map of a fixed world-frame grid is computed (one
Dask job for all placements); a grid position (x, y, z) counts when the strategy carries M at
every yaw of the grid at a pose that is reachable and where the arms do not touch each other
(:mod:`capacity_maps.map_collisions`; ``--no-collisions`` counts every reachable pose), and
stands for one voxel dx dy dz of the (uniform) grid. The volume is the count times the voxel; the
volume the study would give without the collision check is kept beside it
(``volume_<strategy>_ignoring_collisions``).

Not checked: the arms against the carried object. The base yaw barely matters for a Panda: its
first joint turns about the base's vertical, so a base yaw is a joint-1 offset that changes only
the posture target's pull and joint 1's limits.
"""

from __future__ import annotations

from typing import Sequence, Tuple

import numpy as np
import xarray as xr

from .engine import compute_maps
from .grid import STRATEGIES, MapError, MapGrid, check_strategies, usable_poses

__all__ = ['placement_bases', 'placement_cells', 'voxel_volume', 'carried_volume',
           'placement_study', 'placement_strategies', 'best_placement', 'format_placement']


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


def carried_volume(ds, strategy: str, mass: float, grid: MapGrid,
                   collisions: bool = True) -> float:
    """m^3: grid positions where ``strategy`` carries ``mass`` at every yaw, times the voxel;
    only at reachable, collision-free poses (:func:`capacity_maps.grid.usable_poses`) unless
    ``collisions`` is False (then at every reachable pose)."""
    m = np.nan_to_num(ds[f'mass_{strategy}'].values, nan=-np.inf)
    use = usable_poses(ds) if collisions else ds['reachable'].values.astype(bool)
    ok = (use & (m >= mass)).all(axis=3)
    return float(ok.sum()) * voxel_volume(grid)


def placement_study(cell, grid: MapGrid, separations, base_yaws, strategies, mass: float, *,
                    client=None, progress: bool = True, block_poses: int = 4000, attrs=None,
                    line_fn=None, collisions=True, collision_margin: float = 0.0):
    """The study as an ``xarray.Dataset`` over (separation, base_yaw): ``volume_<strategy>`` and
    ``volume_reachable`` (m^3), the bases of every placement; with ``collisions`` (see
    :func:`capacity_maps.engine.compute_map`) ``volume_<strategy>`` counts collision-free poses only,
    and ``volume_<strategy>_ignoring_collisions`` and ``volume_collision_free`` (reachable and
    collision-free at every yaw) are added."""

    strategies = check_strategies(list(strategies))
    separations = np.asarray(separations, float)
    base_yaws = np.asarray(base_yaws, float)
    voxel = voxel_volume(grid)
    cells = placement_cells(cell, separations, base_yaws)
    maps = compute_maps(cells, grid, strategies, client=client, progress=progress,
                        block_poses=block_poses, line_fn=line_fn, collisions=collisions,
                        collision_margin=collision_margin)
    checked = 'collision_free' in maps[0]
    shape = (separations.size, base_yaws.size)
    data = {}
    free = ' and collision-free' if checked else ''
    for s in strategies:
        vol = np.array([carried_volume(ds, s, mass, grid) for ds in maps]).reshape(shape)
        data[f'volume_{s}'] = (('separation', 'base_yaw'), vol,
                               {'units': 'm3', 'long_name': f'volume of the grid where {s} carries '
                                                            f'{mass:g} kg at every yaw (reachable'
                                                            f'{free} poses)'})
    reach = np.array([float(ds['reachable'].values.all(axis=3).sum()) * voxel for ds in maps])
    data['volume_reachable'] = (('separation', 'base_yaw'), reach.reshape(shape),
                                {'units': 'm3', 'long_name': 'volume of the grid reachable by both '
                                                             'arms at every yaw'})
    if checked:
        cf = np.array([float(usable_poses(ds).all(axis=3).sum()) * voxel for ds in maps])
        data['volume_collision_free'] = (
            ('separation', 'base_yaw'), cf.reshape(shape),
            {'units': 'm3', 'long_name': 'volume of the grid reachable by both arms without '
                                         'collisions between them at every yaw'})
        for s in strategies:
            vol = np.array([carried_volume(ds, s, mass, grid, collisions=False) for ds in maps])
            data[f'volume_{s}_ignoring_collisions'] = (
                ('separation', 'base_yaw'), vol.reshape(shape),
                {'units': 'm3', 'long_name': f'volume_{s} without the collision check (every '
                                             'reachable pose counts)'})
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
    pl_attrs = {'title': 'base placement study (capacity_maps.placement)', 'mass': float(mass),
                'mass_units': 'kg', 'strategies': ' '.join(strategies),
                'grid': grid.describe(), 'voxel_volume': voxel, 'voxel_volume_units': 'm3',
                'compute_seconds': float(maps[0].attrs['compute_seconds']),
                'collision_check': maps[0].attrs.get('collision_check', ''),
                'sim_separation': float(np.linalg.norm(np.subtract(*np.asarray(cell.base_pos,
                                                                                float)[:2]))),
                'sim_separation_units': 'm'}
    if checked:
        pl_attrs['collision_margin'] = float(maps[0].attrs['collision_margin'])
        pl_attrs['collision_seconds'] = float(maps[0].attrs['collision_seconds'])
    pl_attrs.update(attrs or {})
    return xr.Dataset(data, coords=coords, attrs=pl_attrs)


def best_placement(pl, strategy: str) -> Tuple[float, float, float]:
    """(separation m, base yaw rad, volume m^3) of the largest volume for ``strategy``."""
    v = pl[f'volume_{strategy}'].values
    i, j = np.unravel_index(int(np.argmax(v)), v.shape)
    return float(pl.separation.values[i]), float(pl.base_yaw.values[j]), float(v[i, j])


def placement_strategies(pl) -> list:
    """The strategies of a placement study (``volume_<strategy>``), in its order."""
    return [n[7:] for n in pl.data_vars if n.startswith('volume_') and n[7:] in STRATEGIES]


def format_placement(pl) -> str:
    """The best placement per strategy, and the sim config's (its separation, base yaw 0) when
    on the grid; with the collision check, each volume also as it would be without."""
    checked = 'volume_collision_free' in pl
    mass = pl.attrs['mass']
    lines = [f'placement study: {pl.separation.size} separations x {pl.base_yaw.size} base yaws, '
             f'grid {pl.attrs["grid"]}, {mass:g} kg, '
             + ('poses where the arms touch excluded' if checked
                else 'collisions between the arms not checked')]

    def vol(name, i, j):
        out = f'{1e3 * float(pl[name].values[i, j]):.1f} L'
        if checked and name != 'volume_collision_free':
            out += f' ({1e3 * float(pl[name + "_ignoring_collisions"].values[i, j]):.1f} L ' \
                   'without the collision check)'
        return out

    for s in placement_strategies(pl):
        d, psi, v = best_placement(pl, s)
        i, j = int(np.argmax(pl.separation.values == d)), int(np.argmax(pl.base_yaw.values == psi))
        lines.append(f'best for {s}: separation {d:.3f} m, base yaw {psi:+.3f} rad: '
                     f'{vol(f"volume_{s}", i, j)} where {mass:g} kg can be carried')
        if checked:
            dn, psin, vn = best_placement(pl, f'{s}_ignoring_collisions')
            lines.append(f'  without the collision check the best would be {dn:.3f} m, '
                         f'{psin:+.3f} rad: {1e3 * vn:.1f} L')
    sim = pl.attrs.get('sim_separation')
    if sim is not None:
        i = np.flatnonzero(np.isclose(pl.separation.values, sim, atol=1e-9))
        j = np.flatnonzero(np.isclose(pl.base_yaw.values, 0.0, atol=1e-12))
        if i.size and j.size:
            names = [f'volume_{s}' for s in placement_strategies(pl)] + \
                    (['volume_collision_free'] if checked else ['volume_reachable'])
            parts = ', '.join(f'{n[7:]} {vol(n, i[0], j[0])}' for n in names)
            lines.append(f'sim layout ({sim:.3f} m, base yaw 0): {parts}')
    return '\n'.join(lines)

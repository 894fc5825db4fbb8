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
import os
import sys
import time
from typing import List, Optional, Sequence, Tuple

import numpy as np
import yaml
from dual_arm_sim.config import ConfigError, default_config_path, load_config, repo_root
from node_runtime.signals import interrupt_on_sigterm

from .engine import compute_map, open_client
from .grid import (AXES, AXIS_UNITS, STRATEGIES, MapError, MapGrid, axis_from_yaml, check_mass, check_reach,
                   check_strategies, collision_options, grid_from_config, grid_overrides, load_map_config,
                   one_line, parse_axis, usable_poses)
from .map_cell import cell_from_config
from .map_io import load_map, write_map
from .map_paths import MapRegion, draw_paths, write_paths
from .map_plots import plot_map, plot_paths, plot_placement
from .placement import format_placement, placement_study, voxel_volume

__all__ = ['main', 'run', 'format_summary']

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
    path = config_path or default_config_path()
    try:
        config = load_config(path)
        cell = cell_from_config(config)
    except (OSError, ValueError, TypeError, KeyError, yaml.YAMLError) as err:
        raise MapError(f'sim config {path}: {one_line(err)}') from None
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



def _require_reachable(ds, grid: MapGrid, what: str = 'the grid'):
    if not bool(ds['reachable'].any()):
        raise MapError(f'{what} ({grid.describe()}) lies outside the arms\' reach: no pose of it '
                       'is reachable by both arms')


def run(args) -> int:
    """The command after argument parsing; MapError for bad input."""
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
                for f in plot_map(ds, mass, out, mcfg):
                    print(f'figure: {f}')
    else:
        grid = grid_from_config(mcfg.get('grid'), f'map config {mcfg["_path"]}: grid',
                                grid_overrides(args))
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
            for f in plot_map(ds, mass, out, mcfg):
                print(f'figure: {f}')
    if args.paths is not None:
        return run_paths(args, mcfg, ds, mass, out)
    return 0


def _axis(args_value, raw, name, where):
    if args_value is not None:
        return parse_axis(args_value, name)
    if raw is None:
        raise MapError(f'{where}.{name}: missing')
    return axis_from_yaml(raw, f'{where}.{name}')


def run_placement(args, mcfg, cell, mass, out, attrs, block_poses, progress) -> int:
    """``capacity_map --placement``: compute, write placement.nc and placement.png, print the best."""
    cfg = mcfg.get('placement') or {}
    where = f'map config {mcfg["_path"]}: placement'
    unknown = set(cfg) - {'separation', 'base_yaw', 'strategies', 'grid'}
    if unknown:
        raise MapError(f'{where}: unknown key(s) {sorted(unknown)}')
    seps = _axis(args.separation, cfg.get('separation'), 'separation', where)
    yaws = _axis(args.base_yaw, cfg.get('base_yaw'), 'base_yaw', where)
    if np.any(seps <= 0):
        raise MapError(f'--separation: every separation must be > 0 m, got {seps.min():g}')
    grid = grid_from_config(cfg.get('grid'), f'{where}.grid', grid_overrides(args, AXES))
    voxel_volume(grid)                                  # fail early on a grid without a volume
    if args.strategy:
        strategies = STRATEGIES if 'all' in args.strategy else check_strategies(args.strategy)
    else:
        strategies = check_strategies(cfg.get('strategies', ['constant', 'adaptive']),
                                      f'{where}.strategies')
    check, margin = collision_options(mcfg, args.no_collisions)
    kw = dict(progress=progress, block_poses=block_poses, attrs=attrs, collisions=check,
              collision_margin=margin)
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


def _path_options(args, mcfg) -> Tuple[str, float, dict, int]:
    cfg = dict(mcfg.get('paths') or {})
    unknown = set(cfg) - {'strategy', 'margin', 'poses', 'hold', 'move', 'first_hold', 'seed',
                          'max_draws'}
    if unknown:
        raise MapError(f'map config {mcfg["_path"]}: paths: unknown key(s) {sorted(unknown)}')
    strategy = (args.strategy or [cfg.get('strategy', 'adaptive')])[0]
    if strategy == 'all':
        raise MapError('--paths: give one --strategy (the region the paths stay in), not all')
    margin = float(args.margin if args.margin is not None else cfg.get('margin', 1.0))
    if not margin >= 0.0:
        raise MapError(f'--margin {margin}: must be >= 0 kg')
    kw = {'n_poses': int(cfg.get('poses', 3)), 'hold': float(cfg.get('hold', 1.0)),
          'move': float(cfg.get('move', 3.5)), 'first_hold': float(cfg.get('first_hold', 0.6)),
          'max_draws': int(cfg.get('max_draws', 2000))}
    seed = int(args.seed if args.seed is not None else cfg.get('seed', 0))
    return strategy, margin, kw, seed


def run_paths(args, mcfg, ds, mass: float, out: str) -> int:
    """``capacity_map --paths N``: draw, write, print one line per path."""
    strategy, margin, kw, seed = _path_options(args, mcfg)
    region = MapRegion(ds, strategy, mass, margin)
    paths = draw_paths(region, args.paths, seed, **kw)
    files = write_paths(paths, os.path.join(out, 'paths'))
    free = ('collision-free, ' if 'collision_free' in ds else 'collisions not checked, ')
    print(f'{len(files)} paths inside the region where {strategy} carries {mass:g} + {margin:g} kg '
          f'({free}{int(region.nodes.sum())} of {region.nodes.size} grid poses):')
    for p, f in zip(paths, files):
        poses = ' '.join(f'({q[0]:.3f},{q[1]:+.3f},{q[2]:.3f},{q[3]:+.2f})' for q in p.poses)
        print(f'  {f}  seed {p.seed}, {p.draws} draws: {poses}')
    if not args.no_plots:
        fig = plot_paths(ds, strategy, mass + margin, [p.poses for p in paths],
                         os.path.join(out, 'paths', 'paths.png'))
        print(f'figure: {fig}')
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
        except (MapError, ConfigError) as err:      # ConfigError: no configuration found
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


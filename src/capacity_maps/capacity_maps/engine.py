"""The Dask engine of a capacity map: the grid's blocks of lines as tasks on a ``distributed`` cluster (a
LocalCluster on 127.0.0.1 or any scheduler), or one after the other in this process; same blocks, same
values either way."""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
from typing import Callable, Dict, Iterator, List, Mapping, Optional, Sequence

import numpy as np

from .grid import STRATEGIES, MapError, MapGrid, check_strategies
from .map_cell import map_line
from .map_collisions import collision_free, load_arm_geometry
from .map_io import to_dataset, versions

__all__ = ['compute_map', 'compute_maps', 'local_client', 'open_client']

def _map_block(cell, positions: np.ndarray, yaws: np.ndarray, optimal: bool,
               line_fn: Callable, collisions=None) -> Dict[str, np.ndarray]:
    """One Dask task: ``line_fn`` along one block's walk, the result as plain arrays; with
    ``collisions`` = (ArmGeometry, margin m) also ``collision_free`` at the settled
    configurations, and ``_collision_seconds`` (this task's time in the check)."""
    res = line_fn(cell, positions, yaws, None, optimal=optimal)
    out = {}
    if collisions is not None:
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
    line_fn = line_fn or map_line
    blocks = grid.blocks(block_poses)
    poses = [grid.poses(idx) for idx in blocks]
    jobs = [(cell, pos, yaw) for cell in cells for pos, yaw in poses]
    t0 = time.perf_counter()
    geom = None
    if collisions is True:
        geom = load_arm_geometry()
    elif collisions is not None and collisions is not False:
        geom = collisions                  # an ArmGeometry
    if not collision_margin >= 0.0:
        raise MapError(f'collision margin {collision_margin}: must be >= 0 m')
    results = _run_tasks(client, jobs, optimal, line_fn, progress,
                         'capacity map' if len(cells) == 1 else f'capacity maps ({len(cells)})',
                         None if geom is None else (geom, float(collision_margin)))
    elapsed = time.perf_counter() - t0
    attrs = {'versions': versions(), **(attrs or {})}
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
        out.append(to_dataset(cell, grid, strategies, blocks, parts, elapsed, attrs))
    return out


def compute_map(cell, grid: MapGrid, strategies: Sequence[str] = STRATEGIES, *, client=None,
                optimal: bool = False, progress: bool = True, block_poses: int = 4000,
                line_fn: Optional[Callable] = None, attrs: Optional[Mapping] = None,
                collisions=True, collision_margin: float = 0.0):
    """The capacity map of ``cell`` over ``grid`` as an ``xarray.Dataset``.

    Parameters
    ----------
    cell : :class:`capacity_maps.map_cell.CellModel`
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


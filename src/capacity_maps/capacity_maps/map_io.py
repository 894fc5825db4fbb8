"""A capacity map as a file: the ``xarray.Dataset`` of a computed map (variables, units, descriptions,
provenance) and its NetCDF4 file (h5netcdf)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from typing import Dict

import numpy as np
import xarray as xr
from dual_arm_sim.config import repo_root

from .grid import AXES, AXIS_UNITS, MapError, MapGrid

__all__ = ['to_dataset', 'versions', 'write_map', 'load_map']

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


def versions() -> str:
    """The versions of Python, the numerical packages and the repository\'s git commit, as JSON."""
    import importlib.metadata as md
    out = {'python': sys.version.split()[0]}
    for pkg in ('numpy', 'numba', 'xarray', 'dask', 'distributed', 'h5netcdf', 'h5py', 'mujoco',
                'pin', 'scikit-image', 'matplotlib'):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            pass
    try:
        out['git'] = subprocess.run(['git', 'rev-parse', 'HEAD'], cwd=repo_root(), text=True,
                                    capture_output=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return json.dumps(out)


def to_dataset(cell, grid: MapGrid, strategies, blocks, parts, elapsed, attrs):
    """The map\'s Dataset from the tasks\' results ``parts`` (dicts of arrays, one per block of grid indices
    ``blocks``): every variable on the grid, NaN where unreachable, with its units and description."""

    shape = grid.shape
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
        'title': 'dual-arm capacity map (capacity_maps)',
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



def write_map(ds, path: str) -> str:
    """One NetCDF4 file (h5netcdf), zlib-compressed."""
    enc = {n: {'zlib': True, 'complevel': 4} for n in ds.data_vars}
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    ds.to_netcdf(path, engine='h5netcdf', encoding=enc)
    return path


def load_map(path: str):
    """A map written by :func:`write_map` (loaded into memory); MapError naming the file."""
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


"""Figures of a capacity map (:mod:`capacity_maps.cli`), headless (Agg).

* :func:`plot_slice`: heat maps of the carriable mass per strategy over (x, y) at one height and
  yaw, grey where the pose is unreachable, red crosses where the arms would touch (both left out
  of the colour map), the contour where the requested mass M is carried, the arm bases;
* :func:`plot_isosurface`: the 3D region where each strategy carries M (marching cubes of
  ``mass_<strategy> = M`` over x, y, z at one yaw, collision-free poses only);
* :func:`plot_placement`: the volume where M is carried over base separation and base yaw, per
  strategy, the best placement starred;
* :func:`plot_map`: the slices and the isosurface a map's configuration asks for.
"""

from __future__ import annotations

import os
from typing import List, Mapping, Optional, Sequence

import numpy as np
from matplotlib.figure import Figure

from .grid import usable_poses
from .placement import placement_strategies

__all__ = ['mass_strategies', 'nearest', 'plot_slice', 'plot_isosurface', 'plot_placement',
           'plot_paths', 'plot_map', 'region_mesh']

_CMAP = 'viridis'
_COLORS = ('tab:red', 'tab:blue', 'tab:green')


def mass_strategies(ds) -> List[str]:
    """The strategies of a map, in its order (variables ``mass_<strategy>``, not the vertical)."""
    return [n[5:] for n in ds.data_vars if n.startswith('mass_') and
            not n.startswith('mass_vertical_')]


def nearest(values: np.ndarray, v: float) -> int:
    """Index of the grid value nearest ``v``."""
    return int(np.argmin(np.abs(np.asarray(values) - v)))


def _masses(ds, strategy: str) -> np.ndarray:
    """``mass_<strategy>`` (kg), NaN where the pose is unreachable or the arms collide."""
    return np.where(usable_poses(ds), ds[f'mass_{strategy}'].values, np.nan)


def _bases(ds) -> np.ndarray:
    return np.asarray(ds.attrs.get('base_position', np.zeros(0)), float).reshape(-1, 3)


def plot_slice(ds, z: float, yaw: float, mass: float, path: str,
               strategies: Optional[Sequence[str]] = None) -> str:
    """Heat maps of ``mass_<strategy>`` (kg) over (x, y) at the grid's height nearest ``z`` and yaw
    nearest ``yaw``; the contour at ``mass``; one panel per strategy, one colour scale."""
    strategies = list(strategies or mass_strategies(ds))
    iz, iw = nearest(ds.z.values, z), nearest(ds.yaw.values, yaw)
    x, y = ds.x.values, ds.y.values
    layers = [_masses(ds, s)[:, :, iz, iw].T for s in strategies]     # (y, x)
    if 'collision_free' in ds:
        hit = (ds['reachable'].values & ~ds['collision_free'].values)[:, :, iz, iw].T
    else:
        hit = np.zeros(layers[0].shape, bool)
    hy, hx = np.nonzero(hit)
    finite = np.concatenate([v[np.isfinite(v)] for v in layers] + [np.zeros(0)])
    vmax = float(max(finite.max() if finite.size else 1.0, mass * 1.2))
    fig = Figure(figsize=(4.2 * len(strategies) + 1.2, 4.4), layout='constrained')
    axes = fig.subplots(1, len(strategies), squeeze=False)[0]
    import matplotlib
    cmap = matplotlib.colormaps[_CMAP].copy()
    cmap.set_bad('0.85')
    bases = _bases(ds)
    mesh = None
    for ax, s, v in zip(axes, strategies, layers):
        mesh = ax.pcolormesh(x, y, np.ma.masked_invalid(v), cmap=cmap, vmin=0.0, vmax=vmax,
                             shading='nearest')
        if x.size > 1 and y.size > 1 and np.nanmax(np.nan_to_num(v, nan=0.0)) >= mass:
            cs = ax.contour(x, y, np.nan_to_num(v, nan=0.0), levels=[mass], colors='w',
                            linewidths=1.6)
            ax.clabel(cs, fmt=f'{mass:g} kg', fontsize=8)
        reach = np.isfinite(v)
        frac = float(np.mean(v[reach] >= mass)) if reach.any() else 0.0
        if hx.size:
            ax.plot(x[hx], y[hy], 'x', color='tab:red', ms=4, mew=1.0, label='arms collide')
        ax.set_title(f'{s}: {mass:g} kg on {100 * frac:.0f} % of the usable slice', fontsize=9)
        if bases.size:
            ax.plot(bases[:, 0], bases[:, 1], 'k^', ms=8, label='bases')
        ax.set_xlabel('object x [m]')
        ax.set_aspect('equal')
    axes[0].set_ylabel('object y [m]')
    fig.suptitle(f'carriable mass at z = {ds.z.values[iz]:.3f} m, yaw = {ds.yaw.values[iw]:+.2f} rad '
                 '(grey: unreachable' + (', red x: the arms collide)' if 'collision_free' in ds
                                         else '; collisions not checked)'), fontsize=10)
    fig.colorbar(mesh, ax=list(axes), label='carriable mass [kg]', shrink=0.9)
    fig.savefig(path, dpi=110)
    return path


def region_mesh(volume: np.ndarray, coords: Sequence[np.ndarray], level: float):
    """Marching-cubes surface of ``volume >= level`` over the grid ``coords`` (x, y, z arrays):
    vertices (k, 3) in m, faces (f, 3). NaN and -inf count as ``level - 1``. The region is known
    only at the grid points, so the surface is clipped to the grid's box: the volume is padded with
    a below-level layer whose coordinates are those of the grid's outer layer, which puts every
    vertex of a crossing into the padding onto the grid's face (a closed cap there). Inside the box
    the surface is marching cubes' of the unpadded grid. None when no grid point reaches
    ``level``."""
    from skimage.measure import marching_cubes

    low = level - 1.0
    vol = np.nan_to_num(np.asarray(volume, float), nan=low, neginf=low, posinf=level + 1.0)
    if not np.any(vol >= level):
        return None
    vol = np.pad(vol, 1, constant_values=low)
    verts, faces, _, _ = marching_cubes(vol, level=level, allow_degenerate=False)
    out = np.empty(verts.shape, float)
    for d, c in enumerate(coords):
        c = np.asarray(c, float)
        padded = np.concatenate(([c[0]], c, [c[-1]]))
        out[:, d] = np.interp(verts[:, d], np.arange(padded.size), padded)
    return out, faces


def plot_isosurface(ds, mass: float, yaw: float, path: str,
                    strategies: Optional[Sequence[str]] = None) -> str:
    """3D view of the region where each strategy carries ``mass`` (kg), at the grid yaw nearest
    ``yaw``: the surface ``mass_<strategy> = mass`` over (x, y, z), the bases."""
    from matplotlib.colors import LightSource
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    strategies = list(strategies or mass_strategies(ds))
    iw = nearest(ds.yaw.values, yaw)
    coords = (ds.x.values, ds.y.values, ds.z.values)
    fig = Figure(figsize=(4.6 * len(strategies), 4.6), layout='constrained')
    bases = _bases(ds)
    cell = np.prod([np.diff(c).mean() if c.size > 1 else 0.0 for c in coords])
    for k, s in enumerate(strategies):
        ax = fig.add_subplot(1, len(strategies), k + 1, projection='3d')
        vol = _masses(ds, s)[:, :, :, iw]
        mesh = region_mesh(vol, coords, mass)
        n = int(np.sum(np.nan_to_num(vol, nan=-np.inf) >= mass))
        if mesh is not None:
            verts, faces = mesh
            ax.add_collection3d(Poly3DCollection(verts[faces], facecolors=_COLORS[k % len(_COLORS)],
                                                 shade=True, lightsource=LightSource(azdeg=225,
                                                                                     altdeg=45),
                                                 alpha=0.8, edgecolor='none'))
        else:
            ax.text2D(0.5, 0.5, f'{mass:g} kg nowhere', transform=ax.transAxes, ha='center')
        if bases.size:
            ax.scatter(bases[:, 0], bases[:, 1], bases[:, 2], c='k', marker='^', s=40)
        ax.set_xlim(min(coords[0][0], bases[:, 0].min() if bases.size else 9), coords[0][-1])
        ax.set_ylim(min(coords[1][0], bases[:, 1].min() if bases.size else 9),
                    max(coords[1][-1], bases[:, 1].max() if bases.size else -9))
        ax.set_zlim(min(coords[2][0], 0.0), max(coords[2][-1], coords[2][0] + 0.1))
        ax.set_xlabel('x [m]')
        ax.set_ylabel('y [m]')
        ax.set_zlabel('z [m]')
        ax.set_title(f'{s}: {mass:g} kg carried in {n * cell * 1e3:.1f} L of the grid', fontsize=9)
    fig.suptitle(f'where {mass:g} kg can be carried (yaw {ds.yaw.values[iw]:+.2f} rad)', fontsize=10)
    fig.savefig(path, dpi=110)
    return path


def plot_placement(pl, path: str) -> str:
    """The placement study (a Dataset with ``volume_<strategy>`` over (separation, base_yaw), m^3):
    one heat map per strategy and one of the reachable (collision-free, when checked) volume, the
    best placement starred (the first of equal ones in (separation, base_yaw) order)."""
    strategies = placement_strategies(pl) + (['collision_free'] if 'volume_collision_free' in pl
                                             else ['reachable'])
    sep, yaw = pl.separation.values, pl.base_yaw.values
    vmax = max(float(np.nanmax(pl[f'volume_{s}'].values)) for s in strategies) * 1e3 or 1.0
    fig = Figure(figsize=(4.2 * len(strategies) + 1.2, 4.0), layout='constrained')
    axes = fig.subplots(1, len(strategies), squeeze=False)[0]
    mesh = None
    for ax, s in zip(axes, strategies):
        v = pl[f'volume_{s}'].values * 1e3                 # L, (separation, base_yaw)
        mesh = ax.pcolormesh(sep, yaw, v.T, cmap=_CMAP, vmin=0.0, vmax=vmax, shading='nearest')
        i, j = np.unravel_index(int(np.nanargmax(v)), v.shape)
        ax.plot(sep[i], yaw[j], marker='*', color='w', mec='k', ms=16)
        what = {'reachable': 'reachable by both arms',
                'collision_free': 'reachable, arms apart'}.get(s, s)
        ax.set_title(f'{what}: best {v[i, j]:.1f} L at {sep[i]:.2f} m, {yaw[j]:+.2f} rad', fontsize=9)
        ax.set_xlabel('base separation [m]')
    axes[0].set_ylabel('base yaw, toed in [rad]')
    fig.suptitle(f'workspace volume where {pl.attrs.get("mass", "?")} kg can be carried', fontsize=10)
    fig.colorbar(mesh, ax=list(axes), label='volume [L]', shrink=0.9)
    fig.savefig(path, dpi=110)
    return path


def plot_paths(ds, strategy: str, level: float, paths: Sequence[np.ndarray], path: str) -> str:
    """The drawn operator paths (each (k, 4) poses x, y, z, yaw, joined by straight moves) in 3D,
    inside the surface ``mass_<strategy> = level`` (kg) at the grid yaw nearest the paths' median
    yaw (the region is 4D: at other yaws it differs)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    yaw = float(np.median(np.concatenate([p[:, 3] for p in paths]))) if paths else 0.0
    iw = nearest(ds.yaw.values, yaw)
    coords = (ds.x.values, ds.y.values, ds.z.values)
    fig = Figure(figsize=(6.0, 5.4), layout='constrained')
    ax = fig.add_subplot(1, 1, 1, projection='3d')
    mesh = region_mesh(_masses(ds, strategy)[:, :, :, iw], coords, level)
    if mesh is not None:
        verts, faces = mesh
        ax.add_collection3d(Poly3DCollection(verts[faces], facecolor='tab:blue', alpha=0.12,
                                             edgecolor='none'))
    for k, p in enumerate(paths):
        line, = ax.plot(p[:, 0], p[:, 1], p[:, 2], '-', lw=2, label=f'path {k}')
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], color=line.get_color(), s=18)
        ax.scatter(p[0, 0], p[0, 1], p[0, 2], color=line.get_color(), marker='s', s=40)
    bases = _bases(ds)
    if bases.size:
        ax.scatter(bases[:, 0], bases[:, 1], bases[:, 2], c='k', marker='^', s=40)
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_zlabel('z [m]')
    if paths:
        ax.legend(fontsize=7, loc='upper left')
    ax.set_title(f'operator paths inside {strategy} >= {level:g} kg (surface at yaw '
                 f'{ds.yaw.values[iw]:+.2f} rad; squares: starts)', fontsize=9)
    fig.savefig(path, dpi=110)
    return path


def plot_map(ds, mass: float, out_dir: str, map_config: Optional[Mapping] = None) -> List[str]:
    """The slices (``slices: {z: [...], yaw: [...]}`` of the map config, nearest grid values, each
    once) and the isosurface (``isosurface_yaw``) into ``out_dir``; the files written."""
    cfg = map_config or {}
    slices = cfg.get('slices') or {}
    zs = slices.get('z') or [float(np.median(ds.z.values))]
    yaws = slices.get('yaw') or [0.0]
    os.makedirs(out_dir, exist_ok=True)
    files, seen = [], set()
    for yaw in yaws:
        for z in zs:
            key = (nearest(ds.z.values, float(z)), nearest(ds.yaw.values, float(yaw)))
            if key in seen:
                continue
            seen.add(key)
            zv, wv = ds.z.values[key[0]], ds.yaw.values[key[1]]
            files.append(plot_slice(ds, zv, wv, mass,
                                    os.path.join(out_dir, f'slice_z{zv:.3f}_yaw{wv:+.2f}.png')))
    files.append(plot_isosurface(ds, mass, float(cfg.get('isosurface_yaw', 0.0)),
                                 os.path.join(out_dir, 'isosurface.png')))
    return files

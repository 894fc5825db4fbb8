"""Compiled (numba) rotation helpers, public: the simulation's kernels and the capacity map's kernel call them.

A kernel module that calls these puts this module among its ``KernelCache`` dependencies
(``capacity_core.kernel_cache``), so an edit here recompiles its callers.
"""

from __future__ import annotations

import math

from capacity_core.kernel_cache import KernelCache

# the cache rule of every kernel module (capacity_core.kernel_cache): keyed on this file
KERNEL_CACHE = KernelCache(__file__)
njit = KERNEL_CACHE.njit

__all__ = ['quat_rotvec', 'mat_quat', 'mat_rotvec']


@njit(cache=True)
def quat_rotvec(w, x, y, z):
    """Rotation vector (axis * angle, shortest way) of the unit quaternion (w, x, y, z)."""
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-15:
        return 2.0 * x, 2.0 * y, 2.0 * z
    k = 2.0 * math.atan2(s, w) / s
    return k * x, k * y, k * z


@njit(cache=True)
def mat_quat(r):
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        return 0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s
    if r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2.0
        return (r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s
    if r[1, 1] > r[2, 2]:
        s = math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2.0
        return (r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s
    s = math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2.0
    return (r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s


@njit(cache=True)
def mat_rotvec(r):
    """Rotation vector of a 3×3 rotation matrix (via its quaternion, Shepperd's method)."""
    w, x, y, z = mat_quat(r)
    return quat_rotvec(w, x, y, z)

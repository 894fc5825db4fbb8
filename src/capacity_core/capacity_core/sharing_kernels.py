"""The adaptive law (:mod:`capacity_core.sharing_law`) compiled: the same source, numba's execution of it (for the
capacity maps' many poses; ~40 us per evaluation against ~2 ms interpreted). The cache rule of every kernel module
applies (:mod:`capacity_core.kernel_cache`): the key covers ``sharing_law``, whose functions these are."""
from numba import types
from numba.extending import overload

from . import sharing_law
from .kernel_cache import KernelCache

KERNEL_CACHE = KernelCache(__file__, sharing_law)
njit = KERNEL_CACHE.njit

__all__ = ['arm_capacity', 'moment_aware_shares']

_f8 = types.float64
_ROWS = (_f8[:, ::1], _f8[:, :, ::1], _f8[:, ::1], _f8[:, ::1])


@overload(sharing_law.arm_capacity, jit_options={'cache': True, 'nogil': True})
def _arm_capacity_in_compiled_code(a, P, lo, hi, i, shares):
    """sharing_law's functions call each other: in compiled code, each the same function compiled."""
    return sharing_law.arm_capacity


@overload(sharing_law.arm_capacity_piece, jit_options={'cache': True, 'nogil': True})
def _arm_capacity_piece_in_compiled_code(a, P, lo, hi, i, shares):
    return sharing_law.arm_capacity_piece


@overload(sharing_law._same_piece, jit_options={'cache': True, 'nogil': True})
def _same_piece_in_compiled_code(c_lo, row_lo, c_hi, row_hi):
    return sharing_law._same_piece


@overload(sharing_law._root_on_piece, jit_options={'cache': True, 'nogil': True})
def _root_on_piece_in_compiled_code(a, P, lo_lam, hi_lam, c0, row0, c1, row1):
    return sharing_law._root_on_piece


arm_capacity = njit(_f8(*_ROWS, types.int64, _f8[::1]), cache=True, nogil=True)(sharing_law.arm_capacity)
moment_aware_shares = njit(_f8(*_ROWS, _f8, types.int64, _f8[::1], _f8[::1]), cache=True,
                           nogil=True)(sharing_law.moment_aware_shares)

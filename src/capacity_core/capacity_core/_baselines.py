"""Compiled (numba) kernels of the two baselines of Table I (internal).

Faithful to the paper's description of

- **Chiacchio et al. (1996)**: slack form ``[J^T; -J^T] f + s = [hi; -lo]``,
  ``s >= 0``; every basic solution with m of the 2n slacks at zero is obtained
  by inverting the 2n x 2n basis matrix: ``C(2n, m)`` inversions of 2n x 2n.
- **Sasaki et al.**: each of the ``C(n, m)`` sets of m joints held at a limit
  (an (n-m)-face set of the torque parallelotop) gives one m x m block
  ``J_I^T`` inverted once, then its ``2^m`` face origins are tested against the
  other joints' limits: ``C(n, m)`` inversions of m x m.

Inversions are counted as attempted (a structurally singular basis, e.g. both
limits of the same joint in Chiacchio's set, is still one attempted inversion),
so the counts equal Table I's formulas exactly.  Like the proposed method they
work in the rank-r reduced coordinates when J is rank deficient.
Imported lazily; numba cache as in :mod:`capacity_core._kernels`.
"""

import numpy as np

from . import _kernels
from ._kernels import (
    SINGLE_SIGNATURE,
    STATUS_BUFFER_FULL,
    STATUS_OK,
    _checked_limits,
    _INITIAL_CAPACITY,
    _add_vertex,
    _copy_matrix,
    _binom,
    _jacobi_svd,
    _lu_factor,
    _lu_solve,
    _next_combination,
    _origin_feasible,
)
from .kernel_cache import KernelCache

# the cache rule of every kernel module (capacity_core.kernel_cache): keyed on this file and _kernels.py
# (its helpers are compiled into these kernels)
KERNEL_CACHE = KernelCache(__file__, _kernels)
njit = KERNEL_CACHE.njit

__all__ = ["sasaki", "chiacchio"]



@njit(cache=True, nogil=True)
def _reduced(J, rank_tol):
    """Rank r and the reduced problem: Jr = S1 V1^T (r x n), U1 (m x r)."""
    m, n = J.shape
    U = np.empty((m, m))
    s = np.empty(m)
    V1 = np.empty((n, m))
    r = _jacobi_svd(J, rank_tol, U, s, V1)
    Jr = np.empty((r, n))
    for i in range(r):
        for j in range(n):
            Jr[i, j] = s[i] * V1[j, i]
    U1 = np.empty((m, r))
    for i in range(m):
        for j in range(r):
            U1[i, j] = U[i, j]
    return r, Jr, U1


@njit(cache=True, nogil=True)
def _lift(g, U1, f):
    m, r = U1.shape
    for i in range(m):
        acc = 0.0
        for j in range(r):
            acc += U1[i, j] * g[j]
        f[i] = acc


@njit(cache=True, nogil=True)
def _sasaki_impl(J, lo, hi, rank_tol, tol, dedup_tol, cap):
    """Sasaki et al.: for each of the C(n, m) sets of m joints held at a limit,
    invert the m x m block J_I^T once and test its 2^m face origins against the
    other joints' limits. Returns (vertices, n_inversions, n_checks, rank, status)."""
    m, n = J.shape
    r, Jr, U1 = _reduced(J, rank_tol)
    if r == 0:
        out = np.zeros((1, m))
        if _origin_feasible(lo, hi, tol):
            return out, 0, 0, r, STATUS_OK
        return np.empty((0, m)), 0, 0, r, STATUS_OK
    n_comb = _binom(n, r)
    npat = 1 << r
    out = np.empty((min(n_comb * npat, cap), m))
    count = 0
    n_inv = 0
    n_chk = 0
    idx = np.arange(r)
    A = np.empty((r, r))
    piv = np.empty(r, dtype=np.int64)
    rhs = np.empty(r)
    g = np.empty(r)
    f = np.empty(m)
    scale = 0.0
    for i in range(n):
        scale = max(scale, abs(lo[i]), abs(hi[i]))
    ftol = tol * (1.0 + scale)
    while True:
        for i in range(r):
            for j in range(r):
                A[i, j] = Jr[j, idx[i]]  # row i: column idx[i] of Jr, i.e. J_I^T
        n_inv += 1
        if _lu_factor(A, r, piv, 1e-12):
            for pat in range(npat):
                n_chk += 1
                for b in range(r):
                    rhs[b] = hi[idx[b]] if (pat >> b) & 1 else lo[idx[b]]
                _lu_solve(A, r, piv, rhs, g)
                feasible = True
                for j in range(n):
                    t = 0.0
                    for c in range(r):
                        t += Jr[c, j] * g[c]
                    if t < lo[j] - ftol or t > hi[j] + ftol:
                        feasible = False
                        break
                if feasible:
                    _lift(g, U1, f)
                    count, full = _add_vertex(out, count, f, dedup_tol)
                    if full:
                        return out[:0].copy(), n_inv, n_chk, r, STATUS_BUFFER_FULL
        if not _next_combination(idx, r, n):
            break
    return out[:count].copy(), n_inv, n_chk, r, STATUS_OK


@njit(cache=True, nogil=True)
def _chiacchio_impl(J, lo, hi, rank_tol, tol, dedup_tol, cap):
    """Chiacchio et al.: slack form [J^T; -J^T] f + s = [hi; -lo], s >= 0.

    Every basic solution with m of the 2n slacks set to zero is computed by
    inverting the 2n x 2n basis matrix [A | I_basic]: C(2n, m) inversions.
    Returns (vertices, n_inversions, n_checks, rank, status)."""
    m, n = J.shape
    r, Jr, U1 = _reduced(J, rank_tol)
    if r == 0:
        out = np.zeros((1, m))
        if _origin_feasible(lo, hi, tol):
            return out, 0, 0, r, STATUS_OK
        return np.empty((0, m)), 0, 0, r, STATUS_OK
    n2 = 2 * n
    n_comb = _binom(n2, r)
    out = np.empty((min(n_comb, cap), m))
    count = 0
    n_inv = 0
    n_chk = 0
    idx = np.arange(r)
    B = np.empty((n2, n2))
    piv = np.empty(n2, dtype=np.int64)
    b = np.empty(n2)
    x = np.empty(n2)
    g = np.empty(r)
    f = np.empty(m)
    zero = np.zeros(n2, dtype=np.bool_)
    scale = 0.0
    for i in range(n):
        b[i] = hi[i]
        b[n + i] = -lo[i]
        scale = max(scale, abs(lo[i]), abs(hi[i]))
    stol = tol * (1.0 + scale)
    while True:
        for i in range(n2):
            zero[i] = False
        for i in range(r):
            zero[idx[i]] = True
        for i in range(n2):
            for j in range(n2):
                B[i, j] = 0.0
        for i in range(n):
            for c in range(r):
                B[i, c] = Jr[c, i]
                B[n + i, c] = -Jr[c, i]
        col = r
        for i in range(n2):
            if not zero[i]:
                B[i, col] = 1.0
                col += 1
        n_inv += 1
        if _lu_factor(B, n2, piv, 1e-12):
            _lu_solve(B, n2, piv, b, x)
            n_chk += 1
            feasible = True
            for i in range(r, n2):
                if x[i] < -stol:
                    feasible = False
                    break
            if feasible:
                for c in range(r):
                    g[c] = x[c]
                _lift(g, U1, f)
                count, full = _add_vertex(out, count, f, dedup_tol)
                if full:
                    return out[:0].copy(), n_inv, n_chk, r, STATUS_BUFFER_FULL
        if not _next_combination(idx, r, n2):
            break
    return out[:count].copy(), n_inv, n_chk, r, STATUS_OK




@njit(SINGLE_SIGNATURE, cache=True, nogil=True)
def sasaki(J, tau_min, tau_max, tau_bias, rank_tol, tol, dedup_tol):
    """Sasaki baseline on validated inputs (see :func:`_kernels.vertex_search`)."""
    n = J.shape[1]
    lo = np.empty(n)
    hi = np.empty(n)
    status = _checked_limits(J, tau_min, tau_max, tau_bias, tol, lo, hi)
    if status != STATUS_OK:
        return np.empty((0, J.shape[0])), 0, 0, 0, status
    Jc = _copy_matrix(J)
    cap = _INITIAL_CAPACITY
    while True:
        V, n_inv, n_chk, r, status = _sasaki_impl(Jc, lo, hi, rank_tol, tol, dedup_tol, cap)
        if status != STATUS_BUFFER_FULL:
            return V, n_inv, n_chk, r, status
        cap *= 8


@njit(SINGLE_SIGNATURE, cache=True, nogil=True)
def chiacchio(J, tau_min, tau_max, tau_bias, rank_tol, tol, dedup_tol):
    """Chiacchio baseline on validated inputs (see :func:`_kernels.vertex_search`)."""
    n = J.shape[1]
    lo = np.empty(n)
    hi = np.empty(n)
    status = _checked_limits(J, tau_min, tau_max, tau_bias, tol, lo, hi)
    if status != STATUS_OK:
        return np.empty((0, J.shape[0])), 0, 0, 0, status
    Jc = _copy_matrix(J)
    cap = _INITIAL_CAPACITY
    while True:
        V, n_inv, n_chk, r, status = _chiacchio_impl(Jc, lo, hi, rank_tol, tol, dedup_tol, cap)
        if status != STATUS_BUFFER_FULL:
            return V, n_inv, n_chk, r, status
        cap *= 8

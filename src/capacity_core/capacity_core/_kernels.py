"""Compiled (numba) kernel of the paper's vertex search, and shared helpers.

This module and :mod:`capacity_core._baselines` are the only ones of
:mod:`capacity_core` that import numba; they are imported lazily, on the first polytope call (or
:func:`capacity_core.warmup`), so that ``import capacity_core`` and the m = 1 closed form stay light.

All kernels are compiled with ``cache=True`` under the rule of every kernel module
(:mod:`capacity_core.kernel_cache`): the machine code is stored in a directory keyed on the contents
of the kernel sources, under ``NUMBA_CACHE_DIR``, so an edited source is never run stale.  Every kernel has a single
explicit signature, so compilation happens once, at import of this module, and never
in a hot path.

Every kernel works in the *reduced* coordinates of the SVD of J (Algorithm 1
of the paper):

.. math:: J = U \\Sigma V^T, \\quad V = [V_1\\; V_2]

computed with a one-sided Jacobi SVD (accurate for small singular values and,
for these tiny matrices, ~10x cheaper than a LAPACK call through numba).
The numerical rank ``r`` is the number of singular values above
``rank_tol * sigma_max``; when ``r < m`` the kernels return the vertices of the
section of the force polytope by range(J) (see :mod:`capacity_core.polytope`).

Every single-polytope kernel returns ``(vertices, n_inversions, n_checks, rank,
status)``: the rank is always a rank (0 when the input was rejected) and the
``status`` one of the ``STATUS_*`` codes below, named here only; the outputs
other than ``status`` are meaningful only when it is :data:`STATUS_OK`.

Conventions: ``lo = tau_min - tau_bias`` and ``hi = tau_max - tau_bias`` are the
residual limits, so the polytope is ``{f : lo <= J^T f <= hi}``.
"""

import numpy as np
from numba import types

from .kernel_cache import KernelCache

# the cache rule of every kernel module (capacity_core.kernel_cache): keyed on this file's contents
KERNEL_CACHE = KernelCache(__file__)
njit = KERNEL_CACHE.njit

__all__ = [
    "STATUS_OK",
    "STATUS_J_NONFINITE",
    "STATUS_TAU_MIN_NONFINITE",
    "STATUS_TAU_MAX_NONFINITE",
    "STATUS_BIAS_NONFINITE",
    "STATUS_LIMITS_ORDER",
    "STATUS_DEGENERATE",
    "vertex_search",
    "vertex_search_batch",
    "thin_svd",
]

_f8_2d = types.float64[:, ::1]
_f8_1d = types.float64[::1]
_f8_3d = types.float64[:, :, ::1]
_i8_1d = types.int64[::1]
# inputs of the public kernels: any layout, read-only accepted (robot limits are read-only)
_f8_2d_any = types.Array(types.float64, 2, "A", readonly=True)
_f8_1d_any = types.Array(types.float64, 1, "A", readonly=True)

#: Status codes of the kernels, returned beside the rank (never in its place).
#: The input was valid and the vertices were found.
STATUS_OK = 0
#: J contains NaN or inf.
STATUS_J_NONFINITE = 1
#: tau_min contains NaN or inf.
STATUS_TAU_MIN_NONFINITE = 2
#: tau_max contains NaN or inf.
STATUS_TAU_MAX_NONFINITE = 3
#: tau_bias contains NaN or inf.
STATUS_BIAS_NONFINITE = 4
#: tau_min > tau_max for some joint.
STATUS_LIMITS_ORDER = 5
#: Some joint has (numerically) zero width, tau_min == tau_max: an equality
#: constraint, which makes every T with that joint free singular; the Python
#: layer eliminates such joints first (polytope._with_equalities).
STATUS_DEGENERATE = 6
#: Internal: the vertex buffer of ``cap`` rows is full; the caller reruns with a
#: larger one (never returned by the public kernels).
STATUS_BUFFER_FULL = 7
#: Which argument a non-finite status names.
NONFINITE_ARGUMENT = {
    STATUS_J_NONFINITE: "J",
    STATUS_TAU_MIN_NONFINITE: "tau_min",
    STATUS_TAU_MAX_NONFINITE: "tau_max",
    STATUS_BIAS_NONFINITE: "tau_bias",
}

_MAX_SWEEPS = 60


# ---------------------------------------------------------------------------
# small dense linear algebra
# ---------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def _jacobi_svd(J, rank_tol, U, s, V1):
    """One-sided Jacobi SVD of J (m x n): J = U diag(s) V1^T, s descending.

    Writes U (m x m), s (m,), V1 (n x m) in place; returns the numerical rank.
    The rotations act on the m columns of A = J^T (length n).
    """
    m, n = J.shape
    A = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            A[i, j] = J[j, i]
    Uw = np.zeros((m, m))
    for j in range(m):
        Uw[j, j] = 1.0
    for _sweep in range(_MAX_SWEEPS):
        rotated = False
        for p in range(m - 1):
            for q in range(p + 1, m):
                alpha = 0.0
                beta = 0.0
                gamma = 0.0
                for i in range(n):
                    ap = A[i, p]
                    aq = A[i, q]
                    alpha += ap * ap
                    beta += aq * aq
                    gamma += ap * aq
                if gamma == 0.0 or abs(gamma) <= 1e-15 * np.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                if zeta >= 0.0:
                    t = 1.0 / (zeta + np.sqrt(1.0 + zeta * zeta))
                else:
                    t = -1.0 / (-zeta + np.sqrt(1.0 + zeta * zeta))
                c = 1.0 / np.sqrt(1.0 + t * t)
                sn = c * t
                for i in range(n):
                    ap = A[i, p]
                    aq = A[i, q]
                    A[i, p] = c * ap - sn * aq
                    A[i, q] = sn * ap + c * aq
                for i in range(m):
                    up = Uw[i, p]
                    uq = Uw[i, q]
                    Uw[i, p] = c * up - sn * uq
                    Uw[i, q] = sn * up + c * uq
        if not rotated:
            break
    norms = np.empty(m)
    for j in range(m):
        acc = 0.0
        for i in range(n):
            acc += A[i, j] * A[i, j]
        norms[j] = np.sqrt(acc)
    order = np.argsort(-norms)
    for jj in range(m):
        j = order[jj]
        s[jj] = norms[j]
        for i in range(m):
            U[i, jj] = Uw[i, j]
        inv = 1.0 / norms[j] if norms[j] > 0.0 else 0.0
        for i in range(n):
            V1[i, jj] = A[i, j] * inv
    r = 0
    if m > 0 and s[0] > 0.0:
        thr = rank_tol * s[0]
        for j in range(m):
            if s[j] > thr:
                r += 1
    return r


@njit(cache=True, nogil=True)
def _complement(V1, r, Q):
    """Orthonormal basis of the complement of span(V1[:, :r]) in R^n.

    Householder QR of V1[:, :r]; writes the full orthogonal factor in Q (n x n):
    Q[:, :r] spans V1[:, :r] and Q[:, r:] is V_2 of the paper (Ker J).
    """
    n = V1.shape[0]
    R = np.empty((n, r))
    for i in range(n):
        for j in range(r):
            R[i, j] = V1[i, j]
    vs = np.zeros((r, n))
    betas = np.zeros(r)
    for j in range(r):
        nrm = 0.0
        for i in range(j, n):
            nrm += R[i, j] * R[i, j]
        nrm = np.sqrt(nrm)
        if nrm == 0.0:
            continue
        alpha = -nrm if R[j, j] >= 0.0 else nrm
        vnorm2 = 0.0
        for i in range(j, n):
            v = R[i, j] - alpha if i == j else R[i, j]
            vs[j, i] = v
            vnorm2 += v * v
        if vnorm2 == 0.0:
            continue
        betas[j] = 2.0 / vnorm2
        for c in range(j, r):
            dot = 0.0
            for i in range(j, n):
                dot += vs[j, i] * R[i, c]
            dot *= betas[j]
            for i in range(j, n):
                R[i, c] -= dot * vs[j, i]
    # Q = H_0 H_1 ... H_{r-1} I
    for i in range(n):
        for j in range(n):
            Q[i, j] = 1.0 if i == j else 0.0
    for j in range(r - 1, -1, -1):
        if betas[j] == 0.0:
            continue
        for c in range(n):
            dot = 0.0
            for i in range(j, n):
                dot += vs[j, i] * Q[i, c]
            dot *= betas[j]
            for i in range(j, n):
                Q[i, c] -= dot * vs[j, i]


@njit(cache=True, nogil=True)
def _lu_factor(A, k, piv, sing_tol):
    """In-place LU with partial pivoting of A[:k, :k]; False if singular."""
    amax = 0.0
    for i in range(k):
        for j in range(k):
            a = abs(A[i, j])
            if a > amax:
                amax = a
    if amax == 0.0:
        return False
    thr = sing_tol * amax
    for c in range(k):
        p = c
        best = abs(A[c, c])
        for i in range(c + 1, k):
            a = abs(A[i, c])
            if a > best:
                best = a
                p = i
        if best <= thr:
            return False
        piv[c] = p
        if p != c:
            for j in range(k):
                tmp = A[c, j]
                A[c, j] = A[p, j]
                A[p, j] = tmp
        inv = 1.0 / A[c, c]
        for i in range(c + 1, k):
            A[i, c] *= inv
            factor = A[i, c]
            if factor != 0.0:
                for j in range(c + 1, k):
                    A[i, j] -= factor * A[c, j]
    return True


@njit(cache=True, nogil=True)
def _lu_solve(LU, k, piv, b, x):
    """Solve with the factors of :func:`_lu_factor`; b is not modified."""
    for i in range(k):
        x[i] = b[i]
    for c in range(k):
        p = piv[c]
        if p != c:
            tmp = x[c]
            x[c] = x[p]
            x[p] = tmp
    for i in range(k):
        acc = x[i]
        for j in range(i):
            acc -= LU[i, j] * x[j]
        x[i] = acc
    for i in range(k - 1, -1, -1):
        acc = x[i]
        for j in range(i + 1, k):
            acc -= LU[i, j] * x[j]
        x[i] = acc / LU[i, i]


@njit(cache=True, nogil=True)
def _binom(n, k):
    if k < 0 or k > n:
        return 0
    res = 1
    for i in range(1, k + 1):
        res = res * (n - k + i) // i
    return res


@njit(cache=True, nogil=True)
def _next_combination(idx, r, n):
    """Advance idx (sorted r-subset of range(n)) lexicographically; False at end."""
    i = r - 1
    while i >= 0 and idx[i] == n - r + i:
        i -= 1
    if i < 0:
        return False
    idx[i] += 1
    for j in range(i + 1, r):
        idx[j] = idx[j - 1] + 1
    return True


@njit(cache=True, nogil=True)
def _add_vertex(out, count, f, dedup_tol):
    """Append f to out[:count] unless an equal vertex is there.

    Returns (the new count, False), or (count, True) if f is new but ``out`` is
    full (the caller then reruns with a larger buffer).
    """
    m = f.shape[0]
    fmax = 0.0
    for j in range(m):
        a = abs(f[j])
        if a > fmax:
            fmax = a
    tol = dedup_tol * (1.0 + fmax)
    for v in range(count):
        same = True
        for j in range(m):
            if abs(out[v, j] - f[j]) > tol:
                same = False
                break
        if same:
            return count, False
    if count == out.shape[0]:
        return count, True
    for j in range(m):
        out[count, j] = f[j]
    return count + 1, False


#: initial vertex buffer rows; a kernel that fills it reruns with 8x more (no
#: array is ever re-bound inside the hot loops: that costs numba refcount traffic)
_INITIAL_CAPACITY = 256


@njit(cache=True, nogil=True)
def _origin_feasible(lo, hi, tol):
    n = lo.shape[0]
    for i in range(n):
        sc = tol * (1.0 + max(abs(lo[i]), abs(hi[i])))
        if lo[i] > sc or hi[i] < -sc:
            return False
    return True


@njit(cache=True, nogil=True)
def _degenerate(lo, hi, tol):
    """True if some joint's residual limits have (numerically) zero width."""
    for i in range(lo.shape[0]):
        if hi[i] - lo[i] <= tol * (1.0 + max(abs(lo[i]), abs(hi[i]))):
            return True
    return False


@njit(cache=True, nogil=True)
def _copy_matrix(J):
    """Mutable C-contiguous copy: every kernel body sees one array type (one compile)."""
    m, n = J.shape
    out = np.empty((m, n))
    for i in range(m):
        for j in range(n):
            out[i, j] = J[i, j]
    return out


@njit(cache=True, nogil=True)
def _residual(J, tau_min, tau_max, tau_bias, lo, hi):
    """Check finiteness/order of the inputs and fill lo, hi; STATUS_OK or the first problem's status."""
    m, n = J.shape
    for i in range(m):
        for j in range(n):
            if not np.isfinite(J[i, j]):
                return STATUS_J_NONFINITE
    for i in range(n):
        if not np.isfinite(tau_min[i]):
            return STATUS_TAU_MIN_NONFINITE
        if not np.isfinite(tau_max[i]):
            return STATUS_TAU_MAX_NONFINITE
        if not np.isfinite(tau_bias[i]):
            return STATUS_BIAS_NONFINITE
        if tau_min[i] > tau_max[i]:
            return STATUS_LIMITS_ORDER
        lo[i] = tau_min[i] - tau_bias[i]
        hi[i] = tau_max[i] - tau_bias[i]
    return STATUS_OK


#: (vertices, n_inversions, n_checks, rank, status) of J, tau_min, tau_max, tau_bias, rank_tol, tol, dedup_tol
SINGLE_SIGNATURE = types.Tuple((_f8_2d, types.int64, types.int64, types.int64, types.int64))(
    _f8_2d_any, _f8_1d_any, _f8_1d_any, _f8_1d_any, types.float64, types.float64, types.float64
)


# ---------------------------------------------------------------------------
# the paper's vertex search (Algorithm 1)
# ---------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def _vertex_search_impl(J, lo, hi, rank_tol, tol, dedup_tol, cap):
    """The vertices of the force polytope ``{f : lo <= J^T f <= hi}`` by the paper's vertex search.

    Inputs: ``J`` (m x n) the Jacobian, ``lo``/``hi`` (n) the residual joint-torque limits (already checked:
    finite, ``lo <= hi``), ``rank_tol`` the SVD's relative rank threshold, ``tol`` the tolerance of the box and
    ``[0, 1]`` tests, ``dedup_tol`` the distance under which two vertices are one, ``cap`` the size of the
    vertex buffer. Returns ``(vertices (count x m), n_inversions, n_checks, rank, status)``: ``n_inversions``
    the LU factorisations made, ``n_checks`` the face origins tested; ``status`` is STATUS_OK, or
    STATUS_BUFFER_FULL (no vertices) when more than ``cap`` were found (:func:`_vertex_search_core` reruns
    with a larger buffer).

    A torque is written ``tau = lo + sum_j alpha_j d_j e_j`` with ``d = hi - lo`` and ``alpha`` in
    ``[0, 1]^n``; it is produced by a force iff it lies in range(J^T), i.e. ``V2^T tau = 0`` with ``V2`` a
    basis of Ker J. The steps:

    1. SVD ``J = U S V1^T`` (one-sided Jacobi), rank ``r``; ``V2`` (the ``k = n - r`` columns of ``Q``) its
       complement. Rank 0: the polytope is the origin if ``lo <= 0 <= hi``, else empty.
    2. Precompute ``W[p] = d_p V2[p, :]`` (joint p's face vector on Ker J), ``V2^T lo``, and
       ``Pd = (U S^-1 V1^T) diag(d)``, so that a vertex is ``f = P lo + sum_j alpha_j Pd[:, j]``.
    3. For every combination of ``r`` *fixed* joints (the others are the ``k`` *free* ones), and each of the
       ``2^r`` face origins ``tau_o`` (every fixed joint at its lower or upper limit, built incrementally by
       pattern bits): keep the origin only if ``V2^T tau_o`` lies in the bounding box of ``T alpha`` over
       ``[0, 1]^k`` (``T = -V2^T [d_j e_j]`` over the free joints; the paper's bounds condition), rows
       tested move-to-front so a hopeless combination is dropped early.
    4. For a combination with an origin left: LU-factor ``T`` once (an inversion; singular: skipped), and per
       surviving origin solve ``T alpha = V2^T tau_o``; an ``alpha`` inside ``[0, 1]^k`` (within ``tol``)
       gives the vertex ``f``, added unless within ``dedup_tol`` of one already found.
    """
    m, n = J.shape
    U = np.empty((m, m))
    s = np.empty(m)
    V1 = np.empty((n, m))
    r = _jacobi_svd(J, rank_tol, U, s, V1)
    if r == 0:
        out = np.zeros((1, m))
        if _origin_feasible(lo, hi, tol):
            return out, 0, 0, r, STATUS_OK
        return np.empty((0, m)), 0, 0, r, STATUS_OK
    k = n - r
    Q = np.empty((n, n))
    _complement(V1, r, Q)
    d = np.empty(n)
    dmax = 0.0
    for i in range(n):
        d[i] = hi[i] - lo[i]
        if abs(d[i]) > dmax:
            dmax = abs(d[i])
    box_tol = tol * (1.0 + dmax)
    # W[p, :] = d_p V2[p, :]  (projection of the face vector tau_p on Ker J)
    W = np.empty((n, k))
    base = np.zeros(k)  # V2^T lo
    for p in range(n):
        for c in range(k):
            v2 = Q[p, r + c]
            W[p, c] = d[p] * v2
            base[c] += v2 * lo[p]
    # pseudo-inverse of J^T restricted to rank r: P = U1 S1^-1 V1^T (m x n);
    # f = P tau = P lo + sum_j alpha_j Pd[:, j] with Pd[:, j] = d_j P[:, j]
    Pd = np.empty((m, n))
    fbase = np.zeros(m)
    for i in range(m):
        for j in range(n):
            acc = 0.0
            for c in range(r):
                acc += U[i, c] * V1[j, c] / s[c]
            Pd[i, j] = acc * d[j]
            fbase[i] += acc * lo[j]
    n_comb = _binom(n, r)
    npat = 1 << r
    # pattern pat = (pat without its lowest set bit) + (that bit): incremental sums
    lowbit = np.zeros(npat, dtype=np.int64)
    for pat in range(1, npat):
        b = 0
        while not ((pat >> b) & 1):
            b += 1
        lowbit[pat] = b
    out = np.empty((min(n_comb * npat, cap), m))
    count = 0
    n_inv = 0
    n_chk = 0
    idx = np.arange(r)
    free = np.empty(k, dtype=np.int64)
    T = np.empty((k, k))
    piv = np.empty(k, dtype=np.int64)
    tlb = np.empty(k)
    tub = np.empty(k)
    proj = np.empty((npat, k))
    ok = np.empty(npat, dtype=np.bool_)
    alpha = np.empty(k)
    y = np.empty(k)
    f = np.empty(m)
    # row sums of the positive / negative parts of -W over all joints: the
    # bounding box of T alpha over a face set is these minus the fixed joints'
    Wpos = np.empty((n, k))
    Wneg = np.empty((n, k))
    totpos = np.zeros(k)
    totneg = np.zeros(k)
    for p in range(n):
        for c in range(k):
            wp = max(W[p, c], 0.0)
            wn = max(-W[p, c], 0.0)
            Wpos[p, c] = wp
            Wneg[p, c] = wn
            totpos[c] += wp
            totneg[c] += wn
    Wf = np.empty((max(r, 1), k))
    first_row = 0
    while True:
        # bounding box of T alpha, T = V2^T [-tau_{free_0} ... -tau_{free_k-1}]
        # (Eq. bounds_condition): t_ub = sum of positive entries of a row of T
        # = sum over free joints of max(-W, 0); t_lb likewise
        for row in range(k):
            ub = totneg[row]
            lb = totpos[row]
            for b in range(r):
                p = idx[b]
                ub -= Wneg[p, row]
                lb -= Wpos[p, row]
                Wf[b, row] = W[p, row]
            tlb[row] = -lb - box_tol
            tub[row] = ub + box_tol
        # the 2^r face origins tau_o: V2^T tau_o = base + sum_{bits} W[fixed],
        # built incrementally (pattern = pattern without its lowest bit + that
        # joint); rows outer so that a combination is dropped as soon as one
        # row excludes all its face origins
        n_chk += npat
        any_ok = True
        if k == 0:
            for pat in range(npat):
                ok[pat] = True
        # rows are visited starting with the one that rejected the previous
        # face set (a cheap move-to-front heuristic: the order does not change
        # the result, only how early a hopeless face set is dropped)
        row = first_row
        for rr in range(k):
            lbr = tlb[row]
            ubr = tub[row]
            acc = base[row]
            proj[0, row] = acc
            v = (acc >= lbr) & (acc <= ubr)
            if rr == 0:
                ok[0] = v
            else:
                ok[0] &= v
            alive = ok[0]
            for pat in range(1, npat):
                acc = proj[pat & (pat - 1), row] + Wf[lowbit[pat], row]
                proj[pat, row] = acc
                v = (acc >= lbr) & (acc <= ubr)
                if rr == 0:
                    ok[pat] = v
                else:
                    ok[pat] &= v
                alive |= ok[pat]
            if not alive:
                any_ok = False
                first_row = row
                break
            row += 1
            if row == k:
                row = 0
        if any_ok:
            # free (face) joints = complement of the fixed set idx (both sorted)
            c = 0
            j = 0
            for i in range(n):
                if j < r and idx[j] == i:
                    j += 1
                else:
                    free[c] = i
                    c += 1
        if any_ok and k > 0:
            for row in range(k):
                for col in range(k):
                    T[row, col] = -W[free[col], row]
        if any_ok:
            if k > 0:
                n_inv += 1
            if k == 0 or _lu_factor(T, k, piv, 1e-12):
                for pat in range(npat):
                    if not ok[pat]:
                        continue
                    # alpha_2 = T^-1 V2^T tau_o: LU forward substitution, then back
                    # substitution that stops at the first alpha outside [0, 1]
                    for i in range(k):
                        y[i] = proj[pat, i]
                    for c in range(k):
                        p = piv[c]
                        if p != c:
                            tmp = y[c]
                            y[c] = y[p]
                            y[p] = tmp
                    for i in range(k):
                        acc = y[i]
                        for j in range(i):
                            acc -= T[i, j] * y[j]
                        y[i] = acc
                    inside = True
                    for i in range(k - 1, -1, -1):
                        acc = y[i]
                        for j in range(i + 1, k):
                            acc -= T[i, j] * alpha[j]
                        a = acc / T[i, i]
                        if a < -tol or a > 1.0 + tol:
                            inside = False
                            break
                        alpha[i] = a
                    if not inside:
                        continue
                    for c in range(k):
                        alpha[c] = min(max(alpha[c], 0.0), 1.0)
                    for i in range(m):
                        acc = fbase[i]
                        for b in range(r):
                            if (pat >> b) & 1:
                                acc += Pd[i, idx[b]]
                        for cc in range(k):
                            acc += alpha[cc] * Pd[i, free[cc]]
                        f[i] = acc
                    count, full = _add_vertex(out, count, f, dedup_tol)
                    if full:
                        return out[:0].copy(), n_inv, n_chk, r, STATUS_BUFFER_FULL
        if r == n or not _next_combination(idx, r, n):
            break
    return out[:count].copy(), n_inv, n_chk, r, STATUS_OK


@njit(cache=True, nogil=True)
def _vertex_search_core(J, lo, hi, rank_tol, tol, dedup_tol):
    """The search, rerun with an 8x larger vertex buffer while it is full; status STATUS_OK."""
    cap = _INITIAL_CAPACITY
    while True:
        V, n_inv, n_chk, r, status = _vertex_search_impl(J, lo, hi, rank_tol, tol, dedup_tol, cap)
        if status != STATUS_BUFFER_FULL:
            return V, n_inv, n_chk, r, status
        cap *= 8


@njit(cache=True, nogil=True)
def _checked_limits(J, tau_min, tau_max, tau_bias, tol, lo, hi):
    """STATUS_OK with the residual limits in lo, hi; else the status that rejects the input."""
    status = _residual(J, tau_min, tau_max, tau_bias, lo, hi)
    if status == STATUS_OK and _degenerate(lo, hi, tol):
        return STATUS_DEGENERATE
    return status


def _vertex_search_checked(J, tau_min, tau_max, tau_bias, rank_tol, tol, dedup_tol):
    """Paper's Algorithm 1 on validated inputs.

    Returns (vertices (k, m), n_inversions, n_checks, rank, status); when
    ``status`` is not STATUS_OK the input was rejected: no vertices, rank 0.
    """
    n = J.shape[1]
    lo = np.empty(n)
    hi = np.empty(n)
    status = _checked_limits(J, tau_min, tau_max, tau_bias, tol, lo, hi)
    if status != STATUS_OK:
        return np.empty((0, J.shape[0])), 0, 0, 0, status
    return _vertex_search_core(_copy_matrix(J), lo, hi, rank_tol, tol, dedup_tol)


vertex_search = njit(SINGLE_SIGNATURE, cache=True, nogil=True)(_vertex_search_checked)


@njit(
    types.Tuple((_f8_2d, _i8_1d, _i8_1d, _i8_1d, _i8_1d, _i8_1d))(
        types.Array(types.float64, 3, "C", readonly=True),
        types.Array(types.float64, 2, "C", readonly=True),
        types.Array(types.float64, 2, "C", readonly=True),
        types.float64,
        types.float64,
        types.float64,
    ),
    cache=True,
    nogil=True,
)
def vertex_search_batch(Js, lo, hi, rank_tol, tol, dedup_tol):
    """Algorithm 1 over a stack of residual limits ``lo``, ``hi`` (finite and ordered: checked by the caller).

    Returns (vertices, offsets (N+1), n_inv, n_chk, rank, status), one entry per
    configuration; status STATUS_DEGENERATE marks one the Python layer redoes.
    """
    N, m, n = Js.shape
    cap = max(16, N * 16)
    out = np.empty((cap, m))
    offsets = np.zeros(N + 1, dtype=np.int64)
    n_inv = np.zeros(N, dtype=np.int64)
    n_chk = np.zeros(N, dtype=np.int64)
    rank = np.zeros(N, dtype=np.int64)
    status = np.zeros(N, dtype=np.int64)
    lot = np.empty(n)
    hit = np.empty(n)
    total = 0
    for t in range(N):
        Jt = _copy_matrix(Js[t])
        for j in range(n):
            lot[j] = lo[t, j]
            hit[j] = hi[t, j]
        if _degenerate(lot, hit, tol):  # redone by the Python layer
            v, a, b, r, st = np.empty((0, m)), 0, 0, 0, STATUS_DEGENERATE
        else:
            v, a, b, r, st = _vertex_search_core(Jt, lot, hit, rank_tol, tol, dedup_tol)
        kv = v.shape[0]
        if total + kv > cap:
            newcap = max(2 * cap, total + kv)
            grown = np.empty((newcap, m))
            grown[:total] = out[:total]
            out = grown
            cap = newcap
        out[total:total + kv] = v
        total += kv
        offsets[t + 1] = total
        n_inv[t] = a
        n_chk[t] = b
        rank[t] = r
        status[t] = st
    return out[:total].copy(), offsets, n_inv, n_chk, rank, status


@njit(
    types.Tuple((_f8_2d, _f8_1d, _f8_2d, types.int64))(_f8_2d, types.float64),
    cache=True,
    nogil=True,
)
def thin_svd(J, rank_tol):
    """J = U diag(s) V1^T (U m x m, s (m,), V1 n x m) and the rank (for tests)."""
    m, n = J.shape
    U = np.empty((m, m))
    s = np.empty(m)
    V1 = np.empty((n, m))
    r = _jacobi_svd(J, rank_tol, U, s, V1)
    return U, s, V1, r

"""The adaptive law, written once: the paper's shares with each arm's capacity taken at the balancing hand moments
the shares themselves command (a fixed point).

Plain Python over numpy arrays, in the subset numba compiles: the load-sharing node runs it as it is (~1.5-2.5 ms
per 40 Hz tick, and no numba import: ~1.6 s of CPU at every node start), the capacity maps and the pre-flight of
many poses run the same source compiled (:mod:`capacity_core.sharing_kernels`, ~40 us). Its callers:
:func:`capacity_core.load_sharing.moment_aware_shares`, ``capacity_maps._map_kernels``.

Rows of arm ``i`` (``n`` joints): ``lo[i] <= a[i] f + P[i] @ s <= hi[i]``, ``f`` the force along the arm's
lifting direction, ``s`` the shares of every arm, ``P[i]`` (n, N) the joint torques per unit share of each arm
(from the balancing moments, linear in the forces), ``lo = tau_min - tau_bias``, ``hi = tau_max - tau_bias``
(``a`` (N, n), ``P`` (N, n, N), ``lo``, ``hi`` (N, n): nested lists in Python, where list indexing is several times
faster than numpy's, C-contiguous float64 arrays compiled; ``shares``, ``capacities`` (N,) are filled in place).
"""
import numpy as np

__all__ = ['arm_capacity', 'moment_aware_shares']


def arm_capacity(a, P, lo, hi, i, shares):
    """N: arm ``i``'s largest force along its lifting direction with the moment of ``shares``, the LP
    ``max f s.t. lo <= a f + P s <= hi``'s value (-inf: infeasible, that moment alone breaks a limit no force
    can relieve; inf: no joint limits the force)."""
    best = np.inf
    least = -np.inf     # the smallest force those joints allow (their other side)
    for j in range(len(a[i])):
        off = 0.0
        for k in range(len(shares)):
            off += P[i][j][k] * shares[k]
        up = hi[i][j] - off
        dn = lo[i][j] - off
        aj = a[i][j]
        if aj > 1e-12:
            bound, floor = up / aj, dn / aj
        elif aj < -1e-12:
            bound, floor = dn / aj, up / aj
        else:
            if dn > 0.0 or up < 0.0:
                return -np.inf
            continue
        if bound < best:
            best = bound
        if floor > least:
            least = floor
    if least > best:    # no force keeps every joint within its limits at this moment
        return -np.inf
    return best


def moment_aware_shares(a, P, lo, hi, tol, max_iter, shares, capacities):
    """Into ``shares`` and ``capacities`` (N,): ``shares = max(c, 0) / sum max(c, 0)`` (equal if that sum is
    0) of the capacities ``c`` at those shares, and returns 0.0. Two arms: bisection on ``lambda_1``
    (``lambda - c_1 / sum c`` is <= 0 at 0 and >= 0 at 1, so a root exists) to ``tol``. More arms: damped
    iteration from equal shares until no share moves by ``tol``; it need not converge (strong couplings
    cycle): then ``shares`` is the last iterate, ``capacities`` are at it (true margins of what is commanded,
    but not the law's shares) and the largest ``|lambda_i - c_i / sum c|`` is returned."""
    n = len(shares)
    if n == 2:
        lo_lam, hi_lam = 0.0, 1.0
        for _ in range(max_iter):
            if hi_lam - lo_lam <= tol:
                break
            lam = 0.5 * (lo_lam + hi_lam)
            shares[0], shares[1] = lam, 1.0 - lam
            c0 = max(arm_capacity(a, P, lo, hi, 0, shares), 0.0)
            c1 = max(arm_capacity(a, P, lo, hi, 1, shares), 0.0)
            share0 = c0 / (c0 + c1) if c0 + c1 > 0.0 else 0.5
            if lam - share0 < 0.0:
                lo_lam = lam
            else:
                hi_lam = lam
        lam = 0.5 * (lo_lam + hi_lam)
        shares[0], shares[1] = lam, 1.0 - lam
        residual = 0.0
    else:
        for i in range(n):
            shares[i] = 1.0 / n
        target = np.empty(n)
        residual = np.inf
        for _ in range(max_iter):
            total = 0.0
            for i in range(n):
                target[i] = max(arm_capacity(a, P, lo, hi, i, shares), 0.0)
                total += target[i]
            worst = 0.0
            for i in range(n):
                target[i] = target[i] / total if total > 0.0 else 1.0 / n
                worst = max(worst, abs(target[i] - shares[i]))
            if worst < tol:
                residual = 0.0
                break
            residual = worst
            for i in range(n):
                shares[i] = 0.5 * (shares[i] + target[i])
    total = 0.0
    for i in range(n):
        capacities[i] = arm_capacity(a, P, lo, hi, i, shares)
        total += max(capacities[i], 0.0)
    if residual == 0.0:
        for i in range(n):
            shares[i] = max(capacities[i], 0.0) / total if total > 0.0 else 1.0 / n
    return residual

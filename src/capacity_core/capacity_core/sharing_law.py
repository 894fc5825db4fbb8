"""The adaptive law, written once: the paper's shares with each arm's capacity taken at the balancing hand moments
the shares themselves command (a fixed point).

Plain Python over numpy arrays, in the subset numba compiles: the load-sharing node runs it as it is (two arms:
~20-40 us per 40 Hz tick since the bisection ends on the exact root of its linear piece, ~180 us before; and no
numba import: ~1.6 s of CPU at every node start), the capacity maps and the pre-flight of many poses run the same
source compiled (:mod:`capacity_core.sharing_kernels`, ~1 us). Its callers:
:func:`capacity_core.load_sharing.moment_aware_shares`, ``capacity_maps._map_kernels``.

Rows of arm ``i`` (``n`` joints): ``lo[i] <= a[i] f + P[i] @ s <= hi[i]``, ``f`` the force along the arm's
lifting direction, ``s`` the shares of every arm, ``P[i]`` (n, N) the joint torques per unit share of each arm
(from the balancing moments, linear in the forces), ``lo = tau_min - tau_bias``, ``hi = tau_max - tau_bias``
(``a`` (N, n), ``P`` (N, n, N), ``lo``, ``hi`` (N, n): nested lists in Python, where list indexing is several times
faster than numpy's, C-contiguous float64 arrays compiled; ``shares``, ``capacities`` (N,) are filled in place).
"""
import numpy as np

__all__ = ['arm_capacity', 'arm_capacity_piece', 'moment_aware_shares']


def arm_capacity(a, P, lo, hi, i, shares):
    """N: arm ``i``'s largest force along its lifting direction with the moment of ``shares``, the LP
    ``max f s.t. lo <= a f + P s <= hi``'s value (-inf: infeasible, that moment alone breaks a limit no force
    can relieve; inf: no joint limits the force)."""
    return arm_capacity_piece(a, P, lo, hi, i, shares)[0]


def arm_capacity_piece(a, P, lo, hi, i, shares):
    """(:func:`arm_capacity`, the joint row that sets it: -1 if none does, i.e. the value is +-inf). The value is
    the least of the joints' bounds, each linear in the shares, so where that row stays the least (and the value
    finite) the capacity is linear in the shares: what the two-arm solve of :func:`moment_aware_shares` uses."""
    best = np.inf
    row = -1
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
                return -np.inf, -1
            continue
        if bound < best:
            best = bound
            row = j
        if floor > least:
            least = floor
    if least > best:    # no force keeps every joint within its limits at this moment
        return -np.inf, -1
    return best, row


def _same_piece(c_lo, row_lo, c_hi, row_hi):
    """Whether an arm's capacity is one linear function between two shares where it is ``c_lo`` (set by joint
    ``row_lo``) and ``c_hi`` (``row_hi``): the same row is the least at both ends (the least of linear bounds is
    concave, so that row is the least in between too), finite at both (the feasibility margin is concave as well:
    feasible at both ends, feasible between) and on the same side of 0 (the law takes max(c, 0))."""
    return row_lo == row_hi and row_lo >= 0 and np.isfinite(c_lo) and np.isfinite(c_hi) and \
        ((c_lo > 0.0) == (c_hi > 0.0))


def _root_on_piece(a, P, lo_lam, hi_lam, c0, row0, c1, row1):
    """The root of ``lambda - c_0 / (c_0 + c_1)`` in ``[lo_lam, hi_lam]`` when both capacities are linear there (the
    rows ``row0``, ``row1`` at ``lo_lam``, where they are ``c0``, ``c1``): ``c_i = u_i + v_i lambda`` (0 where the law
    clips them) makes it the quadratic ``(v0 + v1) l^2 + (u0 + u1 - v0) l - u0``; -1.0 if none is found there."""
    v0 = -(P[0][row0][0] - P[0][row0][1]) / a[0][row0] if c0 > 0.0 else 0.0
    v1 = -(P[1][row1][0] - P[1][row1][1]) / a[1][row1] if c1 > 0.0 else 0.0
    u0 = c0 - v0 * lo_lam if c0 > 0.0 else 0.0
    u1 = c1 - v1 * lo_lam if c1 > 0.0 else 0.0
    if u0 == 0.0 and v0 == 0.0 and u1 == 0.0 and v1 == 0.0:
        root = 0.5                   # both clipped: equal shares
    else:
        qa, qb, qc = v0 + v1, u0 + u1 - v0, -u0
        root = -1.0
        if abs(qa) <= 1e-12 * (abs(qb) + abs(qc)):
            if qb != 0.0:
                root = -qc / qb
        else:
            disc = qb * qb - 4.0 * qa * qc
            if disc >= 0.0:
                sq = np.sqrt(disc)
                q = -0.5 * (qb + sq) if qb >= 0.0 else -0.5 * (qb - sq)
                r1 = q / qa
                r2 = qc / q if q != 0.0 else r1
                span = 1e-12 * (1.0 + hi_lam - lo_lam)
                root = r1 if lo_lam - span <= r1 <= hi_lam + span else r2
    span = 1e-12 * (1.0 + hi_lam - lo_lam)
    if not lo_lam - span <= root <= hi_lam + span:
        return -1.0
    return min(max(root, lo_lam), hi_lam)


def moment_aware_shares(a, P, lo, hi, tol, max_iter, shares, capacities):
    """Into ``shares`` and ``capacities`` (N,): ``shares = max(c, 0) / sum max(c, 0)`` (equal if that sum is
    0) of the capacities ``c`` at those shares, and returns 0.0. Two arms: bisection on ``lambda_1``
    (``lambda - c_1 / sum c`` is <= 0 at 0 and >= 0 at 1, so a root exists) to ``tol``. More arms: damped
    iteration from equal shares until no share moves by ``tol``; it need not converge (strong couplings
    cycle): then ``shares`` is the last iterate, ``capacities`` are at it (true margins of what is commanded,
    but not the law's shares) and the largest ``|lambda_i - c_i / sum c|`` is returned."""
    n = len(shares)
    if n == 2:
        # bisection, ended early by the exact root once both capacities are linear over the bracket (the usual case
        # after a few halvings: ~20 capacity evaluations instead of ~100 at tol 1e-14)
        shares[0], shares[1] = 0.0, 1.0
        c0_lo, r0_lo = arm_capacity_piece(a, P, lo, hi, 0, shares)
        c1_lo, r1_lo = arm_capacity_piece(a, P, lo, hi, 1, shares)
        shares[0], shares[1] = 1.0, 0.0
        c0_hi, r0_hi = arm_capacity_piece(a, P, lo, hi, 0, shares)
        c1_hi, r1_hi = arm_capacity_piece(a, P, lo, hi, 1, shares)
        lo_lam, hi_lam = 0.0, 1.0
        lam = -1.0
        for _ in range(max_iter):
            if hi_lam - lo_lam <= tol:
                break
            if _same_piece(c0_lo, r0_lo, c0_hi, r0_hi) and _same_piece(c1_lo, r1_lo, c1_hi, r1_hi):
                lam = _root_on_piece(a, P, lo_lam, hi_lam, c0_lo, r0_lo, c1_lo, r1_lo)
                if lam >= 0.0:
                    break
            mid = 0.5 * (lo_lam + hi_lam)
            shares[0], shares[1] = mid, 1.0 - mid
            c0, r0 = arm_capacity_piece(a, P, lo, hi, 0, shares)
            c1, r1 = arm_capacity_piece(a, P, lo, hi, 1, shares)
            k0, k1 = max(c0, 0.0), max(c1, 0.0)
            share0 = k0 / (k0 + k1) if k0 + k1 > 0.0 else 0.5
            if mid - share0 < 0.0:
                lo_lam, c0_lo, r0_lo, c1_lo, r1_lo = mid, c0, r0, c1, r1
            else:
                hi_lam, c0_hi, r0_hi, c1_hi, r1_hi = mid, c0, r0, c1, r1
        if lam < 0.0:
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

"""Compiled (numba) kernels of the capacity map: arm kinematics, the settled IK, capacities.

Only this module imports numba (``cache=True``, ``nogil=True``: two threads run two lines at
once). The maths is that of :mod:`capacity_maps.map_cell` (documented there, mirrored by
:func:`capacity_maps.map_cell.map_line_reference`).

Kinematics: a chain of revolute-z joints, ``T_j = T_{j-1} X_j Rz(q_j)`` with the joint placements
``X_j`` of the URDF (pinocchio's ``jointPlacements``), the TCP at ``T_7 X_tip``. World-frame
geometric Jacobian at the TCP, ``J_k = (z_k x (p_e - p_k), z_k)``; gravity torque
``g_j = -gvec . (z_j x sum_{l>=j} m_l (c_l - p_j))``.

The settled IK solves ``e(q) = 0`` (TCP on its grasp) and ``h(q) = n(q)^T K (q_0 - q) = 0`` (the
null-space posture torque of the controller vanishes; n the unit null vector of J). It first
runs the iteration of :func:`dual_arm_sim.kinematics.solve_arm_ik` (damped pseudo-inverse plus
the projected posture step, whose fixed points are the stable equilibria the arms settle in),
then, once close, Newton's method on (e, h) with the exact gradient of h:

.. math:: \\partial h / \\partial q_i = -v_i \\cdot (J J^T)^{-1} J K (q_0 - q) - k_i n_i,
          \\qquad v_i = (\\partial J / \\partial q_i)\\, n

(``dn/dq_i = -J^+ (dJ/dq_i) n`` for a unit null vector), converging quadratically.
"""

from __future__ import annotations

import math

import numpy as np
from capacity_core.kernel_cache import KernelCache

import capacity_core.sharing_kernels as sharing_kernels
import dual_arm_sim.rotations as rotations
from capacity_core.sharing_kernels import moment_aware_shares
from dual_arm_sim.rotations import mat_rotvec

# the cache rule of every kernel module (capacity_core.kernel_cache): keyed on this file, the sim's rotation
# kernels (mat_rotvec is compiled into these kernels) and the adaptive law (moment_aware_shares)
KERNEL_CACHE = KernelCache(__file__, rotations, sharing_kernels)
njit = KERNEL_CACHE.njit

__all__ = ['map_line_kernel', 'S_TOL', 'S_NULL_TOL', 'S_LIMIT_TOL', 'S_REACH_TOL',
           'S_NULL_REACH_TOL', 'S_MAX_ITER', 'S_SWITCH_ERR', 'S_SWITCH_NULL', 'S_STALL_ITER',
           'S_STALL_ITER_COLD', 'N_SETTINGS']

# layout of the settings vector
S_TOL, S_NULL_TOL, S_LIMIT_TOL, S_REACH_TOL, S_NULL_REACH_TOL, S_MAX_ITER = range(6)
S_SWITCH_ERR, S_SWITCH_NULL, S_STALL_ITER, S_STALL_ITER_COLD = 6, 7, 8, 9
N_SETTINGS = 10

_DAMPING = 1e-12        # solve_arm_ik's (J J^T + 1e-12 I)
_MAX_STEP = 0.2         # rad, solve_arm_ik's step bound
_STALL_ERR = 1e-3       # m+rad: above this, a pose error that stalls means out of reach
_MERIT_FLOOR = 1e-8     # m+rad: below this, Newton's progress is rounding
_PLATEAU_ITER = 10      # the pose error changed by less than _PLATEAU_REL in this many iterations
_PLATEAU_REL = 1e-4
_STEP_TOL = 1e-10       # rad: a Newton step this small has converged (rounding and damping floor)


@njit(cache=True, nogil=True)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True, nogil=True)
def _fk(q, base_p, base_R, joint_pos, joint_rot, link_com, tip_pos, tip_rot, P, Z, C, pe, Re):
    """Joint origins P (7, 3), axes Z (7, 3), link COMs C (7, 3), TCP pe (3,), Re (3, 3): world."""
    R = np.empty((3, 3))
    T = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            R[a, b] = base_R[a, b]
    p0, p1, p2 = base_p[0], base_p[1], base_p[2]
    for j in range(7):
        p0 += R[0, 0] * joint_pos[j, 0] + R[0, 1] * joint_pos[j, 1] + R[0, 2] * joint_pos[j, 2]
        p1 += R[1, 0] * joint_pos[j, 0] + R[1, 1] * joint_pos[j, 1] + R[1, 2] * joint_pos[j, 2]
        p2 += R[2, 0] * joint_pos[j, 0] + R[2, 1] * joint_pos[j, 1] + R[2, 2] * joint_pos[j, 2]
        # R <- R X_rot Rz(q)
        for a in range(3):
            for b in range(3):
                T[a, b] = R[a, 0] * joint_rot[j, 0, b] + R[a, 1] * joint_rot[j, 1, b] + \
                    R[a, 2] * joint_rot[j, 2, b]
        c = math.cos(q[j])
        s = math.sin(q[j])
        for a in range(3):
            x = T[a, 0]
            y = T[a, 1]
            R[a, 0] = c * x + s * y
            R[a, 1] = -s * x + c * y
            R[a, 2] = T[a, 2]
        P[j, 0], P[j, 1], P[j, 2] = p0, p1, p2
        Z[j, 0], Z[j, 1], Z[j, 2] = R[0, 2], R[1, 2], R[2, 2]
        for a in range(3):
            C[j, a] = P[j, a] + R[a, 0] * link_com[j, 0] + R[a, 1] * link_com[j, 1] + \
                R[a, 2] * link_com[j, 2]
    for a in range(3):
        pe[a] = P[6, a] + R[a, 0] * tip_pos[0] + R[a, 1] * tip_pos[1] + R[a, 2] * tip_pos[2]
        for b in range(3):
            Re[a, b] = R[a, 0] * tip_rot[0, b] + R[a, 1] * tip_rot[1, b] + R[a, 2] * tip_rot[2, b]


@njit(cache=True, nogil=True)
def _jacobian(P, Z, pe, J):
    """World-aligned (6, 7) geometric Jacobian at the TCP."""
    for k in range(7):
        x, y, z = _cross(Z[k, 0], Z[k, 1], Z[k, 2],
                         pe[0] - P[k, 0], pe[1] - P[k, 1], pe[2] - P[k, 2])
        J[0, k], J[1, k], J[2, k] = x, y, z
        J[3, k], J[4, k], J[5, k] = Z[k, 0], Z[k, 1], Z[k, 2]


@njit(cache=True, nogil=True)
def _gravity(P, Z, C, link_mass, gravity, g):
    """g(q) (7,): the torques that hold the arm against gravity (-gravity along world z)."""
    m = 0.0
    s0 = 0.0
    s1 = 0.0
    for j in range(6, -1, -1):
        m += link_mass[j]
        s0 += link_mass[j] * C[j, 0]
        s1 += link_mass[j] * C[j, 1]
        # z-component of z_j x (S - m p_j)
        r0 = s0 - m * P[j, 0]
        r1 = s1 - m * P[j, 1]
        g[j] = gravity * (Z[j, 0] * r1 - Z[j, 1] * r0)


@njit(cache=True, nogil=True)
def _chol6(J, L):
    """Cholesky factor L of J J^T + damping I (6x6)."""
    for i in range(6):
        for k in range(i + 1):
            s = 0.0
            for m in range(7):
                s += J[i, m] * J[k, m]
            if i == k:
                s += _DAMPING
            for m in range(k):
                s -= L[i, m] * L[k, m]
            if i == k:
                L[i, i] = math.sqrt(s) if s > 0.0 else 1e-300
            else:
                L[i, k] = s / L[k, k]


@njit(cache=True, nogil=True)
def _chol_solve(L, b, x):
    y = np.empty(6)
    for i in range(6):
        s = b[i]
        for m in range(i):
            s -= L[i, m] * y[m]
        y[i] = s / L[i, i]
    for i in range(5, -1, -1):
        s = y[i]
        for m in range(i + 1, 6):
            s -= L[m, i] * x[m]
        x[i] = s / L[i, i]


@njit(cache=True, nogil=True)
def _lu_solve7(M, b, x):
    """Solve the 7x7 system M x = b (partial pivoting; M and b are overwritten). False if singular."""
    n = 7
    for c in range(n):
        piv = c
        best = abs(M[c, c])
        for r in range(c + 1, n):
            if abs(M[r, c]) > best:
                best = abs(M[r, c])
                piv = r
        if best < 1e-300:
            return False
        if piv != c:
            for k in range(n):
                t = M[c, k]
                M[c, k] = M[piv, k]
                M[piv, k] = t
            t = b[c]
            b[c] = b[piv]
            b[piv] = t
        for r in range(c + 1, n):
            f = M[r, c] / M[c, c]
            if f != 0.0:
                for k in range(c, n):
                    M[r, k] -= f * M[c, k]
                b[r] -= f * b[c]
    for r in range(n - 1, -1, -1):
        s = b[r]
        for k in range(r + 1, n):
            s -= M[r, k] * x[k]
        x[r] = s / M[r, r]
    return True


@njit(cache=True, nogil=True)
def _null_vector(J, L, B, n):
    """Unit null vector n of J: the column of N = I - J^T (J J^T)^-1 J of largest diagonal
    (B (6, 7) scratch). Returns that diagonal (0: rank-deficient J gives no unique n)."""
    col = np.empty(6)
    w = np.empty(6)
    for c in range(7):
        for a in range(6):
            col[a] = J[a, c]
        _chol_solve(L, col, w)
        for a in range(6):
            B[a, c] = w[a]
    best = -1.0
    ib = 0
    for i in range(7):
        d = 1.0
        for a in range(6):
            d -= J[a, i] * B[a, i]
        if d > best:
            best = d
            ib = i
    if best <= 1e-12:
        return 0.0
    sc = 1.0 / math.sqrt(best)
    for j in range(7):
        acc = 1.0 if j == ib else 0.0
        for a in range(6):
            acc -= J[a, j] * B[a, ib]
        n[j] = acc * sc
    return best


@njit(cache=True, nogil=True)
def _solve_arm(q, q_post, k, q_min, q_max, base_p, base_R, joint_pos, joint_rot, link_com,
               tip_pos, tip_rot, p_t, R_t, settings, stall_iter, P, Z, C, pe, Re, J, L):
    """The settled IK of one arm, ``q`` (7,) in/out. Returns (pose error, posture residual
    |(I - J^+ J) k (q_post - q)|, iterations, ended on a joint limit)."""
    tol = settings[S_TOL]
    null_tol = settings[S_NULL_TOL]
    max_iter = int(settings[S_MAX_ITER])
    sw_err = settings[S_SWITCH_ERR]
    sw_null = settings[S_SWITCH_NULL]
    e = np.empty(6)
    w6 = np.empty(6)
    u = np.empty(6)
    r = np.empty(7)
    s = np.empty(7)
    n = np.empty(7)
    dq = np.empty(7)
    rhs = np.empty(7)
    M = np.empty((7, 7))
    B = np.empty((6, 7))
    col = np.empty(6)
    Rrel = np.empty((3, 3))
    newton = False
    newton_ok = True
    have_n = False
    merit_last = np.inf
    err = np.inf
    null_res = np.inf
    it = 0
    clipped_runs = 0
    err_best = np.inf
    it_best = 0
    err_plateau = np.inf
    last_step = np.inf
    for it in range(max_iter + 1):
        _fk(q, base_p, base_R, joint_pos, joint_rot, link_com, tip_pos, tip_rot, P, Z, C, pe, Re)
        for a in range(3):
            e[a] = p_t[a] - pe[a]
            for b in range(3):
                Rrel[a, b] = R_t[a, 0] * Re[b, 0] + R_t[a, 1] * Re[b, 1] + R_t[a, 2] * Re[b, 2]
        e[3], e[4], e[5] = mat_rotvec(Rrel)
        err = 0.0
        for a in range(6):
            err += e[a] * e[a]
        err = math.sqrt(err)
        _jacobian(P, Z, pe, J)
        _chol6(J, L)
        # posture step s = N r, N = I - J^T (J J^T)^-1 J; u = (J J^T)^-1 J r
        for j in range(7):
            r[j] = k[j] * (q_post[j] - q[j])
        for a in range(6):
            acc = 0.0
            for j in range(7):
                acc += J[a, j] * r[j]
            col[a] = acc
        _chol_solve(L, col, u)
        null_res = 0.0
        for j in range(7):
            acc = r[j]
            for a in range(6):
                acc -= J[a, j] * u[a]
            s[j] = acc
            null_res += acc * acc
        null_res = math.sqrt(null_res)
        if err < tol and (null_res < null_tol or last_step < _STEP_TOL):
            break
        if it == max_iter:
            break
        if newton:
            # Newton must make progress (err + posture residual falls, above the rounding floor);
            # where it does not (a flat posture potential) solve_arm_ik's iteration takes over
            merit = err + null_res
            if merit > merit_last and merit > _MERIT_FLOOR:
                newton = False
                newton_ok = False
            merit_last = merit
        elif newton_ok and err < sw_err and null_res < sw_null:
            newton = True
            merit_last = err + null_res
        # out of reach: the pose error stalls (no 1 % gain on its best for stall_iter iterations;
        # from a far start solve_arm_ik's error may rise for 25 iterations before it converges)
        if err < 0.99 * err_best:
            err_best = err
            it_best = it
        elif err > _STALL_ERR and stall_iter > 0 and it - it_best >= stall_iter:
            break
        # or it has settled on a plateau (the least-squares pose of an out-of-reach target)
        if it % _PLATEAU_ITER == 0:
            if err > _STALL_ERR and stall_iter > 0 and abs(err - err_plateau) < _PLATEAU_REL * err:
                break
            err_plateau = err
        solved = False
        if newton:
            # unit null vector: N applied to the previous one (N is a rank-1 projector), or at
            # first the column of N of largest diagonal
            nn = 0.0
            if have_n:
                for a in range(6):
                    acc = 0.0
                    for j in range(7):
                        acc += J[a, j] * n[j]
                    col[a] = acc
                _chol_solve(L, col, w6)
                for j in range(7):
                    acc = n[j]
                    for a in range(6):
                        acc -= J[a, j] * w6[a]
                    dq[j] = acc
                    nn += acc * acc
            if nn > 0.25:
                sc = 1.0 / math.sqrt(nn)
                for j in range(7):
                    n[j] = dq[j] * sc
            else:
                nn = _null_vector(J, L, B, n)
            have_n = nn > 1e-12
            if have_n:
                h = 0.0
                for j in range(7):
                    h += n[j] * r[j]
                # v_i = (dJ/dq_i) n, with prefix / suffix sums over the columns
                pw0 = 0.0
                pw1 = 0.0
                pw2 = 0.0
                sv0 = 0.0
                sv1 = 0.0
                sv2 = 0.0
                for kk in range(7):
                    sv0 += J[0, kk] * n[kk]
                    sv1 += J[1, kk] * n[kk]
                    sv2 += J[2, kk] * n[kk]
                for i in range(7):
                    pw0 += Z[i, 0] * n[i]
                    pw1 += Z[i, 1] * n[i]
                    pw2 += Z[i, 2] * n[i]
                    sv0 -= J[0, i] * n[i]
                    sv1 -= J[1, i] * n[i]
                    sv2 -= J[2, i] * n[i]
                    z0, z1, z2 = Z[i, 0], Z[i, 1], Z[i, 2]
                    a0, a1, a2 = _cross(z0, z1, z2, sv0, sv1, sv2)
                    b0, b1, b2 = _cross(pw0, pw1, pw2, J[0, i], J[1, i], J[2, i])
                    # angular: z_i x sum_{k>i} z_k n_k = z_i x (-pw)
                    c0, c1, c2 = _cross(z0, z1, z2, -pw0, -pw1, -pw2)
                    grad = -((a0 + b0) * u[0] + (a1 + b1) * u[1] + (a2 + b2) * u[2]
                             + c0 * u[3] + c1 * u[4] + c2 * u[5]) - k[i] * n[i]
                    M[6, i] = grad
                for a in range(6):
                    for j in range(7):
                        M[a, j] = J[a, j]
                    rhs[a] = e[a]
                rhs[6] = -h
                solved = _lu_solve7(M, rhs, dq)
        if not solved:
            # solve_arm_ik's step: J^+ e + N k (q_post - q)
            for a in range(6):
                col[a] = e[a]
            _chol_solve(L, col, w6)
            for j in range(7):
                acc = s[j]
                for a in range(6):
                    acc += J[a, j] * w6[a]
                dq[j] = acc
        big = 1e-12
        for j in range(7):
            if abs(dq[j]) > big:
                big = abs(dq[j])
        scale = min(1.0, _MAX_STEP / big)
        last_step = scale * big if newton and solved else np.inf
        clipped = False
        for j in range(7):
            v = q[j] + scale * dq[j]
            if v < q_min[j]:
                v = q_min[j]
                clipped = True
            elif v > q_max[j]:
                v = q_max[j]
                clipped = True
            q[j] = v
        if newton:
            clipped_runs = clipped_runs + 1 if clipped else 0
            if clipped_runs >= 5:       # Newton keeps pushing a joint into its limit
                break
    on_limit = False
    lt = settings[S_LIMIT_TOL]
    for j in range(7):
        if q[j] <= q_min[j] + lt or q[j] >= q_max[j] - lt:
            on_limit = True
    return err, null_res, it, on_limit


@njit(cache=True, nogil=True)
def _fmax(J, g, tau_min, tau_max):
    """capacity_core's closed form (max_force_along, zero_tol 1e-9): max f with
    tau_min <= J_z^T f + g <= tau_max (J_z: the world-z row of the linear Jacobian)."""
    amax = 0.0
    for j in range(7):
        if abs(J[2, j]) > amax:
            amax = abs(J[2, j])
    thr = 1e-9 * amax
    smax = np.inf
    for j in range(7):
        lo = tau_min[j] - g[j]
        hi = tau_max[j] - g[j]
        a = J[2, j]
        if a > thr:
            up = hi / a
        elif a < -thr:
            up = lo / a
        else:
            if lo > 0.0 or hi < 0.0:
                return -np.inf       # infeasible: the arm cannot hold itself
            continue
        if up < smax:
            smax = up
    return smax


@njit(cache=True, nogil=True)
def _world_R_obj(Res, grasp_rot, i, Ro):
    """world_R_obj as arm i sees it: Re grasp_rot^T."""
    for a in range(3):
        for b in range(3):
            Ro[a, b] = Res[i, a, 0] * grasp_rot[i, b, 0] + Res[i, a, 1] * grasp_rot[i, b, 1] + \
                Res[i, a, 2] * grasp_rot[i, b, 2]


@njit(cache=True, nogil=True)
def _adaptive_shares(Js, gs, Res, grasp_pos, grasp_rot, weight, tau_min, tau_max, lam):
    """The load-sharing node's adaptive shares, by the same compiled law (capacity_core.sharing_kernels.
    moment_aware_shares): lambda_i = c_i / sum c_j with every capacity taken at the balancing moments the shares
    command (equal split of the couple; its torques per unit share built here), to 1e-14. Into ``lam``."""
    na = lam.shape[0]
    Ro = np.empty((3, 3))
    couple = np.zeros((na, 3))          # object frame, per unit share of arm k: -p_k x (obj_R_world W z) / na
    for k in range(na):
        _world_R_obj(Res, grasp_rot, k, Ro)
        x, y, z = _cross(grasp_pos[k, 0], grasp_pos[k, 1], grasp_pos[k, 2],
                         weight * Ro[2, 0], weight * Ro[2, 1], weight * Ro[2, 2])
        couple[k, 0] = -x / na
        couple[k, 1] = -y / na
        couple[k, 2] = -z / na
    P = np.zeros((na, 7, na))           # joint torque of arm i per unit share of arm k
    for i in range(na):
        _world_R_obj(Res, grasp_rot, i, Ro)
        for k in range(na):
            m0 = Ro[0, 0] * couple[k, 0] + Ro[0, 1] * couple[k, 1] + Ro[0, 2] * couple[k, 2]
            m1 = Ro[1, 0] * couple[k, 0] + Ro[1, 1] * couple[k, 1] + Ro[1, 2] * couple[k, 2]
            m2 = Ro[2, 0] * couple[k, 0] + Ro[2, 1] * couple[k, 1] + Ro[2, 2] * couple[k, 2]
            for j in range(7):
                P[i, j, k] = Js[i, 3, j] * m0 + Js[i, 4, j] * m1 + Js[i, 5, j] * m2
    a = np.empty((na, 7))               # the rows of capacity_core.sharing_kernels
    lo = np.empty((na, 7))
    hi = np.empty((na, 7))
    for i in range(na):
        for j in range(7):
            a[i, j] = Js[i, 2, j]
            lo[i, j] = tau_min[j] - gs[i, j]
            hi[i, j] = tau_max[j] - gs[i, j]
    moment_aware_shares(a, P, lo, hi, 1e-14, 200, lam, np.empty(na))


@njit(cache=True, nogil=True)
def _honest_mass(Js, gs, Res, grasp_pos, grasp_rot, shares, gravity, tau_min, tau_max, grasp_A, grasp_b):
    """kg: largest M >= 0 whose commanded wrenches (shares of M g up, the equal split of the
    balancing couple) keep every joint of every arm within its limits with gravity, and every hand's
    wrench (TCP frame, ``Res[i]^T w``) within the grasp wrench set ``grasp_A w <= grasp_b``."""
    na = shares.shape[0]
    # couple per kg, object frame: C = -sum_i p_i x (obj_R_world F_i), F_i = share_i g z
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    Ro = np.empty((3, 3))
    for i in range(na):
        # world_R_obj from this arm: Re grasp_rot^T
        for a in range(3):
            for b in range(3):
                Ro[a, b] = Res[i, a, 0] * grasp_rot[i, b, 0] + Res[i, a, 1] * grasp_rot[i, b, 1] + \
                    Res[i, a, 2] * grasp_rot[i, b, 2]
        f = shares[i] * gravity
        # obj_R_world (0, 0, f) = f * (Ro[2, 0], Ro[2, 1], Ro[2, 2])
        x, y, z = _cross(grasp_pos[i, 0], grasp_pos[i, 1], grasp_pos[i, 2],
                         f * Ro[2, 0], f * Ro[2, 1], f * Ro[2, 2])
        c0 -= x
        c1 -= y
        c2 -= z
    c0 /= na
    c1 /= na
    c2 /= na
    best = np.inf
    w = np.empty(6)
    for i in range(na):
        for a in range(3):
            for b in range(3):
                Ro[a, b] = Res[i, a, 0] * grasp_rot[i, b, 0] + Res[i, a, 1] * grasp_rot[i, b, 1] + \
                    Res[i, a, 2] * grasp_rot[i, b, 2]
        w[0] = 0.0
        w[1] = 0.0
        w[2] = shares[i] * gravity
        for a in range(3):
            w[3 + a] = Ro[a, 0] * c0 + Ro[a, 1] * c1 + Ro[a, 2] * c2
        for k in range(grasp_b.shape[0]):
            ak = 0.0
            for a in range(3):       # the hand's wrench per kg in its TCP frame: Re^T w
                ak += grasp_A[k, a] * (Res[i, 0, a] * w[0] + Res[i, 1, a] * w[1] + Res[i, 2, a] * w[2]) + \
                    grasp_A[k, 3 + a] * (Res[i, 0, a] * w[3] + Res[i, 1, a] * w[4] + Res[i, 2, a] * w[5])
            if ak > 0.0:
                v = grasp_b[k] / ak
                if v < best:
                    best = v
        for j in range(7):
            gj = gs[i, j]
            if gj > tau_max[j] or gj < tau_min[j]:
                return 0.0
            aj = 0.0
            for a in range(6):
                aj += Js[i, a, j] * w[a]
            if aj > 0.0:
                v = (tau_max[j] - gj) / aj
            elif aj < 0.0:
                v = (tau_min[j] - gj) / aj
            else:
                continue
            if v < best:
                best = v
    return best


@njit(cache=True, nogil=True)
def map_line_kernel(base_p, base_R, grasp_pos, grasp_rot, q_post, kn, q_min, q_max, tau_min,
                    tau_max, joint_pos, joint_rot, link_mass, link_com, tip_pos, tip_rot,
                    gravity, const_shares, positions, yaws, q_start, start_warm, settings,
                    q_out, err_out, reach_out, null_out, iter_out, fmax_out, lam_out,
                    mass_out, massv_out, want_wrench, jac_out, g_out, rot_out, grasp_A, grasp_b, mass,
                    reserve):
    """One line of object poses, in order (see :func:`capacity_maps.map_cell.map_line`).

    Outputs (preallocated, N poses, A arms): ``q_out`` (N, A, 7), ``err_out`` (N,), ``reach_out``
    (N,) uint8, ``null_out`` / ``iter_out`` / ``fmax_out`` / ``lam_out`` (N, A), ``mass_out`` /
    ``massv_out`` (N, 2): constant, adaptive. With ``want_wrench``: each arm's base-frame (6, 7)
    Jacobian ``jac_out`` (N, A, 6, 7), gravity torque ``g_out`` (N, A, 7) and base_R_tcp
    ``rot_out`` (N, A, 3, 3) at the reachable poses (for the optimal LP).
    """
    na = base_p.shape[0]
    npose = positions.shape[0]
    tmin_r = tau_min + reserve         # the limits the load-sharing law works within (its torque reserve)
    tmax_r = tau_max - reserve
    kmax = 0.0
    for j in range(7):
        if kn[j] > kmax:
            kmax = kn[j]
    k = np.empty(7)
    for j in range(7):
        k[j] = kn[j] / kmax
    # reach bound of every arm: from its (fixed) joint-1 origin to the joint-7 origin (which the
    # TCP target fixes: p_7 = p_t - R_t tip_rot^T tip_pos), the sum of the link offsets
    reach = 0.0
    for j in range(1, 7):
        reach += math.sqrt(joint_pos[j, 0] ** 2 + joint_pos[j, 1] ** 2 + joint_pos[j, 2] ** 2)
    shoulder = np.empty((na, 3))
    for i in range(na):
        for a in range(3):
            shoulder[i, a] = base_p[i, a] + base_R[i, a, 0] * joint_pos[0, 0] + \
                base_R[i, a, 1] * joint_pos[0, 1] + base_R[i, a, 2] * joint_pos[0, 2]
    tip_off = np.empty(3)      # tip_rot^T tip_pos: joint-7 origin from the TCP, TCP axes
    for b in range(3):
        tip_off[b] = tip_rot[0, b] * tip_pos[0] + tip_rot[1, b] * tip_pos[1] + \
            tip_rot[2, b] * tip_pos[2]
    P = np.empty((7, 3))
    Z = np.empty((7, 3))
    C = np.empty((7, 3))
    pe = np.empty(3)
    Re = np.empty((3, 3))
    J = np.empty((6, 7))
    L = np.zeros((6, 6))
    Js = np.empty((na, 6, 7))
    gs = np.empty((na, 7))
    Res = np.empty((na, 3, 3))
    fm = np.empty(na)
    lam = np.empty(na)
    q = np.empty((na, 7))
    p_t = np.empty(3)
    R_t = np.empty((3, 3))
    Ro = np.empty((3, 3))
    for i in range(na):
        for j in range(7):
            q[i, j] = q_start[i, j]
            if q[i, j] < q_min[j]:
                q[i, j] = q_min[j]
            elif q[i, j] > q_max[j]:
                q[i, j] = q_max[j]
    warm = start_warm          # the IK starts near a solution (else: from the posture)
    for p in range(npose):
        c = math.cos(yaws[p])
        sn = math.sin(yaws[p])
        Ro[0, 0], Ro[0, 1], Ro[0, 2] = c, -sn, 0.0
        Ro[1, 0], Ro[1, 1], Ro[1, 2] = sn, c, 0.0
        Ro[2, 0], Ro[2, 1], Ro[2, 2] = 0.0, 0.0, 1.0
        ok = True
        worst = 0.0
        for i in range(na):
            for a in range(3):
                p_t[a] = positions[p, a] + Ro[a, 0] * grasp_pos[i, 0] + Ro[a, 1] * grasp_pos[i, 1] \
                    + Ro[a, 2] * grasp_pos[i, 2]
                for b in range(3):
                    R_t[a, b] = Ro[a, 0] * grasp_rot[i, 0, b] + Ro[a, 1] * grasp_rot[i, 1, b] + \
                        Ro[a, 2] * grasp_rot[i, 2, b]
            dist = 0.0
            for a in range(3):
                d = p_t[a] - shoulder[i, a]
                for b in range(3):
                    d -= R_t[a, b] * tip_off[b]
                dist += d * d
            dist = math.sqrt(dist)
            if not ok:
                # the pose is lost already: the other arms' IK would change nothing
                null_out[p, i] = np.nan
                iter_out[p, i] = 0
                continue
            if dist > reach:
                err = dist - reach
                null_out[p, i] = np.nan
                iter_out[p, i] = 0
                ok = False
            else:
                qi = q[i]
                err, nres, its, on_limit = _solve_arm(
                    qi, q_post[i], k, q_min, q_max, base_p[i], base_R[i], joint_pos, joint_rot,
                    link_com, tip_pos, tip_rot, p_t, R_t, settings,
                    int(settings[S_STALL_ITER] if warm else settings[S_STALL_ITER_COLD]),
                    P, Z, C, pe, Re, J, L)
                null_out[p, i] = nres
                iter_out[p, i] = its
                if err > settings[S_REACH_TOL] or nres > settings[S_NULL_REACH_TOL] or on_limit:
                    ok = False
                # capacities at the final q (world = base axes rotated by the base yaw)
                _gravity(P, Z, C, link_mass, gravity, gs[i])
                for a in range(6):
                    for j in range(7):
                        Js[i, a, j] = J[a, j]
                for a in range(3):
                    for b in range(3):
                        Res[i, a, b] = Re[a, b]
            if err > worst or not err == err:
                worst = err
        err_out[p] = worst
        warm = ok
        if not ok:
            reach_out[p] = 0
            for i in range(na):
                for j in range(7):
                    q_out[p, i, j] = np.nan
                    q[i, j] = q_post[i, j]
                fmax_out[p, i] = np.nan
                lam_out[p, i] = np.nan
            for s in range(2):
                mass_out[p, s] = np.nan
                massv_out[p, s] = np.nan
            continue
        reach_out[p] = 1
        total = 0.0
        for i in range(na):
            for j in range(7):
                q_out[p, i, j] = q[i, j]
            # the final J was computed at the final q (the IK returns after evaluating it)
            fm[i] = _fmax(Js[i], gs[i], tau_min, tau_max)
            fmax_out[p, i] = fm[i]
            if fm[i] > 0.0:
                total += fm[i]
        _adaptive_shares(Js, gs, Res, grasp_pos, grasp_rot, mass * gravity, tmin_r, tmax_r, lam)
        for i in range(na):
            lam_out[p, i] = lam[i]
        # vertical criterion: M * min_i f_i / (share_i M g) over loaded arms
        for s in range(2):
            best = np.inf
            for i in range(na):
                sh = const_shares[i] if s == 0 else lam[i]
                if sh > 0.0:
                    v = (fm[i] if fm[i] > 0.0 else 0.0) / (sh * gravity)
                    if v < best:
                        best = v
            massv_out[p, s] = best
            mass_out[p, s] = _honest_mass(Js, gs, Res, grasp_pos, grasp_rot,
                                          const_shares if s == 0 else lam, gravity, tmin_r,
                                          tmax_r, grasp_A, grasp_b)
        if want_wrench:
            for i in range(na):
                # base frame: base_R^T (world quantities); gravity torques are frame-free
                for j in range(7):
                    g_out[p, i, j] = gs[i, j]
                    for a in range(3):
                        v0 = 0.0
                        v1 = 0.0
                        for b in range(3):
                            v0 += base_R[i, b, a] * Js[i, b, j]
                            v1 += base_R[i, b, a] * Js[i, 3 + b, j]
                        jac_out[p, i, a, j] = v0
                        jac_out[p, i, 3 + a, j] = v1
                for a in range(3):
                    for b in range(3):
                        v0 = 0.0
                        for m in range(3):
                            v0 += base_R[i, m, a] * Res[i, m, b]
                        rot_out[p, i, a, b] = v0
    return 0

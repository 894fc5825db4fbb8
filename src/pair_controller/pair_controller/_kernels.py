"""Compiled (numba) kernels of the pair's 1 kHz control cycle: each arm's own model (forward kinematics, TCP
Jacobian, gravity torque from the flattened serial chain), the object estimate, the torque law; co-manipulation
from :mod:`pair_controller._follow`, the arrays' layouts from :mod:`pair_controller._layout`.

One call per cycle (:func:`pair_cycle`) does everything for every arm. No kernel allocates: every intermediate
lives in the caller's preallocated ``work`` rows or in scalars. The maths is documented in
:mod:`pair_controller.controller` and mirrored in numpy + pinocchio by :mod:`pair_controller.reference`.
"""

from __future__ import annotations

import math

from capacity_core.kernel_cache import KernelCache

from . import _follow, _layout
from ._follow import arm_inertial_torque, factor_jjt, pair_follow, solve_jjt
from ._layout import (F_POSITION, F_VELOCITY, J_AXIS, J_LEVER, J_MASS, J_STRIDE, J_T, K_GRAV, K_JAC, K_POS, K_ROT,
                      M_BASE_R, M_BASE_T, M_TCP_R, M_TCP_T, NO_JOINT, N_JOINTS, OBJ_EST_SIZE, PA_ON, P_DLEVEL, P_DN,
                      P_DP, P_DR, P_FBMAX, P_FBWMAX, P_FBWON, P_GRASP_POS, P_GRASP_ROT, P_GRAVITY, P_KLEVEL, P_KN,
                      P_KP, P_KR, P_NULLMAX, P_QMAX, P_QMIN, P_QPOST, P_REG, P_TAUMAX, P_VMAX, W_AXIS, W_B, W_COM,
                      W_LROT, W_ORIGIN, W_RREL, W_TAU0, W_TAUIN, W_TWIST, W_WRENCH, W_X)

# the cache rule of every kernel module (capacity_core.kernel_cache): keyed on this file, the layouts it reads and
# the co-manipulation's kernels it calls
KERNEL_CACHE = KernelCache(__file__, _layout, _follow)
njit = KERNEL_CACHE.njit


# ------------------------------------------------------------------ rotations (flat row-major 3x3 at offset o)
@njit(cache=True)
def _quat_rotvec(w, x, y, z):
    """Rotation vector (axis * angle, shortest way) of the unit quaternion (w, x, y, z)."""
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-15:
        return 2.0 * x, 2.0 * y, 2.0 * z
    k = 2.0 * math.atan2(s, w) / s
    return k * x, k * y, k * z


@njit(cache=True)
def _mat_quat(r, o):
    """Unit quaternion (w, x, y, z) of the rotation matrix ``r[o:o + 9]`` (row-major; Shepperd's method)."""
    r00, r01, r02 = r[o], r[o + 1], r[o + 2]
    r10, r11, r12 = r[o + 3], r[o + 4], r[o + 5]
    r20, r21, r22 = r[o + 6], r[o + 7], r[o + 8]
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        return 0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s
    if r00 > r11 and r00 > r22:
        s = math.sqrt(1.0 + r00 - r11 - r22) * 2.0
        return (r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s
    if r11 > r22:
        s = math.sqrt(1.0 + r11 - r00 - r22) * 2.0
        return (r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s
    s = math.sqrt(1.0 + r22 - r00 - r11) * 2.0
    return (r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s


@njit(cache=True)
def _quat_to(out, o, w, x, y, z):
    """``out[o:o + 9]`` = the rotation matrix of the unit quaternion (w, x, y, z), row-major."""
    out[o] = 1 - 2 * (y * y + z * z)
    out[o + 1] = 2 * (x * y - w * z)
    out[o + 2] = 2 * (x * z + w * y)
    out[o + 3] = 2 * (x * y + w * z)
    out[o + 4] = 1 - 2 * (x * x + z * z)
    out[o + 5] = 2 * (y * z - w * x)
    out[o + 6] = 2 * (x * z - w * y)
    out[o + 7] = 2 * (y * z + w * x)
    out[o + 8] = 1 - 2 * (x * x + y * y)


# ------------------------------------------------------------------ the arm's own model
@njit(cache=True)
def arm_kinematics(model, q, gravity, kin, work):
    """TCP pose, 6x7 TCP Jacobian and gravity torque of one arm at joint angles ``q`` (world frame).

    ``model`` (N_MODEL,): the flattened chain (``pinocchio``: ``oMi = oMparent * jointPlacement * exp(axis q)``,
    the base pose in front); ``gravity`` (3,): m/s^2, world. ``kin`` (N_KIN,) receives the results (K_* layout),
    ``work`` (N_WORK,) the joint origins, axes, link COMs and link rotations. Gravity torque: the torque that holds
    the arm's own links (``tau = g(q)`` holds it still): ``g_i = -a_i . ((sum_{b>=i} m_b c_b - M_i o_i) x gravity)``.
    """
    r00, r01, r02 = model[M_BASE_R], model[M_BASE_R + 1], model[M_BASE_R + 2]
    r10, r11, r12 = model[M_BASE_R + 3], model[M_BASE_R + 4], model[M_BASE_R + 5]
    r20, r21, r22 = model[M_BASE_R + 6], model[M_BASE_R + 7], model[M_BASE_R + 8]
    p0, p1, p2 = model[M_BASE_T], model[M_BASE_T + 1], model[M_BASE_T + 2]
    for j in range(N_JOINTS):
        o = j * J_STRIDE
        t0, t1, t2 = model[o + J_T], model[o + J_T + 1], model[o + J_T + 2]
        p0, p1, p2 = (p0 + r00 * t0 + r01 * t1 + r02 * t2, p1 + r10 * t0 + r11 * t1 + r12 * t2,
                      p2 + r20 * t0 + r21 * t1 + r22 * t2)
        # R = R * placement rotation
        b00, b01, b02 = model[o], model[o + 1], model[o + 2]
        b10, b11, b12 = model[o + 3], model[o + 4], model[o + 5]
        b20, b21, b22 = model[o + 6], model[o + 7], model[o + 8]
        a00 = r00 * b00 + r01 * b10 + r02 * b20
        a01 = r00 * b01 + r01 * b11 + r02 * b21
        a02 = r00 * b02 + r01 * b12 + r02 * b22
        a10 = r10 * b00 + r11 * b10 + r12 * b20
        a11 = r10 * b01 + r11 * b11 + r12 * b21
        a12 = r10 * b02 + r11 * b12 + r12 * b22
        a20 = r20 * b00 + r21 * b10 + r22 * b20
        a21 = r20 * b01 + r21 * b11 + r22 * b21
        a22 = r20 * b02 + r21 * b12 + r22 * b22
        k0, k1, k2 = model[o + J_AXIS], model[o + J_AXIS + 1], model[o + J_AXIS + 2]
        # the joint's motion: rotation by q about the unit axis k
        # (Rodrigues, R_ij = c d_ij + (1-c) k_i k_j - s e_ijl k_l)
        c, s = math.cos(q[j]), math.sin(q[j])
        v = 1.0 - c
        e00, e01, e02 = c + v * k0 * k0, v * k0 * k1 - s * k2, v * k0 * k2 + s * k1
        e10, e11, e12 = v * k1 * k0 + s * k2, c + v * k1 * k1, v * k1 * k2 - s * k0
        e20, e21, e22 = v * k2 * k0 - s * k1, v * k2 * k1 + s * k0, c + v * k2 * k2
        if k0 == 0.0 and k1 == 0.0 and k2 == 1.0:          # the Panda's joints: exactly pinocchio's RZ
            e00, e01, e02, e10, e11, e12, e20, e21, e22 = c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0
        wo = W_ORIGIN + 3 * j
        wa = W_AXIS + 3 * j
        work[wo], work[wo + 1], work[wo + 2] = p0, p1, p2
        work[wa] = a00 * k0 + a01 * k1 + a02 * k2
        work[wa + 1] = a10 * k0 + a11 * k1 + a12 * k2
        work[wa + 2] = a20 * k0 + a21 * k1 + a22 * k2
        r00 = a00 * e00 + a01 * e10 + a02 * e20
        r01 = a00 * e01 + a01 * e11 + a02 * e21
        r02 = a00 * e02 + a01 * e12 + a02 * e22
        r10 = a10 * e00 + a11 * e10 + a12 * e20
        r11 = a10 * e01 + a11 * e11 + a12 * e21
        r12 = a10 * e02 + a11 * e12 + a12 * e22
        r20 = a20 * e00 + a21 * e10 + a22 * e20
        r21 = a20 * e01 + a21 * e11 + a22 * e21
        r22 = a20 * e02 + a21 * e12 + a22 * e22
        wr = W_LROT + 9 * j
        work[wr], work[wr + 1], work[wr + 2] = r00, r01, r02
        work[wr + 3], work[wr + 4], work[wr + 5] = r10, r11, r12
        work[wr + 6], work[wr + 7], work[wr + 8] = r20, r21, r22
        l0, l1, l2 = model[o + J_LEVER], model[o + J_LEVER + 1], model[o + J_LEVER + 2]
        wc = W_COM + 3 * j
        work[wc] = p0 + r00 * l0 + r01 * l1 + r02 * l2
        work[wc + 1] = p1 + r10 * l0 + r11 * l1 + r12 * l2
        work[wc + 2] = p2 + r20 * l0 + r21 * l1 + r22 * l2
    # the TCP frame on the last joint
    t0, t1, t2 = model[M_TCP_T], model[M_TCP_T + 1], model[M_TCP_T + 2]
    x0 = p0 + r00 * t0 + r01 * t1 + r02 * t2
    x1 = p1 + r10 * t0 + r11 * t1 + r12 * t2
    x2 = p2 + r20 * t0 + r21 * t1 + r22 * t2
    kin[K_POS], kin[K_POS + 1], kin[K_POS + 2] = x0, x1, x2
    for i in range(3):
        b0, b1, b2 = model[M_TCP_R + i], model[M_TCP_R + 3 + i], model[M_TCP_R + 6 + i]   # column i
        kin[K_ROT + i] = r00 * b0 + r01 * b1 + r02 * b2
        kin[K_ROT + 3 + i] = r10 * b0 + r11 * b1 + r12 * b2
        kin[K_ROT + 6 + i] = r20 * b0 + r21 * b1 + r22 * b2
    # Jacobian at the TCP: column j = (a_j x (x - o_j), a_j)
    n = N_JOINTS
    for j in range(n):
        wo = W_ORIGIN + 3 * j
        wa = W_AXIS + 3 * j
        ax, ay, az = work[wa], work[wa + 1], work[wa + 2]
        d0, d1, d2 = x0 - work[wo], x1 - work[wo + 1], x2 - work[wo + 2]
        kin[K_JAC + j] = ay * d2 - az * d1
        kin[K_JAC + n + j] = az * d0 - ax * d2
        kin[K_JAC + 2 * n + j] = ax * d1 - ay * d0
        kin[K_JAC + 3 * n + j] = ax
        kin[K_JAC + 4 * n + j] = ay
        kin[K_JAC + 5 * n + j] = az
    # gravity torque, outward sums of the links' first mass moments
    gx, gy, gz = gravity[0], gravity[1], gravity[2]
    s0, s1, s2, msum = 0.0, 0.0, 0.0, 0.0
    for j in range(n - 1, -1, -1):
        m = model[j * J_STRIDE + J_MASS]
        wc = W_COM + 3 * j
        s0 += m * work[wc]
        s1 += m * work[wc + 1]
        s2 += m * work[wc + 2]
        msum += m
        wo = W_ORIGIN + 3 * j
        wa = W_AXIS + 3 * j
        d0, d1, d2 = s0 - msum * work[wo], s1 - msum * work[wo + 1], s2 - msum * work[wo + 2]
        # d x gravity
        c0, c1, c2 = d1 * gz - d2 * gy, d2 * gx - d0 * gz, d0 * gy - d1 * gx
        kin[K_GRAV + j] = -(work[wa] * c0 + work[wa + 1] * c1 + work[wa + 2] * c2)


# ------------------------------------------------------------------ the object as the pair knows it
@njit(cache=True)
def estimate_object(kin, dq, params, out):
    """The object's pose and twist from every arm's forward kinematics (``kin``, rows of :func:`arm_kinematics`)
    and joint velocities ``dq`` (n, 7), each arm's rigid grasp (``params[k, P_GRASP_*]``: TCP pose in the object
    frame): ``out`` (OBJ_EST_SIZE,) receives the arms' mean (rotations averaged as quaternions, then normalised).
    The grasp's compliance and any slip are invisible to it, as to a real robot."""
    k = kin.shape[0]
    n = N_JOINTS
    px, py, pz = 0.0, 0.0, 0.0
    vx, vy, vz = 0.0, 0.0, 0.0
    ox, oy, oz = 0.0, 0.0, 0.0
    q0s, q1s, q2s, q3s = 0.0, 0.0, 0.0, 0.0
    for a in range(k):
        row = kin[a]
        par = params[a]
        # object rotation from this arm: Ro = Rh Rg^T
        ro00 = (row[K_ROT] * par[P_GRASP_ROT] + row[K_ROT + 1] * par[P_GRASP_ROT + 1]
                + row[K_ROT + 2] * par[P_GRASP_ROT + 2])
        ro01 = (row[K_ROT] * par[P_GRASP_ROT + 3] + row[K_ROT + 1] * par[P_GRASP_ROT + 4]
                + row[K_ROT + 2] * par[P_GRASP_ROT + 5])
        ro02 = (row[K_ROT] * par[P_GRASP_ROT + 6] + row[K_ROT + 1] * par[P_GRASP_ROT + 7]
                + row[K_ROT + 2] * par[P_GRASP_ROT + 8])
        ro10 = (row[K_ROT + 3] * par[P_GRASP_ROT] + row[K_ROT + 4] * par[P_GRASP_ROT + 1]
                + row[K_ROT + 5] * par[P_GRASP_ROT + 2])
        ro11 = (row[K_ROT + 3] * par[P_GRASP_ROT + 3] + row[K_ROT + 4] * par[P_GRASP_ROT + 4]
                + row[K_ROT + 5] * par[P_GRASP_ROT + 5])
        ro12 = (row[K_ROT + 3] * par[P_GRASP_ROT + 6] + row[K_ROT + 4] * par[P_GRASP_ROT + 7]
                + row[K_ROT + 5] * par[P_GRASP_ROT + 8])
        ro20 = (row[K_ROT + 6] * par[P_GRASP_ROT] + row[K_ROT + 7] * par[P_GRASP_ROT + 1]
                + row[K_ROT + 8] * par[P_GRASP_ROT + 2])
        ro21 = (row[K_ROT + 6] * par[P_GRASP_ROT + 3] + row[K_ROT + 7] * par[P_GRASP_ROT + 4]
                + row[K_ROT + 8] * par[P_GRASP_ROT + 5])
        ro22 = (row[K_ROT + 6] * par[P_GRASP_ROT + 6] + row[K_ROT + 7] * par[P_GRASP_ROT + 7]
                + row[K_ROT + 8] * par[P_GRASP_ROT + 8])
        g0, g1, g2 = par[P_GRASP_POS], par[P_GRASP_POS + 1], par[P_GRASP_POS + 2]
        rx = ro00 * g0 + ro01 * g1 + ro02 * g2               # COM -> grasp, world
        ry = ro10 * g0 + ro11 * g1 + ro12 * g2
        rz = ro20 * g0 + ro21 * g1 + ro22 * g2
        lx, ly, lz, wx, wy, wz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        for j in range(n):
            qd = dq[a, j]
            lx += row[K_JAC + j] * qd
            ly += row[K_JAC + n + j] * qd
            lz += row[K_JAC + 2 * n + j] * qd
            wx += row[K_JAC + 3 * n + j] * qd
            wy += row[K_JAC + 4 * n + j] * qd
            wz += row[K_JAC + 5 * n + j] * qd
        # v_com = v_tcp + w x (p_com - p_tcp) = v_tcp - w x r
        vx += lx - (wy * rz - wz * ry)
        vy += ly - (wz * rx - wx * rz)
        vz += lz - (wx * ry - wy * rx)
        px += row[K_POS] - rx
        py += row[K_POS + 1] - ry
        pz += row[K_POS + 2] - rz
        ox += wx
        oy += wy
        oz += wz
        # quaternion of Ro (Shepperd), into the running sum's hemisphere
        tr = ro00 + ro11 + ro22
        if tr > 0.0:
            s = math.sqrt(tr + 1.0) * 2.0
            qw, qx, qy, qz = 0.25 * s, (ro21 - ro12) / s, (ro02 - ro20) / s, (ro10 - ro01) / s
        elif ro00 > ro11 and ro00 > ro22:
            s = math.sqrt(1.0 + ro00 - ro11 - ro22) * 2.0
            qw, qx, qy, qz = (ro21 - ro12) / s, 0.25 * s, (ro01 + ro10) / s, (ro02 + ro20) / s
        elif ro11 > ro22:
            s = math.sqrt(1.0 + ro11 - ro00 - ro22) * 2.0
            qw, qx, qy, qz = (ro02 - ro20) / s, (ro01 + ro10) / s, 0.25 * s, (ro12 + ro21) / s
        else:
            s = math.sqrt(1.0 + ro22 - ro00 - ro11) * 2.0
            qw, qx, qy, qz = (ro10 - ro01) / s, (ro02 + ro20) / s, (ro12 + ro21) / s, 0.25 * s
        if a > 0 and qw * q0s + qx * q1s + qy * q2s + qz * q3s < 0.0:
            qw, qx, qy, qz = -qw, -qx, -qy, -qz
        q0s += qw
        q1s += qx
        q2s += qy
        q3s += qz
    nq = math.sqrt(q0s ** 2 + q1s ** 2 + q2s ** 2 + q3s ** 2)
    _quat_to(out, 3, q0s / nq, q1s / nq, q2s / nq, q3s / nq)
    out[0], out[1], out[2] = px / k, py / k, pz / k
    out[12], out[13], out[14] = vx / k, vy / k, vz / k
    out[15], out[16], out[17] = ox / k, oy / k, oz / k


# ------------------------------------------------------------------ the torque law of one arm
@njit(cache=True)
def _clip(v, cap):
    return cap if v > cap else (-cap if v < -cap else v)


@njit(cache=True)
def _bound_feedback_wrench(w, w_set, kin, params):
    """``w[W_WRENCH:+6] - w_set`` (the feedback's force and moment, world axes) clipped per TCP axis to
    ``params[P_FBWMAX:+6]``, in place; ``kin[K_ROT:]`` world_R_tcp row-major. Allocates nothing."""
    for blk in range(2):
        o = W_WRENCH + 3 * blk
        f0 = w[o] - w_set[3 * blk]
        f1 = w[o + 1] - w_set[3 * blk + 1]
        f2 = w[o + 2] - w_set[3 * blk + 2]
        c0 = _clip(kin[K_ROT] * f0 + kin[K_ROT + 3] * f1 + kin[K_ROT + 6] * f2, params[P_FBWMAX + 3 * blk])
        c1 = _clip(kin[K_ROT + 1] * f0 + kin[K_ROT + 4] * f1 + kin[K_ROT + 7] * f2, params[P_FBWMAX + 3 * blk + 1])
        c2 = _clip(kin[K_ROT + 2] * f0 + kin[K_ROT + 5] * f1 + kin[K_ROT + 8] * f2, params[P_FBWMAX + 3 * blk + 2])
        for r in range(3):
            w[o + r] = (w_set[3 * blk + r] + kin[K_ROT + 3 * r] * c0 + kin[K_ROT + 3 * r + 1] * c1
                        + kin[K_ROT + 3 * r + 2] * c2)


@njit(cache=True)
def torque_law(q, qd, kin, params, w_set, obj_est, work, tau_out, err_out, flags_out):
    """One arm's commanded torque (see :mod:`pair_controller.controller`); returns max |tau| / tau_max.

    ``kin``: the arm's row of :func:`arm_kinematics` for this cycle; ``w_set`` (6,): the wrench the hand applies
    before the impedance (force, moment about the TCP; world axes): the setpoint, plus co-manipulation's follow
    wrench when on. ``g + J^T w_set`` is the feed-forward; the rest (impedance, levelling, posture) is the feedback,
    clipped joint by joint to ``params[P_FBMAX:]``. ``obj_est`` (OBJ_EST_SIZE,): the object as the controller knows it.
    ``err_out`` (6,) receives the position and orientation errors, ``flags_out`` (N_FLAGS,) the first joint
    beyond its position / velocity limit (NO_JOINT if none). :func:`factor_jjt` has run on ``work`` this cycle.
    """
    n = N_JOINTS
    flags_out[F_POSITION] = NO_JOINT
    flags_out[F_VELOCITY] = NO_JOINT
    for j in range(n - 1, -1, -1):
        if q[j] <= params[P_QMIN + j] or q[j] >= params[P_QMAX + j]:
            flags_out[F_POSITION] = j
        if abs(qd[j]) > params[P_VMAX + j]:
            flags_out[F_VELOCITY] = j

    R = obj_est
    Rh = kin
    g0, g1, g2 = params[P_GRASP_POS], params[P_GRASP_POS + 1], params[P_GRASP_POS + 2]
    r0 = R[3] * g0 + R[4] * g1 + R[5] * g2
    r1 = R[6] * g0 + R[7] * g1 + R[8] * g2
    r2 = R[9] * g0 + R[10] * g1 + R[11] * g2
    wx, wy, wz = obj_est[15], obj_est[16], obj_est[17]
    e_p0 = obj_est[0] + r0 - kin[K_POS]
    e_p1 = obj_est[1] + r1 - kin[K_POS + 1]
    e_p2 = obj_est[2] + r2 - kin[K_POS + 2]
    v_g0 = obj_est[12] + wy * r2 - wz * r1
    v_g1 = obj_est[13] + wz * r0 - wx * r2
    v_g2 = obj_est[14] + wx * r1 - wy * r0
    for i in range(6):
        s = 0.0
        for j in range(n):
            s += kin[K_JAC + i * n + j] * qd[j]
        work[W_TWIST + i] = s
    # Rrel = (R Rg) Rh^T: the grasp frame the estimate implies against the TCP's
    for i in range(3):
        rg0, rg1, rg2 = 0.0, 0.0, 0.0
        for m in range(3):
            rim = R[3 + 3 * i + m]
            rg0 += rim * params[P_GRASP_ROT + 3 * m]
            rg1 += rim * params[P_GRASP_ROT + 3 * m + 1]
            rg2 += rim * params[P_GRASP_ROT + 3 * m + 2]
        for jj in range(3):
            work[W_RREL + 3 * i + jj] = (rg0 * Rh[K_ROT + 3 * jj] + rg1 * Rh[K_ROT + 3 * jj + 1]
                                         + rg2 * Rh[K_ROT + 3 * jj + 2])
    qw, qx, qy, qz = _mat_quat(work, W_RREL)
    ex, ey, ez = _quat_rotvec(qw, qx, qy, qz)

    kp, dp, kr, dr = params[P_KP], params[P_DP], params[P_KR], params[P_DR]
    w = work
    w[W_WRENCH] = w_set[0] + kp * e_p0 + dp * (v_g0 - work[W_TWIST])
    w[W_WRENCH + 1] = w_set[1] + kp * e_p1 + dp * (v_g1 - work[W_TWIST + 1])
    w[W_WRENCH + 2] = w_set[2] + kp * e_p2 + dp * (v_g2 - work[W_TWIST + 2])
    w[W_WRENCH + 3] = w_set[3] + kr * ex + dr * (wx - work[W_TWIST + 3])
    w[W_WRENCH + 4] = w_set[4] + kr * ey + dr * (wy - work[W_TWIST + 4])
    w[W_WRENCH + 5] = w_set[5] + kr * ez + dr * (wz - work[W_TWIST + 5])
    # levelling: rotate the object's z axis back to vertical (z_obj x e_z = (z_y, -z_x, 0)),
    # damp its tilting rate; yaw is left to the operator (or the pair's follow term)
    kl, dl = params[P_KLEVEL], params[P_DLEVEL]
    w[W_WRENCH + 3] += kl * R[3 + 5] - dl * wx
    w[W_WRENCH + 4] += -kl * R[3 + 2] - dl * wy
    if params[P_FBWON] != 0.0:
        _bound_feedback_wrench(w, w_set, Rh, params)

    # null-space posture, norm-bounded, projected with N = I - J^T (J J^T + reg I)^-1 J
    nrm = 0.0
    for j in range(n):
        t = params[P_KN + j] * (params[P_QPOST + j] - q[j]) - params[P_DN + j] * qd[j]
        work[W_TAU0 + j] = t
        nrm += t * t
    nrm = math.sqrt(nrm)
    if nrm > params[P_NULLMAX]:
        sc = params[P_NULLMAX] / nrm
        for j in range(n):
            work[W_TAU0 + j] *= sc
    for i in range(6):
        s = 0.0
        for j in range(n):
            s += kin[K_JAC + i * n + j] * work[W_TAU0 + j]
        work[W_B + i] = s
    solve_jjt(work)           # W_X = (J J^T + reg I)^-1 J tau0 (factor_jjt ran this cycle)

    worst = 0.0
    for j in range(n):
        ff = kin[K_GRAV + j]
        fb = work[W_TAU0 + j]
        for i in range(6):
            a = kin[K_JAC + i * n + j]
            ff += a * w_set[i]
            fb += a * (w[W_WRENCH + i] - w_set[i] - work[W_X + i])
        cap = params[P_FBMAX + j]
        if fb > cap:
            fb = cap
        elif fb < -cap:
            fb = -cap
        t = ff + fb
        tau_out[j] = t
        ratio = abs(t) / params[P_TAUMAX + j]
        if not ratio <= worst:          # NaN propagates as a trip
            worst = ratio
    err_out[0], err_out[1], err_out[2] = e_p0, e_p1, e_p2
    err_out[3], err_out[4], err_out[5] = ex, ey, ez
    return worst


# ------------------------------------------------------------------ one cycle of the pair
@njit(cache=True)
def pair_cycle(q, dq, tau_j, sensed, model, params, active, use_truth, truth, pair, pair_state, arm_state, advance,
               w_set, w_total, kin, work, obj_est, tau_out, err_out, flags_out, ratio_out):
    """One 1 ms control cycle of every arm in one call.

    Per-arm arrays are stacked on a first axis of length n_arms: ``q``, ``dq`` (n, 7) rad, rad/s; ``tau_j`` (n, 7)
    Nm the measured link-side joint torques, read only with ``sensed`` (and by the co-manipulation); ``model``
    (n, N_MODEL), ``params`` (n, N_PARAMS), ``w_set`` (n, 6) the wrench setpoints (world axes), ``kin`` (n,
    N_KIN) and ``work`` (n, N_WORK) outputs / scratch, ``tau_out`` (n, 7), ``err_out`` (n, 6), ``flags_out``
    (n, N_FLAGS), ``ratio_out`` (n,) (max |tau| / tau_max). Every arm's kinematics are computed; the object
    estimate (``obj_est``) is the mean of their forward kinematics, or ``truth`` (OBJ_EST_SIZE,) when
    ``use_truth``. With ``pair[PA_ON]`` and ``advance`` the pair's co-manipulation (:func:`pair_follow`, state
    ``pair_state``, ``arm_state``; its push from ``tau_j`` when ``sensed`` and ``pair[PA_SENSORS]``) adds its
    wrench to the setpoints; ``w_total`` (n, 6) receives what each arm's law applies.
    The torque law runs for the ``active`` arms; inactive arms' outputs are left as they were.
    """
    na = q.shape[0]
    for k in range(na):
        arm_kinematics(model[k], q[k], params[k, P_GRAVITY:P_GRAVITY + 3], kin[k], work[k])
        factor_jjt(kin[k], params[k, P_REG], work[k])
    if use_truth:
        for i in range(OBJ_EST_SIZE):
            obj_est[i] = truth[i]
    else:
        estimate_object(kin, dq, params, obj_est)
    if pair[PA_ON] != 0.0 and advance:
        pair_follow(obj_est, params, pair, pair_state, w_total, kin, work, tau_j, sensed, w_set, model, dq, arm_state)
        for k in range(na):
            for i in range(6):
                w_total[k, i] += w_set[k, i]
    else:
        for k in range(na):
            for i in range(6):
                w_total[k, i] = w_set[k, i]
    for k in range(na):
        if active[k]:
            ratio_out[k] = torque_law(q[k], dq[k], kin[k], params[k], w_total[k], obj_est, work[k], tau_out[k],
                                      err_out[k], flags_out[k])


@njit(cache=True)
def inertial_all(q, dq, qdd, model, params, kin, work, out):
    """:func:`arm_inertial_torque` of every arm at ``q``, ``dq``, ``qdd`` (n, 7) into ``out`` (n, 7), for tests."""
    for k in range(q.shape[0]):
        arm_kinematics(model[k], q[k], params[k, P_GRAVITY:P_GRAVITY + 3], kin[k], work[k])
        arm_inertial_torque(model[k], dq[k], qdd[k], work[k])
        for j in range(N_JOINTS):
            out[k, j] = work[k, W_TAUIN + j]


@njit(cache=True)
def kinematics_all(q, model, params, kin, work):
    """:func:`arm_kinematics` of every arm (the model alone, no law): for tests and hosts that want the pose."""
    for k in range(q.shape[0]):
        arm_kinematics(model[k], q[k], params[k, P_GRAVITY:P_GRAVITY + 3], kin[k], work[k])

"""Compiled (numba) inner loops of the 1 kHz step: the arm torque law and the operator's wrench.

Only this module imports numba. The kernels read MuJoCo's arrays in place (``qpos``, ``qvel``,
``xpos``, ``xmat``, ``xquat`` and the Jacobians MuJoCo just filled) and write preallocated
outputs, so one control cycle costs a few microseconds instead of tens in numpy calls.
Their maths is documented (and mirrored in plain numpy by the tests) in
:mod:`dual_arm_sim.controller` and :mod:`dual_arm_sim.operator`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ['torque_law', 'operator_wrench', 'quat_rotvec', 'mat_rotvec']

# layout of the float parameter vector of torque_law
P_KP, P_DP, P_KR, P_DR, P_NULLMAX, P_REG, P_MSUB = range(7)
P_GRASP_POS = 7          # 3 entries
P_GRASP_ROT = 10         # 9 entries, row-major
P_KN = 19                # 7 entries
P_DN = 26                # 7 entries
P_QPOST = 33             # 7 entries
P_TAUMAX = 40            # 7 entries
P_GRAVITY = 47           # 3 entries
N_PARAMS = 50
# layout of the int index vector: qpos adr (7), dof adr (7), tcp body, object body, object dof
I_QADR, I_DADR, I_TCP, I_OBJ, I_ODOF = 0, 7, 14, 15, 16
N_INDEX = 17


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
def mat_rotvec(r):
    """Rotation vector of a 3×3 rotation matrix (via its quaternion, Shepperd's method)."""
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        w = 0.25 * s
        x = (r[2, 1] - r[1, 2]) / s
        y = (r[0, 2] - r[2, 0]) / s
        z = (r[1, 0] - r[0, 1]) / s
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2.0
        w = (r[2, 1] - r[1, 2]) / s
        x = 0.25 * s
        y = (r[0, 1] + r[1, 0]) / s
        z = (r[0, 2] + r[2, 0]) / s
    elif r[1, 1] > r[2, 2]:
        s = math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2.0
        w = (r[0, 2] - r[2, 0]) / s
        x = (r[0, 1] + r[1, 0]) / s
        y = 0.25 * s
        z = (r[1, 2] + r[2, 1]) / s
    else:
        s = math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2.0
        w = (r[1, 0] - r[0, 1]) / s
        x = (r[0, 2] + r[2, 0]) / s
        y = (r[1, 2] + r[2, 1]) / s
        z = 0.25 * s
    return quat_rotvec(w, x, y, z)


@njit(cache=True)
def torque_law(qpos, qvel, xpos, xmat, jacp, jacr, jacs, params, index, f_set,
               tau_out, err_out):
    """One arm's commanded torque (see :mod:`dual_arm_sim.controller`); returns max |tau|/tau_max.

    ``jacp``/``jacr``: 3×nv TCP Jacobian, ``jacs``: 3×nv link1-subtree COM Jacobian (MuJoCo's,
    filled this cycle). ``err_out`` (6,) receives the position and orientation errors.
    """
    n = 7
    J = np.empty((6, n))
    q = np.empty(n)
    qd = np.empty(n)
    g = np.empty(n)
    gx, gy, gz = params[P_GRAVITY], params[P_GRAVITY + 1], params[P_GRAVITY + 2]
    msub = params[P_MSUB]
    for j in range(n):
        qa = index[I_QADR + j]
        da = index[I_DADR + j]
        q[j] = qpos[qa]
        qd[j] = qvel[da]
        for i in range(3):
            J[i, j] = jacp[i, da]
            J[3 + i, j] = jacr[i, da]
        g[j] = -msub * (gx * jacs[0, da] + gy * jacs[1, da] + gz * jacs[2, da])

    tcp = index[I_TCP]
    obj = index[I_OBJ]
    odof = index[I_ODOF]
    R = xmat[obj].reshape((3, 3))
    Rh = xmat[tcp].reshape((3, 3))
    gp = params[P_GRASP_POS:P_GRASP_POS + 3]
    Rg = params[P_GRASP_ROT:P_GRASP_ROT + 9].reshape((3, 3))
    r = R @ gp
    wl = qvel[odof + 3:odof + 6]
    w_obj = R @ wl
    e_p = np.empty(3)
    ed_p = np.empty(3)
    for i in range(3):
        e_p[i] = xpos[obj, i] + r[i] - xpos[tcp, i]
    v_g0 = qvel[odof] + w_obj[1] * r[2] - w_obj[2] * r[1]
    v_g1 = qvel[odof + 1] + w_obj[2] * r[0] - w_obj[0] * r[2]
    v_g2 = qvel[odof + 2] + w_obj[0] * r[1] - w_obj[1] * r[0]
    twist = J @ qd
    ed_p[0] = v_g0 - twist[0]
    ed_p[1] = v_g1 - twist[1]
    ed_p[2] = v_g2 - twist[2]
    Rrel = (R @ Rg) @ Rh.T
    ex, ey, ez = mat_rotvec(Rrel)

    kp, dp, kr, dr = params[P_KP], params[P_DP], params[P_KR], params[P_DR]
    wrench = np.empty(6)
    for i in range(3):
        wrench[i] = f_set[i] + kp * e_p[i] + dp * ed_p[i]
    wrench[3] = kr * ex + dr * (w_obj[0] - twist[3])
    wrench[4] = kr * ey + dr * (w_obj[1] - twist[4])
    wrench[5] = kr * ez + dr * (w_obj[2] - twist[5])
    tau = g + J.T @ wrench

    # null-space posture, norm-bounded, projected with N = I - J^T (J J^T + reg I)^-1 J
    tau0 = np.empty(n)
    nrm = 0.0
    for j in range(n):
        tau0[j] = params[P_KN + j] * (params[P_QPOST + j] - q[j]) - params[P_DN + j] * qd[j]
        nrm += tau0[j] * tau0[j]
    nrm = math.sqrt(nrm)
    if nrm > params[P_NULLMAX]:
        sc = params[P_NULLMAX] / nrm
        for j in range(n):
            tau0[j] *= sc
    A = J @ J.T
    for i in range(6):
        A[i, i] += params[P_REG]
    b = J @ tau0
    # Cholesky solve A x = b (A symmetric positive definite, 6x6)
    L = np.zeros((6, 6))
    for i in range(6):
        for k in range(i + 1):
            s = A[i, k]
            for m in range(k):
                s -= L[i, m] * L[k, m]
            if i == k:
                L[i, i] = math.sqrt(s)
            else:
                L[i, k] = s / L[k, k]
    y = np.empty(6)
    for i in range(6):
        s = b[i]
        for m in range(i):
            s -= L[i, m] * y[m]
        y[i] = s / L[i, i]
    x = np.empty(6)
    for i in range(5, -1, -1):
        s = y[i]
        for m in range(i + 1, 6):
            s -= L[m, i] * x[m]
        x[i] = s / L[i, i]
    tau += tau0 - J.T @ x

    worst = 0.0
    for j in range(n):
        tau_out[j] = tau[j]
        ratio = abs(tau[j]) / params[P_TAUMAX + j]
        if not ratio <= worst:          # NaN propagates as a trip
            worst = ratio
    err_out[0], err_out[1], err_out[2] = e_p[0], e_p[1], e_p[2]
    err_out[3], err_out[4], err_out[5] = ex, ey, ez
    return worst


@njit(cache=True)
def operator_wrench(xpos, xquat, xmat, qvel, obj, odof, target, gains, out):
    """The operator's PD wrench on the object (see :mod:`dual_arm_sim.operator`).

    ``target``: position (3), quaternion (4), velocity (3), angular velocity (3), world frame.
    ``gains``: kp, dp, kr, dr, force_max, torque_max. ``out`` (6,): force, torque (world).
    """
    kp, dp, kr, dr, fmax, tmax = gains[0], gains[1], gains[2], gains[3], gains[4], gains[5]
    R = xmat[obj].reshape((3, 3))
    w = R @ qvel[odof + 3:odof + 6]
    # q_err = q_target * conj(q)
    aw, ax, ay, az = target[3], target[4], target[5], target[6]
    bw, bx, by, bz = xquat[obj, 0], -xquat[obj, 1], -xquat[obj, 2], -xquat[obj, 3]
    ew = aw * bw - ax * bx - ay * by - az * bz
    ex = aw * bx + ax * bw + ay * bz - az * by
    ey = aw * by - ax * bz + ay * bw + az * bx
    ez = aw * bz + ax * by - ay * bx + az * bw
    rx, ry, rz = quat_rotvec(ew, ex, ey, ez)
    rv = (rx, ry, rz)
    fn = 0.0
    tn = 0.0
    for i in range(3):
        out[i] = kp * (target[i] - xpos[obj, i]) + dp * (target[7 + i] - qvel[odof + i])
        out[3 + i] = kr * rv[i] + dr * (target[10 + i] - w[i])
        fn += out[i] * out[i]
        tn += out[3 + i] * out[3 + i]
    fn = math.sqrt(fn)
    tn = math.sqrt(tn)
    if fn > fmax:
        for i in range(3):
            out[i] *= fmax / fn
    if tn > tmax:
        for i in range(3):
            out[3 + i] *= tmax / tn

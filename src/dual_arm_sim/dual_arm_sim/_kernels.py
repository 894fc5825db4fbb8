"""Compiled (numba) inner loops of the 1 kHz step: the arm torque law, its actuation and the operator's wrench.

Only this module and :mod:`dual_arm_sim.rotations` (its rotation helpers) use numba. The kernels read MuJoCo's arrays in place (``qpos``, ``qvel``,
``xpos``, ``xmat``, ``xquat`` and the Jacobians MuJoCo just filled) and write preallocated
outputs, so one control cycle costs a few microseconds instead of tens in numpy calls.
Their maths is documented (and mirrored in plain numpy by the tests) in
:mod:`dual_arm_sim.controller` and :mod:`dual_arm_sim.operator`.
"""

from __future__ import annotations

import math

import numpy as np
from capacity_core.kernel_cache import KernelCache

from . import model, rotations
from .model import N_JOINTS
from .rotations import mat_quat, mat_rotvec, quat_rotvec

# the cache rule of every kernel module (capacity_core.kernel_cache): keyed on this file, model.py (N_JOINTS)
# and rotations.py (its compiled rotation helpers)
KERNEL_CACHE = KernelCache(__file__, model, rotations)
njit = KERNEL_CACHE.njit

__all__ = ['torque_law', 'actuate', 'control_all', 'actuate_all', 'operator_wrench', 'person_wrench', 'pair_follow',
           'estimate_object', 'ground_truth_object']

# layout of the float parameter vector of torque_law
P_KP, P_DP, P_KR, P_DR, P_NULLMAX, P_REG, P_MSUB = range(7)
P_GRASP_POS = 7          # 3 entries
P_GRASP_ROT = 10         # 9 entries, row-major
P_KN = 19                # 7 entries
P_DN = 26                # 7 entries
P_QPOST = 33             # 7 entries
P_TAUMAX = 40            # 7 entries
P_GRAVITY = 47           # 3 entries
P_QMIN = 50              # 7 entries: position limits that trip the reflex (-inf: none)
P_QMAX = 57              # 7 entries (inf: none)
P_VMAX = 64              # 7 entries: velocity limits that trip the reflex (inf: none)
P_KLEVEL, P_DLEVEL = 71, 72   # this arm's part of the pair's levelling stiffness / damping
N_PARAMS = 73
# layout of the int flags output of torque_law: each entry is a joint index (0..N_JOINTS-1), never a
# count or a status: the first joint past its position limit (F_POSITION), past its velocity limit
# (F_VELOCITY); NO_JOINT: none. The kernels return no status codes (torque_law returns max |tau|/tau_max).
F_POSITION, F_VELOCITY = 0, 1
N_FLAGS = 2
NO_JOINT = -1
# layout of the int index vector: qpos adr (7), dof adr (7), tcp body
I_QADR, I_DADR, I_TCP = 0, 7, 14
N_INDEX = 15
# layout of an object estimate: position (3), rotation row-major (9), COM velocity (3), angular
# velocity (3), all world frame
OBJ_EST_SIZE = 18


@njit(cache=True)
def torque_law(qpos, qvel, xpos, xmat, jacp, jacr, jacs, params, index, w_set, obj_est,
               tau_out, err_out, flags_out):
    """One arm's commanded torque (see :mod:`dual_arm_sim.controller`); returns max |tau|/tau_max.

    ``jacp``/``jacr``: 3×nv TCP Jacobian, ``jacs``: 3×nv link1-subtree COM Jacobian (MuJoCo's,
    filled this cycle). ``w_set`` (6,): the wrench setpoint (force, moment about the TCP; world
    axes). ``obj_est`` (18,): the controller's estimate of the object (see :data:`OBJ_EST_SIZE`).
    ``err_out`` (6,) receives the position and orientation errors, ``flags_out`` (N_FLAGS,) the
    first joint beyond its position / velocity limit (NO_JOINT if none).
    """
    n = N_JOINTS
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
    flags_out[F_POSITION] = NO_JOINT
    flags_out[F_VELOCITY] = NO_JOINT
    for j in range(n - 1, -1, -1):
        if q[j] <= params[P_QMIN + j] or q[j] >= params[P_QMAX + j]:
            flags_out[F_POSITION] = j
        if abs(qd[j]) > params[P_VMAX + j]:
            flags_out[F_VELOCITY] = j

    tcp = index[I_TCP]
    R = obj_est[3:12].copy().reshape((3, 3))
    Rh = xmat[tcp].reshape((3, 3))
    gp = params[P_GRASP_POS:P_GRASP_POS + 3]
    Rg = params[P_GRASP_ROT:P_GRASP_ROT + 9].reshape((3, 3))
    r = R @ gp
    w_obj = obj_est[15:18]
    e_p = np.empty(3)
    ed_p = np.empty(3)
    for i in range(3):
        e_p[i] = obj_est[i] + r[i] - xpos[tcp, i]
    v_g0 = obj_est[12] + w_obj[1] * r[2] - w_obj[2] * r[1]
    v_g1 = obj_est[13] + w_obj[2] * r[0] - w_obj[0] * r[2]
    v_g2 = obj_est[14] + w_obj[0] * r[1] - w_obj[1] * r[0]
    twist = J @ qd
    ed_p[0] = v_g0 - twist[0]
    ed_p[1] = v_g1 - twist[1]
    ed_p[2] = v_g2 - twist[2]
    Rrel = (R @ Rg) @ Rh.T
    ex, ey, ez = mat_rotvec(Rrel)

    kp, dp, kr, dr = params[P_KP], params[P_DP], params[P_KR], params[P_DR]
    wrench = np.empty(6)
    for i in range(3):
        wrench[i] = w_set[i] + kp * e_p[i] + dp * ed_p[i]
    wrench[3] = w_set[3] + kr * ex + dr * (w_obj[0] - twist[3])
    wrench[4] = w_set[4] + kr * ey + dr * (w_obj[1] - twist[4])
    wrench[5] = w_set[5] + kr * ez + dr * (w_obj[2] - twist[5])
    # levelling: rotate the object's z axis back to vertical (z_obj x e_z = (z_y, -z_x, 0)),
    # damp its tilting rate; yaw is left to the operator
    kl, dl = params[P_KLEVEL], params[P_DLEVEL]
    wrench[3] += kl * R[1, 2] - dl * w_obj[0]
    wrench[4] += -kl * R[0, 2] - dl * w_obj[1]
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
    # Cholesky solve A x = b (A symmetric positive definite, 6x6). Not the map's _map_kernels._chol6:
    # the simulated robot imports nothing of the experiment tooling.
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
def _rotvec_to_target(target, xquat, obj):
    """Rotation vector (world) from body ``obj``'s orientation to the target's (``target[3:7]``, w x y z):
    that of q_target * conj(q)."""
    aw, ax, ay, az = target[3], target[4], target[5], target[6]
    bw, bx, by, bz = xquat[obj, 0], -xquat[obj, 1], -xquat[obj, 2], -xquat[obj, 3]
    ew = aw * bw - ax * bx - ay * by - az * bz
    ex = aw * bx + ax * bw + ay * bz - az * by
    ey = aw * by - ax * bz + ay * bw + az * bx
    ez = aw * bz + ax * by - ay * bx + az * bw
    return quat_rotvec(ew, ex, ey, ez)


@njit(cache=True)
def operator_wrench(xpos, xquat, xmat, qvel, obj, odof, target, gains, out):
    """The operator's PD wrench on the object (see :mod:`dual_arm_sim.operator`).

    ``target``: position (3), quaternion (4), velocity (3), angular velocity (3), world frame.
    ``gains``: kp, dp, kr, dr, force_max, torque_max. ``out`` (6,): force, torque (world).
    """
    kp, dp, kr, dr, fmax, tmax = gains[0], gains[1], gains[2], gains[3], gains[4], gains[5]
    R = xmat[obj].reshape((3, 3))
    w = R @ qvel[odof + 3:odof + 6]
    rx, ry, rz = _rotvec_to_target(target, xquat, obj)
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


# person_wrench's parameters (Operator builds them from PersonGains)
PP_KI, PP_DI, PP_KRI, PP_DRI = 0, 1, 2, 3        # intrinsic (undelayed) impedance: N/m, N s/m, Nm/rad, Nm s/rad
PP_KV, PP_DV, PP_KRV, PP_DRV = 4, 5, 6, 7        # voluntary (delayed) correction gains
PP_ALPHA = 8                                     # first-order low pass per step: dt * 2 pi f_c / (1 + dt * 2 pi f_c)
PP_FMAX, PP_TMAX = 9, 10                         # N, Nm: caps of what the person applies at the handle
PP_HANDLE = 11                                   # (3,) the person's grasp point, object frame
N_PERSON_PARAMS = 14
PERSON_ERR = 12                                  # per history row: pos err, rot err, vel err, ang vel err (world)


@njit(cache=True)
def person_wrench(xpos, xquat, xmat, qvel, obj, odof, target, params, history, head, delay_steps, voluntary,
                  out):
    """A person guiding the object by a handle (see :class:`dual_arm_sim.operator.PersonGains`).

    Force at the handle point (object frame ``params[PP_HANDLE:]``) = the intrinsic impedance toward the
    intended handle pose (the target carried rigidly) on the present state, plus the voluntary correction:
    a PD on the error the person saw ``delay_steps`` steps ago, through a first-order low pass
    (``voluntary`` (6,), the filter's state, updated in place). ``history`` (n, PERSON_ERR) is a ring buffer
    of the errors, ``head`` the row written this step (the caller advances it). Both parts summed, then
    capped at ``PP_FMAX`` / ``PP_TMAX``. ``out`` (12,): the person's force and torque at the handle (world),
    then the equivalent force and torque about the object's centre of mass (for ``xfrc_applied``).
    """
    R = xmat[obj].reshape((3, 3))
    w = R @ qvel[odof + 3:odof + 6]
    Rt = _quat_mat(target[3], target[4], target[5], target[6])
    h = params[PP_HANDLE:PP_HANDLE + 3]
    r = R @ h
    rt = Rt @ h
    rx, ry, rz = _rotvec_to_target(target, xquat, obj)
    row = history[head]
    row[3], row[4], row[5] = rx, ry, rz
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        v_h = qvel[odof + i] + w[j] * r[k] - w[k] * r[j]
        v_t = target[7 + i] + target[10 + j] * rt[k] - target[10 + k] * rt[j]
        row[i] = target[i] + rt[i] - xpos[obj, i] - r[i]
        row[6 + i] = v_t - v_h
        row[9 + i] = target[10 + i] - w[i]
    seen = history[(head - delay_steps) % history.shape[0]]
    alpha = params[PP_ALPHA]
    f = np.empty(3)
    t = np.empty(3)
    fn = 0.0
    tn = 0.0
    for i in range(3):
        voluntary[i] += alpha * (params[PP_KV] * seen[i] + params[PP_DV] * seen[6 + i] - voluntary[i])
        voluntary[3 + i] += alpha * (params[PP_KRV] * seen[3 + i] + params[PP_DRV] * seen[9 + i] - voluntary[3 + i])
        f[i] = params[PP_KI] * row[i] + params[PP_DI] * row[6 + i] + voluntary[i]
        t[i] = params[PP_KRI] * row[3 + i] + params[PP_DRI] * row[9 + i] + voluntary[3 + i]
        fn += f[i] * f[i]
        tn += t[i] * t[i]
    fn = math.sqrt(fn)
    tn = math.sqrt(tn)
    fs = params[PP_FMAX] / fn if fn > params[PP_FMAX] else 1.0
    ts = params[PP_TMAX] / tn if tn > params[PP_TMAX] else 1.0
    for i in range(3):
        out[i] = f[i] * fs
        out[3 + i] = t[i] * ts
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        out[6 + i] = out[i]
        out[9 + i] = out[3 + i] + r[j] * out[k] - r[k] * out[j]


@njit(cache=True)
def ground_truth_object(xpos, xmat, qvel, obj, odof, out):
    """The simulator's true object state in the :data:`OBJ_EST_SIZE` layout (the ideal switch)."""
    R = xmat[obj].reshape((3, 3))
    for i in range(3):
        out[i] = xpos[obj, i]
        out[12 + i] = qvel[odof + i]
    for k in range(9):
        out[3 + k] = xmat[obj, k]
    w = R @ qvel[odof + 3:odof + 6]      # the free joint's angular velocity is in the body frame
    for i in range(3):
        out[15 + i] = w[i]


@njit(cache=True)
def estimate_object(xpos, xmat, qvel, tcp_ids, dof_adr, jacps, jacrs, grasp_pos, grasp_rot, out):
    """The object's pose and twist as a controller knows them: from every arm's joint encoders.

    Each arm's forward kinematics (its TCP pose ``xpos``/``xmat`` and twist ``J(q) qd``) and its
    rigid grasp (``grasp_pos`` (k, 3), ``grasp_rot`` (k, 3, 3): TCP pose in the object frame) give
    one estimate of the object; ``out`` (OBJ_EST_SIZE,) receives their mean (rotations averaged
    as quaternions, then normalised). No simulator ground truth enters: the grasp compliance is
    invisible to it, as to a real robot.
    """
    k = tcp_ids.shape[0]
    pos = np.zeros(3)
    vel = np.zeros(3)
    omg = np.zeros(3)
    qsum = np.zeros(4)
    for a in range(k):
        tcp = tcp_ids[a]
        Rh = xmat[tcp].reshape((3, 3))
        Ro = Rh @ grasp_rot[a].T                       # object rotation from this arm
        r = Ro @ grasp_pos[a]                          # COM -> grasp, world
        v = np.zeros(3)
        w = np.zeros(3)
        for i in range(3):
            for j in range(N_JOINTS):
                v[i] += jacps[a, i, dof_adr[a, j]] * qvel[dof_adr[a, j]]
                w[i] += jacrs[a, i, dof_adr[a, j]] * qvel[dof_adr[a, j]]
        # v_com = v_tcp + w x (p_com - p_tcp) = v_tcp - w x r
        vel[0] += v[0] - (w[1] * r[2] - w[2] * r[1])
        vel[1] += v[1] - (w[2] * r[0] - w[0] * r[2])
        vel[2] += v[2] - (w[0] * r[1] - w[1] * r[0])
        for i in range(3):
            pos[i] += xpos[tcp, i] - r[i]
            omg[i] += w[i]
        qw, qx, qy, qz = mat_quat(Ro)
        if a > 0 and qw * qsum[0] + qx * qsum[1] + qy * qsum[2] + qz * qsum[3] < 0.0:
            qw, qx, qy, qz = -qw, -qx, -qy, -qz        # same hemisphere before averaging
        qsum[0] += qw
        qsum[1] += qx
        qsum[2] += qy
        qsum[3] += qz
    n = math.sqrt(qsum[0] ** 2 + qsum[1] ** 2 + qsum[2] ** 2 + qsum[3] ** 2)
    R = _quat_mat(qsum[0] / n, qsum[1] / n, qsum[2] / n, qsum[3] / n)
    for i in range(3):
        out[i] = pos[i] / k
        out[12 + i] = vel[i] / k
        out[15 + i] = omg[i] / k
    for i in range(3):
        for j in range(3):
            out[3 + 3 * i + j] = R[i, j]


@njit(cache=True)
def _quat_mat(w, x, y, z):
    R = np.empty((3, 3))
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)
    return R


@njit(cache=True)
def actuate(tau_cmd, pending, tau_app, primed, max_step, tau_max, qvel, dof_adr, fc_coulomb, fc_viscous,
            fc_speed, fc_on, ctrl, actuator_ids):
    """One arm's motor torque for this cycle from its command (see :mod:`dual_arm_sim.actuation`).

    ``pending`` (delay + 1, 7): the commands of the last ``delay`` cycles, oldest first (updated);
    ``tau_app`` (7,): the motor torque, moved toward ``pending[0]`` by at most ``max_step`` Nm and
    clipped to ``±tau_max`` (updated); ``primed`` False: the first cycle after the start-up hold, every
    buffer starts at the command. ``ctrl[actuator_ids]`` receives the motor torque plus the robot's
    friction compensation ``fc_coulomb tanh(qd / fc_speed) + fc_viscous qd`` (if ``fc_on``), clipped
    to ``±tau_max``.
    """
    n = tau_cmd.shape[0]
    delay = pending.shape[0] - 1
    if not primed:
        for k in range(delay + 1):
            for j in range(n):
                pending[k, j] = tau_cmd[j]
        for j in range(n):
            tau_app[j] = tau_cmd[j]
    for j in range(n):
        pending[delay, j] = tau_cmd[j]
    for j in range(n):
        s = pending[0, j] - tau_app[j]
        if s < -max_step:          # np.clip's order: max with the lower bound, then min with the upper
            s = -max_step
        if s > max_step:
            s = max_step
        tau_app[j] += s
    for k in range(delay):
        for j in range(n):
            pending[k, j] = pending[k + 1, j]
    for j in range(n):
        lim = tau_max[j]
        u = tau_app[j]
        if u < -lim:
            u = -lim
        if u > lim:
            u = lim
        tau_app[j] = u
        if fc_on:
            qd = qvel[dof_adr[j]]
            u = u + fc_coulomb[j] * math.tanh(qd / fc_speed) + fc_viscous[j] * qd
            if u < -lim:
                u = -lim
            if u > lim:
                u = lim
        ctrl[actuator_ids[j]] = u


# state estimates of control_all (HardwareSpec.state_estimate)
EST_FORWARD_KINEMATICS, EST_GROUND_TRUTH = 0, 1


# co-manipulation (pair_follow): parameters ...
PA_ON, PA_DT, PA_K, PA_D, PA_KYAW, PA_DYAW = 0, 1, 2, 3, 4, 5   # on flag; s; box impedance N/m, N s/m, Nm/rad, Nm s/rad
PA_MASS = 6              # 3: the admittance's virtual mass per world axis (kg)
PA_DAMP = 9              # 3: its virtual damping per axis (N s/m)
PA_IYAW, PA_DAYAW = 12, 13   # yaw: virtual inertia (kg m^2), damping (Nm s/rad)
PA_HANDLE = 14           # 3: where a person holds the object (object frame): their push there turns nothing
N_PAIR_PARAMS = 17
# ... and state: the box setpoint the pair holds, moved by the estimated push
PS_INIT, PS_POS, PS_VEL, PS_YAW, PS_YAWRATE = 0, 1, 4, 7, 8
PS_PUSH = 9              # 4: the estimated push on the object (force (3), yaw moment), world
N_PAIR_STATE = 13


@njit(cache=True)
def pair_follow(obj_est, grasp_pos, pair, state, w_pair):
    """The pair holds the object at a setpoint and follows a push (see :mod:`dual_arm_sim.controller`).

    A box impedance pulls the estimated object (position and yaw) to the setpoint ``state``; the push on the
    object is estimated as what that impedance resists (the quasi-static balance of the box's wrench: the
    weight is the split's, so the rest is someone pushing), and an admittance (virtual mass and damping per
    axis) moves the setpoint with it: the object goes where it is pushed and stays where it is left. The
    first call starts the setpoint at the estimate. The yaw setpoint follows the person's couple only: the
    moment the impedance resists minus that of the estimated push force applied at the handle
    (``pair[PA_HANDLE:]``). ``state[PS_PUSH:]``: that push force and couple. ``w_pair`` (n, 6): each arm's part (force, moment about
    its TCP, world): the force shared equally, the moments making the net wrench the box impedance's at the
    centre of mass.
    """
    n = w_pair.shape[0]
    R = obj_est[3:12].reshape((3, 3))
    yaw = math.atan2(R[1, 0], R[0, 0])
    if state[PS_INIT] == 0.0:
        for i in range(3):
            state[PS_POS + i] = obj_est[i]
            state[PS_VEL + i] = 0.0
        state[PS_YAW] = yaw
        state[PS_YAWRATE] = 0.0
        state[PS_INIT] = 1.0
    dt = pair[PA_DT]
    f = np.empty(3)
    for i in range(3):
        f[i] = pair[PA_K] * (state[PS_POS + i] - obj_est[i]) + pair[PA_D] * (state[PS_VEL + i] - obj_est[12 + i])
    e_yaw = state[PS_YAW] - yaw
    e_yaw = math.atan2(math.sin(e_yaw), math.cos(e_yaw))
    t_yaw = pair[PA_KYAW] * e_yaw + pair[PA_DYAW] * (state[PS_YAWRATE] - obj_est[17])
    # the push the impedance resists moves the setpoint (semi-implicit Euler)
    for i in range(3):
        push = -f[i]
        state[PS_PUSH + i] = push
        state[PS_VEL + i] += dt * (push - pair[PA_DAMP + i] * state[PS_VEL + i]) / pair[PA_MASS + i]
        state[PS_POS + i] += dt * state[PS_VEL + i]
    # the yaw the person means is their couple: the moment of the push about the centre of mass minus that
    # of its force at the handle (a sideways push at the handle moves the object, it does not turn it)
    rh = R @ pair[PA_HANDLE:PA_HANDLE + 3]
    couple = -t_yaw - (rh[0] * state[PS_PUSH + 1] - rh[1] * state[PS_PUSH])
    state[PS_PUSH + 3] = couple
    state[PS_YAWRATE] += dt * (couple - pair[PA_DAYAW] * state[PS_YAWRATE]) / pair[PA_IYAW]
    state[PS_YAW] += dt * state[PS_YAWRATE]
    for k in range(n):
        r = R @ grasp_pos[k]
        for i in range(3):
            w_pair[k, i] = f[i] / n
        # m_k = -r_k x f / n (the force acts at the centre of mass), plus the yaw moment's share
        w_pair[k, 3] = -(r[1] * f[2] - r[2] * f[1]) / n
        w_pair[k, 4] = -(r[2] * f[0] - r[0] * f[2]) / n
        w_pair[k, 5] = -(r[0] * f[1] - r[1] * f[0]) / n + t_yaw / n


@njit(cache=True)
def control_all(qpos, qvel, xpos, xmat, jacp, jacr, jacs, params, index, w_set, active, est_mode, est_tcp,
                est_dof, grasp_pos, grasp_rot, obj, odof, obj_est, tau_out, err_out, flags_out, ratio_out,
                pair, pair_state, w_total):
    """One control cycle of every arm in one call: the object estimate, then :func:`torque_law` of each
    ``active`` arm (the same arithmetic as one call per arm: bit-identical results).

    Per-arm arrays are stacked on a first axis of length n_arms: ``jacp``/``jacr``/``jacs`` (n, 3, nv),
    ``params`` (n, N_PARAMS), ``index`` (n, N_INDEX), ``w_set`` (n, 6), ``tau_out`` (n, 7), ``err_out``
    (n, 6), ``flags_out`` (n, N_FLAGS), ``ratio_out`` (n,) (max |tau| / tau_max). ``est_mode``:
    EST_FORWARD_KINEMATICS (:func:`estimate_object` from ``est_tcp``, ``est_dof``, ``grasp_pos``,
    ``grasp_rot``) or EST_GROUND_TRUTH (:func:`ground_truth_object` of body ``obj``, dof ``odof``);
    ``obj_est`` receives it. Inactive arms' outputs are left as they were. With ``pair[PA_ON]`` the pair's
    co-manipulation (:func:`pair_follow`, state ``pair_state``) adds its wrench to the setpoints: ``w_total``
    (n, 6) receives what each arm's law applies.
    """
    if est_mode == EST_GROUND_TRUTH:
        ground_truth_object(xpos, xmat, qvel, obj, odof, obj_est)
    else:
        estimate_object(xpos, xmat, qvel, est_tcp, est_dof, jacp, jacr, grasp_pos, grasp_rot, obj_est)
    if pair[PA_ON] != 0.0:
        pair_follow(obj_est, grasp_pos, pair, pair_state, w_total)
        for k in range(w_total.shape[0]):
            for i in range(6):
                w_total[k, i] += w_set[k, i]
    else:
        w_total[:, :] = w_set
    for k in range(active.shape[0]):
        if active[k]:
            ratio_out[k] = torque_law(qpos, qvel, xpos, xmat, jacp[k], jacr[k], jacs[k], params[k], index[k],
                                      w_total[k], obj_est, tau_out[k], err_out[k], flags_out[k])


@njit(cache=True)
def actuate_all(tau_cmd, pending, tau_app, active, primed, max_step, tau_max, qvel, dof_adr, fc_coulomb,
                fc_viscous, fc_speed, fc_on, ctrl, actuator_ids):
    """:func:`actuate` for every ``active`` arm; per-arm arrays stacked on a first axis (n_arms)."""
    for k in range(active.shape[0]):
        if active[k]:
            actuate(tau_cmd[k], pending[k], tau_app[k], primed, max_step, tau_max[k], qvel, dof_adr[k],
                    fc_coulomb, fc_viscous, fc_speed, fc_on, ctrl, actuator_ids[k])


# grasp_monitor: failure codes, ordered by severity (a grasp's latched failure only gets worse)
GRASP_OK, GRASP_SLIP, GRASP_OVERLOAD, GRASP_DROPPED = 0, 1, 2, 3
# layout of the float parameter vector of grasp_monitor
G_SLIP_MM, G_SLIP_DEG, G_DROP_MM, G_DROP_STEPS, G_OVERLOAD, G_NEQ = range(6)
N_GRASP_PARAMS = 6
# layout of grasp_monitor's per-arm float rows: outputs, then the grasp frames it reads
GS_WRENCH = 0            # 6: the hand's wrench on the object (TCP frame, about the TCP)
GS_RATIO, GS_SLIP_MM, GS_SLIP_DEG = 6, 7, 8
GS_INTERVAL_MAX = 9      # 3: max ratio, slip mm, slip deg since the caller last restarted them
GS_RUN_MAX = 12          # 3: the same over the run
GS_GRASP_POS = 15        # 3: the TCP (handle centre) in the object frame
GS_GRASP_ROT = 18        # 9: obj_R_handle, row-major
GS_REF_POS = 27          # 3: the handle in the TCP frame when the grasp closed
GS_REF_ROT = 30          # 9: tcp_R_handle then, row-major
N_GS = 39
# layout of grasp_monitor's per-arm int rows
GI_CONTACTS, GI_NO_CONTACT, GI_FAILURE, GI_TCP = range(4)
N_GI = 4
# efc_type of MuJoCo's constraint rows (mjtConstraint)
_EFC_EQUALITY = 0
_EFC_CONTACT_FIRST = 5          # frictionless, pyramidal, elliptic: 5, 6, 7


@njit(cache=True)
def grasp_monitor(efc_type, efc_id, efc_force, efc_J, con_geom, xpos, xmat, nv, obj, odof, owner, A, b, params,
                  monitoring, fs, ints):
    """Per arm: the wrench its hand applies on the object, its grasp wrench ratio, the handle's slip.

    The hand's wrench is the object free joint's part of ``J_efc^T f_efc`` over the constraint rows
    of that hand's grasp: its weld (``owner[eq] == arm`` for an equality row) or its pads' contacts
    (``owner[neq + geom] == arm`` for either geom of the contact, ``neq = params[G_NEQ]``). The
    free joint's generalised force is the force (world) at the centre of mass and the moment (body
    frame) about it; it is stored as the wrench on the object in the TCP frame, the moment about the
    TCP (N, Nm). ``ratio = max_k A_k w / b_k`` (A, b: the grasp wrench set, TCP frame; <= 1 inside).
    Slip: the handle frame (object pose x grasp pose) in the TCP frame against the reference of the
    closed grasp (mm; rotation angle, deg). ``ints[a, GI_CONTACTS]``: the pads' contact points.
    ``monitoring``: update the maxima and the latched failure (GRASP_* codes; a worse one replaces a
    milder one): slip beyond ``params[G_SLIP_MM]`` mm or ``params[G_SLIP_DEG]`` deg -> GRASP_SLIP;
    ``ratio > 1`` with ``params[G_OVERLOAD]`` != 0 (the fixture) -> GRASP_OVERLOAD; slip beyond
    ``params[G_DROP_MM]`` or ``params[G_DROP_STEPS]`` steps without a pad contact -> GRASP_DROPPED.
    Layouts: ``fs`` (n, N_GS) GS_*, ``ints`` (n, N_GI) GI_*. Returns True when a failure got worse.
    """
    na = fs.shape[0]
    neq = int(params[G_NEQ])
    g = np.zeros((na, 6))
    for a in range(na):
        ints[a, GI_CONTACTS] = 0
    nefc = efc_type.shape[0]
    for r in range(nefc):
        t = efc_type[r]
        a = -1
        first = False
        if t == _EFC_EQUALITY:
            a = owner[efc_id[r]]
        elif t >= _EFC_CONTACT_FIRST and con_geom.shape[0] > 0:
            c = efc_id[r]
            a = owner[neq + con_geom[c, 0]]
            if a < 0:
                a = owner[neq + con_geom[c, 1]]
            first = r == 0 or efc_id[r - 1] != c or efc_type[r - 1] < _EFC_CONTACT_FIRST
        if a < 0:
            continue
        if first:
            ints[a, GI_CONTACTS] += 1
        f = efc_force[r]
        base = r * nv + odof
        for k in range(6):
            g[a, k] += efc_J[base + k] * f
    Ro = xmat[obj]
    po0, po1, po2 = xpos[obj, 0], xpos[obj, 1], xpos[obj, 2]
    worse = False
    for a in range(na):
        row = fs[a]
        tcp = ints[a, GI_TCP]
        Rt = xmat[tcp]
        F0, F1, F2 = g[a, 0], g[a, 1], g[a, 2]
        # moment about the COM in world axes (the body-frame torque rotated), then about the TCP
        M0 = Ro[0] * g[a, 3] + Ro[1] * g[a, 4] + Ro[2] * g[a, 5]
        M1 = Ro[3] * g[a, 3] + Ro[4] * g[a, 4] + Ro[5] * g[a, 5]
        M2 = Ro[6] * g[a, 3] + Ro[7] * g[a, 4] + Ro[8] * g[a, 5]
        d0, d1, d2 = po0 - xpos[tcp, 0], po1 - xpos[tcp, 1], po2 - xpos[tcp, 2]
        M0 += d1 * F2 - d2 * F1
        M1 += d2 * F0 - d0 * F2
        M2 += d0 * F1 - d1 * F0
        for i in range(3):       # TCP frame: Rt^T v
            row[GS_WRENCH + i] = Rt[i] * F0 + Rt[3 + i] * F1 + Rt[6 + i] * F2
            row[GS_WRENCH + 3 + i] = Rt[i] * M0 + Rt[3 + i] * M1 + Rt[6 + i] * M2
        worst = -np.inf
        for i in range(A.shape[0]):
            s = 0.0
            for k in range(6):
                s += A[i, k] * row[GS_WRENCH + k]
            s /= b[i]
            if s > worst:
                worst = s
        row[GS_RATIO] = worst
        # the handle: p_h = p_o + Ro gp, R_h = Ro Rg; in the TCP frame: Rt^T (p_h - p_t), Rt^T R_h
        gp = row[GS_GRASP_POS:GS_GRASP_POS + 3]
        h0 = po0 + Ro[0] * gp[0] + Ro[1] * gp[1] + Ro[2] * gp[2] - xpos[tcp, 0]
        h1 = po1 + Ro[3] * gp[0] + Ro[4] * gp[1] + Ro[5] * gp[2] - xpos[tcp, 1]
        h2 = po2 + Ro[6] * gp[0] + Ro[7] * gp[1] + Ro[8] * gp[2] - xpos[tcp, 2]
        slip2 = 0.0
        for i in range(3):
            v = Rt[i] * h0 + Rt[3 + i] * h1 + Rt[6 + i] * h2 - row[GS_REF_POS + i]
            slip2 += v * v
        row[GS_SLIP_MM] = 1e3 * math.sqrt(slip2)
        # trace(Rref^T Rrel), Rrel = Rt^T Ro Rg: sum_ij Rref_ij Rrel_ij
        tr = 0.0
        for i in range(3):
            for j in range(3):
                roj = 0.0            # (Ro Rg)_{kj} summed against Rt_{ki}
                for k in range(3):
                    org = Ro[3 * k] * row[GS_GRASP_ROT + j] + Ro[3 * k + 1] * row[GS_GRASP_ROT + 3 + j] + \
                        Ro[3 * k + 2] * row[GS_GRASP_ROT + 6 + j]
                    roj += Rt[3 * k + i] * org
                tr += row[GS_REF_ROT + 3 * i + j] * roj
        row[GS_SLIP_DEG] = math.degrees(math.acos(min(1.0, max(-1.0, 0.5 * (tr - 1.0)))))
        if not monitoring:
            continue
        for k in range(3):
            v = row[GS_RATIO + k]
            if v > row[GS_INTERVAL_MAX + k]:
                row[GS_INTERVAL_MAX + k] = v
            if v > row[GS_RUN_MAX + k]:
                row[GS_RUN_MAX + k] = v
        if ints[a, GI_CONTACTS] == 0 and params[G_DROP_STEPS] > 0:
            ints[a, GI_NO_CONTACT] += 1
        else:
            ints[a, GI_NO_CONTACT] = 0
        code = GRASP_OK
        if row[GS_SLIP_MM] > params[G_SLIP_MM] or row[GS_SLIP_DEG] > params[G_SLIP_DEG]:
            code = GRASP_SLIP
        if params[G_OVERLOAD] != 0.0 and worst > 1.0:
            code = GRASP_OVERLOAD
        if row[GS_SLIP_MM] > params[G_DROP_MM] or \
                (params[G_DROP_STEPS] > 0 and ints[a, GI_NO_CONTACT] >= params[G_DROP_STEPS]):
            code = GRASP_DROPPED
        if code > ints[a, GI_FAILURE]:
            ints[a, GI_FAILURE] = code
            worse = True
    return worse

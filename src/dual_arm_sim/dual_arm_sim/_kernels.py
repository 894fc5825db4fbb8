"""Compiled (numba) inner loops of the robot's 1 kHz step: its sensors, its actuation, the operator's wrench and
the grasp monitor.

Only this module and :mod:`dual_arm_sim.rotations` (its rotation helpers) use numba here. The kernels read MuJoCo's
arrays in place (``qpos``, ``qvel``, ``xpos``, ``xmat``, ``xquat``, the constraint forces) and write preallocated
outputs, so one step costs a few microseconds instead of tens in numpy calls. The torque law is not the robot's:
it is the pair's controller (``pair_controller``), called by the simulation as a control callback. The maths of
these kernels is documented (and mirrored in plain numpy by the tests) in :mod:`dual_arm_sim.actuation`,
:mod:`dual_arm_sim.operator` and :mod:`dual_arm_sim.grasp`.
"""

from __future__ import annotations

import math

import numpy as np
from capacity_core.kernel_cache import KernelCache

from . import rotations
from .rotations import quat_rotvec

# the cache rule of every kernel module (capacity_core.kernel_cache): keyed on this file and rotations.py (its
# compiled rotation helpers)
KERNEL_CACHE = KernelCache(__file__, rotations)
njit = KERNEL_CACHE.njit

__all__ = ['sense', 'actuate', 'actuate_all', 'actuate_unless_flagged', 'operator_wrench', 'person_wrench',
           'ground_truth_object', 'grasp_monitor']

# layout of an object state: position (3), rotation row-major (9), COM velocity (3), angular velocity (3), all
# world frame (the layout of pair_controller's object estimate, OBJ_EST_SIZE)
OBJ_EST_SIZE = 18


@njit(cache=True)
def sense(qpos, qvel, xpos, xmat, qpos_adr, dof_adr, truth_on, obj, odof, q_out, dq_out, truth_out):
    """What the robots measure this step, for their controller: per arm (rows of ``qpos_adr`` / ``dof_adr``, (n,
    7)) the joint angles ``q_out`` and velocities ``dq_out`` (n, 7); with ``truth_on`` (the ideal hardware's
    ground-truth 'sensor') also the object's true state (:func:`ground_truth_object`) into ``truth_out``."""
    for k in range(qpos_adr.shape[0]):
        for j in range(qpos_adr.shape[1]):
            q_out[k, j] = qpos[qpos_adr[k, j]]
            dq_out[k, j] = qvel[dof_adr[k, j]]
    if truth_on:
        ground_truth_object(xpos, xmat, qvel, obj, odof, truth_out)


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
def operator_wrench(xpos, xquat, xmat, qvel, index, target, gains, out, xfrc):
    """The operator's PD wrench on the object (see :mod:`dual_arm_sim.operator`).

    ``index``: the object's body and the first dof of its free joint (``OP_BODY``, ``OP_DOF``).
    ``target``: position (3), quaternion (4), velocity (3), angular velocity (3), world frame.
    ``gains``: kp, dp, kr, dr, force_max, torque_max. ``out`` (6,): force, torque (world), also written to the
    object's row of ``xfrc`` (MuJoCo's ``xfrc_applied``).
    """
    obj, odof = index[OP_BODY], index[OP_DOF]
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
    for i in range(6):
        xfrc[obj, i] = out[i]


# the operator kernels' int parameters: the object's body, its free joint's first dof, then (person_wrench) the row
# of the delay line written this step and the delay in steps
OP_BODY, OP_DOF, OP_HEAD, OP_DELAY = range(4)
N_OP_INDEX = 4

# person_wrench's parameters (Operator builds them from PersonGains)
PP_KI, PP_DI, PP_KRI, PP_DRI = 0, 1, 2, 3        # intrinsic (undelayed) impedance: N/m, N s/m, Nm/rad, Nm s/rad
PP_KV, PP_DV, PP_KRV, PP_DRV = 4, 5, 6, 7        # voluntary (delayed) correction gains
PP_ALPHA = 8                                     # first-order low pass per step: dt * 2 pi f_c / (1 + dt * 2 pi f_c)
PP_FMAX, PP_TMAX = 9, 10                         # N, Nm: caps of what the person applies at the handle
PP_HANDLE = 11                                   # (3,) the person's grasp point, object frame
N_PERSON_PARAMS = 14
PERSON_ERR = 12                                  # per history row: pos err, rot err, vel err, ang vel err (world)


@njit(cache=True)
def person_wrench(xpos, xquat, xmat, qvel, index, target, params, history, voluntary, out, xfrc):
    """A person guiding the object by a handle (see :class:`dual_arm_sim.operator.PersonGains`).

    Force at the handle point (object frame ``params[PP_HANDLE:]``) = the intrinsic impedance toward the
    intended handle pose (the target carried rigidly) on the present state, plus the voluntary correction:
    a PD on the error the person saw ``index[OP_DELAY]`` steps ago, through a first-order low pass
    (``voluntary`` (6,), the filter's state, updated in place). ``history`` (n, PERSON_ERR) is a ring buffer
    of the errors, ``index[OP_HEAD]`` the row written this step (the caller advances it). Both parts summed, then
    capped at ``PP_FMAX`` / ``PP_TMAX``. ``out`` (6,): the person's force and torque at the handle (world); the
    equivalent force and torque about the object's centre of mass go to its row of ``xfrc`` (``xfrc_applied``).
    """
    obj, odof, head, delay_steps = index[OP_BODY], index[OP_DOF], index[OP_HEAD], index[OP_DELAY]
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
        xfrc[obj, i] = out[i]
        xfrc[obj, 3 + i] = out[3 + i] + r[j] * out[k] - r[k] * out[j]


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


@njit(cache=True)
def actuate_all(tau_cmd, pending, tau_app, active, primed, max_step, tau_max, qvel, dof_adr, fc_coulomb,
                fc_viscous, fc_speed, fc_on, ctrl, actuator_ids):
    """:func:`actuate` for every ``active`` arm; per-arm arrays stacked on a first axis (n_arms)."""
    for k in range(active.shape[0]):
        if active[k]:
            actuate(tau_cmd[k], pending[k], tau_app[k], primed, max_step, tau_max[k], qvel, dof_adr[k],
                    fc_coulomb, fc_viscous, fc_speed, fc_on, ctrl, actuator_ids[k])


@njit(cache=True)
def actuate_unless_flagged(running, tau, err, flags, ratio, no_joint, active, tau_cmd, err_out, pending, tau_app,
                           primed, max_step, tau_max, qvel, dof_adr, fc_coulomb, fc_viscous, fc_speed, fc_on, ctrl,
                           actuator_ids):
    """The step's actuation when no reflex can trip in it, in one call (the simulation's common case).

    If a ``running`` arm that is ``active`` has a cycle the reflex must look at (a joint flagged: ``flags`` (n, f)
    not ``no_joint``; or its torque ratio not <= 1, NaN included), returns that arm's index and changes nothing:
    the caller checks the reflexes and actuates arm by arm. Otherwise returns -1 after what that per-arm path does
    when nothing trips: a stopped arm (``not running`` or not ``active``: brakes on, motors off) gets zero command,
    motor torque and ``ctrl`` (and ``active`` False); an active one's command ``tau[k]`` and error ``err[k]`` are
    copied to ``tau_cmd[k]`` / ``err_out[k]`` and it is actuated (:func:`actuate`)."""
    n = active.shape[0]
    if running:
        for k in range(n):
            if not active[k]:
                continue
            if not ratio[k] <= 1.0:
                return k
            for c in range(flags.shape[1]):
                if flags[k, c] != no_joint:
                    return k
    for k in range(n):
        if running and active[k]:
            for j in range(tau.shape[1]):
                tau_cmd[k, j] = tau[k, j]
            for j in range(err.shape[1]):
                err_out[k, j] = err[k, j]
            actuate(tau_cmd[k], pending[k], tau_app[k], primed, max_step, tau_max[k], qvel, dof_adr[k],
                    fc_coulomb, fc_viscous, fc_speed, fc_on, ctrl, actuator_ids[k])
        else:
            active[k] = False
            for j in range(tau_cmd.shape[1]):
                tau_cmd[k, j] = 0.0
                tau_app[k, j] = 0.0
            for j in range(actuator_ids.shape[1]):
                ctrl[actuator_ids[k, j]] = 0.0
    return -1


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
# layout of grasp_monitor's int parameters: sparse Jacobian (0/1), the model's nv, the object's body, its free joint's
# first dof, monitoring (0/1: update the maxima and the failures)
GX_SPARSE, GX_NV, GX_OBJ, GX_ODOF, GX_MONITORING = range(5)
N_GX = 5
# efc_type of MuJoCo's constraint rows (mjtConstraint)
_EFC_EQUALITY = 0
_EFC_CONTACT_FIRST = 5          # frictionless, pyramidal, elliptic: 5, 6, 7


@njit(cache=True)
def grasp_monitor(efc_type, efc_id, efc_force, efc_J, rownnz, rowadr, colind, con_geom, xpos, xmat, owner, A, b,
                  params, index, scratch, fs, ints):
    """Per arm: the wrench its hand applies on the object, its grasp wrench ratio, the handle's slip.

    The hand's wrench is the object free joint's part of ``J_efc^T f_efc`` over the constraint rows
    of that hand's grasp: its weld (``owner[eq] == arm`` for an equality row) or its pads' contacts
    (``owner[neq + geom] == arm`` for either geom of the contact, ``neq = params[G_NEQ]``). The
    free joint's generalised force is the force (world) at the centre of mass and the moment (body
    frame) about it; it is stored as the wrench on the object in the TCP frame, the moment about the
    TCP (N, Nm). ``ratio = max_k A_k w / b_k`` (A, b: the grasp wrench set, TCP frame; <= 1 inside).
    Slip: the handle frame (object pose x grasp pose) in the TCP frame against the reference of the
    closed grasp (mm; rotation angle, deg). ``ints[a, GI_CONTACTS]``: the pads' contact points.
    ``index[GX_MONITORING]`` != 0: update the maxima and the latched failure (GRASP_* codes; a worse one replaces a
    milder one): slip beyond ``params[G_SLIP_MM]`` mm or ``params[G_SLIP_DEG]`` deg -> GRASP_SLIP;
    ``ratio > 1`` with ``params[G_OVERLOAD]`` != 0 (the fixture) -> GRASP_OVERLOAD; slip beyond
    ``params[G_DROP_MM]`` or ``params[G_DROP_STEPS]`` steps without a pad contact -> GRASP_DROPPED.
    ``efc_J`` is MuJoCo's constraint Jacobian as stored: dense ``nefc * nv``, or with ``index[GX_SPARSE]`` != 0 its
    rows ``rownnz``, ``rowadr``, ``colind`` (the gripper's model is sparse, see :mod:`dual_arm_sim.model`; unread
    when dense). ``index`` (N_GX,) int: GX_* (the model's ``nv``, the object's body and free joint's first dof).
    ``scratch`` (n, 6): work space. Layouts: ``fs`` (n, N_GS) GS_*, ``ints`` (n, N_GI) GI_*. Returns True when a
    failure got worse.
    """
    na = fs.shape[0]
    neq = int(params[G_NEQ])
    sparse, nv, obj, odof = index[GX_SPARSE] != 0, index[GX_NV], index[GX_OBJ], index[GX_ODOF]
    monitoring = index[GX_MONITORING] != 0
    g = scratch
    for a in range(na):
        ints[a, GI_CONTACTS] = 0
        for k in range(6):
            g[a, k] = 0.0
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
        if sparse:
            for p in range(rowadr[r], rowadr[r] + rownnz[r]):
                k = colind[p] - odof
                if 0 <= k < 6:
                    g[a, k] += efc_J[p] * f
        else:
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

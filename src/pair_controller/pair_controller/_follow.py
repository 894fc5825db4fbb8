"""Compiled (numba) kernels of the pair's co-manipulation: the push a person applies on the object, estimated
from the joint torque sensors and the arms' own model (or from what the box impedance resists), and the
admittance that moves the box setpoint with it; the J J^T factor the cycle shares with the torque law. Called by
:func:`pair_controller._kernels.pair_cycle`; no kernel allocates. Mirrored in numpy + pinocchio by
:mod:`pair_controller.reference`.
"""

from __future__ import annotations

import math

from capacity_core.kernel_cache import KernelCache

from . import _layout
from ._layout import (AS_DQPREV, AS_QDD, J_INERTIA, J_MASS, J_STRIDE, K_GRAV, K_JAC, N_JOINTS, PA_ACC_TAU,
                      PA_ARM_INERTIA, PA_D, PA_DAMP, PA_DAYAW, PA_DT, PA_DYAW, PA_HANDLE, PA_INERTIA, PA_IYAW, PA_K,
                      PA_KYAW, PA_MASS, PA_SENSORS, PA_TARE, PS_ACC, PS_BIAS, PS_INIT, PS_MASS, PS_POS, PS_PUSH,
                      PS_SENSED, PS_TARED, PS_VEL, PS_VPREV, PS_YAW, PS_YAWRATE, P_GRASP_POS, P_GRAVITY, W_A, W_AXIS,
                      W_B, W_COM, W_HAND, W_L, W_LROT, W_NE, W_ORIGIN, W_TAUIN, W_X, W_Y)

# the cache rule of every kernel module (capacity_core.kernel_cache): keyed on this file and the layouts it reads
KERNEL_CACHE = KernelCache(__file__, _layout)
njit = KERNEL_CACHE.njit

__all__ = ['arm_inertial_torque', 'factor_jjt', 'hand_wrench', 'pair_follow', 'solve_jjt']


@njit(cache=True)
def arm_inertial_torque(model, dq, qdd, work):
    """``work[W_TAUIN:W_TAUIN + 7]`` = the arm's links' own inertial torque ``M(q) qdd + C(q, qd) qd`` (no gravity:
    ``rnea(q, qd, qdd) - g(q)``) at the pose :func:`arm_kinematics` left in ``work`` (joint origins, axes, COMs,
    link rotations; world frame, base at rest). Newton-Euler in world axes: outward, each link's angular velocity
    and acceleration and its COM's acceleration; inward, ``tau_j = a_j . sum_{b>=j} (N_b + (c_b - o_j) x F_b)``
    with ``F_b = m_b a_cb``, ``N_b = I_b w'_b + w_b x I_b w_b`` (``I_b`` rotated to world)."""
    n = N_JOINTS
    wx, wy, wz = 0.0, 0.0, 0.0          # angular velocity of the previous link
    ax, ay, az = 0.0, 0.0, 0.0          # its angular acceleration
    px, py, pz = 0.0, 0.0, 0.0          # linear acceleration of the previous joint's origin
    ox, oy, oz = work[W_ORIGIN], work[W_ORIGIN + 1], work[W_ORIGIN + 2]
    for j in range(n):
        wo = W_ORIGIN + 3 * j
        wa = W_AXIS + 3 * j
        qx, qy, qz = work[wo], work[wo + 1], work[wo + 2]
        # the origin of joint j is fixed on the previous link
        dx, dy, dz = qx - ox, qy - oy, qz - oz
        # a(o_j) = a(o_{j-1}) + w' x d + w x (w x d)
        t0, t1, t2 = wy * dz - wz * dy, wz * dx - wx * dz, wx * dy - wy * dx
        px += (ay * dz - az * dy) + (wy * t2 - wz * t1)
        py += (az * dx - ax * dz) + (wz * t0 - wx * t2)
        pz += (ax * dy - ay * dx) + (wx * t1 - wy * t0)
        ox, oy, oz = qx, qy, qz
        zx, zy, zz = work[wa], work[wa + 1], work[wa + 2]
        v, acc = dq[j], qdd[j]
        # w'_j = w'_{j-1} + z qdd + w_{j-1} x z qd ; w_j = w_{j-1} + z qd
        ax += zx * acc + (wy * zz - wz * zy) * v
        ay += zy * acc + (wz * zx - wx * zz) * v
        az += zz * acc + (wx * zy - wy * zx) * v
        wx += zx * v
        wy += zy * v
        wz += zz * v
        wc = W_COM + 3 * j
        cx, cy, cz = work[wc] - qx, work[wc + 1] - qy, work[wc + 2] - qz
        t0, t1, t2 = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx
        m = model[j * J_STRIDE + J_MASS]
        f0 = m * (px + (ay * cz - az * cy) + (wy * t2 - wz * t1))
        f1 = m * (py + (az * cx - ax * cz) + (wz * t0 - wx * t2))
        f2 = m * (pz + (ax * cy - ay * cx) + (wx * t1 - wy * t0))
        # I (world) = R I_local R^T, applied to w and w' through the link frame
        oi = j * J_STRIDE + J_INERTIA
        i00, i01, i02 = model[oi], model[oi + 1], model[oi + 2]
        i11, i12, i22 = model[oi + 3], model[oi + 4], model[oi + 5]
        wr = W_LROT + 9 * j
        r00, r01, r02 = work[wr], work[wr + 1], work[wr + 2]
        r10, r11, r12 = work[wr + 3], work[wr + 4], work[wr + 5]
        r20, r21, r22 = work[wr + 6], work[wr + 7], work[wr + 8]
        lw0 = r00 * wx + r10 * wy + r20 * wz
        lw1 = r01 * wx + r11 * wy + r21 * wz
        lw2 = r02 * wx + r12 * wy + r22 * wz
        la0 = r00 * ax + r10 * ay + r20 * az
        la1 = r01 * ax + r11 * ay + r21 * az
        la2 = r02 * ax + r12 * ay + r22 * az
        h0 = i00 * lw0 + i01 * lw1 + i02 * lw2          # I w (link frame)
        h1 = i01 * lw0 + i11 * lw1 + i12 * lw2
        h2 = i02 * lw0 + i12 * lw1 + i22 * lw2
        n0 = i00 * la0 + i01 * la1 + i02 * la2 + (lw1 * h2 - lw2 * h1)
        n1 = i01 * la0 + i11 * la1 + i12 * la2 + (lw2 * h0 - lw0 * h2)
        n2 = i02 * la0 + i12 * la1 + i22 * la2 + (lw0 * h1 - lw1 * h0)
        # N_b in world, plus c_b x F_b (the moment about the world origin, for the inward sums)
        gx, gy, gz = work[wc], work[wc + 1], work[wc + 2]
        b = 6 * j
        work[W_NE + b] = f0
        work[W_NE + b + 1] = f1
        work[W_NE + b + 2] = f2
        work[W_NE + b + 3] = r00 * n0 + r01 * n1 + r02 * n2 + (gy * f2 - gz * f1)
        work[W_NE + b + 4] = r10 * n0 + r11 * n1 + r12 * n2 + (gz * f0 - gx * f2)
        work[W_NE + b + 5] = r20 * n0 + r21 * n1 + r22 * n2 + (gx * f1 - gy * f0)
    # inward: tau_j = a_j . (S_M - o_j x S_F), sums over the links j..n-1
    sf0, sf1, sf2, sm0, sm1, sm2 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for j in range(n - 1, -1, -1):
        b = 6 * j
        sf0 += work[W_NE + b]
        sf1 += work[W_NE + b + 1]
        sf2 += work[W_NE + b + 2]
        sm0 += work[W_NE + b + 3]
        sm1 += work[W_NE + b + 4]
        sm2 += work[W_NE + b + 5]
        wo = W_ORIGIN + 3 * j
        wa = W_AXIS + 3 * j
        qx, qy, qz = work[wo], work[wo + 1], work[wo + 2]
        m0 = sm0 - (qy * sf2 - qz * sf1)
        m1 = sm1 - (qz * sf0 - qx * sf2)
        m2 = sm2 - (qx * sf1 - qy * sf0)
        work[W_TAUIN + j] = work[wa] * m0 + work[wa + 1] * m1 + work[wa + 2] * m2




@njit(cache=True)
def pair_follow(obj_est, params, pair, state, w_pair, kin, work, tau_j, sensed, w_set, model, dq, arm_state):
    """The pair holds the object at a setpoint and follows a push (see :class:`pair_controller.FollowGains`).

    A box impedance pulls the estimated object (position and yaw) to the setpoint ``state``; an admittance
    (virtual mass and damping per axis) moves the setpoint with the estimated push: the object goes where it is
    pushed and stays where it is left. The first call starts the setpoint at the estimate. ``w_pair`` (n, 6)
    receives each arm's part of the box impedance's wrench (force, moment about its TCP, world): the force
    shared equally, the moments making the net wrench the impedance's at the centre of mass (grasps
    ``params[k, P_GRASP_POS:]``).

    The push (``state[PS_PUSH:]``: force, and the person's couple about the vertical) is estimated

    - with ``pair[PA_SENSORS]`` and ``sensed`` (the host gave the joint torques ``tau_j`` (n, 7)), from what
      the pair measures: each hand's wrench on the object from its joint torque sensors (:func:`hand_wrench`;
      with ``pair[PA_ARM_INERTIA]`` less the links' own inertial torque at the joint accelerations ``arm_state``
      (n, N_ARM_STATE) holds, the finite difference of ``dq`` through the same low pass), summed at the centre
      of mass, minus the wrench setpoints' sum (``w_set`` (n, 6), world: the object's
      modelled weight, what the split carries), plus with ``pair[PA_INERTIA]`` the object's ``m a`` (``m`` the
      mass those setpoints lift, ``a`` the estimate's acceleration: the finite difference of its velocity
      through a first-order low pass ``pair[PA_ACC_TAU]``): ``F_push = m a - sum_k (f_k - f_sp,k)``,
      ``M_push = -sum_k (m_k + r_k x f_k - m_sp,k - r_k x f_sp,k)`` (``r_k`` centre of mass -> TCP k); less its
      bias, the mean of the first ``pair[PA_TARE]`` s of sensed cycles (the tare: the setpoint is held, the push
      taken as zero meanwhile; the sensors' offsets and the model's errors, ``state[PS_BIAS:]``);
    - else as what the box impedance resists (the quasi-static balance of the box's wrench: the weight is the
      split's, so the rest is someone pushing).

    The yaw setpoint follows the person's couple only: the push's moment about the vertical minus that of its
    force applied at the handle (``pair[PA_HANDLE:]``).
    """
    n = w_pair.shape[0]
    R = obj_est
    yaw = math.atan2(R[3 + 3], R[3])
    dt = pair[PA_DT]
    if state[PS_INIT] == 0.0:
        for i in range(3):
            state[PS_POS + i] = obj_est[i]
            state[PS_VEL + i] = 0.0
            state[PS_VPREV + i] = obj_est[12 + i]
            state[PS_ACC + i] = 0.0
        state[PS_YAW] = yaw
        state[PS_YAWRATE] = 0.0
        state[PS_INIT] = 1.0
        for k in range(n):
            for j in range(N_JOINTS):
                arm_state[k, AS_DQPREV + j] = dq[k, j]
                arm_state[k, AS_QDD + j] = 0.0
    # the estimate's and the joints' accelerations: finite differences, first-order low pass
    alpha = dt / (pair[PA_ACC_TAU] + dt)
    for i in range(3):
        acc = (obj_est[12 + i] - state[PS_VPREV + i]) / dt
        state[PS_ACC + i] += alpha * (acc - state[PS_ACC + i])
        state[PS_VPREV + i] = obj_est[12 + i]
    for k in range(n):
        for j in range(N_JOINTS):
            acc = (dq[k, j] - arm_state[k, AS_DQPREV + j]) / dt
            arm_state[k, AS_QDD + j] += alpha * (acc - arm_state[k, AS_QDD + j])
            arm_state[k, AS_DQPREV + j] = dq[k, j]
    f0 = pair[PA_K] * (state[PS_POS] - obj_est[0]) + pair[PA_D] * (state[PS_VEL] - obj_est[12])
    f1 = pair[PA_K] * (state[PS_POS + 1] - obj_est[1]) + pair[PA_D] * (state[PS_VEL + 1] - obj_est[13])
    f2 = pair[PA_K] * (state[PS_POS + 2] - obj_est[2]) + pair[PA_D] * (state[PS_VEL + 2] - obj_est[14])
    e_yaw = state[PS_YAW] - yaw
    e_yaw = math.atan2(math.sin(e_yaw), math.cos(e_yaw))
    t_yaw = pair[PA_KYAW] * e_yaw + pair[PA_DYAW] * (state[PS_YAWRATE] - obj_est[17])
    if pair[PA_SENSORS] != 0.0 and sensed:
        # the hands' wrench on the object beyond the setpoints', at the centre of mass
        d0, d1, d2, m0, m1, m2 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        s0, s1, s2 = 0.0, 0.0, 0.0
        inertial = pair[PA_ARM_INERTIA] != 0.0
        for k in range(n):
            if inertial:
                arm_inertial_torque(model[k], dq[k], arm_state[k, AS_QDD:AS_QDD + N_JOINTS], work[k])
            hand_wrench(kin[k], tau_j[k], inertial, work[k])
            h = work[k]
            g0, g1, g2 = params[k, P_GRASP_POS], params[k, P_GRASP_POS + 1], params[k, P_GRASP_POS + 2]
            r0 = R[3] * g0 + R[4] * g1 + R[5] * g2
            r1 = R[6] * g0 + R[7] * g1 + R[8] * g2
            r2 = R[9] * g0 + R[10] * g1 + R[11] * g2
            a0 = h[W_HAND] - w_set[k, 0]
            a1 = h[W_HAND + 1] - w_set[k, 1]
            a2 = h[W_HAND + 2] - w_set[k, 2]
            d0 += a0
            d1 += a1
            d2 += a2
            m0 += h[W_HAND + 3] - w_set[k, 3] + r1 * a2 - r2 * a1
            m1 += h[W_HAND + 4] - w_set[k, 4] + r2 * a0 - r0 * a2
            m2 += h[W_HAND + 5] - w_set[k, 5] + r0 * a1 - r1 * a0
            s0 += w_set[k, 0]
            s1 += w_set[k, 1]
            s2 += w_set[k, 2]
        # the mass the setpoints lift: their force against gravity
        gx, gy, gz = params[0, P_GRAVITY], params[0, P_GRAVITY + 1], params[0, P_GRAVITY + 2]
        gg = gx * gx + gy * gy + gz * gz
        mass = -(s0 * gx + s1 * gy + s2 * gz) / gg if gg > 0.0 else 0.0
        if mass < 0.0:
            mass = 0.0
        state[PS_MASS] = mass
        inertia = mass if pair[PA_INERTIA] != 0.0 else 0.0
        p0 = inertia * state[PS_ACC] - d0
        p1 = inertia * state[PS_ACC + 1] - d1
        p2 = inertia * state[PS_ACC + 2] - d2
        moment_z = -m2
        # the tare: the first cycles' mean is the estimate's bias (nobody pushes yet; the setpoint holds)
        if state[PS_TARED] < pair[PA_TARE] / dt - 0.5:
            c = state[PS_TARED] + 1.0
            state[PS_BIAS] += (p0 - state[PS_BIAS]) / c
            state[PS_BIAS + 1] += (p1 - state[PS_BIAS + 1]) / c
            state[PS_BIAS + 2] += (p2 - state[PS_BIAS + 2]) / c
            state[PS_BIAS + 3] += (moment_z - state[PS_BIAS + 3]) / c
            state[PS_TARED] = c
            p0, p1, p2, moment_z = state[PS_BIAS], state[PS_BIAS + 1], state[PS_BIAS + 2], state[PS_BIAS + 3]
        state[PS_PUSH] = p0 - state[PS_BIAS]
        state[PS_PUSH + 1] = p1 - state[PS_BIAS + 1]
        state[PS_PUSH + 2] = p2 - state[PS_BIAS + 2]
        moment_z -= state[PS_BIAS + 3]
        state[PS_SENSED] = 1.0
    else:
        # what the impedance resists
        state[PS_PUSH] = -f0
        state[PS_PUSH + 1] = -f1
        state[PS_PUSH + 2] = -f2
        moment_z = -t_yaw
        state[PS_SENSED] = 0.0
    # the push moves the setpoint (semi-implicit Euler)
    for i in range(3):
        state[PS_VEL + i] += dt * (state[PS_PUSH + i] - pair[PA_DAMP + i] * state[PS_VEL + i]) / pair[PA_MASS + i]
        state[PS_POS + i] += dt * state[PS_VEL + i]
    # the yaw the person means is their couple: the moment of the push about the centre of mass minus that
    # of its force at the handle (a sideways push at the handle moves the object, it does not turn it)
    h0, h1, h2 = pair[PA_HANDLE], pair[PA_HANDLE + 1], pair[PA_HANDLE + 2]
    rh0 = R[3] * h0 + R[4] * h1 + R[5] * h2
    rh1 = R[6] * h0 + R[7] * h1 + R[8] * h2
    couple = moment_z - (rh0 * state[PS_PUSH + 1] - rh1 * state[PS_PUSH])
    state[PS_PUSH + 3] = couple
    state[PS_YAWRATE] += dt * (couple - pair[PA_DAYAW] * state[PS_YAWRATE]) / pair[PA_IYAW]
    state[PS_YAW] += dt * state[PS_YAWRATE]
    for k in range(n):
        g0, g1, g2 = params[k, P_GRASP_POS], params[k, P_GRASP_POS + 1], params[k, P_GRASP_POS + 2]
        r0 = R[3] * g0 + R[4] * g1 + R[5] * g2
        r1 = R[6] * g0 + R[7] * g1 + R[8] * g2
        r2 = R[9] * g0 + R[10] * g1 + R[11] * g2
        w_pair[k, 0] = f0 / n
        w_pair[k, 1] = f1 / n
        w_pair[k, 2] = f2 / n
        # m_k = -r_k x f / n (the force acts at the centre of mass), plus the yaw moment's share
        w_pair[k, 3] = -(r1 * f2 - r2 * f1) / n
        w_pair[k, 4] = -(r2 * f0 - r0 * f2) / n
        w_pair[k, 5] = -(r0 * f1 - r1 * f0) / n + t_yaw / n


# ------------------------------------------------------------------ J J^T: factored once per cycle, solved twice
@njit(cache=True)
def factor_jjt(kin, reg, work):
    """Cholesky factor ``work[W_L:]`` (lower, 6x6 row-major) of ``A = J J^T + reg I`` (``work[W_A:]``), ``J`` the
    TCP Jacobian of the arm's ``kin`` row: the null-space projector's and the hand wrench's least squares."""
    n = N_JOINTS
    for i in range(6):
        for k in range(i + 1):
            s = 0.0
            for j in range(n):
                s += kin[K_JAC + i * n + j] * kin[K_JAC + k * n + j]
            work[W_A + 6 * i + k] = s
        work[W_A + 7 * i] += reg
    # Cholesky of A (symmetric positive definite, 6x6; its lower triangle)
    for i in range(6):
        for k in range(i + 1):
            s = work[W_A + 6 * i + k]
            for m in range(k):
                s -= work[W_L + 6 * i + m] * work[W_L + 6 * k + m]
            if i == k:
                work[W_L + 7 * i] = math.sqrt(s)
            else:
                work[W_L + 6 * i + k] = s / work[W_L + 7 * k]


@njit(cache=True)
def solve_jjt(work):
    """``work[W_X:W_X + 6]`` = A^-1 ``work[W_B:W_B + 6]`` with the factor of :func:`factor_jjt`."""
    for i in range(6):
        s = work[W_B + i]
        for m in range(i):
            s -= work[W_L + 6 * i + m] * work[W_Y + m]
        work[W_Y + i] = s / work[W_L + 7 * i]
    for i in range(5, -1, -1):
        s = work[W_Y + i]
        for m in range(i + 1, 6):
            s -= work[W_L + 6 * m + i] * work[W_X + m]
        work[W_X + i] = s / work[W_L + 7 * i]


@njit(cache=True)
def hand_wrench(kin, tau_j, inertial, work):
    """The wrench the hand applies on the object (``work[W_HAND:W_HAND + 6]``: force N, moment Nm about the TCP,
    world axes) from the arm's link-side joint torques ``tau_j`` (7,): the least-squares ``f`` of
    ``J^T f = tau_J - g(q) - tau_in`` (``(J J^T + reg I)^-1 J (...)``, :func:`factor_jjt` ran this cycle), ``tau_in``
    the links' own inertial torque ``work[W_TAUIN:]`` (:func:`arm_inertial_torque`) if ``inertial``, else 0.

    A link-side sensor measures the torque the drive applies to the link: the motor's, less the rotor's inertia
    and the gearbox friction. So ``tau_J - g(q)`` is the hand's wrench plus the links' own inertial torque
    ``M(q) qdd + C(q, qd) qd`` (M of the links only: the rotors' inertia is on the motor side); the joints'
    friction is not in it."""
    n = N_JOINTS
    for i in range(6):
        s = 0.0
        for j in range(n):
            s += kin[K_JAC + i * n + j] * (tau_j[j] - kin[K_GRAV + j] - (work[W_TAUIN + j] if inertial else 0.0))
        work[W_B + i] = s
    solve_jjt(work)
    for i in range(6):
        work[W_HAND + i] = work[W_X + i]

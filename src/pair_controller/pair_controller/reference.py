"""The pair's control cycle in plain numpy on pinocchio's algorithms (slow; the tests' oracle).

Same inputs and outputs as :class:`pair_controller.PairController`, but the arm's model comes from pinocchio
itself (``forwardKinematics``, ``computeFrameJacobian``, ``computeGeneralizedGravity``), not from the flattened
chain the kernels use, and the law, the object estimate and the co-manipulation are written out in numpy.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pinocchio as pin

import capacity_core

from .controller import ArmSetup
from .gains import ControllerGains

__all__ = ['ReferenceController']


class ReferenceController:
    """:class:`pair_controller.PairController`'s cycle in numpy; ``robot``: a ``capacity_core`` robot (default
    the Panda)."""

    def __init__(self, arms: Sequence[ArmSetup], gains: ControllerGains, robot=None, dt: float = 0.001,
                 gravity=(0.0, 0.0, -9.81), position_limits: bool = False, velocity_limit=None):
        if gains.wrench_bound_is_auto:
            raise ValueError("controller.feedback_wrench_max is 'auto': resolve it for the grasp held first")
        self.robot = robot or capacity_core.load_robot('panda')
        self.arms = tuple(arms)
        self.gains = gains
        self.dt = dt
        self.g = np.asarray(gravity, dtype=float)
        n = len(self.arms)
        self.n = n
        self.model = pin.Model(self.robot.model)      # a private copy: its gravity is set per arm
        self.data = [self.model.createData() for _ in self.arms]
        self.base_R = [np.asarray(a.base_rotation, dtype=float) for a in self.arms]
        self.base_p = [np.asarray(a.base_position, dtype=float) for a in self.arms]
        self.grasp_p = [np.asarray(a.grasp_position, dtype=float) for a in self.arms]
        self.grasp_R = [np.asarray(a.grasp_rotation, dtype=float) for a in self.arms]
        self.q_posture = np.array([np.asarray(a.q_posture, dtype=float) for a in self.arms])
        self.w_world = np.zeros((n, 6))
        self.q_min = self.robot.q_min if position_limits else np.full(7, -np.inf)
        self.q_max = self.robot.q_max if position_limits else np.full(7, np.inf)
        self.v_max = np.full(7, np.inf) if velocity_limit is None else np.asarray(velocity_limit, dtype=float)
        self.pair_state = None                 # (pos (3), vel (3), yaw, yaw rate) once started
        self.tau = np.zeros((n, 7))
        self.tracking_error = np.zeros((n, 3))
        self.orientation_error = np.zeros((n, 3))
        self.flags = np.full((n, 2), -1)
        self.max_ratio = np.zeros(n)
        self.object_estimate = np.zeros(18)
        self.estimated_push = np.zeros(4)
        self.tcp_position = np.zeros((n, 3))
        self.tcp_rot = np.zeros((n, 3, 3))
        self.jac = np.zeros((n, 6, 7))
        self.gravity = np.zeros((n, 7))

    def set_wrench_setpoint(self, k: int, wrench_base) -> None:
        w = np.zeros(6)
        w[:len(wrench_base)] = wrench_base
        R = self.base_R[k]
        self.w_world[k] = np.concatenate((R @ w[:3], R @ w[3:]))

    def set_posture(self, k: int, q) -> None:
        self.q_posture[k] = np.asarray(q, dtype=float)

    def kinematics(self, q: np.ndarray) -> None:
        """TCP pose, Jacobian (world axes, at the TCP) and gravity torque of every arm, from pinocchio."""
        model, fid = self.model, self.robot.tip_frame_id
        for k in range(self.n):
            d, R, b = self.data[k], self.base_R[k], self.base_p[k]
            pin.forwardKinematics(model, d, q[k])
            pin.updateFramePlacements(model, d)
            tip = d.oMf[fid]
            self.tcp_position[k] = b + R @ tip.translation
            self.tcp_rot[k] = R @ tip.rotation
            J = pin.computeFrameJacobian(model, d, q[k], fid, pin.LOCAL_WORLD_ALIGNED)
            self.jac[k, :3], self.jac[k, 3:] = R @ J[:3], R @ J[3:]
            model.gravity = pin.Motion(R.T @ self.g, np.zeros(3))   # the world's gravity in this arm's base frame
            self.gravity[k] = pin.computeGeneralizedGravity(model, d, q[k])

    def estimate(self, dq: np.ndarray) -> np.ndarray:
        """The mean of every arm's view of the object (forward kinematics, rigid grasps)."""
        pos, vel, omg, quats = [], [], [], []
        for k in range(self.n):
            Ro = self.tcp_rot[k] @ self.grasp_R[k].T
            r = Ro @ self.grasp_p[k]
            tw = self.jac[k] @ dq[k]
            pos.append(self.tcp_position[k] - r)
            vel.append(tw[:3] - np.cross(tw[3:], r))
            omg.append(tw[3:])
            qk = pin.Quaternion(Ro).coeffs()               # x, y, z, w
            qk = np.array([qk[3], qk[0], qk[1], qk[2]])
            if quats and qk @ np.sum(quats, axis=0) < 0.0:
                qk = -qk
            quats.append(qk)
        qm = np.sum(quats, axis=0)
        qm /= np.linalg.norm(qm)
        R = pin.Quaternion(qm[0], qm[1], qm[2], qm[3]).toRotationMatrix()
        return np.concatenate((np.mean(pos, axis=0), R.reshape(-1), np.mean(vel, axis=0), np.mean(omg, axis=0)))

    def inertial_torque(self, q, dq, qdd) -> np.ndarray:
        """(n, 7) the links' own M(q) qdd + C(q, qd) qd: pinocchio's rnea less its gravity torque."""
        model, data = self.model, self.data[0]
        return np.array([pin.rnea(model, data, q[k], dq[k], qdd[k]) - pin.computeGeneralizedGravity(model, data, q[k])
                         for k in range(self.n)])

    def hand_wrenches(self, tau_J: np.ndarray, tau_in=None) -> np.ndarray:
        """(n, 6) each hand's wrench on the object from its joint torques: the least squares of
        J^T f = tau_J - g - tau_in (with the law's Tikhonov term, ``damping_pinv``)."""
        reg = self.gains.damping_pinv * np.eye(6)
        tau_in = np.zeros_like(tau_J) if tau_in is None else tau_in
        return np.array([np.linalg.solve(J @ J.T + reg, J @ (tau_J[k] - self.gravity[k] - tau_in[k]))
                         for k, J in enumerate(self.jac)])

    def follow(self, est: np.ndarray, q, dq, tau_J=None) -> np.ndarray:
        """The co-manipulation's wrench per arm (n, 6), advancing its state; the push from ``tau_J`` if given
        (and ``follow.push_estimate`` is torque_sensors)."""
        fg, dt = self.gains.follow, self.dt
        R = est[3:12].reshape(3, 3)
        yaw = np.arctan2(R[1, 0], R[0, 0])
        if self.pair_state is None:
            self.pair_state = np.concatenate((est[:3], np.zeros(3), [yaw, 0.0]))
            self.v_prev, self.acc = est[12:15].copy(), np.zeros(3)
            self.dq_prev, self.qdd = dq.copy(), np.zeros_like(dq)
            self.tared, self.bias = 0, np.zeros(4)
        s = self.pair_state
        alpha = dt / (fg.acceleration_filter + dt)
        self.acc += alpha * ((est[12:15] - self.v_prev) / dt - self.acc)
        self.v_prev = est[12:15].copy()
        self.qdd += alpha * ((dq - self.dq_prev) / dt - self.qdd)
        self.dq_prev = dq.copy()
        f = fg.stiffness * (s[:3] - est[:3]) + fg.damping * (s[3:6] - est[12:15])
        e_yaw = np.arctan2(np.sin(s[6] - yaw), np.cos(s[6] - yaw))
        t_yaw = fg.yaw_stiffness * e_yaw + fg.yaw_damping * (s[7] - est[17])
        if tau_J is not None and fg.push_estimate == 'torque_sensors':
            self.hand = self.hand_wrenches(tau_J, self.inertial_torque(q, dq, self.qdd) if fg.arm_inertia else None)
            beyond = self.hand - self.w_world                   # the hands' wrench beyond the setpoints'
            force = beyond[:, :3].sum(axis=0)
            moment = sum(beyond[k, 3:] + np.cross(R @ self.grasp_p[k], beyond[k, :3]) for k in range(self.n))
            mass = max(0.0, -self.w_world[:, :3].sum(axis=0) @ self.g / (self.g @ self.g))
            raw = np.append((mass * self.acc if fg.box_inertia else 0.0) - force, -moment[2])
            if self.tared < fg.tare_time / dt - 0.5:        # the tare: the first cycles' mean is the bias
                self.tared += 1
                self.bias += (raw - self.bias) / self.tared
                raw = self.bias.copy()
            push, moment_z = raw[:3] - self.bias[:3], raw[3] - self.bias[3]
        else:
            push = -f
            moment_z = -t_yaw
        s[3:6] += dt * (push - np.asarray(fg.admittance_damping) * s[3:6]) / np.asarray(fg.mass)
        s[:3] += dt * s[3:6]
        rh = R @ np.asarray(fg.handle, dtype=float)
        couple = moment_z - (rh[0] * push[1] - rh[1] * push[0])
        s[7] += dt * (couple - fg.yaw_admittance_damping * s[7]) / fg.yaw_inertia
        s[6] += dt * s[7]
        self.estimated_push = np.concatenate((push, [couple]))
        out = np.zeros((self.n, 6))
        for k in range(self.n):
            r = R @ self.grasp_p[k]
            out[k, :3] = f / self.n
            out[k, 3:] = -np.cross(r, f) / self.n + np.array([0.0, 0.0, t_yaw / self.n])
        return out

    def control(self, q, dq, tau_J=None, active=None, object_state=None, advance=True) -> np.ndarray:
        """:meth:`pair_controller.PairController.control` in numpy."""
        gn = self.gains
        q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        self.kinematics(q)
        est = self.estimate(dq) if object_state is None else np.asarray(object_state, dtype=float).copy()
        self.object_estimate = est
        w_all = self.w_world.copy()
        if gn.follow.enabled and advance:
            w_all += self.follow(est, q, dq, None if tau_J is None else np.asarray(tau_J, dtype=float))
        obj_pos, obj_rot = est[:3], est[3:12].reshape(3, 3)
        v_obj, w_obj = est[12:15], est[15:18]
        for k in range(self.n):
            if active is not None and not active[k]:
                continue
            jp, jr = self.jac[k, :3], self.jac[k, 3:]
            r = obj_rot @ self.grasp_p[k]
            e_p = obj_pos + r - self.tcp_position[k]
            e_r = pin.log3(obj_rot @ self.grasp_R[k] @ self.tcp_rot[k].T)
            ed_p = v_obj + np.cross(w_obj, r) - jp @ dq[k]
            ed_r = w_obj - jr @ dq[k]
            force = w_all[k, :3] + gn.kp * e_p + gn.dp * ed_p
            moment = w_all[k, 3:] + gn.kr * e_r + gn.dr * ed_r
            moment += (gn.k_level * np.cross(obj_rot[:, 2], [0.0, 0.0, 1.0])
                       - gn.d_level * np.array([w_obj[0], w_obj[1], 0.0])) / self.n
            bound = np.asarray(gn.feedback_wrench_max, dtype=float)
            if np.any(np.isfinite(bound)):      # the feedback's wrench at the hand, clipped in TCP axes
                R = self.tcp_rot[k]
                force = w_all[k, :3] + R @ np.clip(R.T @ (force - w_all[k, :3]), -bound[:3], bound[:3])
                moment = w_all[k, 3:] + R @ np.clip(R.T @ (moment - w_all[k, 3:]), -bound[3:], bound[3:])
            tau0 = np.asarray(gn.kn) * (self.q_posture[k] - q[k]) - np.asarray(gn.dn) * dq[k]
            norm0 = np.linalg.norm(tau0)
            if norm0 > gn.null_torque_max:
                tau0 *= gn.null_torque_max / norm0
            J = self.jac[k]
            feed_forward = self.gravity[k] + J.T @ w_all[k]
            feedback = (jp.T @ force + jr.T @ moment - J.T @ w_all[k] + tau0
                        - J.T @ np.linalg.solve(J @ J.T + gn.damping_pinv * np.eye(6), J @ tau0))
            budget = gn.feedback_budget
            tau = feed_forward + np.clip(feedback, -budget, budget)
            self.tau[k] = tau
            self.tracking_error[k] = e_p
            self.orientation_error[k] = e_r
            self.max_ratio[k] = np.max(np.abs(tau) / self.robot.tau_max)
            pos_bad = np.nonzero((q[k] <= self.q_min) | (q[k] >= self.q_max))[0]
            vel_bad = np.nonzero(np.abs(dq[k]) > self.v_max)[0]
            self.flags[k] = (pos_bad[0] if pos_bad.size else -1, vel_bad[0] if vel_bad.size else -1)
        return self.tau

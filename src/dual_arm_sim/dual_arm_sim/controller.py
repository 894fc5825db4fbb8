"""The 1 kHz torque law of one arm, as it would run inside the robot's controller.

.. math::

    \\tau = g(q) + J_p^T \\big(f_{sp} + K_p e_p + D_p \\dot e_p\\big)
          + J_r^T \\big(K_r e_r + D_r \\dot e_r\\big)
          + N \\,\\mathrm{sat}\\big(K_n (q_0 - q) - D_n \\dot q\\big),
    \\qquad N = I - J^+ J

- ``f_sp``: the latest force setpoint (force the hand applies on the object, world frame here;
  the simulation rotates it from the arm's base frame), held between updates.
- ``e_p, e_r``: TCP pose error w.r.t. the grasp pose computed from the object's *measured* pose
  (the impedance follows the object: with a rigid grasp the error is the grasp's compliance only,
  so these terms stay small and leave the limiting joint's margin to the load share).
- ``N``: projector on the null space of the 6×7 TCP Jacobian; the posture term produces no TCP
  wrench, only self-motion of the redundant joint chain. Its fixed point is what
  :func:`dual_arm_sim.kinematics.solve_arm_ik` computes.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import mujoco
import numpy as np

from . import _kernels as K
from .kinematics import gravity_torque, quat_to_mat
from .model import ArmIndex

__all__ = ['ControllerGains', 'ArmController', 'ControllerOutput', 'ReferenceController']


@dataclasses.dataclass(frozen=True)
class ControllerGains:
    """Gains of :class:`ArmController` (SI units)."""

    kp: float = 1000.0        # N/m, TCP position stiffness w.r.t. the grasp point
    dp: float = 30.0          # N s/m
    kr: float = 30.0          # Nm/rad, TCP orientation stiffness w.r.t. the grasp frame
    dr: float = 1.0           # Nm s/rad
    kn: Sequence[float] = (4.0, 4.0, 4.0, 4.0, 1.0, 1.0, 1.0)   # Nm/rad null-space posture
    dn: Sequence[float] = (2.0, 2.0, 2.0, 2.0, 0.3, 0.3, 0.3)   # Nm s/rad null-space damping
    null_torque_max: float = 3.0   # Nm, norm bound of the posture torque before projection
    damping_pinv: float = 1e-9     # Tikhonov term of J^+ (J J^T + d I)^-1


@dataclasses.dataclass
class ControllerOutput:
    """What one control cycle computed (arrays owned by the controller, overwritten per cycle)."""

    tau: np.ndarray               # (7,) commanded torque, before any limiting
    tracking_error: np.ndarray    # (3,) grasp point minus TCP position (m, world)
    orientation_error: np.ndarray  # (3,) rotation vector grasp frame vs TCP (rad, world)


class ArmController:
    """Torque law of one arm; call :meth:`compute` once per 1 ms step after ``mj_step1``.

    The arithmetic runs in a compiled kernel (:func:`dual_arm_sim._kernels.torque_law`);
    :class:`ReferenceController` is the same law in plain numpy (the tests compare them).
    """

    def __init__(self, model: mujoco.MjModel, arm: ArmIndex, gains: ControllerGains,
                 q_posture: np.ndarray, object_body: int, object_dof_adr: int):
        self.model = model
        self.arm = arm
        self.gains = gains
        self.q_posture = np.array(q_posture, dtype=float)
        p = np.zeros(K.N_PARAMS)
        p[K.P_KP], p[K.P_DP], p[K.P_KR], p[K.P_DR] = gains.kp, gains.dp, gains.kr, gains.dr
        p[K.P_NULLMAX], p[K.P_REG] = gains.null_torque_max, gains.damping_pinv
        p[K.P_MSUB] = model.body_subtreemass[arm.root_body]
        p[K.P_GRASP_POS:K.P_GRASP_POS + 3] = arm.grasp_position
        p[K.P_GRASP_ROT:K.P_GRASP_ROT + 9] = quat_to_mat(arm.grasp_quat).reshape(-1)
        p[K.P_KN:K.P_KN + 7] = np.asarray(gains.kn, dtype=float)
        p[K.P_DN:K.P_DN + 7] = np.asarray(gains.dn, dtype=float)
        p[K.P_QPOST:K.P_QPOST + 7] = self.q_posture
        p[K.P_TAUMAX:K.P_TAUMAX + 7] = arm.tau_max
        p[K.P_GRAVITY:K.P_GRAVITY + 3] = model.opt.gravity
        self._params = p
        idx = np.zeros(K.N_INDEX, dtype=np.int64)
        idx[K.I_QADR:K.I_QADR + 7] = arm.qpos_adr
        idx[K.I_DADR:K.I_DADR + 7] = arm.dof_adr
        idx[K.I_TCP], idx[K.I_OBJ], idx[K.I_ODOF] = arm.tcp_body, object_body, object_dof_adr
        self._index = idx
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        self._jacs = np.zeros((3, model.nv))
        self._err = np.zeros(6)
        self.out = ControllerOutput(np.zeros(7), self._err[:3], self._err[3:])
        self.max_ratio = 0.0

    def compute(self, data: mujoco.MjData, f_setpoint_world: np.ndarray) -> ControllerOutput:
        """Commanded torque for the current state (needs ``mj_step1`` / ``mj_forward`` done).

        Parameters
        ----------
        data : the simulation state
        f_setpoint_world : (3,) force the hand applies on the object, world frame (N)

        Returns
        -------
        ControllerOutput (arrays reused between calls); :attr:`max_ratio` is max |tau|/tau_max.
        """
        m = self.model
        mujoco.mj_jacBody(m, data, self._jacp, self._jacr, self.arm.tcp_body)
        mujoco.mj_jacSubtreeCom(m, data, self._jacs, self.arm.root_body)
        self.max_ratio = K.torque_law(data.qpos, data.qvel, data.xpos, data.xmat, self._jacp,
                                      self._jacr, self._jacs, self._params, self._index,
                                      f_setpoint_world, self.out.tau, self._err)
        return self.out


class ReferenceController:
    """The torque law of :class:`ArmController` in plain numpy (slow; the tests' oracle)."""
    def __init__(self, model: mujoco.MjModel, arm: ArmIndex, gains: ControllerGains,
                 q_posture: np.ndarray, object_body: int, object_dof_adr: int):
        self.model = model
        self.arm = arm
        self.gains = gains
        self.q_posture = np.array(q_posture, dtype=float)
        self._kn = np.asarray(gains.kn, dtype=float)
        self._dn = np.asarray(gains.dn, dtype=float)
        self._obj = object_body
        self._obj_dof = object_dof_adr
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        self._jacs = np.zeros((3, model.nv))
        self._grasp_rot = quat_to_mat(arm.grasp_quat)
        self._eye7 = np.eye(7)
        self._reg = gains.damping_pinv * np.eye(6)
        self._quat = np.zeros(4)
        self._rvec = np.zeros(3)
        self.out = ControllerOutput(np.zeros(7), np.zeros(3), np.zeros(3))

    def compute(self, data: mujoco.MjData, f_setpoint_world: np.ndarray) -> ControllerOutput:
        """Commanded torque for the current state (needs ``mj_step1`` / ``mj_forward`` done).

        Parameters
        ----------
        data : the simulation state
        f_setpoint_world : (3,) force the hand applies on the object, world frame (N)
        """
        m, arm, gn = self.model, self.arm, self.gains
        q = data.qpos[arm.qpos_adr]
        qd = data.qvel[arm.dof_adr]
        mujoco.mj_jacBody(m, data, self._jacp, self._jacr, arm.tcp_body)
        jp = self._jacp[:, arm.dof_adr]
        jr = self._jacr[:, arm.dof_adr]
        g = gravity_torque(m, data, arm, self._jacs)

        # Grasp pose from the measured object pose; object twist from its free joint
        # (linear velocity of the COM in world, angular velocity in the body frame).
        obj_pos = data.xpos[self._obj]
        obj_rot = data.xmat[self._obj].reshape(3, 3)
        r = obj_rot @ arm.grasp_position
        grasp_pos = obj_pos + r
        v_obj = data.qvel[self._obj_dof:self._obj_dof + 3]
        w_obj = obj_rot @ data.qvel[self._obj_dof + 3:self._obj_dof + 6]
        v_grasp = v_obj + np.cross(w_obj, r)

        tcp_pos = data.xpos[arm.tcp_body]
        tcp_rot = data.xmat[arm.tcp_body].reshape(3, 3)
        e_p = grasp_pos - tcp_pos
        mujoco.mju_mat2Quat(self._quat, ((obj_rot @ self._grasp_rot) @ tcp_rot.T).reshape(-1))
        mujoco.mju_quat2Vel(self._rvec, self._quat, 1.0)
        e_r = self._rvec
        ed_p = v_grasp - jp @ qd
        ed_r = w_obj - jr @ qd

        force = f_setpoint_world + gn.kp * e_p + gn.dp * ed_p
        moment = gn.kr * e_r + gn.dr * ed_r
        tau = g + jp.T @ force + jr.T @ moment

        # Null-space posture: N tau0 with N = I - J^+ J (N symmetric, ||N tau0|| <= ||tau0||).
        tau0 = self._kn * (self.q_posture - q) - self._dn * qd
        norm0 = np.linalg.norm(tau0)
        if norm0 > gn.null_torque_max:
            tau0 *= gn.null_torque_max / norm0
        jac = np.vstack((jp, jr))
        tau += tau0 - jac.T @ np.linalg.solve(jac @ jac.T + self._reg, jac @ tau0)

        out = self.out
        out.tau[:] = tau
        out.tracking_error[:] = e_p
        out.orientation_error[:] = e_r
        return out

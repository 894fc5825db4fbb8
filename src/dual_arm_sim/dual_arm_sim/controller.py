"""The 1 kHz torque law of one arm, as it would run inside the robot's controller.

.. math::

    \tau = g(q) + J_p^T \big(f_{sp} + K_p e_p + D_p \dot e_p\big)
          + J_r^T \big(m_{sp} + K_r e_r + D_r \dot e_r\big)
          + N \,\mathrm{sat}\big(K_n (q_0 - q) - D_n \dot q\big),
    \qquad N = I - J^+ J

- ``(f_sp, m_sp)``: the latest wrench setpoint (force and moment the hand applies on the object,
  the moment about the TCP; world axes here, the simulation rotates it from the arm's base frame),
  held between updates: the feed-forward J^T w.
- ``e_p, e_r``: TCP pose error w.r.t. the grasp pose on the object *as the controller estimates
  it* (``obj_est``): by default from both arms' joint states (forward kinematics, rigid grasps,
  :func:`dual_arm_sim._kernels.estimate_object`), so the error is half the arms' disagreement
  (the grasp compliance) and the impedance terms stay small; no simulator ground truth enters.
- Levelling: the pair keeps the object's z axis vertical (stiffness ``k_level``, damping
  ``d_level``, each arm ``1/n`` of it as a hand moment): with honest balancing moments nothing
  else would, since a person holds at most ~2 Nm. Yaw and position are the operator's.
- ``N``: projector on the null space of the 6×7 TCP Jacobian; the posture term produces no TCP
  wrench, only self-motion of the redundant joint chain. Its fixed point is what
  :func:`dual_arm_sim.kinematics.solve_arm_ik` computes.
- The kernel also flags the first joint at or beyond its position limit or above its velocity
  limit (the reflex's other two triggers).
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import mujoco
import numpy as np

from . import _kernels as K
from .kinematics import gravity_torque, quat_to_mat
from .model import N_JOINTS, ArmIndex

__all__ = ['ControllerGains', 'FollowGains', 'ArmController', 'ControllerOutput', 'ReferenceController',
           'ground_truth_estimate', 'pair_parameters']


@dataclasses.dataclass(frozen=True)
class FollowGains:
    """Co-manipulation: the pair holds the object where it is and follows a push (SI units).

    A box impedance (``stiffness``, ``damping``; ``yaw_stiffness``, ``yaw_damping``) pulls the estimated object
    to a setpoint; what it resists is taken as the push (the split carries the weight), and an admittance
    (virtual ``mass`` and ``admittance_damping`` per world axis x, y, z; ``yaw_inertia``,
    ``yaw_admittance_damping``) moves the setpoint with it: a steady push F moves the object at
    F / admittance_damping. Off (``enabled: false``), position and yaw are the operator's alone.
    """

    enabled: bool = False
    stiffness: float = 4000.0                 # N/m
    damping: float = 300.0                    # N s/m
    yaw_stiffness: float = 200.0              # Nm/rad
    yaw_damping: float = 20.0                 # Nm s/rad
    mass: Sequence[float] = (6.0, 6.0, 6.0)                   # kg, virtual, per world axis
    admittance_damping: Sequence[float] = (20.0, 20.0, 30.0)  # N s/m
    yaw_inertia: float = 1.0                  # kg m^2
    yaw_admittance_damping: float = 10.0      # Nm s/rad
    handle: Sequence[float] = (0.10, 0.0, 0.0)   # m, object frame: where the person holds (their couple turns it)

    def validate(self) -> None:
        """``ValueError`` naming the first bad field."""
        for f in dataclasses.fields(self):
            if f.name == 'enabled':
                continue
            v = np.asarray(getattr(self, f.name), dtype=float).reshape(-1)
            if f.name == 'handle':
                if v.shape != (3,) or not np.all(np.isfinite(v)):
                    raise ValueError(f'controller.follow.handle must be 3 finite numbers (m), got {v.tolist()}')
                continue
            if f.name in ('mass', 'admittance_damping') and v.shape != (3,):
                raise ValueError(f'controller.follow.{f.name} must be 3 numbers (x, y, z), got {v.tolist()}')
            if not np.all(np.isfinite(v)) or np.any(v < 0.0):
                raise ValueError(f'controller.follow.{f.name} must be finite and >= 0, got {v.tolist()}')
        if np.any(np.asarray(self.mass) <= 0.0) or self.yaw_inertia <= 0.0:
            raise ValueError('controller.follow.mass and yaw_inertia must be > 0 (the admittance divides by them)')


def pair_parameters(follow: FollowGains, dt: float) -> np.ndarray:
    """The parameter vector of :func:`dual_arm_sim._kernels.pair_follow`."""
    p = np.zeros(K.N_PAIR_PARAMS)
    p[K.PA_ON] = 1.0 if follow.enabled else 0.0
    p[K.PA_DT], p[K.PA_K], p[K.PA_D] = dt, follow.stiffness, follow.damping
    p[K.PA_KYAW], p[K.PA_DYAW] = follow.yaw_stiffness, follow.yaw_damping
    p[K.PA_MASS:K.PA_MASS + 3] = follow.mass
    p[K.PA_DAMP:K.PA_DAMP + 3] = follow.admittance_damping
    p[K.PA_IYAW], p[K.PA_DAYAW] = follow.yaw_inertia, follow.yaw_admittance_damping
    p[K.PA_HANDLE:K.PA_HANDLE + 3] = follow.handle
    return p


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
    k_level: float = 200.0    # Nm/rad, the pair keeps the object level (split between the arms)
    d_level: float = 20.0     # Nm s/rad
    follow: FollowGains = FollowGains()   # co-manipulation: hold the object, follow a push


@dataclasses.dataclass
class ControllerOutput:
    """What one control cycle computed (arrays owned by the controller, overwritten per cycle)."""

    tau: np.ndarray               # (7,) commanded torque, before any limiting
    tracking_error: np.ndarray    # (3,) estimated grasp point minus TCP position (m, world)
    orientation_error: np.ndarray  # (3,) rotation vector grasp frame vs TCP (rad, world)
    flags: np.ndarray = None      # (2,) joint past its position / velocity limit, or -1


def ground_truth_estimate(data: mujoco.MjData, object_body: int, object_dof_adr: int,
                          out: np.ndarray = None) -> np.ndarray:
    """The simulator's true object state in the estimate layout (the ideal hardware's 'sensor')."""
    out = np.zeros(K.OBJ_EST_SIZE) if out is None else out
    K.ground_truth_object(data.xpos, data.xmat, data.qvel, object_body, object_dof_adr, out)
    return out


def _wrench6(w: np.ndarray) -> np.ndarray:
    w = np.asarray(w, dtype=float).reshape(-1)
    return w if w.shape == (6,) else np.concatenate((w, np.zeros(3)))


class ArmController:
    """Torque law of one arm; call :meth:`compute` once per 1 ms step after ``mj_step1``.

    The arithmetic runs in a compiled kernel (:func:`dual_arm_sim._kernels.torque_law`);
    :class:`ReferenceController` is the same law in plain numpy (the tests compare them).
    """

    def __init__(self, model: mujoco.MjModel, arm: ArmIndex, gains: ControllerGains,
                 q_posture: np.ndarray, object_body: int, object_dof_adr: int,
                 position_limits: bool = False, velocity_limit=None, n_arms: int = 1):
        self.model = model
        self.arm = arm
        self.gains = gains
        self.q_posture = np.array(q_posture, dtype=float)
        self._obj, self._obj_dof = object_body, object_dof_adr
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
        p[K.P_QMIN:K.P_QMIN + 7] = arm.q_min if position_limits else -np.inf
        p[K.P_QMAX:K.P_QMAX + 7] = arm.q_max if position_limits else np.inf
        p[K.P_VMAX:K.P_VMAX + 7] = np.inf if velocity_limit is None else velocity_limit
        p[K.P_KLEVEL], p[K.P_DLEVEL] = gains.k_level / n_arms, gains.d_level / n_arms
        self._params = p
        idx = np.zeros(K.N_INDEX, dtype=np.int64)
        idx[K.I_QADR:K.I_QADR + 7] = arm.qpos_adr
        idx[K.I_DADR:K.I_DADR + 7] = arm.dof_adr
        idx[K.I_TCP] = arm.tcp_body
        self._index = idx
        self.jacp = np.zeros((3, model.nv))
        self.jacr = np.zeros((3, model.nv))
        self._jacs = np.zeros((3, model.nv))
        self._err = np.zeros(6)
        self._truth = np.zeros(K.OBJ_EST_SIZE)
        self.out = ControllerOutput(np.zeros(N_JOINTS), self._err[:3], self._err[3:],
                                    np.full(K.N_FLAGS, K.NO_JOINT, dtype=np.int64))
        self.max_ratio = 0.0

    def set_posture(self, q) -> None:
        """Replace the null-space posture target ``q_0`` (7 joint angles, rad), from the next cycle.

        Only the self-motion of the joint chain follows it (the term is projected on the null
        space of the TCP Jacobian). Raises ``ValueError`` unless ``q`` is 7 finite numbers; the
        caller checks joint limits (:meth:`DualArmSimulation.set_posture_target`).
        """
        q = np.array(q, dtype=float).reshape(-1)
        if q.shape != (N_JOINTS,) or not np.all(np.isfinite(q)):
            raise ValueError(f'posture target must be 7 finite joint angles, got {q.tolist()}')
        self.q_posture[:] = q
        self._params[K.P_QPOST:K.P_QPOST + 7] = q

    def update_jacobians(self, data: mujoco.MjData) -> None:
        """TCP and subtree-COM Jacobians of the current state (after ``mj_step1``)."""
        mujoco.mj_jacBody(self.model, data, self.jacp, self.jacr, self.arm.tcp_body)
        mujoco.mj_jacSubtreeCom(self.model, data, self._jacs, self.arm.root_body)

    def compute(self, data: mujoco.MjData, wrench_setpoint_world: np.ndarray,
                obj_est: np.ndarray = None, jacobians_ready: bool = False) -> ControllerOutput:
        """Commanded torque for the current state (needs ``mj_step1`` / ``mj_forward`` done).

        Parameters
        ----------
        data : the simulation state
        wrench_setpoint_world : (6,) or (3,) force [and moment about the TCP] the hand applies on
            the object, world axes (N, Nm)
        obj_est : (OBJ_EST_SIZE,) the controller's estimate of the object; default: the truth
        jacobians_ready : :meth:`update_jacobians` was already called for this state

        Returns
        -------
        ControllerOutput (arrays reused between calls); :attr:`max_ratio` is max |tau|/tau_max.
        """
        if not jacobians_ready:
            self.update_jacobians(data)
        if obj_est is None:
            obj_est = ground_truth_estimate(data, self._obj, self._obj_dof, self._truth)
        self.max_ratio = K.torque_law(data.qpos, data.qvel, data.xpos, data.xmat, self.jacp,
                                      self.jacr, self._jacs, self._params, self._index,
                                      _wrench6(wrench_setpoint_world), obj_est, self.out.tau,
                                      self._err, self.out.flags)
        return self.out


class ReferenceController:
    """The torque law of :class:`ArmController` in plain numpy (slow; the tests' oracle)."""
    def __init__(self, model: mujoco.MjModel, arm: ArmIndex, gains: ControllerGains,
                 q_posture: np.ndarray, object_body: int, object_dof_adr: int, n_arms: int = 1):
        self.n_arms = n_arms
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
        self.out = ControllerOutput(np.zeros(N_JOINTS), np.zeros(3), np.zeros(3))

    def set_posture(self, q) -> None:
        """:meth:`ArmController.set_posture`."""
        q = np.array(q, dtype=float).reshape(-1)
        if q.shape != (N_JOINTS,) or not np.all(np.isfinite(q)):
            raise ValueError(f'posture target must be 7 finite joint angles, got {q.tolist()}')
        self.q_posture[:] = q

    def compute(self, data: mujoco.MjData, wrench_setpoint_world: np.ndarray,
                obj_est: np.ndarray = None) -> ControllerOutput:
        """Commanded torque for the current state (needs ``mj_step1`` / ``mj_forward`` done).

        Parameters are those of :meth:`ArmController.compute`.
        """
        m, arm, gn = self.model, self.arm, self.gains
        w_set = _wrench6(wrench_setpoint_world)
        if obj_est is None:
            obj_est = ground_truth_estimate(data, self._obj, self._obj_dof)
        q = data.qpos[arm.qpos_adr]
        qd = data.qvel[arm.dof_adr]
        mujoco.mj_jacBody(m, data, self._jacp, self._jacr, arm.tcp_body)
        jp = self._jacp[:, arm.dof_adr]
        jr = self._jacr[:, arm.dof_adr]
        g = gravity_torque(m, data, arm, self._jacs)

        # Grasp pose and twist from the estimated object state (world frame).
        obj_pos = obj_est[0:3]
        obj_rot = obj_est[3:12].reshape(3, 3)
        r = obj_rot @ arm.grasp_position
        grasp_pos = obj_pos + r
        v_obj = obj_est[12:15]
        w_obj = obj_est[15:18]
        v_grasp = v_obj + np.cross(w_obj, r)

        tcp_pos = data.xpos[arm.tcp_body]
        tcp_rot = data.xmat[arm.tcp_body].reshape(3, 3)
        e_p = grasp_pos - tcp_pos
        mujoco.mju_mat2Quat(self._quat, ((obj_rot @ self._grasp_rot) @ tcp_rot.T).reshape(-1))
        mujoco.mju_quat2Vel(self._rvec, self._quat, 1.0)
        e_r = self._rvec
        ed_p = v_grasp - jp @ qd
        ed_r = w_obj - jr @ qd

        force = w_set[:3] + gn.kp * e_p + gn.dp * ed_p
        moment = w_set[3:] + gn.kr * e_r + gn.dr * ed_r
        z_obj = obj_rot[:, 2]                  # levelling: the object's z axis back to vertical
        moment += (gn.k_level * np.cross(z_obj, [0.0, 0.0, 1.0])
                   - gn.d_level * np.array([w_obj[0], w_obj[1], 0.0])) / self.n_arms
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

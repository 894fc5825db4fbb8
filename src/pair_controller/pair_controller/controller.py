r"""The pair's 1 kHz torque law: per arm, robot state in, joint torques out.

.. math::

    \tau = g(q) + J_p^T \big(f_{sp} + K_p e_p + D_p \dot e_p\big)
          + J_r^T \big(m_{sp} + K_r e_r + D_r \dot e_r + m_{level}\big)
          + N \,\mathrm{sat}\big(K_n (q_0 - q) - D_n \dot q\big),
    \qquad N = I - J^+ J

- ``g(q)``, ``J = (J_p; J_r)`` (6x7, at the TCP, world axes), the TCP pose: the controller's own model of the
  arm (:mod:`pair_controller.arm_model`, from the URDF), computed in the cycle's compiled call.
- ``(f_sp, m_sp)``: the latest wrench setpoint of the arm (force and moment the hand applies on the object,
  the moment about the TCP), given in the arm's base frame and held between updates: the feed-forward J^T w.
  With co-manipulation on, the pair's follow wrench (:class:`FollowGains`) is added to it.
- ``e_p, e_r``: TCP pose error w.r.t. the grasp pose on the object *as the controller estimates it*: the mean of
  both arms' forward kinematics through their rigid grasps, so the error is half the arms' disagreement (the
  grasp compliance) and the impedance terms stay small. A simulation may pass the true object state instead.
- Levelling ``m_level``: the pair keeps the object's z axis vertical (stiffness ``k_level``, damping ``d_level``,
  each arm ``1/n`` of it as a hand moment). Yaw and position are the operator's (or the follow term's).
- ``N``: projector on the null space of the TCP Jacobian; the posture term produces no TCP wrench, only
  self-motion of the redundant joint chain.
- The cycle also flags the first joint at or beyond its position limit or above its velocity limit.
"""

from __future__ import annotations

import dataclasses
from typing import Optional, Sequence, Union

import numpy as np

from . import _kernels as kernels
from . import _layout as layout
from .arm_model import ArmModel, panda_model
from .gains import ControllerGains, FollowGains

__all__ = ['ArmSetup', 'PairController', 'follow_parameters']


@dataclasses.dataclass(frozen=True)
class ArmSetup:
    """What the controller knows of one arm's place in the cell (SI units, world frame).

    ``base_position`` (3,) m and ``base_rotation`` (3, 3) world_R_base: where the arm's base stands;
    ``grasp_position`` (3,) m and ``grasp_rotation`` (3, 3) object_R_tcp: the TCP pose in the object frame (the
    object description's grasp); ``q_posture`` (7,) rad: the initial null-space posture target.
    """

    name: str
    base_position: Sequence[float]
    base_rotation: np.ndarray
    grasp_position: Sequence[float]
    grasp_rotation: np.ndarray
    q_posture: Sequence[float]


def follow_parameters(follow: FollowGains, dt: float) -> np.ndarray:
    """The parameter vector of the compiled co-manipulation (``pair_follow``)."""
    p = np.zeros(layout.N_PAIR_PARAMS)
    p[layout.PA_ON] = 1.0 if follow.enabled else 0.0
    p[layout.PA_DT], p[layout.PA_K], p[layout.PA_D] = dt, follow.stiffness, follow.damping
    p[layout.PA_KYAW], p[layout.PA_DYAW] = follow.yaw_stiffness, follow.yaw_damping
    p[layout.PA_MASS:layout.PA_MASS + 3] = follow.mass
    p[layout.PA_DAMP:layout.PA_DAMP + 3] = follow.admittance_damping
    p[layout.PA_IYAW], p[layout.PA_DAYAW] = follow.yaw_inertia, follow.yaw_admittance_damping
    p[layout.PA_HANDLE:layout.PA_HANDLE + 3] = follow.handle
    p[layout.PA_SENSORS] = (layout.PUSH_TORQUE_SENSORS if follow.push_estimate == 'torque_sensors'
                             else layout.PUSH_IMPEDANCE)
    p[layout.PA_INERTIA] = 1.0 if follow.box_inertia else 0.0
    p[layout.PA_ACC_TAU] = follow.acceleration_filter
    p[layout.PA_ARM_INERTIA] = 1.0 if follow.arm_inertia else 0.0
    p[layout.PA_TARE] = follow.tare_time
    return p


class PairController:
    """The torque controller of a pair (or any number) of 7-joint arms holding one object.

    Call :meth:`control` once per 1 ms cycle with what the robots report (joint angles and velocities); it
    returns the commanded joint torques of every arm (``tau``, (n, 7) Nm, gravity of the arm's own links
    included). Between cycles, :meth:`set_wrench_setpoint` and :meth:`set_posture` change the inputs of the next
    cycle. Every array is allocated here, once; a cycle allocates nothing and is one compiled call.

    Parameters
    ----------
    arms : the arms' setups (order = the first axis of every per-arm array)
    gains : the torque law's gains (``config/controller.yaml``)
    model : the arm's model (default: example-robot-data's Panda, the URDF the simulation and the nodes use);
        one model for every arm, or one per arm
    dt : s, the cycle period (the co-manipulation's integration step)
    gravity : (3,) m/s^2, world
    position_limits : flag a joint at or beyond the model's position limits (``flags``)
    velocity_limit : (7,) rad/s flagged above (None: none)
    """

    def __init__(self, arms: Sequence[ArmSetup], gains: ControllerGains,
                 model: Union[ArmModel, Sequence[ArmModel], None] = None, dt: float = 0.001,
                 gravity: Sequence[float] = (0.0, 0.0, -9.81), position_limits: bool = False,
                 velocity_limit: Optional[Sequence[float]] = None):
        """The cell (arms, models, gravity, limits) and the gains, checked (``ValueError`` naming the field; gains
        with ``feedback_wrench_max`` ``auto`` must be resolved for the grasp first: ``gains.for_grasp(grasp)``);
        every array of the cycle allocated here."""
        gains.validate()
        if gains.wrench_bound_is_auto:
            raise ValueError("controller.feedback_wrench_max is 'auto': resolve it for the grasp held first "
                             '(gains.for_grasp(object_description.grasp))')
        arms = tuple(arms)
        if not arms:
            raise ValueError('the controller needs at least one arm')
        names = [a.name for a in arms]
        if len(set(names)) != len(names):
            raise ValueError(f'arm names must be unique, got {names}')
        if not dt > 0:
            raise ValueError(f'dt must be > 0, got {dt}')
        models = [model or panda_model()] * len(arms) if not isinstance(model, (list, tuple)) else list(model)
        if len(models) != len(arms):
            raise ValueError(f'{len(models)} arm models for {len(arms)} arms')
        self.arms = arms
        self.arm_names = tuple(names)
        self.models = tuple(models)
        self.gains = gains
        self.dt = float(dt)
        self._index = {a: k for k, a in enumerate(self.arm_names)}
        na, nj = len(arms), layout.N_JOINTS
        self.n_arms = na
        self._model = np.zeros((na, layout.N_MODEL))
        self._params = np.zeros((na, layout.N_PARAMS))
        vmax = np.full(nj, np.inf) if velocity_limit is None else np.asarray(velocity_limit, dtype=float)
        if vmax.shape != (nj,):
            raise ValueError(f'velocity_limit must be {nj} numbers, got {vmax.tolist()}')
        g = np.asarray(gravity, dtype=float)
        for k, (arm, m) in enumerate(zip(arms, models)):
            self._model[k] = m.chain
            self._model[k, layout.M_BASE_R:layout.M_BASE_R + 9] = _rotation(arm.base_rotation,
                                                                              f'{arm.name}.base_rotation')
            self._model[k, layout.M_BASE_T:layout.M_BASE_T + 3] = _vector(arm.base_position,
                                                                            f'{arm.name}.base_position')
            p = self._params[k]
            p[layout.P_KP], p[layout.P_DP], p[layout.P_KR], p[layout.P_DR] = gains.kp, gains.dp, gains.kr, gains.dr
            p[layout.P_NULLMAX], p[layout.P_REG] = gains.null_torque_max, gains.damping_pinv
            p[layout.P_GRASP_POS:layout.P_GRASP_POS + 3] = _vector(arm.grasp_position, f'{arm.name}.grasp_position')
            p[layout.P_GRASP_ROT:layout.P_GRASP_ROT + 9] = _rotation(arm.grasp_rotation, f'{arm.name}.grasp_rotation')
            p[layout.P_KN:layout.P_KN + nj] = np.asarray(gains.kn, dtype=float)
            p[layout.P_DN:layout.P_DN + nj] = np.asarray(gains.dn, dtype=float)
            p[layout.P_TAUMAX:layout.P_TAUMAX + nj] = m.tau_max
            p[layout.P_GRAVITY:layout.P_GRAVITY + 3] = g
            p[layout.P_QMIN:layout.P_QMIN + nj] = m.q_min if position_limits else -np.inf
            p[layout.P_QMAX:layout.P_QMAX + nj] = m.q_max if position_limits else np.inf
            p[layout.P_VMAX:layout.P_VMAX + nj] = vmax
            p[layout.P_KLEVEL], p[layout.P_DLEVEL] = gains.k_level / na, gains.d_level / na
            p[layout.P_FBMAX:layout.P_FBMAX + nj] = gains.feedback_budget
            p[layout.P_FBWMAX:layout.P_FBWMAX + 6] = np.asarray(gains.feedback_wrench_max, dtype=float)
            p[layout.P_FBWON] = float(np.any(np.isfinite(np.asarray(gains.feedback_wrench_max, dtype=float))))
        self._base_rotation = np.array([self._model[k, layout.M_BASE_R:layout.M_BASE_R + 9].reshape(3, 3)
                                        for k in range(na)])
        for arm in arms:
            self.set_posture(arm.name, arm.q_posture)
        self._pair = follow_parameters(gains.follow, self.dt)
        self._pair_state = np.zeros(layout.N_PAIR_STATE)
        self._arm_state = np.zeros((na, layout.N_ARM_STATE))
        # inputs held between cycles
        self._w_base = np.zeros((na, 6))      # wrench setpoints as given, base frames
        self._w_world = np.zeros((na, 6))     # ... in world axes (what the law adds)
        self._w_total = np.zeros((na, 6))
        self._all_active = np.ones(na, dtype=np.bool_)
        self._no_truth = np.zeros(layout.OBJ_EST_SIZE)
        self._no_tau_J = np.zeros((na, nj))
        # outputs, overwritten every cycle (read them, do not keep references across cycles if you need copies)
        self._kin = np.zeros((na, layout.N_KIN))
        self._work = np.zeros((na, layout.N_WORK))
        self.tau = np.zeros((na, nj))                     # Nm, commanded torque (gravity included), before any limit
        self._err = np.zeros((na, 6))
        self.tracking_error = self._err[:, :3]            # m, estimated grasp point minus TCP position (world)
        self.orientation_error = self._err[:, 3:]         # rad, rotation vector TCP -> grasp frame (world)
        # joint past its position / velocity limit
        self.flags = np.full((na, layout.N_FLAGS), layout.NO_JOINT, dtype=np.int64)
        self.max_ratio = np.zeros(na)                     # max |tau_j| / tau_max_j of the cycle
        self.object_estimate = np.zeros(layout.OBJ_EST_SIZE)   # what the law used (FK estimate or the given truth)
        self.tcp_position = self._kin[:, layout.K_POS:layout.K_POS + 3]
        self.gravity = self._kin[:, layout.K_GRAV:layout.K_GRAV + nj]   # Nm, g(q) of the arm's own links

    # ------------------------------------------------------------------ inputs between cycles
    def index(self, arm: Union[str, int]) -> int:
        """The row of ``arm`` (its name or its row)."""
        if isinstance(arm, (int, np.integer)) and 0 <= int(arm) < self.n_arms:
            return int(arm)
        try:
            return self._index[arm]
        except KeyError:
            raise KeyError(f'unknown arm {arm!r}; arms are {list(self.arm_names)}') from None

    def set_wrench_setpoint(self, arm: Union[str, int], wrench_base) -> None:
        """The wrench the hand applies on the object from the next cycle, held until replaced: (3,) force (N) or
        (6,) force and moment about the TCP (N, Nm), in the arm's base frame. ``ValueError`` for a non-finite or
        wrong-shape wrench, ``KeyError`` for an unknown arm."""
        k = self.index(arm)
        w = np.array(wrench_base, dtype=float).reshape(-1)
        if w.shape not in ((3,), (6,)) or not np.all(np.isfinite(w)):
            raise ValueError(f'setpoint for {self.arm_names[k]} must be 3 (force) or 6 (force, moment) finite '
                             f'numbers, got {wrench_base!r}')
        if w.shape == (3,):
            w = np.concatenate((w, np.zeros(3)))
        rot = self._base_rotation[k]
        self._w_base[k] = w
        self._w_world[k, :3] = rot @ w[:3]
        self._w_world[k, 3:] = rot @ w[3:]

    def wrench_setpoint(self, arm: Union[str, int]) -> np.ndarray:
        """The wrench setpoint of ``arm`` as given (base frame: force N, moment Nm), shape (6,)."""
        return self._w_base[self.index(arm)].copy()

    def set_posture(self, arm: Union[str, int], q) -> None:
        """The null-space posture target ``q_0`` of ``arm`` (7 joint angles, rad) from the next cycle.

        Only the self-motion of the joint chain follows it. ``ValueError`` (naming the joint) for a wrong shape,
        a non-finite value or a value outside the model's joint limits; ``KeyError`` for an unknown arm."""
        k = self.index(arm)
        name, m = self.arm_names[k], self.models[k]
        try:
            q = np.array(q, dtype=float).reshape(-1)
        except (TypeError, ValueError) as err:
            raise ValueError(f'posture target for {name} must be 7 numbers, got {q!r}') from err
        if q.shape != (layout.N_JOINTS,):
            raise ValueError(f'posture target for {name} must be {layout.N_JOINTS} joint angles, got {q.size}')
        for j in range(layout.N_JOINTS):
            if not np.isfinite(q[j]):
                raise ValueError(f'posture target for {name}: {m.joint_names[j]} is not finite ({q[j]})')
            if not m.q_min[j] <= q[j] <= m.q_max[j]:
                raise ValueError(f'posture target for {name}: {m.joint_names[j]} = {q[j]:.4f} rad is '
                                 f'outside its limits [{m.q_min[j]:.4f}, {m.q_max[j]:.4f}]')
        self._params[k, layout.P_QPOST:layout.P_QPOST + layout.N_JOINTS] = q

    def posture(self, arm: Union[str, int]) -> np.ndarray:
        """The current null-space posture target of ``arm`` (rad), shape (7,)."""
        k = self.index(arm)
        return self._params[k, layout.P_QPOST:layout.P_QPOST + layout.N_JOINTS].copy()

    def reset(self) -> None:
        """Forget the co-manipulation's setpoint: the next cycle starts it at the object estimate again."""
        self._pair_state[:] = 0.0
        self._arm_state[:] = 0.0

    # ------------------------------------------------------------------ the cycle
    def control(self, q: np.ndarray, dq: np.ndarray, tau_J: Optional[np.ndarray] = None,
                active: Optional[np.ndarray] = None, object_state: Optional[np.ndarray] = None,
                advance: bool = True) -> np.ndarray:
        """One 1 ms cycle: the commanded torque of every arm, (n, 7) Nm (:attr:`tau`, overwritten next cycle).

        Parameters
        ----------
        q, dq : (n, 7) float64 C arrays: joint angles (rad) and velocities (rad/s) of every arm, this cycle
        tau_J : (n, 7) float64 C array: the measured link-side joint torques (Nm) of this cycle (a Panda's
            ``tau_J``); read by the co-manipulation's push estimate (``follow.push_estimate: torque_sensors``;
            a cycle without it falls back to the impedance's estimate), not by the rest of the law
        active : (n,) bool, the arms whose law runs (a stopped arm's outputs keep their last values); default all
        object_state : (18,) the object's true state (simulation only: ``hardware.state_estimate:
            ground_truth``) instead of the estimate from the arms' forward kinematics
        advance : False: the outputs for this state without moving the co-manipulation's state (a preview: the
            follow wrench is left out)
        """
        use_truth = object_state is not None
        sensed = tau_J is not None
        kernels.pair_cycle(q, dq, tau_J if sensed else self._no_tau_J, sensed, self._model, self._params,
                           self._all_active if active is None else active, use_truth,
                           object_state if use_truth else self._no_truth, self._pair, self._pair_state,
                           self._arm_state, advance,
                           self._w_world, self._w_total, self._kin, self._work, self.object_estimate, self.tau,
                           self._err, self.flags, self.max_ratio)
        return self.tau

    __call__ = control

    # ------------------------------------------------------------------ diagnostics
    @property
    def follows(self) -> bool:
        """The pair's co-manipulation is on."""
        return bool(self._pair[layout.PA_ON])

    @property
    def reads_torque_sensors(self) -> bool:
        """The law reads ``tau_J`` (co-manipulation on, its push from the joint torque sensors): a host that
        does not pass it otherwise saves measuring it."""
        return self.follows and self._pair[layout.PA_SENSORS] == layout.PUSH_TORQUE_SENSORS

    @property
    def hand_wrench(self) -> np.ndarray:
        """(n, 6) each hand's wrench on the object its torque sensors gave in the last co-manipulation cycle
        (force N, moment Nm about the TCP, world axes; zeros until one read ``tau_J``)."""
        return self._work[:, layout.W_HAND:layout.W_HAND + 6].copy()

    @property
    def push_bias(self) -> np.ndarray:
        """(4,) the sensed push's bias the tare found (force N (3), moment about the vertical Nm; world)."""
        return self._pair_state[layout.PS_BIAS:layout.PS_BIAS + 4].copy()

    @property
    def push_from_sensors(self) -> bool:
        """The last co-manipulation cycle's push came from the joint torque sensors (else the impedance)."""
        return bool(self._pair_state[layout.PS_SENSED])

    @property
    def pair_setpoint(self) -> np.ndarray:
        """(4,) the box setpoint co-manipulation holds (x, y, z m, yaw rad; world); zeros until its first cycle."""
        s = self._pair_state
        return np.array([s[layout.PS_POS], s[layout.PS_POS + 1], s[layout.PS_POS + 2], s[layout.PS_YAW]])

    @property
    def estimated_push(self) -> np.ndarray:
        """(4,) the push co-manipulation estimates on the object (force N (3), yaw couple Nm; world)."""
        return self._pair_state[layout.PS_PUSH:layout.PS_PUSH + 4].copy()

    @property
    def follow_wrench(self) -> np.ndarray:
        """(n, 6) the wrench each arm's law applied in the last cycle (setpoint plus follow term; world)."""
        return self._w_total.copy()

    def tcp_rotation(self, arm: Union[str, int]) -> np.ndarray:
        """(3, 3) world_R_tcp of ``arm`` in the last cycle (the controller's forward kinematics)."""
        k = self.index(arm)
        return self._kin[k, layout.K_ROT:layout.K_ROT + 9].reshape(3, 3).copy()

    def jacobian(self, arm: Union[str, int]) -> np.ndarray:
        """(6, 7) TCP Jacobian of ``arm`` in the last cycle (linear rows first, world axes, at the TCP)."""
        k = self.index(arm)
        return self._kin[k, layout.K_JAC:layout.K_JAC + 6 * layout.N_JOINTS].reshape(6, layout.N_JOINTS).copy()

    def inertial_torque(self, q: np.ndarray, dq: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """(n, 7) Nm the links' own inertial torque ``M(q) qdd + C(q, qd) qd`` of every arm (gravity excluded), from
        the controller's model (what the push estimate subtracts from ``tau_J - g``); also fills what
        :meth:`kinematics` does."""
        out = np.zeros((self.n_arms, layout.N_JOINTS))
        kernels.inertial_all(*(np.ascontiguousarray(a, dtype=float) for a in (q, dq, qdd)), self._model, self._params,
                             self._kin, self._work, out)
        return out

    def kinematics(self, q: np.ndarray) -> None:
        """The model alone at joint angles ``q`` (n, 7): fills :attr:`tcp_position`, :meth:`tcp_rotation`,
        :meth:`jacobian`, :attr:`gravity` (no law, no state change)."""
        kernels.kinematics_all(np.ascontiguousarray(q, dtype=float), self._model, self._params, self._kin, self._work)


def _vector(v, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f'{what} must be 3 finite numbers, got {a.tolist()}')
    return a


def _rotation(r, what: str) -> np.ndarray:
    a = np.asarray(r, dtype=float)
    if a.shape != (3, 3) or not np.all(np.isfinite(a)) or not np.allclose(a @ a.T, np.eye(3), atol=1e-9) \
            or np.linalg.det(a) < 0.0:
        raise ValueError(f'{what} must be a 3x3 rotation matrix, got {a.tolist()}')
    return a.reshape(-1)

"""``DualArmSimulation``: two torque-controlled Pandas carrying an object, stepped at 1 kHz.

Per 1 ms step::

    mj_step1                       positions, velocities of the current state
    the pair's controller          called as a libfranka control callback: every arm's joint angles and
                                   velocities in (and, with the ideal hardware only, the object's true
                                   state), every arm's commanded torque out (pair_controller: its own model
                                   of the arms, the object estimate from their forward kinematics, the law)
    for each arm:                  the robot's own 1 kHz loop
        reflex: |tau_cmd| > tau_max, a joint at its position limit or above its velocity limit
                ->  brakes on, motors off, ReflexEvent; the supervisor stops the other arm too
        motor torque = tau_cmd delayed by hardware.actuation_delay, its change limited to
                       hardware.torque_rate_limit (libfranka's 1 Nm per 1 ms), plus the
                       robot's own (imperfect) friction compensation
    operator wrench on the object  (PD toward the scenario target, a person's force and torque)
    mj_step2                       integrate (joint friction: MuJoCo frictionloss + damping)
    grasp monitor                  every hand's wrench on the object, its ratio to the grasp wrench
                                   set, the handle's slip in the fingers, grasp failures
                                   (:mod:`dual_arm_sim.grasp`)

The grasp is the object description's: a fixture (weld) or a parallel gripper whose pads hold the
object's handles by friction only. A gripper's grasp closes before t = 0: the fingers start on the
handles and the object settles into them for ``gripper.settle_time`` with the arms held.

After a reflex, :meth:`DualArmSimulation.recover` is the robots' error recovery (brakes -> hold -> resume).

Pure Python (no ROS): the ROS node :mod:`dual_arm_sim.dual_panda_sim` wraps it. Deterministic:
the same configuration, scenario and setpoint sequence give bit-identical trajectories.
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Dict, List, Mapping, Optional

import mujoco
import numpy as np

from . import _kernels as kernels
from .actuation import actuate as _actuate
from .config import SimConfig, load_config
from .controller import F_POSITION, F_VELOCITY, NO_JOINT, OBJ_EST_SIZE, TorqueController, make_controller
from .grasp import GraspMonitor, GraspReading, close_grippers, wrench_set_of
from .kinematics import place_object_and_arms, quat_to_mat
from .model import JOINT_NAMES, N_JOINTS, BuiltModel, build_model
from .operator import Operator
from .reflex import SUPERVISOR, Reflex, ReflexEvent
from .scenario import Scenario, load_scenario
from .plant_mismatch import apply_mismatch, draw_mismatch
from .torque_sensor import TorqueSensors

__all__ = ['ArmState', 'SimState', 'Trajectory', 'DualArmSimulation', 'JOINT_NAMES']

_LOG = logging.getLogger('dual_arm_sim')


@dataclasses.dataclass(frozen=True)
class ArmState:
    """Snapshot of one arm (copies; joint order ``panda_joint1`` … ``panda_joint7``)."""

    name: str
    position: np.ndarray          # rad
    velocity: np.ndarray          # rad/s
    effort: np.ndarray            # Nm, torque applied by the motors (0 once stopped)
    measured_torque: np.ndarray   # Nm, the link-side joint torque sensors (a Panda's tau_J, torque_sensor.py)
    commanded: np.ndarray         # Nm, the controller's torque before delay, rate limit, reflex
    tracking_error: np.ndarray    # m, estimated grasp point minus TCP position (world frame)
    tcp_position: np.ndarray      # m, world frame
    tcp_rotation: np.ndarray      # (3, 3) world_R_tcp
    stopped: bool                 # the reflex has stopped this arm


@dataclasses.dataclass(frozen=True)
class SimState:
    """Snapshot of the whole simulation at ``time``."""

    time: float
    arms: Dict[str, ArmState]
    object_position: np.ndarray
    object_quat: np.ndarray       # (w, x, y, z)
    target_position: np.ndarray
    target_quat: np.ndarray
    operator_force: np.ndarray    # N, world frame (ideal operator: at the centre of mass; person: at the handle)
    operator_torque: np.ndarray   # Nm
    object_estimate: np.ndarray   # (OBJ_EST_SIZE,) what the controller believes (pair_controller)
    pair_setpoint: np.ndarray = None   # (4,) co-manipulation: the box setpoint the pair holds (x, y, z m, yaw rad)
    estimated_push: np.ndarray = None  # (4,) co-manipulation: the push it estimates (force N (3), yaw moment Nm)
    grasps: Dict[str, GraspReading] = dataclasses.field(default_factory=dict)   # per arm, see grasp.py


@dataclasses.dataclass
class Trajectory:
    """Recorded samples: ``t`` (k,), per-arm arrays (k, 7) / (k, 3), object/target (k, 3|4)."""

    t: np.ndarray
    q: Dict[str, np.ndarray]
    qd: Dict[str, np.ndarray]
    effort: Dict[str, np.ndarray]
    commanded: Dict[str, np.ndarray]
    tracking_error: Dict[str, np.ndarray]
    object_position: np.ndarray
    object_quat: np.ndarray
    target_position: np.ndarray
    target_quat: np.ndarray


class RecoveryError(RuntimeError):
    """An error recovery that cannot be done now (nothing stopped, or still braked at the start)."""


class DualArmSimulation:
    """The simulated robots, object and operator.

    Parameters
    ----------
    config : SimConfig, optional
        Model, gains, postures (default: ``config/sim.yaml``).
    scenario : Scenario, optional
        The operator's plan (default: the config's scenario file).
    initial_setpoints : mapping arm -> (3,) force or (6,) wrench in the arm's base frame, optional
        Setpoints before the first :meth:`set_force_setpoint` (default zero).
    start_braked : bool
        Start with every arm's brakes on and motors off (as a Panda before its controller
        starts) until :meth:`release_brakes`; the scenario clock starts at the release. The ROS
        node does this and releases once setpoints for every arm have arrived.
    actuation : callable, optional
        Command -> motor torque of one arm per cycle (default the compiled
        :func:`dual_arm_sim._kernels.actuate`; :func:`dual_arm_sim.actuation.actuate_reference` is the
        same in numpy, for tests and benchmarks).
    controller : TorqueController, optional
        The pair's torque controller the robots run (default :func:`dual_arm_sim.controller.make_controller` of
        the configuration: ``pair_controller.PairController``); called once per step with the measured joint
        states, as a libfranka control callback.
    """

    def __init__(self, config: Optional[SimConfig] = None, scenario: Optional[Scenario] = None,
                 initial_setpoints: Optional[Mapping[str, np.ndarray]] = None,
                 start_braked: bool = False, actuation=None, controller: Optional[TorqueController] = None):
        self.config = config or load_config()
        self._actuate = _actuate if actuation is None else actuation
        self.scenario = scenario or load_scenario(self.config.scenario_path)
        hw = self.hardware = self.config.hardware
        self._build_plant(hw)
        self.mass = float(self.config.model.obj.mass)
        self.weight = self.mass * float(-self.model.opt.gravity[2])
        self.initial_q = self._initial_state()
        vmax = np.asarray(hw.velocity_limit, dtype=float)
        self._attach_controller(controller)
        self.reflexes = {n: Reflex(self.model, a, hw.brake_torque, hw.friction_coulomb)
                         for n, a in self.built.arms.items()}
        self._vmax = vmax
        self.operator = Operator(self.scenario, self.config.operator, self.built.object_body,
                                 self.built.object_dof_adr, dt=self.model.opt.timestep)
        self.events: List[ReflexEvent] = []
        self.recoveries: List[tuple] = []     # (time, arms) of each error recovery
        self._release_at: Optional[int] = None   # step at which a recovery's brakes open
        self.steps = 0                        # physics steps taken
        self._ready = False                   # set_force_setpoint: recompute state() at t = 0
        self._allocate_arm_state(hw)
        for name, f in (initial_setpoints or {}).items():
            self.set_force_setpoint(name, f)
        self._set_up_actuation(hw)
        self.release_step: Optional[int] = None
        self.release_time: Optional[float] = None
        self.grasp = GraspMonitor(self.built, self.arm_names, self.config.grasp_monitor,
                                  wrench_set_of(self.config.model.grasp))
        self.grasp_events: List[tuple] = []   # (time, arm, failure) each time a grasp failure got worse
        self._close_grasp()
        if start_braked:
            for reflex in self.reflexes.values():
                reflex.hold(self.data)
        else:
            self.release_step, self.release_time = 0, 0.0
        # the first control cycle's outputs, so state() at t = 0 is complete
        mujoco.mj_forward(self.model, self.data)
        self._compute_outputs_only()
        self._ready = True

    # ------------------------------------------------------------------ set-up
    def _build_plant(self, hw) -> None:
        """The compiled model with the hardware's joint friction, its data, and the plant mismatch when enabled."""
        self.built: BuiltModel = build_model(dataclasses.replace(
            self.config.model, friction_coulomb=hw.friction_coulomb,
            friction_viscous=hw.friction_viscous))
        self.model = self.built.model
        self.data = mujoco.MjData(self.model)
        self.arm_names = tuple(self.built.arms)
        # plant != model: the links and torque sensors of the simulated arms differ from the URDF's
        self.mismatch = None
        self._sensor_offset = {n: np.zeros(N_JOINTS) for n in self.arm_names}
        if self.config.plant_mismatch.enabled:
            self.mismatch = draw_mismatch(self.config.plant_mismatch, self.model, self.built.arms)
            apply_mismatch(self.model, self.data, self.mismatch)
            self._sensor_offset = dict(self.mismatch.sensor_offset)

    def _attach_controller(self, controller: Optional[TorqueController]) -> None:
        """The pair's torque controller (the configuration's unless one is given), checked to run our arms."""
        # the pair's controller: user code the robots call, not part of them (pair_controller)
        self.controller: TorqueController = (make_controller(self.config, gravity=self.model.opt.gravity)
                                             if controller is None else controller)
        if tuple(self.controller.arm_names) != self.arm_names:
            raise ValueError(f'the controller runs the arms {list(self.controller.arm_names)}, the simulation has '
                             f'{list(self.arm_names)} (same names, same order)')

    def _allocate_arm_state(self, hw) -> None:
        """The per-arm state of the control cycle: commands, delay lines, measurements, model indices."""
        # Per-arm state in arrays stacked over the arms (the compiled control cycle takes them in one
        # call); the per-arm dicts hold views of row k.
        na = len(self.arm_names)
        self._delay = hw.delay_steps(self.model.opt.timestep)
        self._tau_cmd_all = np.zeros((na, N_JOINTS))
        self._tau_app_all = np.zeros((na, N_JOINTS))
        self._err_all = np.zeros((na, 3))
        # actuation: commands wait delay_steps cycles, then the motor torque moves toward them by at
        # most rate * dt per cycle. Both start at the first command after the start-up hold: a Panda
        # whose brakes open already holds its own weight.
        self._pending_all = np.zeros((na, self._delay + 1, N_JOINTS))
        # what the robots measure each step, for the controller (joint states; the truth only if ideal)
        self._active = np.zeros(na, dtype=np.bool_)
        self._q_meas = np.zeros((na, N_JOINTS))
        self._dq_meas = np.zeros((na, N_JOINTS))
        self._truth = np.zeros(OBJ_EST_SIZE)
        self._truth_on = hw.state_estimate == 'ground_truth'
        self._tau_cmd = {n: self._tau_cmd_all[k] for k, n in enumerate(self.arm_names)}
        self._tau_applied = {n: self._tau_app_all[k] for k, n in enumerate(self.arm_names)}
        self._err = {n: self._err_all[k] for k, n in enumerate(self.arm_names)}
        self._pending = {n: self._pending_all[k] for k, n in enumerate(self.arm_names)}
        arms = [self.built.arms[n] for n in self.arm_names]
        self._qadr_all = np.array([a.qpos_adr for a in arms], dtype=np.int64)
        self._tau_max_all = np.array([a.tau_max for a in arms])
        self._dof_all = np.array([a.dof_adr for a in arms])
        self._act_all = np.array([a.actuator_ids for a in arms])
        # the joint torque sensors (tau_J), read after every step for the next control cycle (1 ms old, as a
        # robot's state is) when the controller reads them (its co-manipulation's push estimate)
        self._torque_sensors = TorqueSensors(self.model, self._dof_all, [a.brake_eqs for a in arms],
                                             [self._sensor_offset[n] for n in self.arm_names])
        self._reads_tau_J = bool(getattr(self.controller, 'reads_torque_sensors', True))

    def _set_up_actuation(self, hw) -> None:
        """Torque rate limit, the actuation's priming flag and the robot's own friction compensation."""
        self._max_step = hw.torque_rate_limit * self.model.opt.timestep
        self._actuation_primed = False
        # the robot's own friction compensation (added to the motor torque, like a Panda's joint loop)
        self._fc_coulomb = hw.friction_compensation * np.asarray(hw.friction_coulomb, dtype=float)
        self._fc_viscous = hw.friction_compensation * np.asarray(hw.friction_viscous, dtype=float)
        self._fc_speed = float(hw.friction_compensation_speed)
        self._fc_on = bool(np.any(self._fc_coulomb) or np.any(self._fc_viscous))

    def _initial_state(self) -> Dict[str, np.ndarray]:
        pos, quat, _, _ = self.scenario.target(0.0)
        post = self.config.q_posture
        res = place_object_and_arms(self.built, self.data, pos, quat, post, post,
                                    self.config.controller.kn)
        bad = {n: e for n, (q, e) in res.items() if e > 1e-6}
        if bad:
            raise ValueError(f'scenario {self.scenario.name!r}: initial grasp not reachable '
                             f'(IK error {bad})')
        return {n: q.copy() for n, (q, e) in res.items()}

    def _close_grasp(self) -> None:
        """Gripper: fingers on the handles, grip on, the object settling into the fingers with the
        arms held (physics only, before t = 0); then the slip reference of every grasp."""
        m, d = self.model, self.data
        close_grippers(self.built, d)
        mujoco.mj_forward(m, d)
        settle = self.config.model.gripper.settle_time if self.built.spec.grasp_type == 'parallel_gripper' else 0.0
        n = int(round(settle / m.opt.timestep))
        if n > 0:
            for reflex in self.reflexes.values():
                reflex.hold(d)
            for _ in range(n):
                mujoco.mj_step(m, d)
            for reflex in self.reflexes.values():
                d.eq_active[reflex.arm.brake_eqs] = 0
            arm_dofs = np.concatenate([a.dof_adr for a in self.built.arms.values()])
            d.qvel[arm_dofs] = 0.0
            d.time = 0.0
            mujoco.mj_forward(m, d)
        self.grasp.set_reference(d)
        self.grasp.update(d, monitoring=False)
        self.grasp.take_interval()            # the first interval starts from the closed grasp

    # ------------------------------------------------------------------ inputs
    def set_force_setpoint(self, arm: str, wrench_base: np.ndarray) -> None:
        """Set the wrench the hand applies on the object; held until replaced.

        ``wrench_base``: (3,) force (N) or (6,) force and moment about the TCP (N, Nm), in the
        arm's base frame. Raises ``KeyError`` for an unknown arm, ``ValueError`` for a non-finite
        or wrong-shape wrench.
        """
        if arm not in self.built.arms:
            raise KeyError(f'unknown arm {arm!r}; arms are {list(self.arm_names)}')
        self.controller.set_wrench_setpoint(arm, wrench_base)    # checked there: ValueError as documented
        if self.steps == 0 and self._ready:   # keep state() at t = 0 consistent
            self._compute_outputs_only()

    def set_posture_target(self, arm: str, q) -> None:
        """Set the null-space posture target of ``arm``'s controller; held until replaced.

        ``q``: 7 joint angles (rad, ``panda_joint1`` … ``panda_joint7``) within the joint limits.
        The TCP keeps following the grasp: only the arm's self-motion (its 7th degree of freedom)
        moves toward it. Raises ``KeyError`` for an unknown arm, ``ValueError`` (naming the joint)
        for a wrong shape, a non-finite value or a value outside the joint's limits.
        """
        if arm not in self.built.arms:
            raise KeyError(f'unknown arm {arm!r}; arms are {list(self.arm_names)}')
        self.controller.set_posture(arm, q)     # checked there against the joint limits: ValueError naming the joint

    def posture_target(self, arm: str) -> np.ndarray:
        """The current null-space posture target of ``arm`` (rad), shape (7,)."""
        return self.controller.posture(arm)

    def force_setpoint(self, arm: str) -> np.ndarray:
        """The wrench setpoint of ``arm`` (base frame: force N, moment Nm), shape (6,)."""
        return self.controller.wrench_setpoint(arm)

    # ------------------------------------------------------------------ stepping
    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def released(self) -> bool:
        """True once the start-up brakes are released (always True without ``start_braked``)."""
        return self.release_step is not None

    def release_brakes(self) -> None:
        """End the braked start: brakes off, torque loops on, the scenario clock starts now."""
        if self.released:
            return
        for reflex in self.reflexes.values():
            reflex.release(self.data)
        self.release_step, self.release_time = self.steps, self.time

    @property
    def scenario_time(self) -> float:
        """Time on the scenario's clock (0 until the brakes are released)."""
        return 0.0 if self.release_time is None else self.time - self.release_time

    @property
    def failed(self) -> bool:
        """True once any arm has tripped its reflex (a recovery does not undo it: the run has failed)."""
        return bool(self.events)

    def recover(self, hold: float = 0.1) -> List[str]:
        """Error recovery after a reflex, as franka_ros2's error recovery: every stopped arm's reflex is re-armed,
        its brakes stay on (as they tripped) for ``hold`` s with its motors off, then they open and its torque loop
        resumes on the controller's current inputs (the force setpoints held, the posture target), its delay line
        primed as at the first release (a Panda whose brakes open already holds its own weight). The
        co-manipulation's setpoint restarts at the object where it stands. Returns the arms recovered;
        :class:`RecoveryError` says why there is nothing to recover. The reflex events stay (``failed``)."""
        if not self.released:
            raise RecoveryError('the arms are still on their start-up brakes: nothing to recover')
        stopped = [name for name in self.arm_names if self.reflexes[name].tripped]
        if not stopped:
            raise RecoveryError('no arm is stopped by a reflex: nothing to recover')
        if not hold >= 0.0:
            raise ValueError(f'hold must be >= 0 s, got {hold}')
        for name in stopped:
            self.reflexes[name].recover()
        self._release_at = self.steps + int(round(hold / self.model.opt.timestep))
        self.recoveries.append((float(self.time), tuple(stopped)))
        _LOG.warning('error recovery at t=%.3f s: %s re-armed; brakes open in %.3f s', self.time,
                     ', '.join(stopped), hold)
        return stopped

    def _end_recovery_hold(self) -> None:
        """The recovery's hold is over: brakes off, torque loops on (primed with their next command)."""
        self._release_at = None
        for reflex in self.reflexes.values():
            if reflex.holding:
                reflex.release(self.data)
        self._actuation_primed = False
        reset = getattr(self.controller, 'reset', None)
        if reset is not None:
            reset()

    def step(self, n: int = 1) -> List[ReflexEvent]:
        """Advance ``n`` steps of 1 ms; returns the reflex events that happened in them."""
        m, d = self.model, self.data
        new = []
        loop = [(k, self.built.arms[name], self.reflexes[name], self._tau_cmd[name], self._tau_applied[name],
                 self._err[name]) for k, name in enumerate(self.arm_names)]
        reflexes = [(k, reflex) for k, _, reflex, *_ in loop]
        ctrl = self.controller
        control = ctrl.control
        ctrl_arr = d.ctrl
        operator = self.operator
        running = self.released
        t_rel = self.release_time if running else 0.0
        max_step = float(self._max_step)
        fc_on, fc_c, fc_v, fc_speed = self._fc_on, self._fc_coulomb, self._fc_viscous, self._fc_speed
        tau_cmd_all, tau_app_all, err_all, pending_all = (self._tau_cmd_all, self._tau_app_all, self._err_all,
                                                          self._pending_all)
        tau_max_all, dof_all, act_all = self._tau_max_all, self._dof_all, self._act_all
        actuate_unless_flagged = kernels.actuate_unless_flagged
        qpos, qvel, xpos, xmat = d.qpos, d.qvel, d.xpos, d.xmat
        active = self._active
        # the controller's outputs (overwritten by every cycle)
        cyc_tau, cyc_err, cyc_flags, cyc_ratio = ctrl.tau, ctrl.tracking_error, ctrl.flags, ctrl.max_ratio
        q_meas, dq_meas, qadr, dadr, truth, truth_on = (self._q_meas, self._dq_meas, self._qadr_all, self._dof_all,
                                                        self._truth, self._truth_on)
        obj, odof = self.built.object_body, self.built.object_dof_adr
        compiled = self._actuate is _actuate
        grasp = self.grasp
        sensors = self._torque_sensors if self._reads_tau_J else None
        tau_j = sensors.out if sensors is not None else None
        for _ in range(int(n)):
            if self._release_at is not None and self.steps >= self._release_at:
                self._end_recovery_hold()
            mujoco.mj_step1(m, d)
            t = d.time
            if running:
                for k, reflex in reflexes:
                    active[k] = not (reflex.tripped or reflex.holding)
                # the robots' measurements, then the pair's control callback: joint states in, torques out
                kernels.sense(qpos, qvel, xpos, xmat, qadr, dadr, truth_on, obj, odof, q_meas, dq_meas, truth)
                # tau_J of the previous step; none before the first (the state at t = 0 was never actuated)
                control(q_meas, dq_meas, tau_j if self.steps else None, active, truth if truth_on else None)
            # one compiled call unless a reflex has something to check in this cycle (then arm by arm)
            if compiled and actuate_unless_flagged(
                    running, cyc_tau, cyc_err, cyc_flags, cyc_ratio, NO_JOINT, active, tau_cmd_all, err_all,
                    pending_all, tau_app_all, self._actuation_primed, max_step, tau_max_all, qvel, dof_all,
                    fc_c, fc_v, fc_speed, fc_on, ctrl_arr, act_all) < 0:
                if running:
                    self._actuation_primed = True
                per_arm = ()
            else:
                per_arm = loop
            for k, arm, reflex, tau_cmd, tau_app, err in per_arm:
                if reflex.tripped or reflex.holding or not running:  # stopped: brakes hold, motors off
                    active[k] = False
                    tau_cmd[:] = 0.0
                    tau_app[:] = 0.0
                    ctrl_arr[arm.actuator_ids] = 0.0
                    continue
                tau = cyc_tau[k]
                tau_cmd[:] = tau
                err[:] = cyc_err[k]
                flags = cyc_flags[k]
                event = None       # the state's limits first (they explain a torque that follows)
                if flags[F_POSITION] != NO_JOINT:
                    event = reflex.check_position(d, int(flags[F_POSITION]), t)
                elif flags[F_VELOCITY] != NO_JOINT:
                    j = int(flags[F_VELOCITY])
                    event = reflex.check_velocity(d, j, float(self._vmax[j]), t)
                elif not cyc_ratio[k] <= 1.0:        # above a limit, or NaN
                    event = reflex.check(d, tau, t)
                if event is not None:
                    new.extend(self._stop_pair(event))
                    active[k] = False
                    tau_app[:] = 0.0
                    ctrl_arr[arm.actuator_ids] = 0.0
                    continue
                if not compiled:      # a reference actuation (numpy), one arm at a time
                    self._actuate(tau, pending_all[k], tau_app, self._actuation_primed, max_step,
                                  arm.tau_max, qvel, arm.dof_adr, fc_c, fc_v, fc_speed, fc_on, ctrl_arr,
                                  arm.actuator_ids)
            if per_arm and running:
                if compiled:
                    # delay, rate limit, the motor's own limit, friction compensation (actuation.py)
                    kernels.actuate_all(cyc_tau, pending_all, tau_app_all, active, self._actuation_primed,
                                        max_step, tau_max_all, qvel, dof_all, fc_c, fc_v, fc_speed, fc_on,
                                        ctrl_arr, act_all)
                self._actuation_primed = True
            operator.apply(d, t - t_rel if running else 0.0)
            mujoco.mj_step2(m, d)
            if sensors is not None:
                sensors.read(d)       # tau_J of the step just taken
            self.steps += 1
            if grasp.update(d):
                self._grasp_failed(t)
        return new

    def _grasp_failed(self, t: float) -> None:
        for k, name in enumerate(self.arm_names):
            what = self.grasp.failure_name(k)
            if what != 'none' and (not self.grasp_events or
                                   (name, what) not in [(a, w) for _, a, w in self.grasp_events]):
                self.grasp_events.append((float(t), name, what))
                _LOG.error('grasp failure (%s): %s at t=%.3f s, slip %.2f mm / %.2f deg, grasp wrench ratio %.2f',
                           what, name, t, self.grasp.slip_mm[k], self.grasp.slip_deg[k], self.grasp.ratio[k])

    def take_grasp_interval(self) -> Dict[str, GraspReading]:
        """Every arm's grasp reading with its maxima since the previous call (then restarted)."""
        return self.grasp.take_interval()

    def _stop_pair(self, event: ReflexEvent) -> List[ReflexEvent]:
        """Record ``event``; with the supervisor, every other running arm stops at once too."""
        events = [event]
        if self.hardware.supervisor:
            for k, (name, reflex) in enumerate(self.reflexes.items()):
                other = reflex.trip(self.data, event.time, SUPERVISOR)
                if other is not None:
                    self._tau_cmd[name][:] = 0.0
                    self._tau_applied[name][:] = 0.0
                    self.data.ctrl[self.built.arms[name].actuator_ids] = 0.0
                    self._active[k] = False   # an arm earlier in this step's loop: no actuation after the stop
                    events.append(other)
        for ev in events:
            self.events.append(ev)
            _LOG.error('reflex (%s): %s stopped at t=%.3f s, %s %.3f, limit %.3f', ev.reason,
                       ev.arm, ev.time, ev.joint or '-', ev.demanded, ev.limit)
        return events

    def _measure(self) -> None:
        """The robots' measurements of the current state (joint states; the object's truth if ideal)."""
        d, b = self.data, self.built
        kernels.sense(d.qpos, d.qvel, d.xpos, d.xmat, self._qadr_all, self._dof_all, self._truth_on, b.object_body,
                b.object_dof_adr, self._q_meas, self._dq_meas, self._truth)

    def _compute_outputs_only(self) -> None:
        """Fill the outputs of state() at t = 0 (the torques the first cycle will apply): a preview of the
        controller's cycle that leaves its state (the co-manipulation's setpoint) untouched."""
        d = self.data
        self.operator.apply(d, self.scenario_time, advance=False)
        if not self.released:
            return
        self._measure()
        ctrl = self.controller
        tau_j = self._torque_sensors.read(d) if self._reads_tau_J else None
        ctrl.control(self._q_meas, self._dq_meas, tau_j, None, self._truth if self._truth_on else None,
                     advance=False)
        for k, name in enumerate(self.arm_names):
            self._tau_cmd[name][:] = ctrl.tau[k]
            self._err[name][:] = ctrl.tracking_error[k]
            arm = self.built.arms[name]
            np.clip(ctrl.tau[k], -arm.tau_max, arm.tau_max, out=self._tau_applied[name])

    # ------------------------------------------------------------------ outputs
    def state(self) -> SimState:
        """Snapshot of the current state (positions/velocities at :attr:`time`; torques,
        errors and operator wrench of the last control cycle)."""
        d, b = self.data, self.built
        arms = {}
        tau_J = self._torque_sensors.read(d, out=np.empty((len(self.arm_names), N_JOINTS)))   # offsets included
        for k, (name, arm) in enumerate(b.arms.items()):
            arms[name] = ArmState(
                name=name, position=d.qpos[arm.qpos_adr].copy(),
                velocity=d.qvel[arm.dof_adr].copy(), effort=self._tau_applied[name].copy(),
                measured_torque=tau_J[k],
                commanded=self._tau_cmd[name].copy(), tracking_error=self._err[name].copy(),
                tcp_position=d.xpos[arm.tcp_body].copy(),
                tcp_rotation=d.xmat[arm.tcp_body].reshape(3, 3).copy(),
                stopped=self.reflexes[name].tripped or self.reflexes[name].holding)
        adr = b.object_qpos_adr
        return SimState(time=self.time, arms=arms,
                        object_position=d.qpos[adr:adr + 3].copy(),
                        object_quat=d.qpos[adr + 3:adr + 7].copy(),
                        target_position=np.array(self.operator.target_pos, dtype=float),
                        target_quat=np.array(self.operator.target_quat, dtype=float),
                        operator_force=np.array(self.operator.force, dtype=float),
                        operator_torque=np.array(self.operator.torque, dtype=float),
                        object_estimate=np.array(self.controller.object_estimate, dtype=float),
                        pair_setpoint=np.array(self.controller.pair_setpoint, dtype=float),
                        estimated_push=np.array(self.controller.estimated_push, dtype=float),
                        grasps={n: self.grasp.reading(k) for k, n in enumerate(self.arm_names)})

    def object_tilt(self) -> float:
        """Angle (rad) between the object's z axis and the target's z axis."""
        adr = self.built.object_qpos_adr
        z = quat_to_mat(self.data.qpos[adr + 3:adr + 7])[:, 2]
        zt = quat_to_mat(self.operator.target_quat)[:, 2]
        return float(np.arccos(np.clip(z @ zt, -1.0, 1.0)))

    def run(self, duration: float, record_rate: float = 100.0,
            setpoint_fn=None, setpoint_period: float = 0.025) -> Trajectory:
        """Step for ``duration`` s, recording at ``record_rate`` Hz (the first sample at start).

        ``setpoint_fn(sim) -> {arm: force_base}`` (optional) is called every ``setpoint_period``
        s of sim time — a stand-in for the 40 Hz load-sharing node.
        """
        dt = self.model.opt.timestep
        n_total = int(round(duration / dt))
        every = max(1, int(round(1.0 / (record_rate * dt))))
        sp_every = max(1, int(round(setpoint_period / dt)))
        rows = []
        # the physics in blocks between the instants where something happens (step(n) = n times step(1))
        block = int(np.gcd(every, sp_every)) if setpoint_fn is not None else every
        k = 0
        while True:
            if setpoint_fn is not None and k % sp_every == 0 and k < n_total:
                for name, f in setpoint_fn(self).items():
                    self.set_force_setpoint(name, f)
            if k % every == 0:
                rows.append(self.state())
            if k >= n_total:
                break
            n = min(block - k % block, n_total - k)
            self.step(n)
            k += n
        return _stack(rows, self.arm_names)


def _stack(rows: List[SimState], names) -> Trajectory:
    def per_arm(attr):
        return {n: np.array([getattr(r.arms[n], attr) for r in rows]) for n in names}
    return Trajectory(
        t=np.array([r.time for r in rows]), q=per_arm('position'), qd=per_arm('velocity'),
        effort=per_arm('effort'), commanded=per_arm('commanded'),
        tracking_error=per_arm('tracking_error'),
        object_position=np.array([r.object_position for r in rows]),
        object_quat=np.array([r.object_quat for r in rows]),
        target_position=np.array([r.target_position for r in rows]),
        target_quat=np.array([r.target_quat for r in rows]))

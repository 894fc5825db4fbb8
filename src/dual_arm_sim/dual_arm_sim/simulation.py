"""``DualArmSimulation``: two torque-controlled Pandas carrying an object, stepped at 1 kHz.

Per 1 ms step::

    mj_step1                       positions, velocities, Jacobians of the current state
    for each arm:                  the robot's own 1 kHz loop
        tau_cmd = controller(state, latest force setpoint)
        reflex: any |tau_cmd| > tau_max  ->  brakes on, motors off, ReflexEvent
        ctrl = tau_cmd (within limits by construction; clipped defensively)
    operator wrench on the object  (PD toward the scenario target)
    mj_step2                       integrate

Pure Python (no ROS): the ROS node :mod:`dual_arm_sim.dual_panda_sim` wraps it. Deterministic:
the same configuration, scenario and setpoint sequence give bit-identical trajectories.
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Dict, List, Mapping, Optional

import mujoco
import numpy as np

from .config import SimConfig, load_config
from .controller import ArmController
from .kinematics import place_object_and_arms, quat_to_mat
from .model import JOINT_NAMES, BuiltModel, build_model
from .operator import Operator
from .reflex import Reflex, ReflexEvent
from .scenario import Scenario, load_scenario

__all__ = ['ArmState', 'SimState', 'Trajectory', 'DualArmSimulation', 'JOINT_NAMES']

_LOG = logging.getLogger('dual_arm_sim')


@dataclasses.dataclass(frozen=True)
class ArmState:
    """Snapshot of one arm (copies; joint order ``panda_joint1`` … ``panda_joint7``)."""

    name: str
    position: np.ndarray          # rad
    velocity: np.ndarray          # rad/s
    effort: np.ndarray            # Nm, torque applied by the motors (0 once stopped)
    commanded: np.ndarray         # Nm, the controller's torque before any limiting
    tracking_error: np.ndarray    # m, grasp point minus TCP position (world frame)
    tcp_position: np.ndarray      # m, world frame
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
    operator_force: np.ndarray
    operator_torque: np.ndarray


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


class DualArmSimulation:
    """The simulated robots, object and operator.

    Parameters
    ----------
    config : SimConfig, optional
        Model, gains, postures (default: ``config/sim.yaml``).
    scenario : Scenario, optional
        The operator's plan (default: the config's scenario file).
    initial_setpoints : mapping arm -> (3,) force in the arm's base frame (N), optional
        Setpoints in force before the first :meth:`set_force_setpoint` (default zero).
    start_braked : bool
        Start with every arm's brakes on and motors off (as a Panda before its controller
        starts) until :meth:`release_brakes`; the scenario clock starts at the release. The ROS
        node does this and releases once setpoints for every arm have arrived.
    """

    def __init__(self, config: Optional[SimConfig] = None, scenario: Optional[Scenario] = None,
                 initial_setpoints: Optional[Mapping[str, np.ndarray]] = None,
                 start_braked: bool = False):
        self.config = config or load_config()
        self.scenario = scenario or load_scenario(self.config.scenario_path)
        self.built: BuiltModel = build_model(self.config.model)
        self.model = self.built.model
        self.data = mujoco.MjData(self.model)
        self.arm_names = tuple(self.built.arms)
        self.mass = float(self.config.model.obj.mass)
        self.weight = self.mass * float(-self.model.opt.gravity[2])
        self.initial_q = self._initial_state()
        self.controllers = {
            n: ArmController(self.model, a, self.config.controller, self.config.q_posture[n],
                             self.built.object_body, self.built.object_dof_adr)
            for n, a in self.built.arms.items()}
        self.reflexes = {n: Reflex(self.model, a) for n, a in self.built.arms.items()}
        self.operator = Operator(self.scenario, self.config.operator, self.built.object_body,
                                 self.built.object_dof_adr, dt=self.model.opt.timestep)
        self.events: List[ReflexEvent] = []
        self.steps = 0                        # physics steps taken
        self._setpoint_base = {n: np.zeros(3) for n in self.arm_names}
        self._setpoint_world = {n: np.zeros(3) for n in self.arm_names}
        for name, f in (initial_setpoints or {}).items():
            self.set_force_setpoint(name, f)
        self._tau_cmd = {n: np.zeros(7) for n in self.arm_names}
        self._tau_applied = {n: np.zeros(7) for n in self.arm_names}
        self._err = {n: np.zeros(3) for n in self.arm_names}
        self.release_step: Optional[int] = None
        self.release_time: Optional[float] = None
        if start_braked:
            for reflex in self.reflexes.values():
                reflex.hold(self.data)
        else:
            self.release_step, self.release_time = 0, 0.0
        # the first control cycle's outputs, so state() at t = 0 is complete
        mujoco.mj_forward(self.model, self.data)
        self._compute_outputs_only()

    # ------------------------------------------------------------------ set-up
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

    # ------------------------------------------------------------------ inputs
    def set_force_setpoint(self, arm: str, force_base: np.ndarray) -> None:
        """Set the force (N, arm base frame) the hand applies on the object; held until replaced.

        Raises ``KeyError`` for an unknown arm, ``ValueError`` for a non-finite or wrong-shape force.
        """
        if arm not in self.built.arms:
            raise KeyError(f'unknown arm {arm!r}; arms are {list(self.arm_names)}')
        f = np.asarray(force_base, dtype=float).reshape(-1)
        if f.shape != (3,) or not np.all(np.isfinite(f)):
            raise ValueError(f'force setpoint for {arm} must be 3 finite numbers, got {force_base!r}')
        self._setpoint_base[arm][:] = f
        self._setpoint_world[arm][:] = self.built.arms[arm].base_rotation @ f
        if self.steps == 0 and hasattr(self, '_tau_cmd'):   # keep state() at t = 0 consistent
            self._compute_outputs_only()

    def force_setpoint(self, arm: str) -> np.ndarray:
        """The setpoint in force for ``arm`` (base frame, N)."""
        return self._setpoint_base[arm].copy()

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
        """True once any arm has tripped its reflex."""
        return bool(self.events)

    def step(self, n: int = 1) -> List[ReflexEvent]:
        """Advance ``n`` steps of 1 ms; returns the reflex events that happened in them."""
        m, d = self.model, self.data
        new = []
        loop = [(name, self.built.arms[name], ctrl, self.reflexes[name], self._tau_cmd[name],
                 self._tau_applied[name], self._err[name], self._setpoint_world[name])
                for name, ctrl in self.controllers.items()]
        ctrl_arr = d.ctrl
        operator = self.operator
        running = self.released
        t_rel = self.release_time if running else 0.0
        for _ in range(int(n)):
            mujoco.mj_step1(m, d)
            t = d.time
            for name, arm, ctrl, reflex, tau_cmd, tau_app, err, f_world in loop:
                if reflex.tripped or not running:  # stopped: brakes hold, motors off
                    tau_cmd[:] = 0.0
                    tau_app[:] = 0.0
                    ctrl_arr[arm.actuator_ids] = 0.0
                    continue
                out = ctrl.compute(d, f_world)
                tau_cmd[:] = out.tau
                err[:] = out.tracking_error
                if ctrl.max_ratio <= 1.0:          # the common case: within every limit
                    tau_app[:] = out.tau
                else:
                    event = reflex.check(d, out.tau, t)
                    if event is not None:
                        self.events.append(event)
                        new.append(event)
                        _LOG.error('reflex: %s stopped at t=%.3f s, %s commanded %.2f Nm, '
                                   'limit %.2f Nm', event.arm, event.time, event.joint,
                                   event.demanded, event.limit)
                        tau_app[:] = 0.0
                    else:                          # cannot happen; clip defensively
                        np.clip(out.tau, -arm.tau_max, arm.tau_max, out=tau_app)
                ctrl_arr[arm.actuator_ids] = tau_app
            operator.apply(d, t - t_rel if running else 0.0)
            mujoco.mj_step2(m, d)
            self.steps += 1
        return new

    def _compute_outputs_only(self) -> None:
        """Fill the outputs of state() at t = 0 (the torques the first cycle will apply)."""
        d = self.data
        self.operator.apply(d, self.scenario_time)
        if not self.released:
            return
        for name, ctrl in self.controllers.items():
            out = ctrl.compute(d, self._setpoint_world[name])
            self._tau_cmd[name][:] = out.tau
            self._err[name][:] = out.tracking_error
            arm = self.built.arms[name]
            np.clip(out.tau, -arm.tau_max, arm.tau_max, out=self._tau_applied[name])

    # ------------------------------------------------------------------ outputs
    def state(self) -> SimState:
        """Snapshot of the current state (positions/velocities at :attr:`time`; torques,
        errors and operator wrench of the last control cycle)."""
        d, b = self.data, self.built
        arms = {}
        for name, arm in b.arms.items():
            arms[name] = ArmState(
                name=name, position=d.qpos[arm.qpos_adr].copy(),
                velocity=d.qvel[arm.dof_adr].copy(), effort=self._tau_applied[name].copy(),
                commanded=self._tau_cmd[name].copy(), tracking_error=self._err[name].copy(),
                tcp_position=d.xpos[arm.tcp_body].copy(),
                stopped=self.reflexes[name].tripped)
        adr = b.object_qpos_adr
        return SimState(time=self.time, arms=arms,
                        object_position=d.qpos[adr:adr + 3].copy(),
                        object_quat=d.qpos[adr + 3:adr + 7].copy(),
                        target_position=np.array(self.operator.target_pos, dtype=float),
                        target_quat=np.array(self.operator.target_quat, dtype=float),
                        operator_force=np.array(self.operator.force, dtype=float),
                        operator_torque=np.array(self.operator.torque, dtype=float))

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
        for k in range(n_total + 1):
            if setpoint_fn is not None and k % sp_every == 0 and k < n_total:
                for name, f in setpoint_fn(self).items():
                    self.set_force_setpoint(name, f)
            if k % every == 0:
                rows.append(self.state())
            if k < n_total:
                self.step(1)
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

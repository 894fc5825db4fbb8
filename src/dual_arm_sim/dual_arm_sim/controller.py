"""How the simulated robot hosts the pair's torque controller (the robot-side user code of ``pair_controller``).

The torque law itself is not part of the robot: it is :class:`pair_controller.PairController`, which a real pair
runs in its libfranka / ros2_control loop. The simulation calls it once per 1 ms step exactly as such a control
callback is called — the robots' joint angles and velocities in, the commanded joint torques out — through the
small protocol :class:`TorqueController`; any object with these members can stand in for it
(``DualArmSimulation(controller=...)``). :func:`make_controller` builds the default one from the simulation's
configuration: the same URDF as the plant, the arms' base poses of ``sim.yaml``, the grasps of the object
description, the gains of ``config/controller.yaml``, the hardware's velocity limits and position-limit reflex.

Dependency direction: ``dual_arm_sim`` imports ``pair_controller``'s public API (never its private modules);
``pair_controller`` imports nothing of ``dual_arm_sim``.
"""

from __future__ import annotations

from typing import Optional, Protocol, Sequence, Union

import mujoco
import numpy as np

from pair_controller import (F_POSITION, F_VELOCITY, NO_JOINT, OBJ_EST_SIZE, ArmSetup, ControllerGains, FollowGains,
                             PairController, panda_model)

from . import _kernels as kernels
from .kinematics import quat_to_mat
from .model import rpy_to_quat, yaw_quat

__all__ = ['TorqueController', 'make_controller', 'arm_setups', 'ground_truth_estimate', 'ControllerGains',
           'FollowGains', 'PairController', 'F_POSITION', 'F_VELOCITY', 'NO_JOINT', 'OBJ_EST_SIZE']


class TorqueController(Protocol):
    """What the simulation needs of the pair's controller (:class:`pair_controller.PairController` has it).

    Per step the simulation writes the measured joint state and calls :meth:`control`; it reads the outputs of
    that cycle from the attributes (arrays of shape (n_arms, ...) in the order of :attr:`arm_names`).
    """

    arm_names: Sequence[str]
    tau: np.ndarray                 # (n, 7) Nm, commanded torque of the cycle
    tracking_error: np.ndarray      # (n, 3) m
    flags: np.ndarray               # (n, 2) int: joint past its position (F_POSITION) / velocity (F_VELOCITY) limit
    max_ratio: np.ndarray           # (n,) max |tau| / tau_max
    object_estimate: np.ndarray     # (OBJ_EST_SIZE,)

    def control(self, q: np.ndarray, dq: np.ndarray, tau_J: Optional[np.ndarray] = None,
                active: Optional[np.ndarray] = None, object_state: Optional[np.ndarray] = None,
                advance: bool = True) -> np.ndarray: ...

    def set_wrench_setpoint(self, arm: Union[str, int], wrench_base) -> None: ...

    def wrench_setpoint(self, arm: Union[str, int]) -> np.ndarray: ...

    def set_posture(self, arm: Union[str, int], q) -> None: ...

    def posture(self, arm: Union[str, int]) -> np.ndarray: ...

    @property
    def pair_setpoint(self) -> np.ndarray: ...

    @property
    def estimated_push(self) -> np.ndarray: ...


def arm_setups(config) -> tuple:
    """The controller's view of the cell of a :class:`dual_arm_sim.config.SimConfig`: per arm its base pose
    (``sim.yaml`` ``arms:``), its grasp (the object description) and its posture target."""
    return tuple(ArmSetup(name=a.name, base_position=tuple(a.base_position),
                          base_rotation=quat_to_mat(yaw_quat(a.base_yaw)),
                          grasp_position=tuple(a.grasp_position),
                          grasp_rotation=quat_to_mat(rpy_to_quat(a.grasp_rpy)),
                          q_posture=np.asarray(config.q_posture[a.name], dtype=float))
                 for a in config.model.arms)


def make_controller(config, gravity=(0.0, 0.0, -9.81)) -> PairController:
    """The pair's controller for a :class:`dual_arm_sim.config.SimConfig` (its model: the plant's URDF; its
    feedback wrench bound ``auto`` resolved for the object's grasp)."""
    hw = config.hardware
    return PairController(arm_setups(config), config.controller.for_grasp(config.model.grasp),
                          model=panda_model(config.model.urdf_path or ''),
                          dt=config.model.timestep, gravity=tuple(float(g) for g in gravity),
                          position_limits=hw.position_limit_reflex,
                          velocity_limit=np.asarray(hw.velocity_limit, dtype=float))


def ground_truth_estimate(data: mujoco.MjData, object_body: int, object_dof_adr: int,
                          out: np.ndarray = None) -> np.ndarray:
    """The simulator's true object state in the estimate layout (the ideal hardware's 'sensor')."""
    out = np.zeros(OBJ_EST_SIZE) if out is None else out
    kernels.ground_truth_object(data.xpos, data.xmat, data.qvel, object_body, object_dof_adr, out)
    return out

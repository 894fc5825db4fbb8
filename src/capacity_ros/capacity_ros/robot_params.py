"""The robot model a node computes with, from its parameters (shared by every node of an arm)."""
import dataclasses

import numpy as np

import capacity_core
from node_runtime.params import ParameterError

__all__ = ['robot_from_parameters']


def _load(p):
    try:
        if p['urdf_path']:
            locked = tuple(p.get('locked_joints') or ())
            return capacity_core.load_robot_from_urdf(p['urdf_path'], p['tip_frame'], locked_joints=locked)
        return capacity_core.load_robot(p['robot'], tip_frame=p['tip_frame'] or None)
    except (ValueError, OSError) as err:
        name = 'urdf_path' if p['urdf_path'] else 'robot'
        raise ParameterError(f"parameter '{name}' / 'tip_frame': {err}") from err


def _limits(robot, p):
    n = robot.n
    tau_min = robot.tau_min if p.get('tau_min') is None else np.asarray(p['tau_min'], dtype=float)
    tau_max = robot.tau_max if p.get('tau_max') is None else np.asarray(p['tau_max'], dtype=float)
    for name, value in (('tau_min', tau_min), ('tau_max', tau_max)):
        if value.shape != (n,) or not np.all(np.isfinite(value)):
            raise ParameterError(f"parameter '{name}' must have {n} finite values, got {value.tolist()}")
    if np.any(tau_min > tau_max):
        bad = [robot.joint_names[i] for i in np.flatnonzero(tau_min > tau_max)]
        raise ParameterError(f"parameters 'tau_min' > 'tau_max' for joints {bad}")
    return tau_min, tau_max


def robot_from_parameters(p):
    """capacity_core.RobotModel of parameters ``robot`` | ``urdf_path`` (+ ``locked_joints``), ``tip_frame``,
    with the torque limits ``tau_min`` / ``tau_max`` when given (else the URDF's); a ParameterError names the
    parameter that is wrong."""
    robot = _load(p)
    tau_min, tau_max = _limits(robot, p)
    return dataclasses.replace(robot, tau_min=tau_min, tau_max=tau_max)

"""The controller's own model of one arm: the serial chain of its URDF, flattened from pinocchio once.

The kernels (:func:`pair_controller._kernels.arm_kinematics`) compute from it, per cycle, the TCP pose, the 6x7
TCP Jacobian and the gravity torque of the arm's own links (the hand and the locked fingers included: pinocchio's
reduced model merges their inertia into the last link), and for the co-manipulation's push the links' inertial
torque. Nothing of it is read from a simulator.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pinocchio as pin

import capacity_core

from . import _layout as layout

__all__ = ['ArmModel', 'flatten_chain', 'panda_model']

_AXES = {'JointModelRX': (1.0, 0.0, 0.0), 'JointModelRY': (0.0, 1.0, 0.0), 'JointModelRZ': (0.0, 0.0, 1.0)}


@dataclasses.dataclass(frozen=True, eq=False)
class ArmModel:
    """One arm's flattened chain and limits (SI units; joint order of ``joint_names``).

    ``chain`` (N_MODEL,): joint placements, axes, link masses, COMs and rotational inertias, the TCP frame (the
    base pose entries are left at identity: the controller fills them per arm). ``tau_max`` (Nm), ``q_min``,
    ``q_max`` (rad), ``dq_max`` (rad/s): the URDF's limits. ``mass``: kg of everything the joints move.
    """

    name: str
    joint_names: tuple
    tip_frame: str
    chain: np.ndarray = dataclasses.field(repr=False)
    tau_max: np.ndarray = dataclasses.field(repr=False)
    q_min: np.ndarray = dataclasses.field(repr=False)
    q_max: np.ndarray = dataclasses.field(repr=False)
    dq_max: np.ndarray = dataclasses.field(repr=False)
    mass: float = 0.0
    urdf_path: str = ''

    @classmethod
    def from_robot(cls, robot: 'capacity_core.RobotModel') -> 'ArmModel':
        """The model of a ``capacity_core`` robot (its pinocchio model, locked joints already removed)."""
        chain, mass = flatten_chain(robot.model, robot.tip_frame_id)
        return cls(name=robot.name, joint_names=tuple(robot.joint_names), tip_frame=robot.tip_frame, chain=chain,
                   tau_max=_ro(robot.tau_max), q_min=_ro(robot.q_min), q_max=_ro(robot.q_max),
                   dq_max=_ro(robot.dq_max), mass=mass, urdf_path=robot.urdf_path or '')


def _ro(a):
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def flatten_chain(model: pin.Model, tip_frame_id: int):
    """(chain (N_MODEL,), moving mass kg) of a pinocchio model of a serial arm of ``layout.N_JOINTS`` revolute joints
    (each the child of the previous, the first of the universe) with the TCP frame on the last one.

    ``ValueError`` naming what does not fit (another joint count, a branch, a prismatic joint, a tip frame on
    another joint).
    """
    n = layout.N_JOINTS
    if model.njoints != n + 1:
        raise ValueError(f'the controller needs an arm of {n} joints, the model has {model.njoints - 1}')
    chain = np.zeros(layout.N_MODEL)
    mass = 0.0
    for j in range(1, n + 1):
        if model.parents[j] != j - 1:
            raise ValueError(f'joint {model.names[j]!r} is not a child of {model.names[j - 1]!r}: not a serial chain')
        joint = model.joints[j]
        kind = joint.shortname()
        if kind in _AXES:
            axis = np.array(_AXES[kind])
        elif kind == 'JointModelRevoluteUnaligned':
            axis = np.asarray(joint.extract().axis, dtype=float)
            axis = axis / np.linalg.norm(axis)
        else:
            raise ValueError(f'joint {model.names[j]!r} is a {kind}: the controller models revolute joints only')
        o = (j - 1) * layout.J_STRIDE
        placement = model.jointPlacements[j]
        chain[o + layout.J_R:o + layout.J_R + 9] = np.asarray(placement.rotation).reshape(-1)
        chain[o + layout.J_T:o + layout.J_T + 3] = placement.translation
        chain[o + layout.J_AXIS:o + layout.J_AXIS + 3] = axis
        inertia = model.inertias[j]
        chain[o + layout.J_MASS] = inertia.mass
        chain[o + layout.J_LEVER:o + layout.J_LEVER + 3] = inertia.lever
        rot = np.asarray(inertia.inertia)                  # about the COM, joint frame
        chain[o + layout.J_INERTIA:o + layout.J_INERTIA + 6] = (rot[0, 0], rot[0, 1], rot[0, 2], rot[1, 1],
                                                                  rot[1, 2], rot[2, 2])
        mass += float(inertia.mass)
    frame = model.frames[tip_frame_id]
    if frame.parentJoint != n:
        raise ValueError(f'tip frame {frame.name!r} is on joint {model.names[frame.parentJoint]!r}, '
                         f'not on the last joint {model.names[n]!r}')
    chain[layout.M_TCP_R:layout.M_TCP_R + 9] = np.asarray(frame.placement.rotation).reshape(-1)
    chain[layout.M_TCP_T:layout.M_TCP_T + 3] = frame.placement.translation
    chain[layout.M_BASE_R:layout.M_BASE_R + 9] = np.eye(3).reshape(-1)
    chain.setflags(write=False)
    return chain, mass


@functools.lru_cache(maxsize=8)
def panda_model(urdf_path: str = '') -> ArmModel:
    """The Panda of example-robot-data (``capacity_core.load_robot('panda')``: the URDF the simulation and the
    nodes read, fingers locked closed with their mass kept, TCP ``panda_hand_tcp``), or of another URDF file of
    the same arm (``urdf_path``). Loaded once per path (the model is immutable)."""
    if urdf_path:
        robot = capacity_core.load_robot_from_urdf(urdf_path, 'panda_hand_tcp',
                                                   locked_joints=('panda_finger_joint1', 'panda_finger_joint2'),
                                                   name='panda')
    else:
        robot = capacity_core.load_robot('panda')
    return ArmModel.from_robot(robot)

"""ROS messages of the simulated robots <-> numpy: what the node publishes and what it takes in.

Each ``*_msg`` function builds the message the node publishes, each ``*_from_msg`` reads one back
(the node reads setpoints and posture targets; the tests read everything, round trips). Stamps are
integer nanoseconds of sim time; poses are ``(position (3,), quaternion (w, x, y, z))``; wrenches
``(6,)`` force then torque; joint vectors in ``JOINT_NAMES`` order.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Sequence, Tuple

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from capacity_msgs.msg import GraspState as GraspStateMsg
from capacity_msgs.msg import ReflexEvent as ReflexEventMsg
from geometry_msgs.msg import PoseStamped, Vector3Stamped, WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from node_runtime.stamps import NS, stamp_msg, stamp_ns  # the workspace's one stamp conversion, re-exported

from .grasp import GraspReading
from .model import JOINT_NAMES
from .reflex import ReflexEvent

if TYPE_CHECKING:   # imported where used: tf2_msgs may be the workspace's own build
    from tf2_msgs.msg import TFMessage

__all__ = ['stamp_msg', 'stamp_ns', 'clock_msg', 'joint_state_msg', 'joint_state_from_msg', 'wrench_msg',
           'wrench_from_msg', 'vector_msg', 'vector_from_msg', 'pose_msg', 'pose_from_msg', 'reflex_msg',
           'reflex_from_msg', 'posture_target_from_msg', 'grasp_state_msg', 'grasp_state_from_msg']



def clock_msg(t_ns: int) -> Clock:
    return Clock(clock=stamp_msg(t_ns))


def joint_state_msg(stamp: TimeMsg, position=None, velocity=None, effort=None) -> JointState:
    """A JointState of the seven arm joints (``panda_joint1..7``); fields left None stay empty."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(JOINT_NAMES)
    if position is not None:
        msg.position = position.tolist()
    if velocity is not None:
        msg.velocity = velocity.tolist()
    if effort is not None:
        msg.effort = effort.tolist()
    return msg


def joint_state_from_msg(msg: JointState) -> Tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """(stamp ns, position, velocity, effort) in ``JOINT_NAMES`` order (an empty field: shape (0,)).

    ValueError naming the problem: a missing or repeated joint, a field whose length is not the names'.
    """
    names = list(msg.name)
    if len(set(names)) != len(names):
        raise ValueError('a joint is given twice')
    missing = [j for j in JOINT_NAMES if j not in names]
    if missing:
        raise ValueError(f'missing joint(s) {", ".join(missing)}')
    order = [names.index(j) for j in JOINT_NAMES]
    out = []
    for field in ('position', 'velocity', 'effort'):
        values = np.asarray(getattr(msg, field), dtype=float)
        if values.size and values.size != len(names):
            raise ValueError(f'{len(names)} names but {values.size} {field} values')
        out.append(values[order] if values.size else values)
    return (stamp_ns(msg.header.stamp), *out)


def posture_target_from_msg(msg: JointState) -> Tuple[int, np.ndarray]:
    """(stamp ns, the 7 target angles by joint name); ValueError naming the problem (the simulation
    checks the values: finite, within the joint limits)."""
    if len(msg.name) != len(msg.position):
        raise ValueError(f'{len(msg.name)} names but {len(msg.position)} positions')
    t, q, _, _ = joint_state_from_msg(msg)
    return t, q


def wrench_msg(stamp: TimeMsg, frame_id: str, force: Sequence[float], torque: Sequence[float]) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    f, m = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z = float(force[0]), float(force[1]), float(force[2])
    m.x, m.y, m.z = float(torque[0]), float(torque[1]), float(torque[2])
    return msg


def wrench_from_msg(msg: WrenchStamped) -> Tuple[int, np.ndarray]:
    """(stamp ns, (6,) force then torque); ValueError if any component is not finite."""
    f, m = msg.wrench.force, msg.wrench.torque
    w = (f.x, f.y, f.z, m.x, m.y, m.z)
    if not all(math.isfinite(v) for v in w):
        raise ValueError(f'non-finite wrench {w}')
    return stamp_ns(msg.header.stamp), np.array(w)


def vector_msg(stamp: TimeMsg, frame_id: str, v: Sequence[float]) -> Vector3Stamped:
    msg = Vector3Stamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.vector.x, msg.vector.y, msg.vector.z = float(v[0]), float(v[1]), float(v[2])
    return msg


def vector_from_msg(msg: Vector3Stamped) -> Tuple[int, np.ndarray]:
    return stamp_ns(msg.header.stamp), np.array([msg.vector.x, msg.vector.y, msg.vector.z])


def pose_msg(stamp: TimeMsg, frame_id: str, position: Sequence[float], quat_wxyz: Sequence[float]) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    p, q = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = float(position[0]), float(position[1]), float(position[2])
    q.w, q.x, q.y, q.z = float(quat_wxyz[0]), float(quat_wxyz[1]), float(quat_wxyz[2]), float(quat_wxyz[3])
    return msg


def pose_from_msg(msg: PoseStamped) -> Tuple[int, np.ndarray, np.ndarray]:
    """(stamp ns, position (3,), quaternion (w, x, y, z))."""
    p, q = msg.pose.position, msg.pose.orientation
    return stamp_ns(msg.header.stamp), np.array([p.x, p.y, p.z]), np.array([q.w, q.x, q.y, q.z])


def reflex_msg(event: ReflexEvent, dt_ns: int, frame_id: str) -> ReflexEventMsg:
    """The event, stamped at the start of its control cycle (its time floored to the ``dt_ns`` grid)."""
    msg = ReflexEventMsg()
    msg.header.stamp = stamp_msg(int(round(event.time * 1e9)) // dt_ns * dt_ns)
    msg.header.frame_id = frame_id
    msg.arm, msg.joint, msg.reason = event.arm, event.joint, event.reason
    msg.demanded, msg.limit = float(event.demanded), float(event.limit)
    return msg


def reflex_from_msg(msg: ReflexEventMsg) -> ReflexEvent:
    return ReflexEvent(time=stamp_ns(msg.header.stamp) / NS, arm=msg.arm, joint=msg.joint,
                       demanded=float(msg.demanded), limit=float(msg.limit), reason=msg.reason)


def grasp_state_msg(stamp: TimeMsg, frame_id: str, arm: str, grasp_type: str,
                    reading: GraspReading) -> GraspStateMsg:
    """One arm's grasp (:class:`dual_arm_sim.grasp.GraspReading`) as ``capacity_msgs/GraspState``."""
    msg = GraspStateMsg()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.arm, msg.grasp_type = arm, grasp_type
    w = [float(v) for v in reading.wrench]
    f, m = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, m.x, m.y, m.z = w
    msg.ratio, msg.max_ratio = float(reading.ratio), float(reading.max_ratio)
    msg.slip_mm, msg.slip_deg = float(reading.slip_mm), float(reading.slip_deg)
    msg.max_slip_mm, msg.max_slip_deg = float(reading.max_slip_mm), float(reading.max_slip_deg)
    msg.contacts = int(reading.contacts)
    msg.failure = reading.failure
    return msg


def grasp_state_from_msg(msg: GraspStateMsg) -> Tuple[int, GraspReading]:
    """(stamp ns, the reading)."""
    f, m = msg.wrench.force, msg.wrench.torque
    return stamp_ns(msg.header.stamp), GraspReading(
        wrench=np.array([f.x, f.y, f.z, m.x, m.y, m.z]), ratio=msg.ratio, slip_mm=msg.slip_mm,
        slip_deg=msg.slip_deg, contacts=int(msg.contacts), max_ratio=msg.max_ratio,
        max_slip_mm=msg.max_slip_mm, max_slip_deg=msg.max_slip_deg, failure=msg.failure)


def tf_message(stamp: TimeMsg, edges) -> 'TFMessage':
    """tf2_msgs/TFMessage of ``edges`` ((parent, child, position (3,), quaternion w, x, y, z), see tf_tree)."""
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    msg = TFMessage()
    for parent, child, p, q in edges:
        tf = TransformStamped()
        tf.header.stamp = stamp
        tf.header.frame_id = parent
        tf.child_frame_id = child
        t, r = tf.transform.translation, tf.transform.rotation
        t.x, t.y, t.z = float(p[0]), float(p[1]), float(p[2])
        r.w, r.x, r.y, r.z = float(q[0]), float(q[1]), float(q[2]), float(q[3])
        msg.transforms.append(tf)
    return msg


class TfMessageBuffer:
    """One tf2_msgs/TFMessage for a fixed list of (parent, child) frames, refilled in place for each publish
    (building 15 TransformStamped with their 5 sub-messages at every 25 ms boundary was a third of the sim's
    publishing CPU). ``fill`` sets the stamp and the transforms; the message is published at once (rclpy
    serialises on publish), so reusing it is safe."""

    def __init__(self, frames):
        from geometry_msgs.msg import TransformStamped
        from tf2_msgs.msg import TFMessage

        self.msg = TFMessage()
        for parent, child in frames:
            tf = TransformStamped()
            tf.header.frame_id = parent
            tf.child_frame_id = child
            self.msg.transforms.append(tf)
        self.positions = np.zeros((len(frames), 3))
        self.quats = np.zeros((len(frames), 4))

    def fill(self, stamp: TimeMsg) -> 'TFMessage':
        """The message with ``stamp`` and the transforms in :attr:`positions` / :attr:`quats` (w, x, y, z)."""
        for tf, p, q in zip(self.msg.transforms, self.positions.tolist(), self.quats.tolist()):
            tf.header.stamp = stamp
            t, r = tf.transform.translation, tf.transform.rotation
            t.x, t.y, t.z = p
            r.w, r.x, r.y, r.z = q
        return self.msg


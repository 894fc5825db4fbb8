"""The robot model a node computes with, from its parameters: one loader for every per-arm node
(capacity_node, polytope_markers, posture_node).

Where the model comes from, the first that applies:

1. ``robot_description`` (the URDF itself, as robot_state_publisher takes it) if not empty;
2. ``urdf_path`` (a URDF file) if not empty;
3. ``robot_description_topic`` if not empty: the node waits at start-up (up to
   ``robot_description_timeout`` s) for one std_msgs/String on it, transient local as
   robot_state_publisher publishes it (a relative name such as ``robot_description`` resolves in the
   node's namespace);
4. ``robot``, a built-in model (panda, ur5, planar4r).

With a URDF (1-3) the arm's joints are the movable joints on the chain from the URDF's root link to
``tip_frame`` whose names start with ``joint_prefix`` (``capacity_core.load_arm``): exactly what the
arm's joint states carry (``fr3_joint1`` ... ``fr3_joint7``, or franka_ros2's prefixed
``left_fr3_joint1`` ...). Every other movable joint — the fingers, which franka_ros2 publishes on the
gripper's own joint states, the other arm of a two-arm description — is locked at
``locked_position`` (default 0: the fingers closed), its mass kept; ``locked_joints`` locks chain
joints too. The computations are in the URDF's root frame, which ``base_frame`` names in the
messages (default: the root link).

A URDF that does not parse, an unknown tip frame, a prefix that matches no joint, no message on the
topic in time: one line naming the parameter, exit code 2 (``node_runtime.run_node``).
"""
import dataclasses
import time

import numpy as np
import pinocchio as pin
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

import capacity_core
from node_runtime.params import ParameterError
from node_runtime.signals import stop_requested

__all__ = ['ROBOT_DESCRIPTION_QOS', 'robot_parameters', 'robot_from_parameters', 'base_frame_of']

# As robot_state_publisher publishes /robot_description: reliable, transient local, depth 1.
ROBOT_DESCRIPTION_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                   durability=DurabilityPolicy.TRANSIENT_LOCAL)


def robot_parameters(builtin='panda, ur5 or planar4r', tip='Frame where the force is applied'):
    """The parameter-table entries of the robot model, shared by the per-arm nodes."""
    return {
        'robot_description': ('', 'The URDF itself (XML, as robot_state_publisher takes it: '
                                  '-p robot_description:="$(cat arm.urdf)"); wins over urdf_path, '
                                  'robot_description_topic and robot'),
        'urdf_path': ('', 'URDF file of the arm (if robot_description is empty); wins over robot_description_topic '
                          'and robot'),
        'robot_description_topic': ('', 'If robot_description and urdf_path are empty: wait at start-up for the URDF '
                                        'on this std_msgs/String topic (transient local, e.g. robot_description: '
                                        'relative, in the node namespace); empty: use robot'),
        'robot_description_timeout': (10.0, 's (wall), how long to wait for the robot_description_topic message',
                                      {'range': (0.1, 3600.0)}),
        'robot': ('panda', f'Built-in model from example-robot-data: {builtin} (used when no URDF is given; '
                           'fr3 is not in example-robot-data: give its URDF)'),
        'tip_frame': ('', f'{tip}; empty: the built-in robot default (Panda: panda_hand_tcp), with a URDF '
                          '<joint_prefix>hand_tcp'),
        'joint_prefix': ('', "With a URDF: the arm's joints are the chain joints (root to tip_frame) whose names "
                             'start with this (e.g. left_fr3_, franka_ros2 arm prefix); empty: the whole chain'),
        'locked_joints': (None, "Joints locked as well (a chain joint the arm's joint states do not carry); "
                                'unset: none. With a URDF every movable joint off the chain (fingers) is locked'),
        'locked_position': (0.0, 'm or rad, where every locked joint is fixed (0: the Panda/FR3 fingers closed); '
                                 'their mass is kept', {'range': (-10.0, 10.0)}),
    }


def _source(p):
    """(parameter name, kind) of where the model comes from (the precedence of the module doc)."""
    if p['robot_description']:
        return 'robot_description', 'xml'
    if p['urdf_path']:
        return 'urdf_path', 'path'
    if p['robot_description_topic']:
        return 'robot_description_topic', 'topic'
    return 'robot', 'builtin'


def _wait_for_description(node, topic, timeout):
    """The first std_msgs/String on ``topic`` (transient local) within ``timeout`` s; ParameterError if
    none. A Ctrl-C meanwhile stops the node (KeyboardInterrupt, a clean exit)."""
    received = []
    sub = node.create_subscription(String, topic, received.append, ROBOT_DESCRIPTION_QOS)
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    resolved = sub.topic_name
    node.get_logger().info(f'waiting up to {timeout:g} s for the URDF on {resolved}')
    deadline = time.monotonic() + timeout
    try:
        while not received and time.monotonic() < deadline:
            if stop_requested():
                raise KeyboardInterrupt(stop_requested())
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.remove_node(node)
        executor.shutdown()
        node.destroy_subscription(sub)
    if not received:
        raise ParameterError(f"parameter 'robot_description_topic': no URDF on {resolved} within {timeout:g} s "
                             '(is robot_state_publisher running, in this namespace?)')
    return received[0].data


def _builtin(p, locked):
    robot = capacity_core.load_robot(p['robot'], tip_frame=p['tip_frame'] or None)
    prefix = p['joint_prefix']
    if prefix and not all(j.startswith(prefix) for j in robot.joint_names):
        # a prefix selects the URDF's joints, it does not rename them
        raise ParameterError(f"parameter 'joint_prefix': {prefix!r} matches no joint of robot {p['robot']!r} "
                             f"({', '.join(robot.joint_names)}); a prefixed arm needs its URDF (robot_description)")
    if not locked and p['locked_position'] == 0.0:
        return robot
    if robot.urdf_path is None:
        raise ParameterError(f"parameter 'locked_joints': robot {p['robot']!r} is built in code, nothing to lock")
    return capacity_core.load_arm(urdf_path=robot.urdf_path, tip_frame=robot.tip_frame, locked_joints=locked,
                                  locked_position=p['locked_position'], name=robot.name)


def _load(node, p):
    name, kind = _source(p)
    locked = tuple(p.get('locked_joints') or ())
    try:
        if kind == 'builtin':
            return _builtin(p, locked), name
        xml = p['robot_description'] if kind == 'xml' else None
        if kind == 'topic':
            xml = _wait_for_description(node, p['robot_description_topic'], p['robot_description_timeout'])
        return capacity_core.load_arm(urdf_xml=xml, urdf_path=p['urdf_path'] if kind == 'path' else None,
                                      tip_frame=p['tip_frame'], joint_prefix=p['joint_prefix'],
                                      locked_joints=locked, locked_position=p['locked_position']), name
    except ParameterError:
        raise
    except (ValueError, OSError) as err:
        raise ParameterError(f"parameter {_culprit(str(err), name)}: {err}") from err


_CULPRITS = (('tip frame', 'tip_frame'), ('joint prefix', 'joint_prefix'), ('locked joint', 'locked_joints'),
             ('locked position', 'locked_position'))


def _culprit(text, source):
    """The parameter an error of the model is about ('tip_frame' ...), with the source it came from."""
    what = next((param for phrase, param in _CULPRITS if phrase in text), source)
    return f"'{what}'" if what == source else f"'{what}' ({source})"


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


def robot_from_parameters(node, p):
    """capacity_core.RobotModel from the parameters ``p`` of :func:`robot_parameters` (source by the
    precedence of the module doc), with the torque limits ``tau_min`` / ``tau_max`` when given (else the
    URDF's). Returns ``(robot, source)``, source the parameter it came from; a ParameterError names the
    parameter that is wrong."""
    robot, source = _load(node, p)
    tau_min, tau_max = _limits(robot, p)
    return dataclasses.replace(robot, tau_min=tau_min, tau_max=tau_max), source


def base_frame_of(robot, base_frame):
    """The frame_id of the outputs: ``base_frame``, or if empty the model's root link (the frame the
    kinematics is expressed in: ``panda_link0`` for the Panda)."""
    if base_frame:
        return base_frame
    model = robot.model
    root = next((f.name for f in model.frames if f.parentJoint == 0 and f.name != 'universe'
                 and f.type == pin.FrameType.BODY), None)
    return root or 'world'

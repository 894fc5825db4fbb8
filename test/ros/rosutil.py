"""Helpers for the node integration tests: messages, bad-input tables, oracles, process start-up."""
import math
import subprocess

import numpy as np
from scipy.optimize import linprog

from capacity_testing import CONFIG

PANDA_JOINTS = [f'panda_joint{i}' for i in range(1, 8)]
READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


def joint_state(node, names, positions, stamp=None, velocities=()):
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.header.stamp = (stamp or node.get_clock().now()).to_msg()
    msg.name = list(names)
    msg.position = [float(v) for v in positions]
    msg.velocity = [float(v) for v in velocities]
    return msg


def _with(q, index, value):
    q = np.array(q, dtype=float)
    q[index] = value
    return q


# Joint states every per-arm node must refuse (names, positions, the joint the message must name or '').
BAD_JOINT_STATES = {
    'nan': (PANDA_JOINTS, _with(READY, 3, math.nan), 'panda_joint4'),
    'inf': (PANDA_JOINTS, _with(READY, 6, math.inf), 'panda_joint7'),
    'wrong_length': (PANDA_JOINTS, READY[:5], ''),
    'missing_joint': (PANDA_JOINTS[:6], READY[:6], 'panda_joint7'),
    'unknown_joint': (PANDA_JOINTS[:6] + ['elbow'], READY, 'elbow'),
    'duplicate_joint': (PANDA_JOINTS[:6] + ['panda_joint1'], READY, 'panda_joint1'),
}


def bad_joint_states(node):
    """{kind: sensor_msgs/JointState} of :data:`BAD_JOINT_STATES`, stamped now on ``node``'s clock."""
    return {kind: joint_state(node, names, q) for kind, (names, q, _) in BAD_JOINT_STATES.items()}


def lp_vertical_force(J, g, tau_min, tau_max, direction=(0.0, 0.0, 1.0)):
    """Oracle: max and min s such that tau_min <= g + J^T (s d) <= tau_max, by linear programming."""
    a = J.T @ np.asarray(direction)
    A = np.concatenate([a, -a])[:, None]
    b = np.concatenate([tau_max - g, g - tau_min])
    hi = linprog([-1.0], A_ub=A, b_ub=b, bounds=[(None, None)], method='highs')
    lo = linprog([1.0], A_ub=A, b_ub=b, bounds=[(None, None)], method='highs')
    assert hi.status == 0 and lo.status == 0
    return -hi.fun, lo.fun


def panda_capacity_oracle(q):
    """(max, min) vertical force of the Panda at q: pinocchio J and g, then the LP oracle."""
    import capacity_core

    robot = capacity_core.load_robot('panda')
    data = robot.model.createData()
    J = capacity_core.task_jacobian(robot, data, q)
    g = capacity_core.gravity_torque(robot, data, q)
    return lp_vertical_force(J, g, robot.tau_min, robot.tau_max), robot


def start_arm_node(processes, executable, arm, params_file, *ros_args):
    """``ros2 run capacity_ros <executable> --ros-args -r __ns:=/<arm> --params-file config/<params_file> ...``"""
    return processes.ros2_run('capacity_ros', executable, '-r', f'__ns:=/{arm}',
                              '--params-file', str(CONFIG / params_file), *ros_args, name=f'{executable}_{arm}')


def start_capacity_node(processes, arm, *ros_args):
    return start_arm_node(processes, 'capacity_node', arm, 'capacity.yaml', *ros_args)


def start_polytope_markers(processes, arm, *ros_args):
    return start_arm_node(processes, 'polytope_markers', arm, 'polytope_markers.yaml', *ros_args)


def start_posture_node(processes, arm, *ros_args):
    return start_arm_node(processes, 'posture_node', arm, 'posture.yaml', *ros_args)


def joint_state_publisher(ros, arm):
    """A publisher of ``/<arm>/joint_states`` that a node under test has already subscribed to."""
    from sensor_msgs.msg import JointState

    pub = ros.node.create_publisher(JointState, f'/{arm}/joint_states', 10)
    ros.wait_for_subscribers(pub)
    return pub


def publish_until(ros, publish, answer, timeout=10.0, period=0.01):
    """Call ``publish()`` every ``period`` s (a timer of the probe node) until ``answer()`` is not None or
    ``timeout`` s pass; returns the answer (or None)."""
    timer = ros.node.create_timer(period, publish)
    try:
        ros.spin_until(lambda: answer() is not None, timeout)
    finally:
        timer.cancel()
        ros.node.destroy_timer(timer)
    return answer()


def stream_until_answered(ros, pub, received, names, positions, timeout=10.0, period=0.01):
    """Publish joint states of ``positions`` every ``period`` s until a message of ``received`` carries
    the stamp of one of them (``header.stamp``, or its first marker's for a MarkerArray); returns it (or None)."""
    sent = []

    def stamp(msg):
        return msg.markers[0].header.stamp if hasattr(msg, 'markers') else msg.header.stamp

    def answer():
        return next((m for m in received if (not hasattr(m, 'markers') or m.markers) and stamp(m) in sent), None)

    def publish():
        msg = joint_state(ros.node, names, positions)
        sent.append(msg.header.stamp)
        pub.publish(msg)

    return publish_until(ros, publish, answer, timeout, period)


def run_with_parameters(executable, *args):
    """``ros2 run capacity_ros <executable> --ros-args <args>`` to its end (for bad parameters); (code, output)."""
    result = subprocess.run(['ros2', 'run', 'capacity_ros', executable, '--ros-args', *args],
                            capture_output=True, text=True, timeout=60)
    return result.returncode, result.stdout + result.stderr


def start_load_sharing_node(processes, *ros_args):
    return processes.ros2_run('capacity_ros', 'load_sharing_node',
                              '--params-file', str(CONFIG / 'load_sharing.yaml'), *ros_args)


def assert_same_points(A, B, tol):
    """The point sets A (a, m) and B (b, m) are equal: each point of one within ``tol`` of one of the other."""
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    assert A.shape == B.shape, (A.shape, B.shape)
    d = np.linalg.norm(A[:, None, :] - B[None, :, :], axis=2)
    assert d.min(axis=1).max() <= tol and d.min(axis=0).max() <= tol, (d.min(axis=1).max(), d.min(axis=0).max())


def assert_mesh_is_the_hull_surface(P, V):
    """A TRIANGLE_LIST's corners P (3t, 3) against the expected vertices V (k, 3) (same units): P's vertex
    set is V (to 1e-6 of the largest coordinate), every triangle lies on a facet of V's convex hull (scipy's
    qhull, an independent oracle) and is wound outwards, and the triangles cover the hull's surface once
    (their areas sum to its area). Returns the hull."""
    import pytest
    from scipy.spatial import ConvexHull

    P, V = np.asarray(P, dtype=float), np.asarray(V, dtype=float)
    assert P.shape[0] % 3 == 0 and P.shape[0] > 0, P.shape
    fmax = np.abs(V).max()
    assert_same_points(np.unique(P, axis=0), V, 1e-6 * fmax)
    hull = ConvexHull(V)
    assert len(hull.vertices) == len(V), 'an expected vertex is not extreme'
    tri = P.reshape(-1, 3, 3)
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area2 = np.linalg.norm(normals, axis=1)
    assert np.all(area2 > 0.0)
    unit = normals / area2[:, None]
    side = np.einsum('tj,vtj->vt', unit, V[:, None, :] - tri[None, :, 0])   # (k, t) signed distances
    assert side.max() <= 1e-7 * fmax, 'a vertex lies outside a triangle\'s plane: not a hull facet'
    eq = hull.equations                      # n . x + c <= 0 inside, |n| = 1
    for t in range(len(tri)):
        on_facet = (np.abs(eq[:, :3] @ unit[t] - 1.0) < 1e-6) & \
                   (np.abs(eq[:, :3] @ tri[t, 0] + eq[:, 3]) < 1e-6 * fmax)
        assert on_facet.any(), f'triangle {t} lies on no facet of the hull'
    assert 0.5 * area2.sum() == pytest.approx(hull.area, rel=1e-9)
    return hull


def diagnostics_matching(arrays, text):
    return [s for a in arrays for s in a.status if text in s.message]


def diagnostic_value(status, key):
    """The value of ``key`` in a DiagnosticStatus's key/values (None if absent)."""
    return next((kv.value for kv in status.values if kv.key == key), None)


def stamp_ns(msg):
    from rclpy.time import Time

    return Time.from_msg(msg.header.stamp).nanoseconds


def wait_rejected(ros, diagnostics, count, timeout=5.0):
    """Spin until a node's /diagnostics reports ``count`` rejected samples (its own counter)."""
    return ros.spin_until(lambda: any(diagnostic_value(s, 'rejected_samples') == str(count)
                                      for s in diagnostics_matching(diagnostics, 'rejected joint state')), timeout)


def wait_accepted(ros, diagnostics, name, count, timeout=5.0):
    """Spin until node ``name*``'s /diagnostics reports at least ``count`` accepted samples (its own
    counter, at least once a second): a sample was handled even when nothing is published for it."""
    def seen():
        return max((int(diagnostic_value(s, 'accepted_samples')) for a in diagnostics for s in a.status
                    if s.name.startswith(name) and diagnostic_value(s, 'accepted_samples') is not None), default=-1)

    return ros.spin_until(lambda: seen() >= count, timeout)


def status_after(ros, diagnostics, name, after, timeout=5.0):
    """The first DiagnosticStatus named ``name*`` stamped at or after ``after`` (an rclpy Time, the probe's
    clock; the nodes' statuses come at least once a second on the steady clock), or None."""
    from rclpy.time import Time

    def find():
        return next((s for a in diagnostics if Time.from_msg(a.header.stamp) >= after
                     for s in a.status if s.name.startswith(name)), None)

    ros.spin_until(lambda: find() is not None, timeout)
    return find()

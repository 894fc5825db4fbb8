"""polytope_markers, started with `ros2 run`: the published meshes against capacity_core and a qhull oracle.

The node publishes, per accepted joint state, one visualization_msgs/MarkerArray: the residual
force polytope (TRIANGLE_LIST at the TCP, points = scale * forces), the force ellipsoid (SPHERE) and
the vertical capacity (ARROW). Oracles: capacity_core's polytope vertices at the same q, an
independent scipy ConvexHull of them (facets, area), pinocchio's TCP placement and the LP of rosutil.
"""
import numpy as np
import pytest

from rosutil import (PANDA_JOINTS, READY, assert_mesh_is_the_hull_surface, bad_joint_states, diagnostic_value,
                     joint_state, joint_state_publisher, lp_vertical_force, run_with_parameters, start_polytope_markers,
                     status_after, stream_until_answered, wait_rejected)

pytestmark = pytest.mark.slow

SCALE = 0.002          # config/polytope_markers.yaml
NAMESPACES = {'force_polytope', 'force_ellipsoid', 'vertical_capacity'}


def _oracle(q):
    """TCP position (pinocchio), J, g and capacity_core's polytope vertices / ellipsoid at q."""
    import pinocchio as pin

    import capacity_core

    robot = capacity_core.load_robot('panda')
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    tcp = data.oMf[robot.model.getFrameId('panda_hand_tcp')].translation.copy()
    J = capacity_core.task_jacobian(robot, data, q)
    g = capacity_core.gravity_torque(robot, data, q)
    V = capacity_core.force_polytope_vertices(J, robot.tau_min, robot.tau_max, g)
    E = capacity_core.force_ellipsoid(J, robot.tau_min, robot.tau_max, g)
    return robot, tcp, J, g, V, E


def _xyz(p):
    return np.array([p.x, p.y, p.z])


def _rotation(o):
    x, y, z, w = o.x, o.y, o.z, o.w
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _configs():
    rng = np.random.default_rng(11)
    lo = np.array([-2.8, -1.7, -2.8, -3.0, -2.8, 0.0, -2.8])
    hi = np.array([2.8, 1.7, 2.8, -0.1, 2.8, 3.7, 2.8])
    return [READY, np.array([0.3, 0.4, -0.2, -1.6, 0.1, 2.2, 0.0])] + [rng.uniform(lo, hi) for _ in range(2)]


def test_markers_match_capacity_core_and_the_convex_hull(ros, processes):
    from visualization_msgs.msg import Marker, MarkerArray

    start_polytope_markers(processes, 'left_arm')
    received = ros.collect(MarkerArray, '/left_arm/force_polytope')
    pub = joint_state_publisher(ros, 'left_arm')
    order = np.random.default_rng(5).permutation(7)
    for k, q in enumerate(_configs()):
        names = PANDA_JOINTS if k % 2 == 0 else [PANDA_JOINTS[i] for i in order]   # any joint order
        values = q if k % 2 == 0 else q[order]
        array = stream_until_answered(ros, pub, received, names, values, period=0.02)
        assert array is not None, processes.dump()
        robot, tcp, J, g, V, E = _oracle(q)
        by_ns = {m.ns: m for m in array.markers}
        assert set(by_ns) == NAMESPACES and len(array.markers) == 3
        stamp = array.markers[0].header.stamp
        for m in array.markers:
            assert m.header.frame_id == 'left_panda_link0' and m.header.stamp == stamp and m.id == 0
            assert m.action == Marker.ADD

        # (a) polytope mesh: placed at the TCP, points = scale * forces
        mesh = by_ns['force_polytope']
        assert mesh.type == Marker.TRIANGLE_LIST
        assert np.allclose(_xyz(mesh.pose.position), tcp, atol=1e-9)
        assert (mesh.pose.orientation.x, mesh.pose.orientation.y, mesh.pose.orientation.z,
                mesh.pose.orientation.w) == (0.0, 0.0, 0.0, 1.0)
        P = np.array([_xyz(p) for p in mesh.points]) / SCALE      # N, in the TCP-offset frame
        assert P.shape[0] % 3 == 0 and P.shape[0] > 0
        # its vertices are capacity_core's, every triangle lies on a facet of the hull (an independent
        # qhull of capacity_core's vertices), wound outwards, and together they cover its surface once
        hull = assert_mesh_is_the_hull_surface(P, V)
        fmax = np.abs(V).max()
        eq = hull.equations                      # n . x + c <= 0 inside, |n| = 1

        # (b) ellipsoid: centre offset by the bias, diameters along its axes
        ell = by_ns['force_ellipsoid']
        assert ell.type == Marker.SPHERE and not E.empty
        assert np.allclose(_xyz(ell.pose.position), tcp + SCALE * E.center, atol=1e-9)
        assert np.allclose([ell.scale.x, ell.scale.y, ell.scale.z], 2.0 * SCALE * E.radii, rtol=1e-9)
        R = _rotation(ell.pose.orientation)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) == pytest.approx(1.0)
        assert np.allclose(np.abs(np.einsum('ji,ji->i', R, E.axes)), 1.0, atol=1e-9)   # columns = +-axes

        # (c) vertical capacity arrow: from the TCP, length = scale * max force along +z
        arrow = by_ns['vertical_capacity']
        assert arrow.type == Marker.ARROW and len(arrow.points) == 2
        start, end = _xyz(arrow.points[0]), _xyz(arrow.points[1])
        assert np.allclose(start, tcp, atol=1e-9)
        f_max, _ = lp_vertical_force(J, g, robot.tau_min, robot.tau_max)
        import capacity_core
        cap = capacity_core.max_force_along(J, (0.0, 0.0, 1.0), robot.tau_min, robot.tau_max, g)
        assert np.allclose((end - start)[:2], 0.0, atol=1e-12) and end[2] > start[2]
        assert np.linalg.norm(end - start) == pytest.approx(cap.max_force * SCALE, rel=1e-9)
        assert np.linalg.norm(end - start) / SCALE == pytest.approx(f_max, rel=1e-6)
        # the arrow ends on the polytope's boundary: f_max z is in the hull, 1 % more is not
        assert np.all(eq[:, :3] @ [0.0, 0.0, cap.max_force] + eq[:, 3] <= 1e-6 * fmax)
        assert np.any(eq[:, :3] @ [0.0, 0.0, 1.01 * cap.max_force] + eq[:, 3] > 0.0)


def test_at_most_one_marker_array_per_tick_stamped_with_the_sample(ros, processes):
    from visualization_msgs.msg import MarkerArray

    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.duration import Duration

    start_polytope_markers(processes, 'right_arm')
    received = ros.collect(MarkerArray, '/right_arm/force_polytope', qos=100)
    diagnostics = ros.collect(DiagnosticArray, '/diagnostics')
    pub = joint_state_publisher(ros, 'right_arm')
    sent = []

    def publish():
        msg = joint_state(ros.node, PANDA_JOINTS, READY)
        sent.append(msg.header.stamp)
        pub.publish(msg)

    timer = ros.node.create_timer(0.01, publish)            # 100 Hz of samples, 10 Hz of markers
    ros.spin_for(2.0)
    timer.cancel()
    # the barrier: the tick after the last sample draws it (one publisher: every earlier array is in)
    assert ros.spin_until(lambda: received and received[-1].markers[0].header.stamp == sent[-1], 5.0), \
        processes.dump()
    count = len(received)
    assert 8 <= count <= 22, count                          # 2 s at rate_hz 10 (+1 tick, loaded machine)
    ns = [a.markers[0].header.stamp.sec * 10 ** 9 + a.markers[0].header.stamp.nanosec for a in received]
    assert all(a.markers[0].header.stamp in sent for a in received)
    assert all(b > a for a, b in zip(ns, ns[1:]))
    assert all(m.header.frame_id == 'right_panda_link0' for a in received for m in a.markers)
    # no new sample: nothing more. The node's own count of published arrays, in a status it sends at
    # least 0.25 s (2+ ticks) later, is exactly what arrived.
    status = status_after(ros, diagnostics, 'polytope_markers: right_arm',
                          ros.node.get_clock().now() + Duration(seconds=0.25))
    assert status is not None, processes.dump()
    assert diagnostic_value(status, 'published') == str(count) and len(received) == count


def test_bad_joint_states_publish_nothing_and_the_node_keeps_running(ros, processes):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.duration import Duration
    from visualization_msgs.msg import MarkerArray

    node = start_polytope_markers(processes, 'left_arm')
    received = ros.collect(MarkerArray, '/left_arm/force_polytope')
    diagnostics = ros.collect(DiagnosticArray, '/diagnostics')
    pub = joint_state_publisher(ros, 'left_arm')
    k = 0
    for _ in range(3):
        for kind, msg in bad_joint_states(ros.node).items():   # each one seen refused (the node's count)
            pub.publish(msg)
            k += 1
            assert wait_rejected(ros, diagnostics, k), (kind, processes.dump())
    assert node.poll() is None, processes.dump()
    good = joint_state(ros.node, PANDA_JOINTS, READY)
    pub.publish(good)                       # the barrier: the next tick draws it, after any bad one
    assert ros.spin_until(lambda: received, 5.0), processes.dump()
    assert [a.markers[0].header.stamp for a in received] == [good.header.stamp], \
        'a marker was published from a bad joint state'
    # and nothing more without a new sample: the node's count in a status 2+ ticks later
    status = status_after(ros, diagnostics, 'polytope_markers: left_arm',
                          ros.node.get_clock().now() + Duration(seconds=0.25))
    assert status is not None and diagnostic_value(status, 'published') == '1', processes.dump()
    assert len(received) == 1
    log = processes.output(node)
    assert 'rejected joint state' in log, log
    assert 'panda_joint4' in log, log       # the NaN joint is named (one line per second: the first one)
    assert node.poll() is None


@pytest.mark.parametrize('args, parameter', [
    (['-p', 'scale:=-0.002'], 'scale'),
    (['-p', 'rate_hz:=0.0'], 'rate_hz'),
    (['-p', 'robot:=planar4r'], 'robot'),
])
def test_invalid_parameters_exit_2_naming_the_parameter(args, parameter):
    code, out = run_with_parameters('polytope_markers', *args)
    assert code == 2, out
    assert f"'{parameter}'" in out
    assert 'Traceback' not in out


def test_stamp_grid_draws_the_first_sample_of_each_period_without_a_clock(ros, processes):
    """trigger stamp_grid (what the lockstep experiment runs, off /clock): 150 samples stamped 10 ms apart from
    t = 100.004 s, in bursts of 10 (as a fast simulation delivers them), give exactly one MarkerArray per 0.1 s of
    their stamps, each stamped with the first sample at or after that multiple, whatever the node's own clock."""
    from builtin_interfaces.msg import Time
    from visualization_msgs.msg import MarkerArray

    proc = start_polytope_markers(processes, 'right_arm', '-p', 'trigger:=stamp_grid')
    received = ros.collect(MarkerArray, '/right_arm/force_polytope', qos=100)
    pub = joint_state_publisher(ros, 'right_arm')
    warm = joint_state(ros.node, PANDA_JOINTS, READY)
    warm.header.stamp = Time(sec=50, nanosec=0)         # until it is drawn, the node's reader may not have matched
    assert ros.spin_until(lambda: pub.publish(warm) or received, 10.0), processes.dump()
    received.clear()
    stamps = [100_004_000_000 + 10_000_000 * k for k in range(150)]
    for start in range(0, len(stamps), 10):
        for ns in stamps[start:start + 10]:
            msg = joint_state(ros.node, PANDA_JOINTS, READY)
            msg.header.stamp = Time(sec=ns // 10 ** 9, nanosec=ns % 10 ** 9)
            pub.publish(msg)
        ros.spin_for(0.02)
    first_of_period = {}
    for ns in stamps:
        first_of_period.setdefault(ns // 100_000_000, ns)
    expected = sorted(first_of_period.values())
    assert ros.spin_until(lambda: len(received) >= len(expected), 10.0), (len(received), processes.dump())
    ros.spin_for(0.3)
    got = [a.markers[0].header.stamp.sec * 10 ** 9 + a.markers[0].header.stamp.nanosec for a in received]
    assert got == expected
    # the jump from the warm-up's 50 s to 100.004 s left the periods between without a sample: said, not silent
    assert 'stamp_grid: 499 period(s) without a sample' in processes.output(proc), processes.output(proc)

"""pair_polytope_markers, started with `ros2 run`: the pair's Minkowski-sum mesh at the object against
independent oracles.

The test publishes both arms' ArmCapacity (J6, residual bounds and TCP pose from pinocchio at known
configurations, as capacity_node fills them) and checks the received MarkerArray: the mesh's vertices,
scaled back and rotated into object axes, are the vertices of the Minkowski sum computed by pycddlib
(H -> V of each arm's residual force polytope, then the extreme points of the pairwise sums), the
mesh's support value in random directions is the sum of both polytopes' support values (one LP each,
no vertex enumeration), every triangle is a facet of the hull; the arrow is the sum of both arms' LP
vertical capacities; everything is placed at the object as the display arm sees it.
"""
import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from capacity_testing import CONFIG
from rosutil import (READY, assert_mesh_is_the_hull_surface, assert_same_points, diagnostic_value,
                     diagnostics_matching, lp_vertical_force, publish_until, run_with_parameters)

pytestmark = pytest.mark.slow

SCALE = 0.002
ARMS = ('left_arm', 'right_arm')
# the fig3 settled configurations of pose 1 (left stretched) and a second, generic pair
POSE1_LEFT = np.array([-0.78669, 0.72936, -0.22224, -1.12873, 0.15308, 1.84268, -0.20962])
Q_RIGHT = np.array([0.3, 0.4, -0.2, -1.6, 0.1, 2.2, 0.0])


def _start(processes, *ros_args):
    return processes.ros2_run('capacity_ros', 'pair_polytope_markers',
                              '-p', f"object_description:={CONFIG / 'object.yaml'}", *ros_args,
                              name='pair_polytope_markers')


def _grasps():
    import capacity_core

    return capacity_core.load_object_description(CONFIG / 'object.yaml').grasps


def _rotation_quaternion(R):
    import pinocchio as pin

    q = pin.Quaternion(R)
    q.normalize()
    return q.x, q.y, q.z, q.w


class Arm:
    """One arm's oracle at q: pinocchio J6 (base axes), g, TCP pose; its force polytope in object axes."""

    def __init__(self, q, grasp, base_R_obj=None):
        import pinocchio as pin

        import capacity_core

        robot = capacity_core.load_robot('panda')
        data = robot.create_data()
        self.J6 = pin.computeFrameJacobian(robot.model, data, q, robot.tip_frame_id, pin.LOCAL_WORLD_ALIGNED)
        self.g = capacity_core.gravity_torque(robot, data, q)
        pin.framesForwardKinematics(robot.model, data, q)
        self.tcp = data.oMf[robot.tip_frame_id].translation.copy()
        tcp_R = data.oMf[robot.tip_frame_id].rotation.copy()
        if base_R_obj is not None:     # a TCP orientation consistent with this view of the object
            tcp_R = base_R_obj @ grasp.rotation
        self.tcp_R = tcp_R
        self.base_R_obj = tcp_R @ grasp.rotation.T
        self.object_position = self.tcp - self.base_R_obj @ grasp.position
        self.tau_min, self.tau_max = robot.tau_min, robot.tau_max
        self.rmin, self.rmax = robot.tau_min - self.g, robot.tau_max - self.g
        J_obj = self.base_R_obj.T @ self.J6[:3]
        self.A = np.vstack([J_obj.T, -J_obj.T])         # P_obj = {f : A f <= b}
        self.b = np.concatenate([self.rmax, -self.rmin])

    def message(self, arm, stamp):
        from capacity_msgs.msg import ArmCapacity

        msg = ArmCapacity()
        msg.header.stamp = stamp
        msg.header.frame_id = f'{arm.split("_")[0]}_panda_link0'
        msg.arm = arm
        msg.wrench_jacobian = self.J6.ravel().tolist()
        msg.residual_min = self.rmin.tolist()
        msg.residual_max = self.rmax.tolist()
        p, o = msg.tcp_pose.position, msg.tcp_pose.orientation
        p.x, p.y, p.z = (float(v) for v in self.tcp)
        o.x, o.y, o.z, o.w = (float(v) for v in _rotation_quaternion(self.tcp_R))
        return msg

    def cdd_vertices(self):
        """Vertices of P_obj by pycddlib (H -> V), an enumeration independent of capacity_core's."""
        import cdd

        mat = cdd.matrix_from_array(np.hstack([self.b[:, None], -self.A]).tolist(), rep_type=cdd.RepType.INEQUALITY)
        rows = np.array(cdd.copy_generators(cdd.polyhedron_from_matrix(mat)).array, dtype=float)   # pycddlib 3
        assert np.all(rows[:, 0] == 1.0), 'the residual force polytope is bounded: vertices only'
        return rows[:, 1:]

    def support(self, u):
        """max u . f over P_obj (LP)."""
        res = linprog(-np.asarray(u), A_ub=self.A, b_ub=self.b, bounds=[(None, None)] * 3, method='highs')
        assert res.status == 0
        return -res.fun


def _xyz(p):
    return np.array([p.x, p.y, p.z])


def _publish_until_answered(ros, pubs, arms_msgs, received, timeout=15.0):
    """Publish both capacities every 50 ms until a MarkerArray stamped with the display arm's arrives."""
    stamp = arms_msgs[0].header.stamp

    def publish():
        for pub, msg in zip(pubs, arms_msgs):
            pub.publish(msg)

    return publish_until(ros, publish, lambda: next(
        (a for a in received if a.markers and a.markers[0].header.stamp == stamp), None), timeout, period=0.05)


@pytest.fixture
def pair_publishers(ros):
    from capacity_msgs.msg import ArmCapacity

    pubs = [ros.node.create_publisher(ArmCapacity, f'/{arm}/capacity', 10) for arm in ARMS]
    return pubs


@pytest.mark.parametrize('views', ['consistent', 'forward_kinematics'])
def test_pair_mesh_is_the_minkowski_sum_at_the_object(ros, processes, pair_publishers, views):
    """consistent: both arms see the object with the same (yawed) orientation, so the arrow is the sum
    of their vertical capacities; forward_kinematics: the TCP poses of two unrelated configurations
    (each arm's view differs), the sum is still exact in object axes."""
    import capacity_core
    from visualization_msgs.msg import Marker, MarkerArray

    grasps = _grasps()
    yaw = 0.4
    R_obj = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    common = R_obj if views == 'consistent' else None
    arms = [Arm(POSE1_LEFT, grasps['left_arm'], common), Arm(Q_RIGHT, grasps['right_arm'], common)]
    _start(processes)
    received = ros.collect(MarkerArray, '/pair/force_polytope')
    for pub in pair_publishers:
        ros.wait_for_subscribers(pub)
    stamp = ros.node.get_clock().now().to_msg()
    msgs = [arm.message(name, stamp) for arm, name in zip(arms, ARMS)]
    array = _publish_until_answered(ros, pair_publishers, msgs, received)
    assert array is not None, processes.dump()

    by_ns = {m.ns: m for m in array.markers if m.id == 0}
    assert sorted((m.ns, m.id) for m in array.markers) == [('grasp_force_section', 0), ('grasp_force_section', 1),
                                                           ('pair_force_polytope', 0), ('pair_vertical_capacity', 0)]
    for m in array.markers:   # the display arm (the first): its frame and stamp
        assert m.header.frame_id == 'left_panda_link0' and m.header.stamp == stamp and m.action == Marker.ADD
    left = arms[0]
    mesh = by_ns['pair_force_polytope']
    assert mesh.type == Marker.TRIANGLE_LIST
    np.testing.assert_allclose(_xyz(mesh.pose.position), left.object_position, atol=1e-9)
    P_base = np.array([_xyz(p) for p in mesh.points]) / SCALE          # N, the display arm's base axes
    P_obj = P_base @ left.base_R_obj                                     # N, object axes

    # (a) vertices: pycddlib's vertices of each arm, their pairwise sums' hull = the mesh's vertices,
    # and the same set as capacity_core's Minkowski sum
    V1, V2 = arms[0].cdd_vertices(), arms[1].cdd_vertices()
    S = (V1[:, None, :] + V2[None, :, :]).reshape(-1, 3)
    V_oracle = S[ConvexHull(S).vertices]
    fmax = np.abs(V_oracle).max()
    assert_same_points(np.unique(P_obj, axis=0), V_oracle, 1e-6 * fmax)
    V_core = capacity_core.force_polytope_sum(left.base_R_obj.T @ left.J6[:3], left.rmin, left.rmax,
                                              arms[1].base_R_obj.T @ arms[1].J6[:3], arms[1].rmin, arms[1].rmax)
    assert_same_points(V_core, V_oracle, 1e-6 * fmax)

    # (b) support values: the sum's support is the sum of the supports (LPs, no vertex enumeration)
    rng = np.random.default_rng(12)
    for u in rng.normal(size=(40, 3)):
        u /= np.linalg.norm(u)
        expected = arms[0].support(u) + arms[1].support(u)
        assert (P_obj @ u).max() == pytest.approx(expected, rel=1e-7, abs=1e-6 * fmax)

    # (c) every triangle is a facet of the hull, outward, covering it once
    assert_mesh_is_the_hull_surface(P_obj, V_oracle)

    # (d) the arrow: from the object, up by the pair's vertical capacity: the largest s with s z in the sum
    # (z: the display base's up, in object axes), by an LP over both arms' forces (f1 + f2 = s z)
    arrow = by_ns['pair_vertical_capacity']
    assert arrow.type == Marker.ARROW and len(arrow.points) == 2
    start, end = _xyz(arrow.points[0]), _xyz(arrow.points[1])
    np.testing.assert_allclose(start, left.object_position, atol=1e-9)
    np.testing.assert_allclose((end - start)[:2], 0.0, atol=1e-12)
    z_obj = left.base_R_obj.T @ np.array([0.0, 0.0, 1.0])
    f_pair = _pair_ray_lp(arms, z_obj)
    assert (end - start)[2] / SCALE == pytest.approx(f_pair, rel=1e-7)
    assert f_pair <= arms[0].support(z_obj) + arms[1].support(z_obj) + 1e-6
    if views == 'consistent':   # upright bases, one view of the object: at least the sum of the arms' capacities
        f_arms = sum(lp_vertical_force(a.J6[:3], a.g, a.tau_min, a.tau_max)[0] for a in arms)
        assert f_pair >= f_arms - 1e-6 and 100.0 < f_arms < 400.0

    # (e) the grasp wrench set's force section at each hand, posed as the display arm sees the object
    _assert_grasp_sections(array, left, grasps)


def _assert_grasp_sections(array, view, grasps):
    """Marker id k at hand k: its position the hand's TCP (the view's object pose and the grasp), its mesh the
    forces the fixture of config/object.yaml transmits at zero moment, in TCP axes: the box |F_k| <= force_max_k
    read from the YAML, and in random directions the support value of an LP over the convex combinations of the
    6-D set's vertices with zero moment (not its H-representation, which the node intersects)."""
    import yaml
    from visualization_msgs.msg import Marker

    import capacity_core

    raw = yaml.safe_load((CONFIG / 'object.yaml').read_text())['grasp']
    assert raw['type'] == 'fixture'
    f_max = np.array(raw['fixture']['force_max'], dtype=float)
    box = np.array(np.meshgrid(*[[-1.0, 1.0]] * 3, indexing='ij')).reshape(3, -1).T * f_max
    W = capacity_core.grasp_wrench_set(capacity_core.load_object_description(CONFIG / 'object.yaml').grasp).vertices
    sections = sorted((m for m in array.markers if m.ns == 'grasp_force_section'), key=lambda m: m.id)
    rng = np.random.default_rng(5)
    for k, (arm, mesh) in enumerate(zip(ARMS, sections)):
        grasp = grasps[arm]
        assert mesh.id == k and mesh.type == Marker.TRIANGLE_LIST and mesh.header.frame_id == 'left_panda_link0'
        assert 0.0 < mesh.color.a < 1.0
        np.testing.assert_allclose(_xyz(mesh.pose.position), view.object_position + view.base_R_obj @ grasp.position,
                                   atol=1e-9)
        P_tcp = np.array([_xyz(p) for p in mesh.points]) / SCALE @ (view.base_R_obj @ grasp.rotation)   # N, TCP axes
        assert_mesh_is_the_hull_surface(P_tcp, box)
        for u in rng.normal(size=(20, 3)):
            # max u . W[:, :3]^T a  s.t.  W[:, 3:]^T a = 0, sum a = 1, a >= 0
            res = linprog(-(W[:, :3] @ u), A_eq=np.vstack([W[:, 3:].T, np.ones(len(W))]),
                          b_eq=np.concatenate([np.zeros(3), [1.0]]), bounds=(0, None), method='highs')
            assert res.status == 0
            assert (P_tcp @ u).max() == pytest.approx(-res.fun, rel=1e-7, abs=1e-6)


def _pair_ray_lp(arms, d):
    """max s such that f1 in P1, f2 in P2 (object axes) and f1 + f2 = s d: an LP in (f1, f2, s)."""
    a1, a2 = arms
    A = np.block([[a1.A, np.zeros_like(a1.A), np.zeros((len(a1.b), 1))],
                  [np.zeros_like(a2.A), a2.A, np.zeros((len(a2.b), 1))]])
    b = np.concatenate([a1.b, a2.b])
    A_eq = np.hstack([np.eye(3), np.eye(3), -np.asarray(d)[:, None]])
    c = np.zeros(7)
    c[6] = -1.0
    res = linprog(c, A_ub=A, b_ub=b, A_eq=A_eq, b_eq=np.zeros(3), bounds=[(None, None)] * 7, method='highs')
    assert res.status == 0
    return -res.fun


def test_from_both_capacity_nodes(ros, processes):
    """The real chain: both arms' capacity_node from joint states, then this node; the mesh is pycddlib's
    sum at the joint states' configurations (TCP poses and polytopes from pinocchio in the test)."""
    from sensor_msgs.msg import JointState
    from visualization_msgs.msg import MarkerArray

    from rosutil import PANDA_JOINTS, joint_state, start_capacity_node

    grasps = _grasps()
    qs = {'left_arm': POSE1_LEFT, 'right_arm': Q_RIGHT}
    for arm in ARMS:
        start_capacity_node(processes, arm)
    _start(processes)
    received = ros.collect(MarkerArray, '/pair/force_polytope')
    pubs = {arm: ros.node.create_publisher(JointState, f'/{arm}/joint_states', 10) for arm in ARMS}
    for pub in pubs.values():
        ros.wait_for_subscribers(pub)
    sent = []

    def publish():
        stamp = ros.node.get_clock().now()
        for arm in ARMS:
            pubs[arm].publish(joint_state(ros.node, PANDA_JOINTS, qs[arm], stamp=stamp))
        sent.append(stamp.to_msg())

    array = publish_until(ros, publish, lambda: next(
        (a for a in received if a.markers and a.markers[0].header.stamp in sent), None), 20.0, period=0.02)
    assert array is not None, processes.dump()
    arms = [Arm(qs[arm], grasps[arm]) for arm in ARMS]
    mesh = next(m for m in array.markers if m.ns == 'pair_force_polytope')
    np.testing.assert_allclose(_xyz(mesh.pose.position), arms[0].object_position, atol=1e-6)
    P_obj = np.array([_xyz(p) for p in mesh.points]) / SCALE @ arms[0].base_R_obj
    V1, V2 = arms[0].cdd_vertices(), arms[1].cdd_vertices()
    S = (V1[:, None, :] + V2[None, :, :]).reshape(-1, 3)
    V_oracle = S[ConvexHull(S).vertices]
    assert_mesh_is_the_hull_surface(P_obj, V_oracle)


def test_bad_capacities_are_refused_and_the_node_keeps_running(ros, processes, pair_publishers):
    from diagnostic_msgs.msg import DiagnosticArray
    from visualization_msgs.msg import MarkerArray


    grasps = _grasps()
    arms = [Arm(READY, grasps['left_arm']), Arm(Q_RIGHT, grasps['right_arm'])]
    node = _start(processes)
    received = ros.collect(MarkerArray, '/pair/force_polytope')
    diagnostics = ros.collect(DiagnosticArray, '/diagnostics')
    for pub in pair_publishers:
        ros.wait_for_subscribers(pub)
    stamp = ros.node.get_clock().now().to_msg()
    good_right = arms[1].message('right_arm', stamp)
    bad = {}
    m = arms[0].message('left_arm', stamp)
    m.wrench_jacobian[4] = float('nan')
    bad['nan'] = m
    m = arms[0].message('left_arm', stamp)
    m.residual_max = m.residual_max[:6]
    bad['sizes'] = m
    m = arms[0].message('left_arm', stamp)
    m.tcp_pose.orientation.w, m.tcp_pose.orientation.x = 1.0, 1.0
    bad['quaternion'] = m
    m = arms[0].message('right_arm', stamp)
    bad['other_arm'] = m
    for k, (kind, msg) in enumerate(bad.items(), start=1):      # each one seen refused (the node's count)
        pair_publishers[1].publish(good_right)
        pair_publishers[0].publish(msg)
        assert ros.spin_until(lambda: any(diagnostic_value(s, 'rejected_capacities') == str(k) for s in
                                          diagnostics_matching(diagnostics, 'rejected capacity on /left_arm')),
                              5.0), (kind, processes.dump())
    assert ros.spin_until(lambda: len(diagnostics_matching(diagnostics, 'rejected capacity on /left_arm')) >= 4,
                          5.0), [s.message for a in diagnostics for s in a.status]
    texts = [s.message for s in diagnostics_matching(diagnostics, 'rejected capacity on /left_arm')]
    for part in ('non-finite', 'no residual wrench polytope', 'unit quaternion', "arm 'right_arm'"):
        assert any(part in t for t in texts), (part, texts)
    assert node.poll() is None
    later = ros.node.get_clock().now().to_msg()     # the barrier: a good pair, stamped after the bad ones
    good = arms[0].message('left_arm', later)
    array = _publish_until_answered(ros, pair_publishers, [good, arms[1].message('right_arm', later)], received)
    assert array is not None, processes.dump()
    assert all(a.markers and a.markers[0].header.stamp == later for a in received), \
        'a pair polytope was published from a refused capacity'


@pytest.mark.parametrize('args, parameter', [
    ([], 'object_description'),
    (['-p', 'object_description:=/no/such/object.yaml'], 'object_description'),
    (['-p', f"object_description:={CONFIG / 'object.yaml'}", '-p', 'arms:=[left_arm]'], 'arms'),
    (['-p', f"object_description:={CONFIG / 'object.yaml'}", '-p', 'arms:=[left_arm,third_arm]'],
     'object_description'),
    (['-p', f"object_description:={CONFIG / 'object.yaml'}", '-p', 'display_arm:=third_arm'], 'display_arm'),
    (['-p', f"object_description:={CONFIG / 'object.yaml'}", '-p', 'scale:=-1.0'], 'scale'),
])
def test_invalid_parameters_exit_2_naming_the_parameter(args, parameter):
    code, out = run_with_parameters('pair_polytope_markers', *args)
    assert code == 2, out
    assert f"'{parameter}'" in out and 'Traceback' not in out


def test_stamp_grid_draws_the_first_pair_of_each_period_from_interleaved_bursts(ros, processes, pair_publishers):
    """trigger stamp_grid (what the experiment runs, off /clock): capacities every 25 ms from t = 10 s, delivered arm
    by arm in bursts of four (one arm's next capacities before the other's: as a loaded machine takes them), give
    exactly one MarkerArray per 0.1 s of their stamps, each at its multiple (the first pair of that period)."""
    from builtin_interfaces.msg import Time
    from visualization_msgs.msg import MarkerArray

    _start(processes, '-p', 'trigger:=stamp_grid')
    received = ros.collect(MarkerArray, '/pair/force_polytope', qos=100)
    for pub in pair_publishers:
        ros.wait_for_subscribers(pub)
    grasps = _grasps()
    arms = [Arm(POSE1_LEFT, grasps['left_arm']), Arm(Q_RIGHT, grasps['right_arm'])]

    def send(ns_list):
        for pub, arm, name in zip(pair_publishers, arms, ARMS):
            for ns in ns_list:
                pub.publish(arm.message(name, Time(sec=ns // 10 ** 9, nanosec=ns % 10 ** 9)))

    # until a first pair is drawn, a reader may not have matched: then the run starts
    assert ros.spin_until(lambda: send([5_000_000_000]) or received, 10.0), processes.dump()
    received.clear()
    stamps = [10_000_000_000 + 25_000_000 * k for k in range(48)]
    for start in range(0, len(stamps), 4):
        send(stamps[start:start + 4])
        ros.spin_for(0.05)
    expected = [ns for ns in stamps if ns % 100_000_000 == 0]
    assert ros.spin_until(lambda: len(received) >= len(expected), 10.0), (len(received), processes.dump())
    ros.spin_for(0.3)
    got = [a.markers[0].header.stamp.sec * 10 ** 9 + a.markers[0].header.stamp.nanosec for a in received]
    assert got == expected

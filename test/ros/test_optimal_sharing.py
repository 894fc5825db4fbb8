"""load_sharing_node strategy 'optimal' on the real chain: joint states -> two capacity nodes (wrench
polytopes in ArmCapacity) -> one LP per split -> wrench setpoints. Oracle: the LP written in the
world frame from pinocchio (capacity_core.distribute_wrench), and balance recomputed here; bad
polytopes are rejected with a diagnostic and never reach a setpoint."""
import numpy as np
import pinocchio as pin
import pytest

import capacity_core

from capacity_testing import REPO
from rosutil import (PANDA_JOINTS, diagnostic_value, diagnostics_matching, joint_state, start_capacity_node,
                     start_load_sharing_node)

pytestmark = pytest.mark.slow
G = 12.0 * 9.81
ARMS = ('left_arm', 'right_arm')
OBJECT = REPO / 'config' / 'object.yaml'
# as the oracle
BOUNDS = ('-p', 'hand_side_force_max:=40.0', '-p', 'hand_moment_max:=10.0', '-p', 'torque_reserve:=0.0')


@pytest.fixture(scope='module')
def pose1():
    """Both arms' joint angles holding the default box at pose 1 (the left arm weak), from the IK."""
    import mujoco

    from dual_arm_sim.config import load_config
    from dual_arm_sim.kinematics import place_object_and_arms
    from dual_arm_sim.model import build_model, rpy_to_quat

    config = load_config()
    built = build_model(config.model)
    data = mujoco.MjData(built.model)
    res = place_object_and_arms(built, data, np.array([0.45, -0.25, 0.22]), rpy_to_quat([0.0, 0.0, 0.0]),
                                config.q_posture, config.q_posture, config.controller.kn)
    return built, {arm: q for arm, (q, _) in res.items()}


def _oracle(built, q, hand_force=None, hand_moment=None):
    """The world-frame LP with each hand's grasp wrench set (the object description's, TCP frame, turned into the
    world by the TCP's rotation: the bases are world aligned) less the grasp's margin (the description's)."""
    import capacity_core

    robot = capacity_core.load_robot('panda')
    spec = capacity_core.load_object_description(OBJECT).grasp
    grasp_set, grasp_margin = capacity_core.grasp_wrench_set(spec), spec.margin
    polys, sets = [], []
    for a in ARMS:
        data = robot.create_data()
        polys.append(capacity_core.arm_wrench_polytope(robot, data, q[a], base_position=built.arms[a].base_position))
        pin.framesForwardKinematics(robot.model, data, q[a])
        sets.append((grasp_set.in_frame(data.oMf[robot.tip_frame_id].rotation)[0], (1.0 - grasp_margin) * grasp_set.b))
    return capacity_core.distribute_wrench(polys, [0.0, 0.0, G, 0.0, 0.0, 0.0], [0.45, -0.25, 0.22], grasp_sets=sets,
                                           hand_force_bounds=hand_force, hand_moment_bounds=hand_moment), polys


def test_optimal_split_on_the_chain_matches_the_world_frame_lp(ros, processes, pose1):
    from capacity_msgs.msg import LoadShare
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState

    built, q = pose1
    for arm in ARMS:
        start_capacity_node(processes, arm)
    start_load_sharing_node(processes, '-p', 'strategy:=optimal', '-p', f'object_description:={OBJECT}', *BOUNDS)
    shares = ros.collect(LoadShare, '/load_share')
    setpoints = {arm: ros.collect(WrenchStamped, f'/{arm}/force_setpoint') for arm in ARMS}
    pubs = {arm: ros.node.create_publisher(JointState, f'/{arm}/joint_states', 10) for arm in ARMS}
    for pub in pubs.values():
        ros.wait_for_subscribers(pub)
    ros.node.create_timer(0.01, lambda: [pubs[a].publish(joint_state(ros.node, PANDA_JOINTS, q[a])) for a in ARMS])
    fresh = lambda: [s for s in shares if not s.stale]  # noqa: E731
    assert ros.spin_until(lambda: len(fresh()) > 20, 30.0), processes.dump()
    last = fresh()[-1]
    oracle, polys = _oracle(built, q, 40.0, 10.0)
    assert last.strategy == 'optimal' and last.feasible and not last.stale
    assert min(last.torque_margins) == pytest.approx(oracle.min_margin, abs=1e-6)
    assert last.carriable_mass == pytest.approx(oracle.max_scale * 12.0, rel=1e-6)
    assert last.carriable_mass > 20.0                  # vs 16.4 kg for the lambda rule, 10.2 kg for 0.5
    assert sum(last.setpoints) == pytest.approx(G, abs=1e-6) and last.moment_residual < 1e-6
    assert 0.0 < np.median([s.solve_time for s in fresh()]) < 0.01      # the LPs of a split, s
    # the setpoints on the arms' topics: balance the weight about the COM (bases are world aligned)
    stamp = last.header.stamp
    for arm in ARMS:
        assert ros.spin_until(lambda: any(w.header.stamp == stamp for w in setpoints[arm]), 5.0)
    w = {a: [m for m in setpoints[a] if m.header.stamp == stamp][-1].wrench for a in ARMS}
    F = np.array([[w[a].force.x, w[a].force.y, w[a].force.z] for a in ARMS])
    M = np.array([[w[a].torque.x, w[a].torque.y, w[a].torque.z] for a in ARMS])
    com = np.array([0.45, -0.25, 0.22])
    np.testing.assert_allclose(F.sum(axis=0), [0.0, 0.0, G], atol=1e-6)
    moment = sum(M[i] + np.cross(polys[i].tcp_position - com, F[i]) for i in range(2))
    np.testing.assert_allclose(moment, 0.0, atol=1e-5)
    assert np.all(np.linalg.norm(F[:, :2], axis=1) <= 40.0 + 1e-6) and np.all(np.abs(M) <= 10.0 + 1e-6)
    for i, arm in enumerate(ARMS):          # within the torque limits with the reported margin
        tau = polys[i].joint_torques(np.concatenate((F[i], M[i])))
        assert np.all(tau <= polys[i].tau_max + 1e-6) and np.all(tau >= polys[i].tau_min - 1e-6)


def _capacity_msg(node, arm, good=True):
    """An ArmCapacity with a wrench polytope (level top-down TCP): the ready-pose Panda's."""
    import capacity_core
    from capacity_msgs.msg import ArmCapacity

    robot = capacity_core.load_robot('panda')
    data = robot.create_data()
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785])
    J6 = pin.computeFrameJacobian(robot.model, data, q, robot.tip_frame_id, pin.LOCAL_WORLD_ALIGNED)
    g = capacity_core.gravity_torque(robot, data, q)
    msg = ArmCapacity(arm=arm, max_force=100.0, min_force=-50.0, limiting_joint='panda_joint2')
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.header.frame_id = f'{arm}_base'
    msg.direction.z = 1.0
    msg.tcp_pose.orientation.x, msg.tcp_pose.orientation.w = 1.0, 0.0   # TCP z down: the object level
    msg.wrench_jacobian = J6.ravel().tolist()
    msg.residual_min = (robot.tau_min - g).tolist()
    msg.residual_max = (robot.tau_max - g).tolist()
    if not good:
        msg.residual_max = [float('nan')] + list(msg.residual_max)[1:]
    return msg


def _optimal_node(ros, processes, *args):
    """The node with strategy optimal (default object, 40 N / 10 Nm grippers, ``args`` more), the probe's
    /load_share and /diagnostics, and its capacity publishers matched: (shares, diagnostics, pubs)."""
    from capacity_msgs.msg import ArmCapacity, LoadShare
    from diagnostic_msgs.msg import DiagnosticArray

    start_load_sharing_node(processes, '-p', 'strategy:=optimal', '-p', f'object_description:={OBJECT}', *BOUNDS,
                            *args)
    shares = ros.collect(LoadShare, '/load_share')
    diagnostics = ros.collect(DiagnosticArray, '/diagnostics')
    pubs = {arm: ros.node.create_publisher(ArmCapacity, f'/{arm}/capacity', 10) for arm in ARMS}
    for pub in pubs.values():
        ros.wait_for_subscribers(pub)
    return shares, diagnostics, pubs


@pytest.mark.parametrize('bad', ['nan', 'missing', 'wrong_arm'])
def test_bad_polytopes_are_rejected_and_never_published(ros, processes, bad):
    from geometry_msgs.msg import WrenchStamped

    shares, diagnostics, pubs = _optimal_node(ros, processes)
    setpoints = ros.collect(WrenchStamped, '/right_arm/force_setpoint')

    def publish(right_good):
        pubs['left_arm'].publish(_capacity_msg(ros.node, 'left_arm'))
        msg = _capacity_msg(ros.node, 'right_arm', good=right_good or bad != 'nan')
        if not right_good and bad == 'missing':
            msg.wrench_jacobian, msg.residual_min, msg.residual_max = [], [], []
        if not right_good and bad == 'wrong_arm':
            msg.arm = 'third_arm'
        pubs['right_arm'].publish(msg)

    for _ in range(40):                      # a good stream: a feasible split
        publish(True)
        ros.spin_for(0.025)
    assert ros.spin_until(lambda: shares and shares[-1].feasible, 10.0), processes.dump()
    good = len(shares)
    for _ in range(8):                       # then the right arm's polytope is bad
        publish(False)
        ros.spin_for(0.025)
    words = {'nan': 'non-finite wrench polytope', 'missing': 'no residual wrench polytope',
             'wrong_arm': "it is arm 'third_arm'"}[bad]
    assert ros.spin_until(lambda: diagnostics_matching(diagnostics, words), 5.0), processes.dump()
    ros.spin_for(0.3)
    for s in shares[good:]:                  # splits go on from the held good capacity, or go stale
        assert np.all(np.isfinite(s.setpoints)) and np.all(np.isfinite(s.shares))
    for w in setpoints:
        values = [w.wrench.force.x, w.wrench.force.y, w.wrench.force.z, w.wrench.torque.x, w.wrench.torque.y,
                  w.wrench.torque.z]
        assert np.all(np.isfinite(values))


def test_optimal_needs_an_object_description():
    import subprocess

    result = subprocess.run(['ros2', 'run', 'capacity_ros', 'load_sharing_node', '--ros-args',
                             '-p', 'strategy:=optimal', '-p', "object_description:=''"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "parameter 'object_description' is required by strategy 'optimal'" in result.stdout + result.stderr


def test_infeasible_from_the_start_sends_the_least_violating_distribution(ros, processes):
    """30 kg from the first split: beyond both arms' torques (about 2 x 110 N here), within the fixture's
    200 N per hand: no feasible distribution and none to hold. The node sends the least-violating balanced one,
    marked infeasible (the arms' reflexes decide), and says so."""
    shares, diagnostics, pubs = _optimal_node(ros, processes, '-p', 'object_mass:=30.0')
    ros.node.create_timer(0.025, lambda: [pubs[a].publish(_capacity_msg(ros.node, a)) for a in ARMS])
    assert ros.spin_until(lambda: [s for s in shares if not s.stale], 10.0), processes.dump()
    share = [s for s in shares if not s.stale][-1]
    assert share.feasible is False and share.carriable_mass < 30.0
    assert sum(share.setpoints) == pytest.approx(30.0 * 9.81, abs=1e-6) and share.moment_residual < 1e-6
    assert min(share.torque_margins) < 0.0 and np.all(np.isfinite(share.torque_margins))
    assert ros.spin_until(lambda: diagnostics_matching(diagnostics, 'least-violating'), 5.0)
    # the grasp margin the node keeps is the object description's (no parameter of its own)
    margin = str(capacity_core.load_object_description(OBJECT).grasp.margin)
    assert [diagnostic_value(s, 'grasp_margin') for a in diagnostics for s in a.status
            if diagnostic_value(s, 'grasp_margin') is not None][-1] == margin


def test_no_distribution_within_the_gripper_bounds_still_gives_one_split_per_tick(ros, processes):
    """The object tilted 60 deg (e.g. sliding out of a stopped pair's hands): its weight has an 87 %
    sideways part in the object frame, more than the hands may hold sideways (2 x 40 N), so even the
    least-violating LP fails. The node still sends one split per tick (the lambda split, marked
    infeasible) instead of nothing, so a lockstep robot never waits for it."""
    shares, _, pubs = _optimal_node(ros, processes)
    half = np.radians(60.0) / 2          # Rx(60 deg) Rx(180 deg), the top-down TCP tilted: w, x below

    def publish():
        stamp = ros.node.get_clock().now().to_msg()
        for arm in ARMS:
            msg = _capacity_msg(ros.node, arm)
            msg.header.stamp = stamp
            msg.tcp_pose.orientation.w, msg.tcp_pose.orientation.x = -np.sin(half), np.cos(half)
            pubs[arm].publish(msg)

    ros.node.create_timer(0.025, publish)
    assert ros.spin_until(lambda: len([s for s in shares if not s.stale]) >= 5, 10.0), processes.dump()
    fresh = [s for s in shares if not s.stale]
    assert all(s.feasible is False for s in fresh)
    assert all(abs(sum(s.setpoints) - G) < 1e-6 and np.all(np.isfinite(s.setpoints)) for s in fresh)


def test_demand_beyond_reach_holds_the_last_feasible_split(ros, processes):
    """The fallback chain's first step through the node: 12 kg split, then object_mass 60 kg at run time
    (no distribution within the limits). The node re-sends the last feasible wrenches, marked infeasible
    (not stale), one per tick, and keeps holding them (the held split is not replaced by its infeasible
    copy); its carriable mass stays the LP's (s* M is the same mass whatever M), and it says so."""
    from geometry_msgs.msg import WrenchStamped

    from test_load_sharing_node import _set_parameters

    # object_mass_rate 0: the new mass at once (its ramp is test_load_sharing_node's)
    shares, diagnostics, pubs = _optimal_node(ros, processes, '-p', 'object_mass_rate:=0.0')
    setpoints = ros.collect(WrenchStamped, '/left_arm/force_setpoint')
    ros.node.create_timer(0.025, lambda: [pubs[a].publish(_capacity_msg(ros.node, a)) for a in ARMS])
    assert ros.spin_until(lambda: [s for s in shares if not s.stale and s.feasible], 10.0), processes.dump()
    assert _set_parameters(ros, '/load_sharing_node', object_mass=60.0)['object_mass'] == (True, '')
    held = lambda: [s for s in shares if not s.stale and s.demand == pytest.approx(60.0 * 9.81)]  # noqa: E731
    assert ros.spin_until(lambda: len(held()) >= 5, 10.0), processes.dump()
    feasible = [s for s in shares if not s.stale and s.feasible][-1]
    assert all(s.feasible is False for s in held())
    for s in held():
        assert list(s.shares) == list(feasible.shares) and list(s.setpoints) == list(feasible.setpoints)
        assert [(w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z) for w in s.wrenches] == \
            [(w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z) for w in feasible.wrenches]
        assert s.carriable_mass == pytest.approx(feasible.carriable_mass, rel=1e-6) and s.carriable_mass < 60.0
        assert s.solve_time > 0.0                     # this tick's LP, not the held one's
    last = held()[-1]
    assert ros.spin_until(lambda: any(w.header.stamp == last.header.stamp for w in setpoints), 5.0)
    assert ros.spin_until(lambda: diagnostics_matching(diagnostics, 'holding the last feasible one'), 5.0)

"""load_sharing_node, started with `ros2 run`: the split law, setpoints, staleness, the full chain."""
import numpy as np
import pytest

from rosutil import (PANDA_JOINTS, READY, diagnostics_matching, joint_state, panda_capacity_oracle,
                     start_capacity_node, start_load_sharing_node)

pytestmark = pytest.mark.slow
G = 12.0 * 9.81
ARMS = ('left_arm', 'right_arm')


def capacity(node, arm, max_force, stamp=None):
    from capacity_msgs.msg import ArmCapacity

    msg = ArmCapacity(arm=arm, max_force=float(max_force), min_force=-50.0, limiting_joint='panda_joint2')
    msg.header.stamp = (stamp or node.get_clock().now()).to_msg()
    msg.header.frame_id = f'{arm}_base'
    msg.direction.z = 1.0
    return msg


def _setup(ros, processes, *args):
    from capacity_msgs.msg import ArmCapacity, LoadShare
    from geometry_msgs.msg import WrenchStamped

    start_load_sharing_node(processes, *args)
    shares = ros.collect(LoadShare, '/load_share')
    setpoints = {arm: ros.collect(WrenchStamped, f'/{arm}/force_setpoint') for arm in ARMS}
    pubs = {arm: ros.node.create_publisher(ArmCapacity, f'/{arm}/capacity', 10) for arm in ARMS}
    for pub in pubs.values():
        ros.wait_for_subscribers(pub)
    return pubs, shares, setpoints


def _publish_pair(ros, pubs, f_left, f_right):
    stamp = ros.node.get_clock().now()
    pubs['left_arm'].publish(capacity(ros.node, 'left_arm', f_left, stamp))
    pubs['right_arm'].publish(capacity(ros.node, 'right_arm', f_right, stamp))
    return stamp.to_msg()


@pytest.mark.parametrize('strategy, f_left, f_right, expected_shares, feasible', [
    ('adaptive', 44.0, 110.0, [44.0 / 154.0, 110.0 / 154.0], True),
    ('adaptive', 40.0, 60.0, [0.4, 0.6], False),             # pair below 117.7 N: best split, infeasible
    ('constant', 44.0, 110.0, [0.5, 0.5], False),            # left cannot carry 58.9 N
    ('constant', 80.0, 90.0, [0.5, 0.5], True),
])
def test_split_follows_the_law(ros, processes, strategy, f_left, f_right, expected_shares, feasible):
    pubs, shares, setpoints = _setup(ros, processes, '-p', f'strategy:={strategy}')
    ros.node.create_timer(0.025, lambda: _publish_pair(ros, pubs, f_left, f_right))   # a 40 Hz stream
    done = lambda: [s for s in shares if not s.stale and list(s.capacities) == [f_left, f_right]]  # noqa: E731
    assert ros.spin_until(done, 10.0), processes.dump()
    share = done()[-1]
    stamp = share.header.stamp
    assert share.strategy == strategy and list(share.arms) == list(ARMS)
    np.testing.assert_allclose(share.shares, expected_shares, atol=1e-12)
    np.testing.assert_allclose(share.setpoints, np.array(expected_shares) * G, atol=1e-9)
    assert sum(share.setpoints) == pytest.approx(G, abs=1e-9)
    assert share.demand == pytest.approx(G) and share.total_capacity == pytest.approx(f_left + f_right)
    assert share.feasible is feasible and share.stale is False
    for arm, expected in zip(ARMS, share.setpoints):
        assert ros.spin_until(lambda: any(w.header.stamp == stamp for w in setpoints[arm]), 5.0)
        wrench = [w for w in setpoints[arm] if w.header.stamp == stamp][-1]
        assert wrench.header.frame_id == f'{arm}_base'
        assert (wrench.wrench.force.x, wrench.wrench.force.y) == (0.0, 0.0)
        assert wrench.wrench.force.z == pytest.approx(expected, abs=1e-9)


def test_stale_capacity_holds_the_last_valid_split(ros, processes):
    from diagnostic_msgs.msg import DiagnosticArray

    pubs, shares, _ = _setup(ros, processes)
    diagnostics = ros.collect(DiagnosticArray, '/diagnostics')
    for _ in range(10):                      # a valid stream: left 50 N, right 100 N
        _publish_pair(ros, pubs, 50.0, 100.0)
        ros.spin_for(0.025)
    assert ros.spin_until(lambda: shares and not shares[-1].stale, 5.0)
    first = len(shares)
    for _ in range(12):                      # the right arm goes silent; the left one changes
        pubs['left_arm'].publish(capacity(ros.node, 'left_arm', 20.0))
        ros.spin_for(0.025)
    assert ros.spin_until(lambda: shares[-1].stale, 5.0)
    # Within the 75 ms timeout the right arm's last capacity still counts; after it, the split freezes.
    k = next(i for i in range(first, len(shares)) if shares[i].stale)
    valid, stale = shares[k - 1], shares[k:]
    assert not valid.stale and list(valid.capacities) == [20.0, 100.0]
    assert len(stale) >= 5
    for s in stale:
        np.testing.assert_allclose(s.shares, valid.shares)
        np.testing.assert_allclose(s.setpoints, valid.setpoints)
        assert all(np.isfinite(s.setpoints))
    assert ros.spin_until(lambda: diagnostics_matching(diagnostics, "stale capacity from ['right_arm']"), 5.0)
    _publish_pair(ros, pubs, 60.0, 60.0)     # the right arm is back: a fresh split again
    assert ros.spin_until(lambda: not shares[-1].stale and list(shares[-1].shares) == [0.5, 0.5], 5.0)


def test_full_chain_from_joint_states(ros, processes):
    """Joint states -> two capacity nodes -> load sharing: shares equal the oracle capacities' ratio."""
    from capacity_msgs.msg import LoadShare
    from sensor_msgs.msg import JointState

    q_right = np.array([0.2, 0.6, 0.0, -1.2, 0.0, 1.9, 0.8])
    for arm in ARMS:
        start_capacity_node(processes, arm)
    start_load_sharing_node(processes)
    shares = ros.collect(LoadShare, '/load_share')
    pubs = {arm: ros.node.create_publisher(JointState, f'/{arm}/joint_states', 10) for arm in ARMS}
    for pub in pubs.values():
        ros.wait_for_subscribers(pub)

    def publish():
        pubs['left_arm'].publish(joint_state(ros.node, PANDA_JOINTS, READY))
        pubs['right_arm'].publish(joint_state(ros.node, PANDA_JOINTS, q_right))

    ros.node.create_timer(0.01, publish)
    assert ros.spin_until(lambda: len(shares) > 20, 20.0), processes.dump()
    (f_left, _), _ = panda_capacity_oracle(READY)
    (f_right, _), _ = panda_capacity_oracle(q_right)
    last = shares[-1]
    np.testing.assert_allclose(last.capacities, [f_left, f_right], atol=1e-6)
    np.testing.assert_allclose(last.shares, [f_left / (f_left + f_right), f_right / (f_left + f_right)], atol=1e-9)
    assert sum(last.setpoints) == pytest.approx(G, abs=1e-9)


@pytest.mark.parametrize('args, parameter', [
    (['-p', 'object_mass:=0.0'], 'object_mass'),
    (['-p', 'strategy:=greedy'], 'strategy'),
    (['-p', 'strategy:=constant', '-p', 'constant_shares:=[0.7,0.7]'], 'constant_shares'),
    (['-p', "arms:=['left_arm','left_arm']"], 'arms'),
])
def test_invalid_parameters_exit_nonzero_naming_the_parameter(args, parameter):
    import subprocess

    result = subprocess.run(['ros2', 'run', 'capacity_ros', 'load_sharing_node', '--ros-args', *args],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert f"'{parameter}'" in result.stdout + result.stderr


def test_safety_margin_marks_a_tight_split_infeasible(ros, processes):
    pubs, shares, _ = _setup(ros, processes, '-p', 'safety_margin:=0.15')
    ros.node.create_timer(0.025, lambda: _publish_pair(ros, pubs, 60.0, 70.0))   # G / F_max = 0.906
    assert ros.spin_until(lambda: [s for s in shares if not s.stale], 10.0), processes.dump()
    share = [s for s in shares if not s.stale][-1]
    np.testing.assert_allclose(share.shares, [60.0 / 130.0, 70.0 / 130.0])
    assert share.feasible is False


def test_share_rate_limit_makes_lambda_ramp_instead_of_jump(ros, processes):
    pubs, shares, _ = _setup(ros, processes, '-p', 'max_share_rate:=0.5')
    timer = ros.node.create_timer(0.025, lambda: _publish_pair(ros, pubs, 100.0, 100.0))
    assert ros.spin_until(lambda: shares and not shares[-1].stale and shares[-1].shares[0] == 0.5, 10.0)
    timer.cancel()
    first = len(shares)
    ros.node.create_timer(0.025, lambda: _publish_pair(ros, pubs, 25.0, 100.0))    # target lambda = 0.2
    assert ros.spin_until(lambda: shares[-1].shares[0] == pytest.approx(0.2), 10.0)
    ramp = shares[first:]
    lam = np.array([s.shares[0] for s in ramp])
    t = np.array([s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 for s in ramp])
    assert np.all(np.diff(lam) <= 1e-12)                          # monotone towards the target
    duration = t[np.argmax(lam <= 0.2 + 1e-9)] - t[0]
    assert duration >= 0.3 / 0.5 - 0.1                           # 0.3 of lambda at 0.5 /s takes 0.6 s
    for s in ramp:
        assert sum(s.setpoints) == pytest.approx(G, abs=1e-9)


def test_arm_without_capacity_publisher_is_a_startup_error(processes):
    import subprocess

    result = subprocess.run(['ros2', 'run', 'capacity_ros', 'load_sharing_node', '--ros-args',
                             '-p', "arms:=['left_arm','middle_arm']", '-p', 'arm_discovery_timeout:=2.0'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "parameter 'arms'" in result.stderr + result.stdout and '/middle_arm/capacity' in result.stderr + result.stdout


def test_launch_script_starts_the_chain_and_stops_on_ctrl_c(ros, processes):
    """launch_scripts/run_capacity_nodes.sh: a user's robot drivers only add their joint states."""
    import os
    import signal

    from capacity_msgs.msg import LoadShare
    from sensor_msgs.msg import JointState

    from capacity_testing import REPO

    script = processes.start('bash', REPO / 'launch_scripts' / 'run_capacity_nodes.sh', name='run_capacity_nodes')
    shares = ros.collect(LoadShare, '/load_share')
    pubs = {arm: ros.node.create_publisher(JointState, f'/{arm}/joint_states', 10) for arm in ARMS}
    for pub in pubs.values():
        ros.wait_for_subscribers(pub, timeout=60.0)
    ros.node.create_timer(0.01, lambda: [p.publish(joint_state(ros.node, PANDA_JOINTS, READY)) for p in pubs.values()])
    assert ros.spin_until(lambda: [s for s in shares if not s.stale], 30.0), processes.dump()
    np.testing.assert_allclose([s for s in shares if not s.stale][-1].shares, [0.5, 0.5], atol=1e-12)
    os.killpg(script.pid, signal.SIGINT)
    script.wait(20)
    assert script.returncode in (0, 130), processes.dump()
    ros.spin_for(1.0)
    assert ros.node.count_publishers('/load_share') == 0      # every node it started is gone

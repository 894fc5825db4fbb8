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
    # and the node's writers matched by the probe's readers (a split published before is lost)
    topics = ['/load_share'] + [f'/{arm}/force_setpoint' for arm in ARMS]
    assert ros.spin_until(lambda: all(ros.node.count_publishers(t) >= 1 for t in topics), 15.0), processes.dump()
    # kept: the probe sees the node's writers, but not whether they have matched its readers yet; the only
    # observable would be a split, and a warm-up split would be held by the stale logic the tests check
    ros.spin_for(0.2)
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
    # A split waits for every arm's capacity of its tick: none mixes the left arm's new capacities with
    # the right arm's last one. Once that one is older than the 75 ms timeout, the split freezes.
    assert all(s.stale for s in shares[first:]), [(list(s.capacities), s.stale, s.header.stamp)
                                                  for s in shares[first - 3:]]
    valid, stale = shares[first - 1], shares[first:]
    assert not valid.stale and list(valid.capacities) == [50.0, 100.0]
    assert len(stale) >= 5
    for s in stale:
        np.testing.assert_allclose(s.shares, valid.shares)
        np.testing.assert_allclose(s.setpoints, valid.setpoints)
        assert all(np.isfinite(s.setpoints))
    assert ros.spin_until(lambda: diagnostics_matching(diagnostics, "stale capacity from ['right_arm']"), 5.0)
    _publish_pair(ros, pubs, 60.0, 60.0)     # the right arm is back: a fresh split again
    assert ros.spin_until(lambda: not shares[-1].stale and list(shares[-1].shares) == [0.5, 0.5], 5.0)


def test_one_split_per_tick_from_that_ticks_capacities(ros, processes):
    """Two arms at 40 Hz: one LoadShare (and one setpoint per arm) per tick, not one per capacity, each
    from the capacities of one tick (same stamp), whatever their arrival order, even when an arm's
    next tick arrives before the other arm's current one."""
    from geometry_msgs.msg import WrenchStamped

    from rclpy.duration import Duration

    # capacity_timeout 1 s: the pairing is under test, not staleness (a loaded machine's 75 ms gap in the
    # 50 ms-paced stream would hold a split stale in between: 2 of 10 runs beside a CPU hog)
    pubs, shares, setpoints = _setup(ros, processes, '-p', 'capacity_timeout:=1.0')
    for arm in ARMS:     # keep every setpoint
        setpoints[arm] = ros.collect(WrenchStamped, f'/{arm}/force_setpoint', qos=1000)
    shares[:] = []
    ros.spin_for(0.5)
    ticks = 60
    sent = {}
    for k in range(0, ticks, 2):             # two ticks at a time, in four arrival orders
        now = ros.node.get_clock().now()
        t0, t1 = now, now + Duration(nanoseconds=25_000_000)
        caps = {(arm, i): capacity(ros.node, arm, (50.0 if arm == 'left_arm' else 100.0) + k + i, t)
                for arm in ARMS for i, t in ((0, t0), (1, t1))}
        order = [[('left_arm', 0), ('right_arm', 0), ('left_arm', 1), ('right_arm', 1)],
                 [('right_arm', 0), ('left_arm', 0), ('right_arm', 1), ('left_arm', 1)],
                 [('left_arm', 0), ('left_arm', 1), ('right_arm', 0), ('right_arm', 1)],
                 [('right_arm', 0), ('right_arm', 1), ('left_arm', 0), ('left_arm', 1)]][(k // 2) % 4]
        for key in order:
            pubs[key[0]].publish(caps[key])
        for i, t in ((0, t0), (1, t1)):
            sent[(t.nanoseconds // 10**9, t.nanoseconds % 10**9)] = [50.0 + k + i, 100.0 + k + i]
        ros.spin_for(0.05)
    assert ros.spin_until(lambda: len(shares) >= ticks, 10.0), (len(shares), processes.dump())
    # the barrier: a distinguishable pair after the stream; once its split is in, every split (and
    # stale hold) of the stream is (one publisher, in order)
    barrier = _publish_pair(ros, pubs, 999.0, 999.0)
    assert ros.spin_until(lambda: any(s.header.stamp == barrier and not s.stale for s in shares), 10.0), \
        processes.dump()
    shares = shares[:next(i for i, s in enumerate(shares) if s.header.stamp == barrier)]
    fresh = [s for s in shares if not s.stale]     # (then stale holds: the stream stopped)
    assert len(fresh) == ticks and shares[:ticks] == fresh, [(s.header.stamp, s.stale) for s in shares]
    for s in fresh:                           # one tick each: both capacities of that stamp
        assert list(s.capacities) == sent[(s.header.stamp.sec, s.header.stamp.nanosec)]
    assert len({(s.header.stamp.sec, s.header.stamp.nanosec) for s in fresh}) == ticks
    for arm in ARMS:                          # one per split (and per stale hold)
        assert [w.header.stamp for w in setpoints[arm][:ticks]] == [s.header.stamp for s in fresh]


def _set_parameters(ros, node, **values):
    """Set parameters through the node's set_parameters service; returns {name: (successful, reason)}."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    client = ros.node.create_client(SetParameters, f'{node}/set_parameters')
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(SetParameters.Request(
        parameters=[Parameter(name, value=value).to_parameter_msg() for name, value in values.items()]))
    assert ros.spin_until(future.done, 10.0)
    return {name: (r.successful, r.reason) for name, r in zip(values, future.result().results)}


def test_a_changed_object_mass_is_ramped(ros, processes):
    """object_mass 12 -> 8 kg with object_mass_rate 4 kg/s: the demand falls by at most 4 kg/s x the capacities'
    dt per split, never overshoots, and reaches 8 kg after about 1 s; the ramp is logged."""
    pubs, shares, _ = _setup(ros, processes, '-p', 'object_mass_rate:=4.0')
    ros.node.create_timer(0.025, lambda: _publish_pair(ros, pubs, 60.0, 90.0))
    assert ros.spin_until(lambda: shares, 10.0), processes.dump()
    assert _set_parameters(ros, '/load_sharing_node', object_mass=8.0) == {'object_mass': (True, '')}
    assert ros.spin_until(lambda: shares[-1].demand == pytest.approx(8.0 * 9.81), 10.0), processes.dump()
    fresh = [s for s in shares if not s.stale]
    demands = np.array([s.demand for s in fresh]) / 9.81
    stamps_ns = np.array([s.header.stamp.sec * 1_000_000_000 + s.header.stamp.nanosec for s in fresh], dtype=np.int64)
    steps = np.diff(demands)
    assert np.all(steps <= 1e-9) and demands.min() == pytest.approx(8.0)        # down, no overshoot
    assert np.all(-steps <= 4.0 * np.diff(stamps_ns) * 1e-9 + 1e-9)            # at most 4 kg/s
    ramp = np.flatnonzero((demands > 8.0 + 1e-9) & (demands < 12.0 - 1e-9))
    assert ramp.size >= 10                                                     # about 1 s of 25 ms ticks
    for s in fresh:
        assert sum(s.setpoints) == pytest.approx(s.demand, abs=1e-9)
    node = processes.procs[-1]
    assert ros.spin_until(lambda: 'object mass ramp done: 8.000 kg' in processes.output(node), 5.0)
    assert 'the mass ramps from 12.000 kg at 4 kg/s: 1.00 s' in processes.output(node)


def test_runtime_parameters_are_applied_or_refused_with_a_reason(ros, processes):
    """strategy, object_mass, safety_margin, max_share_rate, constant_shares change the next split; bad
    values and read-only parameters are refused with a reason (also as `ros2 param set` prints it)."""
    import math
    import subprocess

    pubs, shares, setpoints = _setup(ros, processes, '-p', 'object_mass_rate:=0.0')   # a new mass at once
    ros.node.create_timer(0.025, lambda: _publish_pair(ros, pubs, 60.0, 90.0))

    def next_share():
        n = len(shares)
        assert ros.spin_until(lambda: len(shares) > n + 1, 5.0), processes.dump()
        return shares[-1]

    assert ros.spin_until(lambda: shares, 10.0), processes.dump()
    assert next_share().demand == pytest.approx(G)
    assert _set_parameters(ros, '/load_sharing_node', object_mass=8.0) == {'object_mass': (True, '')}
    share = next_share()
    assert share.demand == pytest.approx(8.0 * 9.81) == pytest.approx(78.48)
    assert sum(share.setpoints) == pytest.approx(78.48, abs=1e-9) and not share.stale
    np.testing.assert_allclose(share.shares, [0.4, 0.6], atol=1e-12)
    assert _set_parameters(ros, '/load_sharing_node', object_mass=12)['object_mass'][0]   # an integer: 12.0
    assert next_share().demand == pytest.approx(G)

    assert _set_parameters(ros, '/load_sharing_node', strategy='constant')['strategy'][0]
    share = next_share()
    assert share.strategy == 'constant' and list(share.shares) == [0.5, 0.5]
    assert _set_parameters(ros, '/load_sharing_node', constant_shares=[0.25, 0.75])['constant_shares'][0]
    np.testing.assert_allclose(next_share().shares, [0.25, 0.75])
    assert _set_parameters(ros, '/load_sharing_node', strategy='adaptive', safety_margin=0.3) == \
        {'strategy': (True, ''), 'safety_margin': (True, '')}
    share = next_share()           # 117.72 N <= 0.7 * 150 N = 105 N fails: infeasible with the margin
    assert share.strategy == 'adaptive' and share.feasible is False
    np.testing.assert_allclose(share.shares, [0.4, 0.6], atol=1e-12)
    assert _set_parameters(ros, '/load_sharing_node', safety_margin=0.0)['safety_margin'][0]
    assert next_share().feasible is True

    refused = _set_parameters(ros, '/load_sharing_node', object_mass=-1.0, safety_margin=math.nan,
                              max_share_rate=math.inf, strategy='greedy', gravity=1.62,
                              constant_shares=[0.5, 0.6], arms=['left_arm'], hand_moment_max=-1.0)
    assert {name: ok for name, (ok, _) in refused.items()} == dict.fromkeys(refused, False), refused
    assert 'out of range' in refused['object_mass'][1] and 'Min: 0.001' in refused['object_mass'][1]
    assert 'out of range' in refused['safety_margin'][1] and 'nan' in refused['safety_margin'][1]
    assert 'out of range' in refused['max_share_rate'][1]
    assert "'strategy' must be one of 'adaptive', 'constant', 'optimal', got 'greedy'" in refused['strategy'][1]
    assert 'read-only' in refused['gravity'][1] and 'read-only' in refused['arms'][1]
    assert 'constant_shares' in refused['constant_shares'][1] and 'summing to 1' in refused['constant_shares'][1]
    assert 'out of range' in refused['hand_moment_max'][1]
    optimal = _set_parameters(ros, '/load_sharing_node', strategy='optimal')['strategy']
    assert optimal == (False, "parameter 'object_description' is required by strategy 'optimal' (the grasps "
                              'locate the hands around the centre of mass)')
    share = next_share()            # nothing refused took effect
    assert share.demand == pytest.approx(G) and share.strategy == 'adaptive' and share.feasible

    # the user's view: `ros2 param set` prints the node's reason and fails
    result = subprocess.run(['ros2', 'param', 'set', '/load_sharing_node', 'object_mass', '-5.0'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode != 0 and 'out of range' in result.stdout + result.stderr, result
    result = subprocess.run(['ros2', 'param', 'set', '/load_sharing_node', 'object_mass', '8.0'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result
    assert ros.spin_until(lambda: shares[-1].demand == pytest.approx(78.48), 5.0)


def test_share_rate_limit_set_at_run_time_ramps_lambda(ros, processes):
    pubs, shares, _ = _setup(ros, processes)
    timer = ros.node.create_timer(0.025, lambda: _publish_pair(ros, pubs, 100.0, 100.0))
    assert ros.spin_until(lambda: shares and not shares[-1].stale and shares[-1].shares[0] == 0.5, 10.0)
    assert _set_parameters(ros, '/load_sharing_node', max_share_rate=0.5)['max_share_rate'][0]
    timer.cancel()
    first = len(shares)
    ros.node.create_timer(0.025, lambda: _publish_pair(ros, pubs, 25.0, 100.0))    # target lambda = 0.2
    assert ros.spin_until(lambda: shares[-1].shares[0] == pytest.approx(0.2), 10.0)
    lam = np.array([s.shares[0] for s in shares[first:]])
    t = np.array([s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 for s in shares[first:]])
    assert np.all(np.diff(lam) <= 1e-12) and t[np.argmax(lam <= 0.2 + 1e-9)] - t[0] >= 0.5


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
    assert ("parameter 'arms'" in result.stderr + result.stdout
            and '/middle_arm/capacity' in result.stderr + result.stdout)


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
    assert script.returncode == 0, processes.dump()
    # every node it started is gone (seen on the graph within the same 1 s as before, without waiting it out)
    assert ros.spin_until(lambda: ros.node.count_publishers('/load_share') == 0, 1.0), processes.dump()

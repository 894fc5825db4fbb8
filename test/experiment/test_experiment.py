"""The experiment end to end: real nodes, a shortened scenario, outcomes asserted from the bags."""
import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from capacity_testing import REPO, grasp_file, run_experiments

pytestmark = pytest.mark.slow
ARMS = ('left_arm', 'right_arm')
LIMITS = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])


def bag_messages(bag, topic):
    from capacity_bringup.bag import read_bag

    return [m for _, m in read_bag(bag, topics=[topic]).get(topic, [])]


@pytest.fixture(scope='module')
def runs(experiment_runs):
    return experiment_runs


@pytest.fixture(scope='module')
def both_strategies(runs):
    return runs['both']


def test_adaptive_succeeds_and_constant_trips_the_reflex_from_the_bags(both_strategies):
    out, _ = both_strategies
    for strategy in ('adaptive', 'constant'):
        assert (out / strategy / 'metadata.yaml').is_file()
    # Adaptive: no reflex event recorded, every commanded torque within its limit, shares ~ 0.31.
    for arm in ARMS:
        assert bag_messages(out / 'adaptive', f'/{arm}/reflex') == []
        torques = np.array([list(m.effort) for m in bag_messages(out / 'adaptive', f'/{arm}/commanded_torque')])
        assert len(torques) >= 2.0 * 40 and np.all(np.abs(torques) <= LIMITS)
    shares = bag_messages(out / 'adaptive', '/load_share')
    fresh = [s for s in shares if not s.stale]
    assert fresh and all(s.feasible for s in fresh)
    assert 0.25 < fresh[-1].shares[0] < 0.4
    assert all(abs(sum(s.setpoints) - 12.0 * 9.81) < 1e-9 for s in shares)
    # Constant 50/50: the left arm (weak at pose 1) stops with a reflex on a joint above its limit,
    # and the supervisor stops the right arm with it.
    events = bag_messages(out / 'constant', '/left_arm/reflex')
    assert len(events) == 1 and events[0].arm == 'left_arm' and events[0].reason == 'torque_limit'
    assert abs(events[0].demanded) > abs(events[0].limit) == 87.0
    other = bag_messages(out / 'constant', '/right_arm/reflex')
    assert [(e.arm, e.reason) for e in other] == [('right_arm', 'supervisor')]
    assert other[0].header.stamp == events[0].header.stamp
    assert not any(s.feasible for s in bag_messages(out / 'constant', '/load_share'))


def _law_parameter(name):
    """A load_sharing_node parameter of config/load_sharing.yaml (the experiment's)."""
    import yaml
    from node_runtime.params import params_file_section

    return params_file_section(yaml.safe_load((REPO / 'config' / 'load_sharing.yaml').read_text()),
                               '/load_sharing_node')[name]


def _vertical_capacity(cap, reserve):
    """N: the largest force along ``cap.direction`` in the ArmCapacity's residual wrench polytope shrunk by
    ``reserve`` Nm on every joint, no moment (``residual_min + r <= J_v^T f d <= residual_max - r``)."""
    J = np.array(cap.wrench_jacobian).reshape(6, -1)
    a = J[:3].T @ np.array([cap.direction.x, cap.direction.y, cap.direction.z])
    lo, hi = np.array(cap.residual_min) + reserve, np.array(cap.residual_max) - reserve
    return float(min(min(hi[a > 0] / a[a > 0]), min(lo[a < 0] / a[a < 0])))


def _rotation(q):
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()


def test_the_arms_carry_the_weight_and_the_couple_from_the_bags(both_strategies):
    """Who carried the load, from the bag: the operator's vertical share, the object on target and
    level, and the commanded wrenches in moment balance (recomputed here from each arm's TCP pose
    and the object description, independently of the node's own residual)."""
    import capacity_core

    out, _ = both_strategies
    bag = out / 'adaptive'
    G = 12.0 * 9.81
    ops = bag_messages(bag, '/object/operator_wrench')
    assert len(ops) >= 2.0 * 40
    late = [m for m in ops if m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 > 0.6]
    fz = np.array([m.wrench.force.z for m in late])
    assert abs(fz.mean()) / G < 0.10 and np.all(np.abs(fz) <= 30.0 + 1e-9)
    grasps = capacity_core.load_object_description(REPO / 'config' / 'object.yaml').grasps
    reserve = _law_parameter('torque_reserve')
    caps = {arm: {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in bag_messages(bag, f'/{arm}/capacity')}
            for arm in ARMS}
    checked = 0
    for share in bag_messages(bag, '/load_share'):
        if share.stale:
            continue
        assert share.moment_residual < 1e-6
        forces = np.array([[w.force.x, w.force.y, w.force.z] for w in share.wrenches])
        moments = np.array([[w.torque.x, w.torque.y, w.torque.z] for w in share.wrenches])
        assert np.linalg.norm(moments) > 1.0          # the 0.31 / 0.69 split needs its couple
        # one split per tick: the wrenches were computed from both arms' capacities of the share's stamp
        stamp = (share.header.stamp.sec, share.header.stamp.nanosec)
        assert all(stamp in caps[arm] for arm in ARMS), stamp
        rot = np.array([_rotation(caps[arm][stamp].tcp_pose.orientation) for arm in ARMS])
        residual = capacity_core.moment_balance_residual(forces, moments, rot, [grasps[a] for a in ARMS])
        assert np.linalg.norm(residual) < 1e-6, (stamp, residual)
        # the lambda rule on the capacities it publishes: those at the moments it commands, less its torque
        # reserve (true margins: test_load_sharing checks them against an LP), near the gravity-only ones of
        # the capacity nodes' residual polytopes less the same reserve (the moments change them by < 15 %)
        c = np.array(share.capacities)
        np.testing.assert_allclose(share.shares, c / c.sum(), rtol=1e-9)
        node = np.array([_vertical_capacity(caps[arm][stamp], reserve) for arm in ARMS])
        assert np.all(np.abs(c - node) < 0.15 * node), (stamp, c, node)
        assert np.all(node < [caps[arm][stamp].max_force for arm in ARMS])    # the reserve costs capacity
        checked += 1
    assert checked >= 40


def test_summary_and_figures(both_strategies):
    out, result = both_strategies
    summary = json.loads((out / 'summary.json').read_text())
    assert set(summary) == {'adaptive', 'constant'}
    adaptive, constant = summary['adaptive'], summary['constant']
    assert adaptive['success'] is True and adaptive['reflex_events'] == []
    assert max(max(j.values()) for j in adaptive['peak_torque_ratio'].values()) <= 1.0
    assert adaptive['min_capacity_margin'] > 0.0
    assert adaptive['max_object_error'] < 0.05
    assert adaptive['max_object_error'] <= 0.03 and adaptive['max_orientation_error_deg'] <= 3.0
    assert adaptive['object_dropped'] is False and adaptive['operator_weight_share'] < 0.10
    assert adaptive['max_operator_force'] <= 30.0 + 1e-9 and adaptive['max_operator_torque'] <= 2.0 + 1e-9
    assert adaptive['max_moment_residual'] < 1e-6
    # the recorder got every telemetry sample of both runs (the bags' own counts: 40 Hz from t = 0 to the end)
    assert adaptive['samples_missing'] == {} and constant['samples_missing'] == {}
    for strategy in ('adaptive', 'constant'):
        torques = bag_messages(out / strategy, '/left_arm/commanded_torque')
        assert len(torques) == round(summary[strategy]['duration'] * 40) + 1
        assert len(bag_messages(out / strategy, '/load_share')) == len(torques)   # a split every boundary
    assert constant['success'] is False
    assert [(e['arm'], e['joint'], e['reason']) for e in constant['reflex_events']] == [
        ('left_arm', 'panda_joint2', 'torque_limit'), ('right_arm', '', 'supervisor')]
    assert constant['object_dropped'] is True         # the stopped pair's brakes let it down
    assert constant['peak_torque_ratio']['left_arm']['panda_joint2'] > 1.0
    assert constant['min_capacity_margin'] < 0.0
    for key in ('success', 'reflex_events', 'peak_torque_ratio', 'min_capacity_margin', 'max_object_error', 'bag',
                'max_object_tilt_deg', 'max_operator_force', 'max_operator_torque', 'operator_weight_share'):
        assert key in adaptive and key in constant
    # config/object.yaml's fixture: measured every 1 ms, within its declared limits, nothing slipped
    assert adaptive['grasp_type'] == 'fixture' and adaptive['grasp_failure'] == 'none'
    assert 0.2 < adaptive['max_grasp_wrench_ratio'] < 1.0
    assert adaptive['max_grasp_slip_mm'] < 2.0 and adaptive['max_grasp_slip_deg'] < 1.0
    assert set(adaptive['grasp']) == set(ARMS)
    assert '| adaptive | yes |' in (out / 'summary.md').read_text()
    for strategy in ('adaptive', 'constant'):
        png = out / f'{strategy}.png'
        assert png.read_bytes()[:4] == b'\x89PNG' and png.stat().st_size > 30_000
    assert '[constant] FAILED' in result.stdout and '[adaptive] success' in result.stdout


def test_replay_of_a_recorded_run_delivers_its_messages(both_strategies, ros, processes):
    from capacity_msgs.msg import LoadShare

    out, _ = both_strategies
    recorded = bag_messages(out / 'adaptive', '/load_share')
    received = ros.collect(LoadShare, '/load_share', qos=1000)
    replay = processes.start('ros2', 'run', 'capacity_bringup', 'replay', str(out / 'adaptive'),
                             '--ros-args', '-p', 'rate:=4.0', name='replay')
    assert ros.spin_until(lambda: replay.poll() is not None, 60.0), processes.output(replay)
    ros.spin_for(0.5)
    assert replay.returncode == 0, processes.output(replay)
    assert [list(m.shares) for m in received] == [list(m.shares) for m in recorded]


def _fields(msg, skip=('compute_time', 'solve_time')):
    """Every field of a message, recursively, as plain values (the measured times left out)."""
    if hasattr(msg, 'get_fields_and_field_types'):
        return {name: _fields(getattr(msg, name), skip)
                for name in msg.get_fields_and_field_types() if name not in skip}
    if isinstance(msg, (list, tuple)) or type(msg).__name__ in ('array', 'ndarray'):
        return [_fields(v, skip) for v in msg]
    return 'nan' if isinstance(msg, float) and msg != msg else msg   # NaN == NaN here


def _ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _stamps_only_in_one(runs):
    """The stamps (s) one run has more often than the other: where a tick was lost or repeated."""
    from collections import Counter

    a, b = (Counter(_ns(m) for m in run) for run in runs)
    return {'run 1': sorted(k * 1e-9 for k in a - b), 'run 2': sorted(k * 1e-9 for k in b - a)}


class _HogWhileSimulating:
    """A CPU-bound process (``while True: pass``) beside the runs' simulations: started as soon as the first sim's
    log appears (its process is up: its start-up, its wait for the chain and its lockstep loop all run beside the
    hog), stopped once every sim has logged its last line (``after the brake release``). Not during the runs' node
    start-up before the sims nor their analysis after: there it took ~25 of every ~30 s of a core from the rest of
    the suite and perturbed nothing the determinism is about."""

    def __init__(self, sim_logs):
        self.sim_logs, self.started_late, self.proc = sim_logs, None, None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)
        self._thread.start()

    def _text(self, log):
        found = sorted(log.parent.glob(log.name)) if log.parent.is_dir() else []
        return found[0].read_text() if found else None

    def _watch(self):
        while not self._stop.is_set() and not any(self._text(log) is not None for log in self.sim_logs):
            time.sleep(0.01)
        if self._stop.is_set():
            return
        self.started_late = any('brakes released' in (self._text(log) or '') for log in self.sim_logs)
        self.proc = subprocess.Popen([sys.executable, '-c', 'while True: pass'], start_new_session=True)
        while not self._stop.is_set() and not all('after the brake release' in (self._text(log) or '')
                                                  for log in self.sim_logs):
            time.sleep(0.01)
        self._kill()

    def _kill(self):
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()

    def close(self):
        self._stop.set()
        self._thread.join()
        self._kill()


@pytest.mark.parametrize('latency', [0.0, 0.025], ids=['setpoints_at_their_state', 'chain_latency_25ms'])
def test_lockstep_runs_reproduce_exactly(tmp_path, latency):
    """Two lockstep runs beside a CPU-heavy process (while their simulations run) give the same messages: every
    field of the joint states, capacities, splits and setpoints, except the measured compute / solve times; also
    with a chain latency (the sim steps on while the chain computes: the overlap must not let timing in).
    The two runs go side by side (each in its own ROS domain): each one's nodes compete for the 2 cores
    with the hog and with the other run's, more load than one run beside the hog had.

    Beside the hog the nodes' sim clocks lag the data (rclpy receives /clock best effort, depth 1): a
    capacity ahead of the load-sharing node's clock, counted as stale, would lose that tick's split or add
    a stale one (the load-sharing node's clock_lag_tolerance counts it fresh)."""
    hog = _HogWhileSimulating([tmp_path / f'run{k}' / 'logs' / 'adaptive' / 'dual_panda_sim*.log' for k in (1, 2)])
    try:
        run_experiments([tmp_path / f'run{k}' for k in (1, 2)], '--strategy', 'adaptive', '--duration', '1.5',
                        '--chain-latency', str(latency), '--no-figures')
    finally:
        hog.close()
    assert hog.proc is not None and hog.started_late is False     # the hog ran from before either sim started
    bags = [tmp_path / f'run{k}' / 'adaptive' for k in (1, 2)]
    summaries = [json.loads((tmp_path / f'run{k}' / 'summary.json').read_text())['adaptive'] for k in (1, 2)]
    # A lockstep wait that timed out is a tick without its split (the sim went on with the previous one):
    # the nodes' warnings say why (e.g. a sample judged stale against a lagging clock).
    warnings = [line for k in (1, 2) for log in sorted((tmp_path / f'run{k}' / 'logs').glob('*/*.log'))
                for line in log.read_text().splitlines() if '[WARN]' in line or '[ERROR]' in line]
    assert summaries[0]['lockstep_timeouts'] == summaries[1]['lockstep_timeouts'] == 0, warnings
    # every setpoint acted exactly the chain latency after the state it was computed from (the sim's report)
    for k in (1, 2):
        sim_log = next((tmp_path / f'run{k}' / 'logs' / 'adaptive').glob('dual_panda_sim*.log')).read_text()
        ms = latency * 1e3
        assert f'setpoint age when applied: mean {ms:.1f} ms, max {ms:.1f} ms' in sim_log, sim_log[-2000:]
    # The last boundary's joint states end the run: the capacities and split computed from them come
    # after the simulation stopped (nothing waits for them), so whether the recorder still gets them
    # before it is stopped depends on timing. Every message the lockstep loop consumed must agree.
    ends = [max(_ns(m) for m in bag_messages(bag, '/left_arm/joint_states')) for bag in bags]
    assert ends[0] == ends[1]
    topics = ['/load_share'] + [f'/{arm}/{t}' for arm in ARMS for t in ('joint_states', 'capacity', 'force_setpoint')]
    for topic in topics:
        keep = (lambda m: True) if topic.endswith('joint_states') else (lambda m: _ns(m) < ends[0])
        msgs = [[m for m in bag_messages(bag, topic) if keep(m)] for bag in bags]
        assert len(msgs[0]) == len(msgs[1]) >= 50, (topic, len(msgs[0]), len(msgs[1]), _stamps_only_in_one(msgs))
        runs = [[_fields(m) for m in run] for run in msgs]
        for k, (a, b) in enumerate(zip(*runs)):
            assert a == b, (topic, k, a, b)
    for bag in bags:
        shares = bag_messages(bag, '/load_share')
        assert not any(s.stale for s in shares)
        stamps = [(s.header.stamp.sec, s.header.stamp.nanosec) for s in shares]
        assert len(set(stamps)) == len(stamps)        # one split per tick
    for key in ('min_capacity_margin', 'max_object_error', 'peak_torque_ratio', 'lambda_range'):
        assert summaries[0][key] == summaries[1][key], key


def test_the_bags_record_the_force_polytope_markers(both_strategies):
    """Markers are on by default: each arm's polytope and the pair's Minkowski sum, drawn from the
    capacities of that run. They run off the lockstep path, drawn on their samples' stamps (trigger
    stamp_grid, off /clock): exactly one MarkerArray per 0.1 s of sim time, from the first boundary sample of
    each period (boundaries every 25 ms: at the multiples of 0.1 s). Asserted: the stream starts with the run
    (the sim waits for the marker nodes' subscriptions), its stamps are the multiples of 0.1 s, one each, and
    it covers the run."""
    out, _ = both_strategies
    bag = out / 'adaptive'
    joint_end = max(_ns(m) for m in bag_messages(bag, '/left_arm/joint_states')) * 1e-9
    for topic in ('/left_arm/force_polytope', '/right_arm/force_polytope', '/pair/force_polytope'):
        arrays = bag_messages(bag, topic)
        meshes = [m for a in arrays for m in a.markers if m.type == m.TRIANGLE_LIST and m.ns != 'grasp_force_section']
        assert meshes and all(len(m.points) >= 3 * 4 and len(m.points) % 3 == 0 for m in meshes), topic
        if topic == '/pair/force_polytope':     # and the grasp set's force section at both hands, every time
            assert all(sorted(m.id for m in a.markers if m.ns == 'grasp_force_section') == [0, 1] for a in arrays)
        stamps = np.array([_ns(m) for m in meshes]) * 1e-9
        assert np.allclose(np.diff(stamps), 0.1, atol=1e-6), (topic, stamps)
        assert np.allclose(stamps / 0.1, np.round(stamps / 0.1), atol=1e-6), (topic, stamps)
        assert stamps[0] <= 0.5 and stamps[-1] >= joint_end - 0.1 - 1e-6, (topic, stamps[0], stamps[-1], joint_end)


def test_the_bag_logs_each_stamped_message_at_its_stamp(both_strategies):
    """The recorder wakes in batches (wake_period), so its clock when it takes a message says little: a message
    that starts with a header (and /clock) is logged at its own stamp, an unstamped one (/tf) at the recorder's
    clock."""
    from capacity_bringup.bag import read_messages

    out, _ = both_strategies
    logged = {}
    for topic, t, msg in read_messages(out / 'adaptive', ['/left_arm/joint_states', '/load_share', '/clock', '/tf',
                                                         '/right_arm/force_setpoint']):
        logged.setdefault(topic, []).append((t, msg))
    for topic in ('/left_arm/joint_states', '/load_share', '/right_arm/force_setpoint'):
        assert len(logged[topic]) >= 2.0 * 40, topic
        assert all(t == _ns(m) for t, m in logged[topic]), topic
    assert all(t == m.clock.sec * 1_000_000_000 + m.clock.nanosec for t, m in logged['/clock'])
    # /tf at the recorder's sim-time clock when taken: at or after its transforms' stamp, give or take the one
    # boundary whose /clock may still be on its way, and within a batch or two of it
    lag = np.array([t - _ns(m.transforms[0]) for t, m in logged['/tf']]) * 1e-9
    assert len(lag) >= 2.0 * 40 and lag.min() >= -0.025 - 1e-9 and lag.max() < 2.0, (lag.min(), lag.max())


def test_fixture_below_the_commanded_wrench_fails_the_run_with_overload(runs):
    """--object: adapters rated 2 Nm, below the balancing moment the lambda rule commands the right hand at
    pose 1 (2.7 Nm, its force_setpoint in the bag; the adapter sees more, 12 Nm about TCP x, the arms'
    feedback adding to it): the sim's monitor latches an overload and summary.json fails the run with it, and
    with nothing else (no reflex)."""
    from capacity_bringup.bag import read_bag

    out, result = runs['overload']
    summary = json.loads((out / 'summary.json').read_text())['adaptive']
    assert summary['grasp_type'] == 'fixture' and summary['grasp_failure'] == 'overload'
    assert summary['success'] is False and summary['failures'] == ['grasp overload']
    assert summary['reflex_events'] == [] and summary['max_grasp_wrench_ratio'] > 1.0
    assert summary['grasp']['right_arm']['max_wrench'][3] > 2.0      # |moment about TCP x| the adapter saw
    setpoints = [m.wrench.torque for _, m in read_bag(out / 'adaptive', topics=['/right_arm/force_setpoint'])
                 ['/right_arm/force_setpoint']]
    assert max(np.linalg.norm([t.x, t.y, t.z]) for t in setpoints) > 2.0 * 1.2     # commanded beyond the rating
    assert '[adaptive] FAILED' in result.stdout and 'grasp overload' in result.stdout


def test_weak_grip_fails_the_run_with_its_grasp(runs):
    """--object: a 20 N grip (mu 0.5) lets the 12 kg box go at once; the summary says how (the run: the
    module's `runs` fixture, beside the both-strategies run)."""
    out, result = runs['weak']
    summary = json.loads((out / 'summary.json').read_text())['adaptive']
    assert summary['success'] is False and summary['grasp_type'] == 'parallel_gripper'
    assert summary['grasp_failure'] in ('slip', 'dropped') and summary['max_grasp_slip_mm'] > 2.0
    assert summary['grasp_failure_time'] < 0.5
    assert '[adaptive] FAILED' in result.stdout and 'grasp ' in result.stdout


@pytest.mark.parametrize('gripper, expected', [(None, 'no such file'), ({'grip_force': 150.0}, 'grip_force 150'),
                                             ({'grip_force': 500.0, 'grip_force_max': 1000.0}, 'grip_force_max 1000')])
def test_bad_object_description_is_one_line_and_exit_2(tmp_path, capsys, gripper, expected):
    from capacity_bringup.experiment import parse_args

    path = (tmp_path / 'missing.yaml' if gripper is None
            else grasp_file(tmp_path, 'strong', 'parallel_gripper', **gripper))
    with pytest.raises(SystemExit) as exit_:
        parse_args(['--object', str(path), '--out', str(tmp_path / 'out')])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and expected in err and '--object' in err
    assert len([line for line in err.splitlines() if 'error' in line]) == 1, err


@pytest.mark.parametrize('text, expected', [(None, 'No such file'), ('max_position_error: -1\n', 'max_position_error')])
def test_bad_verdict_file_is_one_line_and_exit_2(tmp_path, capsys, text, expected):
    from capacity_bringup.experiment import parse_args

    path = tmp_path / 'verdict.yaml'
    if text is not None:
        path.write_text(text)
    with pytest.raises(SystemExit) as exit_:
        parse_args(['--verdict', str(path), '--out', str(tmp_path / 'out')])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and expected in err and '--verdict' in err
    assert len([line for line in err.splitlines() if 'error' in line]) == 1, err


@pytest.mark.parametrize('args, expected', [(['--operator', 'person', '--operator-delay', '0.1805'],
                                             'multiple of the time step'),
                                            (['--operator', 'robot'], 'invalid choice')])
def test_bad_operator_is_one_line_and_exit_2(tmp_path, capsys, args, expected):
    from capacity_bringup.experiment import parse_args

    with pytest.raises(SystemExit) as exit_:
        parse_args(args + ['--out', str(tmp_path / 'out')])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and expected in err and '--operator' in err
    assert len([line for line in err.splitlines() if 'error' in line]) == 1, err


@pytest.mark.parametrize('reserve, fails', [(1.0, True), (1.5, False), (2.0, False)])
def test_a_controller_feedback_beyond_the_laws_reserve_is_refused(tmp_path, capsys, reserve, fails):
    """The controller's feedback_torque_max (1.5 Nm, config/controller.yaml) must fit in the load-sharing law's
    torque_reserve, or the published margins would not hold: one line naming both, exit 2, nothing started."""
    import shutil

    import yaml
    from capacity_bringup.experiment import parse_args

    config = tmp_path / 'config'
    shutil.copytree(REPO / 'config', config)
    raw = yaml.safe_load((config / 'load_sharing.yaml').read_text())
    raw['/**']['ros__parameters']['torque_reserve'] = reserve
    (config / 'load_sharing.yaml').write_text(yaml.safe_dump(raw))
    argv = ['--config-dir', str(config), '--out', str(tmp_path / 'out')]
    if not fails:
        assert parse_args(argv).config_dir == config
        return
    with pytest.raises(SystemExit) as exit_:
        parse_args(argv)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and 'feedback_torque_max (1.5 Nm)' in err and 'torque_reserve (1 Nm' in err
    assert len([line for line in err.splitlines() if 'error' in line]) == 1, err


@pytest.mark.parametrize('margin, scale, fails', [(0.1, None, False), (0.1, 1.0, False), (0.1, 1.05, True),
                                                  (0.3, 1.05, True), (0.3, 0.97, False)])
def test_a_controller_feedback_wrench_beyond_the_grasp_margin_is_refused(tmp_path, capsys, margin, scale, fails):
    """The controller's feedback wrench bound at the hand (feedback_wrench_max, TCP axes) must fit in the part of the
    grasp wrench set the laws leave free (the 140 N gripper's grasp.parallel_gripper.margin): auto (scale None) is
    the box that fills it; a box 5 % above it on the torsion axis alone (0.062 Nm at margin 0.1, of 0.62 Nm in the
    set) is one line naming both, exit 2; 3 % below passes."""
    import capacity_core
    import yaml
    from capacity_bringup.experiment import parse_args

    obj = grasp_file(tmp_path, 'grip140', 'parallel_gripper', grip_force=140.0, margin=margin)
    raw = yaml.safe_load((REPO / 'config' / 'controller.yaml').read_text())
    raw['controller']['feedback_wrench_max'] = 'auto'
    if scale is not None:
        grasp = capacity_core.load_object_description(obj).grasp
        box = capacity_core.grasp_wrench_set(grasp).feedback_box(margin)
        box[4] *= scale                                     # about the closing axis: the pads' torsion
        raw['controller']['feedback_wrench_max'] = box.tolist()
    (tmp_path / 'controller.yaml').write_text(yaml.safe_dump(raw))
    sim = yaml.safe_load((REPO / 'config' / 'sim.yaml').read_text())
    sim.update(controller=str(tmp_path / 'controller.yaml'), object=str(REPO / 'config' / 'object.yaml'),
               scenario=str(REPO / 'config' / 'scenarios' / 'fig3_four_poses.yaml'))
    (tmp_path / 'sim.yaml').write_text(yaml.safe_dump(sim))
    argv = ['--sim-config', str(tmp_path / 'sim.yaml'), '--out', str(tmp_path / 'out'), '--object', str(obj)]
    if not fails:
        assert parse_args(argv).sim_config == tmp_path / 'sim.yaml'
        return
    with pytest.raises(SystemExit) as exit_:
        parse_args(argv)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and 'feedback_wrench_max' in err and f"margin ({margin:g}" in err, err
    assert len([line for line in err.splitlines() if 'error' in line]) == 1, err


def test_help_documents_the_options():
    result = subprocess.run(['ros2', 'run', 'capacity_bringup', 'run_experiment', '--help'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0
    for option in ('--scenario', '--strategy', '--mass', '--true-mass', '--ideal', '--chain-latency', '--out',
                   '--object', '--verdict', '--operator', '--operator-delay', '--follow'):
        assert option in result.stdout

"""The experiment end to end: real nodes, a shortened scenario, outcomes asserted from the bags."""
import json
import subprocess

import numpy as np
import pytest

from capacity_testing import REPO

pytestmark = pytest.mark.slow
ARMS = ('left_arm', 'right_arm')
LIMITS = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])


def run_experiment(out, *args, timeout=300):
    result = subprocess.run(['ros2', 'run', 'dual_arm_sim', 'run_experiment', '--out', str(out), *args],
                            capture_output=True, text=True, timeout=timeout, cwd=REPO)
    logs = '\n'.join(f'--- {p}\n{p.read_text()[-3000:]}' for p in sorted(out.glob('logs/*/*.log')))
    assert result.returncode == 0, result.stdout + result.stderr + logs
    return result


def bag_messages(bag, topic):
    from dual_arm_sim.bag import read_bag

    return [m for _, m in read_bag(bag, topics=[topic]).get(topic, [])]


@pytest.fixture(scope='module')
def both_strategies(tmp_path_factory):
    out = tmp_path_factory.mktemp('experiment')
    # 2.5 s of sim time at pose 1: the left arm holds less than half the weight (50 N < 58.9 N).
    result = run_experiment(out, '--duration', '2.5')
    return out, result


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
    # Constant 50/50: the left arm (weak at pose 1) stops with a reflex on a joint above its limit.
    events = bag_messages(out / 'constant', '/left_arm/reflex')
    assert len(events) == 1 and events[0].arm == 'left_arm'
    assert abs(events[0].demanded) > abs(events[0].limit) == 87.0
    assert bag_messages(out / 'constant', '/right_arm/reflex') == []
    assert not any(s.feasible for s in bag_messages(out / 'constant', '/load_share'))


def test_summary_and_figures(both_strategies):
    out, result = both_strategies
    summary = json.loads((out / 'summary.json').read_text())
    assert set(summary) == {'adaptive', 'constant'}
    adaptive, constant = summary['adaptive'], summary['constant']
    assert adaptive['success'] is True and adaptive['reflex_events'] == []
    assert max(max(j.values()) for j in adaptive['peak_torque_ratio'].values()) <= 1.0
    assert adaptive['min_capacity_margin'] > 0.0
    assert adaptive['max_object_error'] < 0.05
    assert constant['success'] is False
    assert [(e['arm'], e['joint']) for e in constant['reflex_events']] == [('left_arm', 'panda_joint2')]
    assert constant['peak_torque_ratio']['left_arm']['panda_joint2'] > 1.0
    assert constant['min_capacity_margin'] < 0.0
    for key in ('success', 'reflex_events', 'peak_torque_ratio', 'min_capacity_margin', 'max_object_error', 'bag'):
        assert key in adaptive and key in constant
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
    replay = processes.start('ros2', 'run', 'dual_arm_sim', 'replay', str(out / 'adaptive'),
                             '--ros-args', '-p', 'rate:=4.0', name='replay')
    assert ros.spin_until(lambda: replay.poll() is not None, 60.0), processes.output(replay)
    ros.spin_for(0.5)
    assert replay.returncode == 0, processes.output(replay)
    assert [list(m.shares) for m in received] == [list(m.shares) for m in recorded]


def test_lockstep_runs_reproduce_exactly(tmp_path):
    for k in (1, 2):
        run_experiment(tmp_path / f'run{k}', '--strategy', 'adaptive', '--duration', '1.5')
    for arm in ARMS:
        runs = [bag_messages(tmp_path / f'run{k}' / 'adaptive', f'/{arm}/joint_states') for k in (1, 2)]
        assert len(runs[0]) == len(runs[1]) >= 50
        for a, b in zip(*runs):
            assert a.header.stamp == b.header.stamp
            assert list(a.position) == list(b.position) and list(a.velocity) == list(b.velocity)


def test_help_documents_the_options():
    result = subprocess.run(['ros2', 'run', 'dual_arm_sim', 'run_experiment', '--help'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0
    for option in ('--scenario', '--strategy', '--mass', '--out'):
        assert option in result.stdout

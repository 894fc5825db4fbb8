"""Ctrl-C / SIGTERM on the entry points: a clean stop (exit 0, no traceback), no process left behind,
the bag finalised."""
import os
import signal
import subprocess
import time
import uuid
from pathlib import Path

import pytest

from capacity_testing import REPO

pytestmark = pytest.mark.slow


def processes_with(marker):
    """Pids of every live process whose environment holds ``marker`` (children inherit it, whatever
    their session or process group)."""
    pids = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            env = (entry / 'environ').read_bytes().split(b'\0')
            state = (entry / 'stat').read_text().rsplit(')', 1)[1].split()[0]
        except OSError:
            continue
        if marker.encode() in env and state != 'Z':
            pids.append(int(entry.name))
    return pids


def wait_for(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.1)
    raise AssertionError(f'timed out after {timeout} s waiting for {what}')


def start(cmd, tmp_path, name):
    marker = f'CAPACITY_CTRL_C_TEST={uuid.uuid4().hex}'
    key, value = marker.split('=')
    log = open(tmp_path / f'{name}.out', 'w+')
    proc = subprocess.Popen([str(c) for c in cmd], stdout=log, stderr=subprocess.STDOUT, cwd=REPO,
                            start_new_session=True, env={**os.environ, key: value, 'PYTHONUNBUFFERED': '1'})
    proc.log, proc.marker = log, marker
    return proc


def output(proc):
    proc.log.flush()
    proc.log.seek(0)
    return proc.log.read()


def finish(proc, timeout):
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        for pid in processes_with(proc.marker):
            os.kill(pid, signal.SIGKILL)
        raise AssertionError(f'did not stop within {timeout} s:\n{output(proc)}')


@pytest.fixture(scope='module')
def interrupted_run(tmp_path_factory):
    """run_experiment, SIGINT once the simulation runs (its brakes released); the rest observed."""
    tmp = tmp_path_factory.mktemp('ctrl_c')
    out = tmp / 'out'
    proc = start(['ros2', 'run', 'capacity_bringup', 'run_experiment', '--strategy', 'adaptive', '--out', out,
                  '--duration', '60'], tmp, 'run_experiment')
    sim_log = out / 'logs' / 'adaptive' / 'dual_panda_sim.log'
    from capacity_msgs.msg import LoadShare

    from capacity_testing import RosProbe

    probe = RosProbe('ctrl_c_probe')
    shares = probe.collect(LoadShare, '/load_share')
    try:
        wait_for(lambda: sim_log.is_file() and 'brakes released' in sim_log.read_text()
                 or proc.poll() is not None, 180, 'the simulation to run')
        assert proc.poll() is None, output(proc)
        children = [pid for pid in processes_with(proc.marker) if pid != proc.pid]
        # mid-run: the chain splits (the recorder, subscribed to the same topics, records)
        assert probe.spin_until(lambda: len(shares) >= 20, 60.0), output(proc)
        proc.send_signal(signal.SIGINT)           # Ctrl-C (the terminal sends it to the orchestrator)
        code = finish(proc, 90)
    finally:
        probe.close()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    return dict(code=code, out=out, text=output(proc), children=children, marker=proc.marker,
                logs={p.name: p.read_text() for p in (out / 'logs' / 'adaptive').glob('*.log')})


def test_ctrl_c_on_run_experiment_exits_0_without_traceback(interrupted_run):
    r = interrupted_run
    assert r['code'] == 0, r['text']
    assert 'Traceback' not in r['text'], r['text']
    assert 'interrupted (SIGINT)' in r['text'], r['text']
    for name, text in r['logs'].items():
        for sign in ('Traceback', 'Failed to publish log message to rosout', 'Exception ignored', 'Failed to fini'):
            assert sign not in text, f'{name}:\n{text}'


def test_ctrl_c_on_run_experiment_stops_every_child(interrupted_run):
    r = interrupted_run
    # the sim, the chain (both capacity nodes and the load-sharing node) and the observers (the recorder and the
    # marker nodes): three processes (run_nodes.COMPOSED), each in its own session
    assert len(r['children']) >= 3 and set(r['logs']) == {'dual_panda_sim.log', 'chain.log', 'observers.log'}, \
        (r['children'], sorted(r['logs']))
    assert processes_with(r['marker']) == [], 'processes of the run left behind'
    for pid in r['children']:
        assert not Path(f'/proc/{pid}').exists() or 'Z' in Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1][:3]


def test_ctrl_c_on_run_experiment_finalises_the_bag(interrupted_run):
    from capacity_bringup.bag import read_bag

    bag = interrupted_run['out'] / 'adaptive'
    assert (bag / 'metadata.yaml').is_file()
    messages = read_bag(bag, topics=['/clock', '/load_share'])
    assert len(messages['/clock']) > 0 and len(messages['/load_share']) > 0
    assert 'closed, metadata.yaml written' in interrupted_run['text']


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_replay_stops_cleanly_on_signal(interrupted_run, tmp_path, sig, ros):
    from rosgraph_msgs.msg import Clock

    clocks = ros.collect(Clock, '/clock')
    bag = interrupted_run['out'] / 'adaptive'
    proc = start(['ros2', 'run', 'capacity_bringup', 'replay', bag, '--ros-args', '-p', 'rate:=0.2'], tmp_path,
                 'replay')
    try:
        wait_for(lambda: 'replaying' in output(proc) or proc.poll() is not None, 60, 'replay to start')
        assert ros.spin_until(lambda: len(clocks) >= 3, 30.0), output(proc)   # past start_delay: publishing
        assert proc.poll() is None, output(proc)
        proc.send_signal(sig)
        code = finish(proc, 20)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    text = output(proc)
    assert code == 0 and 'Traceback' not in text and 'RCLError' not in text, text
    assert 'stopped after' in text, text


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_bag_recorder_closes_the_bag_on_signal(tmp_path, sig):
    from capacity_bringup.bag import read_bag

    proc = start(['ros2', 'run', 'capacity_bringup', 'bag_recorder', '--ros-args', '-p', f'output:={tmp_path / "bag"}'],
                 tmp_path, 'bag_recorder')
    try:
        wait_for(lambda: 'recording' in output(proc) or proc.poll() is not None, 60, 'the recorder to start')
        proc.send_signal(sig)
        code = finish(proc, 20)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    text = output(proc)
    assert code == 0 and 'Traceback' not in text and 'Failed to publish' not in text, text
    assert (tmp_path / 'bag' / 'metadata.yaml').is_file() and read_bag(tmp_path / 'bag') == {}


def test_run_sim_script_ctrl_c_stops_every_node(tmp_path):
    """launch_scripts/run_sim.sh: sim + capacity chain in sim time; Ctrl-C stops all, exit 0."""
    proc = start([REPO / 'launch_scripts' / 'run_sim.sh', '--ros-args', '-p', 'duration:=0'], tmp_path, 'run_sim')
    try:
        wait_for(lambda: 'brakes released' in output(proc) or proc.poll() is not None, 120, 'the sim to run')
        assert proc.poll() is None, output(proc)
        assert len(processes_with(proc.marker)) >= 5      # the script, the sim, 2 capacity nodes, load sharing
        proc.send_signal(signal.SIGINT)
        code = finish(proc, 60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    text = output(proc)
    assert code == 0 and 'Traceback' not in text, text
    for sign in ('Failed to publish log message to rosout', 'Exception ignored', 'Failed to fini'):
        assert sign not in text, text
    wait_for(lambda: processes_with(proc.marker) == [], 10, 'every node to exit')


@pytest.mark.parametrize('error', [RuntimeError, TypeError])
def test_a_ctrl_c_turned_into_a_pybind_error_is_still_a_clean_stop(tmp_path, monkeypatch, capsys, error):
    """A Ctrl-C raised inside a pybind11 call (rclpy converting a message) comes out as its RuntimeError or
    TypeError ('Unable to convert call argument', seen in CI, the run's nodes left running): run_experiment stops
    what it started and exits 0 as for any Ctrl-C."""
    import signal
    import sys

    from capacity_bringup import experiment
    from capacity_bringup.processes import INTERRUPTS, SUPERVISORS, Supervisor

    run = Supervisor(tmp_path / 'logs')
    child = run.start('sleeper', [sys.executable, '-c', 'import time; time.sleep(60)'])
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}   # main() installs its own

    def broken(strategy, args, monitor):
        INTERRUPTS.received = 'SIGINT'
        raise error('Unable to convert call argument')
    monkeypatch.setattr(experiment, 'run_strategy', broken)
    monkeypatch.setattr(experiment, 'preflight', lambda args, strategies: ([], []))
    try:
        assert experiment.main(['--strategy', 'adaptive', '--out', str(tmp_path / 'out')]) == 0
        assert child.poll() is not None and 'interrupted (SIGINT)' in capsys.readouterr().err
    finally:
        INTERRUPTS.received = None
        if run in SUPERVISORS:
            SUPERVISORS.remove(run)
        if child.poll() is None:
            child.kill()
        for sig, handler in handlers.items():
            signal.signal(sig, handler)

"""Ctrl-C at any moment of any entry point is a clean stop: exit 0, no traceback, no rosout error, nothing
left running. Each entry point is started as a shell starts it (a process group of its own, signals at
their defaults) and SIGINT goes to the whole group, as a terminal's Ctrl-C does, at 0.1 s (the
interpreter starting), 0.5 s (the imports) and 2 s (ROS starting or running); the three runs of one
entry point go side by side."""
import os
import shutil
import signal
import subprocess
import time
import uuid
from pathlib import Path

import pytest

from capacity_testing import REPO

pytestmark = pytest.mark.slow

DELAYS_S = (0.1, 0.5, 2.0)
STOP_TIMEOUT_S = 40.0
SCRIPTS = REPO / 'launch_scripts'

ENTRY_POINTS = {
    'run_sim.sh': [SCRIPTS / 'run_sim.sh', '--ros-args', '-p', 'duration:=0'],
    'run_capacity_nodes.sh': [SCRIPTS / 'run_capacity_nodes.sh'],
    'run_experiment.sh': [SCRIPTS / 'run_experiment.sh', '--strategy', 'adaptive', '--out', '{tmp}/out'],
    'run_experiment': ['ros2', 'run', 'capacity_bringup', 'run_experiment', '--strategy', 'adaptive',
                       '--out', '{tmp}/out'],
    'dual_panda_sim': ['ros2', 'run', 'dual_arm_sim', 'dual_panda_sim', '--ros-args', '-p', 'duration:=0'],
    'capacity_node': ['ros2', 'run', 'capacity_ros', 'capacity_node', '--ros-args', '-r', '__ns:=/left_arm'],
    'compose': ['ros2', 'run', 'capacity_bringup', 'compose', 'capacity_ros.capacity_node', '--ros-args', '-r',
                '__ns:=/left_arm', '--', 'capacity_bringup.bag_recorder', '--ros-args', '-p', 'output:={tmp}/bag',
                '--'],
    'load_sharing_node': ['ros2', 'run', 'capacity_ros', 'load_sharing_node'],
    'polytope_markers': ['ros2', 'run', 'capacity_ros', 'polytope_markers'],
    'pair_polytope_markers': ['ros2', 'run', 'capacity_ros', 'pair_polytope_markers', '--ros-args', '-p',
                              f'object_description:={REPO / "config" / "object.yaml"}'],
    'posture_node': ['ros2', 'run', 'capacity_ros', 'posture_node', '--ros-args', '-r', '__ns:=/left_arm'],
    'bag_recorder': ['ros2', 'run', 'capacity_bringup', 'bag_recorder', '--ros-args', '-p', 'output:={tmp}/bag'],
    'replay': ['ros2', 'run', 'capacity_bringup', 'replay', '{bag}', '--ros-args', '-p', 'loop:=true'],
    'ros2 bag play': ['ros2', 'bag', 'play', '{bag}', '--loop'],
}

SIGNS_OF_AN_UNCLEAN_STOP = ('Traceback', 'Exception ignored', 'Failed to publish log message to rosout',
                            'Failed to fini', 'KeyboardInterrupt')


def processes_with(marker):
    """Pids of the live processes whose environment holds ``marker`` (inherited by every child)."""
    pids = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            env = (entry / 'environ').read_bytes().split(b'\0')
            state = (entry / 'stat').read_text().rsplit(')', 1)[1].split()[0]
        except OSError:
            continue
        if marker in env and state != 'Z':
            pids.append(int(entry.name))
    return pids


def _wait_for(condition, timeout, period=0.2):
    """Poll ``condition()`` every ``period`` s until it holds or ``timeout`` s passed; returns its last value."""
    deadline = time.monotonic() + timeout
    value = condition()
    while not value and time.monotonic() < deadline:
        time.sleep(period)
        value = condition()
    return value


def _cmdline(pid):
    try:
        return Path(f'/proc/{pid}/cmdline').read_bytes()
    except OSError:
        return b''


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    """A 0.4 s bag of five strings (what replay and `ros2 bag play` loop over)."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from capacity_bringup.bag import BagWriter

    path = tmp_path_factory.mktemp('ctrl_c') / 'bag'
    topic = f'/ctrl_c_{os.getpid()}/chatter'
    writer = BagWriter(path, [(topic, 'std_msgs/msg/String')])
    for i in range(5):
        writer.write(topic, 10**9 + i * 10**8, serialize_message(String(data=f'message {i}')))
    writer.close()
    return path


def start(cmd, tmp, delay, bag=None):
    """``cmd`` in a session of its own with its output in a file; SIGINT to its group ``delay`` s later."""
    tag = uuid.uuid4().hex
    log = open(tmp / f'out-{delay}.log', 'w+')
    env = {**os.environ, 'PYTHONUNBUFFERED': '1', 'CAPACITY_CTRL_C_TEST': tag}
    proc = subprocess.Popen([str(c).replace('{tmp}', str(tmp)).replace('{bag}', str(bag)) for c in cmd],
                            stdout=log, stderr=subprocess.STDOUT, cwd=REPO, env=env, start_new_session=True)
    proc.log, proc.marker, proc.sigint_at = log, f'CAPACITY_CTRL_C_TEST={tag}'.encode(), time.monotonic() + delay
    return proc


@pytest.mark.parametrize('entry_point', sorted(ENTRY_POINTS))
def test_ctrl_c_at_any_moment_stops_cleanly(entry_point, tmp_path, request):
    cmd = ENTRY_POINTS[entry_point]
    recorded = request.getfixturevalue('bag') if '{bag}' in cmd else None
    runs = {}
    for delay in DELAYS_S:
        (tmp_path / str(delay)).mkdir()
        runs[delay] = start(cmd, tmp_path / str(delay), delay, recorded)
    try:
        for delay in DELAYS_S:             # in order of their delays
            proc = runs[delay]
            time.sleep(max(0.0, proc.sigint_at - time.monotonic()))
            proc.ran_until_sigint = proc.poll() is None    # else it ended by itself: nothing tested
            if proc.ran_until_sigint:
                os.killpg(proc.pid, signal.SIGINT)
        deadline = time.monotonic() + STOP_TIMEOUT_S
        codes = {}
        for delay, proc in runs.items():
            try:
                codes[delay] = proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                codes[delay] = 'still running'
        left = {delay: processes_with(proc.marker) for delay, proc in runs.items()}
    finally:
        for proc in runs.values():
            for pid in processes_with(proc.marker):
                os.kill(pid, signal.SIGKILL)
    for delay, proc in runs.items():
        proc.log.seek(0)
        text = proc.log.read()
        where = f'{entry_point}, SIGINT at {delay} s (exit {codes[delay]}):\n{text[-3000:]}'
        assert proc.ran_until_sigint, where
        assert codes[delay] == 0, where
        assert not [s for s in SIGNS_OF_AN_UNCLEAN_STOP if s in text], where
        assert left[delay] == [], f'{where}\nprocesses left running: {left[delay]}'


@pytest.mark.parametrize('package', ['capacity_ros', 'dual_arm_sim', 'capacity_maps', 'capacity_bringup'])
def test_every_executable_of_a_node_runtime_package_starts_with_exit_on_interrupt(package, monkeypatch):
    """What the fallback `ros2 run` relies on when it holds SIGINT / SIGTERM across its exec of them:
    each console_script goes through node_runtime.signals.run_main / run_tool, to its module's main() (its
    package's, or node_runtime's: capacity_bringup's compose)."""
    import importlib
    import re
    from importlib.metadata import distribution

    import node_runtime.signals

    manifest = (REPO / 'src' / package / 'package.xml').read_text()
    assert re.search(r'<exec_depend>node_runtime</exec_depend>', manifest)
    started = []
    monkeypatch.setattr(node_runtime.signals, 'exit_on_interrupt', lambda: started.append('exit_on_interrupt'))
    monkeypatch.setattr(importlib, 'import_module', lambda name: started.append(name) or
                        type('module', (), {'main': staticmethod(lambda: started.append('main'))}))
    scripts = [e for e in distribution(package.replace('_', '-')).entry_points if e.group == 'console_scripts']
    assert len(scripts) >= 1
    for script in scripts:
        started.clear()
        script.load()()
        assert started[0] == 'exit_on_interrupt' and started[-1] == 'main', (script, started)
        assert started[1].startswith((package + '.', 'node_runtime.')), (script, started)


def test_the_fallback_execs_a_node_runtime_executable_with_the_signals_held(monkeypatch):
    """`ros2 bag play` unblocks SIGINT / SIGTERM (as every verb but `run`) and then execs the replay executable
    through `ros2 run`'s exec: the signals must be held across that exec too, else a Ctrl-C in the executable's
    interpreter start-up kills it before it can act (exit -2, no output: seen once at 0.1 s in a suite run)."""
    import importlib.machinery
    import importlib.util
    import sys

    fallback = REPO / 'launch_scripts' / 'ros2_fallback'
    monkeypatch.syspath_prepend(str(fallback))
    loader = importlib.machinery.SourceFileLoader('ros2_fallback_main', str(fallback / 'ros2'))
    module = importlib.util.module_from_spec(importlib.util.spec_from_loader(loader.name, loader))
    loader.exec_module(module)
    held = {}

    class Exec(Exception):
        pass

    def execve(path, argv, env):
        held['mask'] = signal.pthread_sigmask(signal.SIG_BLOCK, [])
        raise Exec(path)

    monkeypatch.setattr(module.os, 'execve', execve)
    before = signal.pthread_sigmask(signal.SIG_UNBLOCK, (signal.SIGINT, signal.SIGTERM))   # as main() does
    try:
        with pytest.raises(Exec):
            module.exec_executable('capacity_bringup', 'replay', [])
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)
    assert {signal.SIGINT, signal.SIGTERM} <= held['mask'], held['mask']
    assert sys.modules.get('ros2_fallback_main') is None


@pytest.mark.parametrize('script', ['run_capacity_nodes.sh', 'run_sim.sh'])
def test_a_killed_launch_script_takes_its_nodes_with_it(script, tmp_path):
    """SIGKILL of the script alone, not its members' process groups: the members get their parent-death signal
    (SIGTERM) and stop, instead of running on as orphans (they did before)."""
    proc = start(ENTRY_POINTS[script], tmp_path, 0.0)
    try:
        members = lambda: [p for p in processes_with(proc.marker) if p != proc.pid]  # noqa: E731
        # the nodes: members with ROS arguments (a short-lived helper of the script, e.g. its dirname, is none)
        nodes = lambda: [p for p in members() if b'--ros-args' in _cmdline(p)]  # noqa: E731
        assert _wait_for(lambda: len(nodes()) >= 2, 60.0), f'the nodes did not start (members: {members()})'
        time.sleep(2.0)                      # past their start-up
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10.0)
        _wait_for(lambda: not members(), 20.0)
        left = members()
    finally:
        for pid in processes_with(proc.marker):
            os.kill(pid, signal.SIGKILL)
    assert left == [], f'{script}: members left running after the script was killed: {left}'


def test_a_launch_script_aborted_by_its_supervisor_has_every_node_write_where_it_is(tmp_path):
    """SIGABRT of the script alone (stop_process_groups' answer to a stop that did not end within its timeout):
    the script passes it on to its members (each in a process group of its own), whose faulthandlers write their
    stacks into the output, where a hung stop can be read; then no member is left."""
    proc = start(ENTRY_POINTS['run_capacity_nodes.sh'], tmp_path, 0.0)
    try:
        nodes = lambda: [p for p in processes_with(proc.marker) if b'--ros-args' in _cmdline(p)]  # noqa: E731
        # every node built and spinning: each one's start-up line (under load a node 2 s after its start was still
        # declaring its parameters)
        up = ('[left_arm.capacity_node]', '[right_arm.capacity_node]', 'active: splitting')
        _wait_for(lambda: all(line in Path(proc.log.name).read_text() for line in up), 90.0)
        assert len(nodes()) == 3, f'the nodes did not start: {nodes()}\n{Path(proc.log.name).read_text()}'
        time.sleep(0.5)
        os.kill(proc.pid, signal.SIGABRT)
        assert proc.wait(10.0) == 134        # the script ends as aborted (128 + SIGABRT), after passing it on
        _wait_for(lambda: not nodes(), 20.0)
        left = nodes()
    finally:
        for pid in processes_with(proc.marker):
            os.kill(pid, signal.SIGKILL)
    out = Path(proc.log.name).read_text()
    assert left == [] and out.count('Fatal Python error: Aborted') == 3, out[-3000:]
    assert out.count('in spin_lean') >= 3, out[-3000:]       # where each node was: its spin


@pytest.mark.parametrize('command', ['dirname', 'setpriv'])
@pytest.mark.parametrize('script', ['run_capacity_nodes.sh', 'run_experiment.sh', 'run_sim.sh'])
def test_a_ctrl_c_while_the_script_waits_on_its_first_commands_is_a_clean_stop(script, command, tmp_path):
    """A launch script's first commands, before node_group.sh's trap: untrapped, bash drops a SIGINT whose
    foreground child exits normally (it takes the child to have handled it; `setpriv --help | grep`) and dies
    of one that comes during a `$(dirname ...)`. Seen once on a loaded CI machine: a SIGINT at 0.1 s was
    lost and the run went on. Here the window is widened: ``command`` ignores SIGINT and takes 1 s."""
    shims = tmp_path / 'shims'
    shims.mkdir()
    real = shutil.which(command)
    (shims / command).write_text(f"#!/bin/sh\ntrap '' INT\nsleep 1\nexec {real} \"$@\"\n")
    (shims / command).chmod(0o755)
    tag = uuid.uuid4().hex
    env = {**os.environ, 'PATH': f'{shims}:{os.environ["PATH"]}', 'CAPACITY_CTRL_C_TEST': tag}
    log = tmp_path / 'out.log'
    with open(log, 'w') as out:
        proc = subprocess.Popen([SCRIPTS / script], stdout=out, stderr=subprocess.STDOUT, cwd=REPO, env=env,
                                start_new_session=True)
    try:
        time.sleep(0.4)
        os.killpg(proc.pid, signal.SIGINT)
        try:
            code = proc.wait(10)
        except subprocess.TimeoutExpired:
            code = 'still running'
    finally:
        for pid in processes_with(f'CAPACITY_CTRL_C_TEST={tag}'.encode()):
            os.kill(pid, signal.SIGKILL)
    assert code == 0, f'{script}, SIGINT while in {command}: exit {code}\n{log.read_text()[-2000:]}'

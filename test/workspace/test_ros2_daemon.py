"""The fallback CLI's graph daemon (`ros2 daemon start|stop|status`, opt-in as ros2cli's): while it runs, `node list`,
`topic list` and `service list` answer from its graph without discovering it themselves (no 1.5 s spin); what they
list equals what the direct way (`--no-daemon`) lists; stop ends the process and removes its socket."""
import os
import statistics
import subprocess
import time

import pytest

from capacity_testing import REPO, RosProbe

pytestmark = pytest.mark.slow
FALLBACK = REPO / 'launch_scripts' / 'ros2_fallback' / 'ros2'
DISCOVERY_WAIT_S = 1.5          # ros2_common's: what the direct way spins


def ros2(*args):
    t = time.monotonic()
    result = subprocess.run([str(FALLBACK), *map(str, args)], capture_output=True, text=True, timeout=60, cwd=REPO,
                            env={**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    result.seconds = time.monotonic() - t
    return result


def _daemon_pids():
    out = subprocess.run(['pgrep', '-f', str(REPO / 'launch_scripts' / 'ros2_fallback' / 'ros2_daemon.py')],
                         capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def test_the_daemon_answers_the_list_verbs_and_stops():
    from std_srvs.srv import Trigger

    assert ros2('daemon', 'status').stdout == 'The daemon is not running\n'
    name = f'daemon_probe_{os.getpid()}'
    probe = RosProbe(name)
    try:
        probe.node.create_service(Trigger, f'/{name}/poke', lambda _req, res: res)
        assert ros2('daemon', 'start').stdout == 'The daemon has been started\n'
        assert ros2('daemon', 'start').stdout == 'The daemon is already running\n'
        assert ros2('daemon', 'status').stdout == 'The daemon is running\n'
        lists = {verb: [ros2(verb, 'list') for _ in range(5)] for verb in ('node', 'topic', 'service')}
        direct = {verb: ros2(verb, 'list', '--no-daemon') for verb in ('node', 'topic', 'service')}
    finally:
        probe.close()
        stopped = ros2('daemon', 'stop')
    assert stopped.stdout == 'The daemon has been stopped\n', stopped.stdout + stopped.stderr
    assert ros2('daemon', 'status').stdout == 'The daemon is not running\n'
    assert _daemon_pids() == []
    assert f'/{name}' in lists['node'][-1].stdout.splitlines()
    assert f'/{name}/poke' in lists['service'][-1].stdout.splitlines()
    for verb, calls in lists.items():
        assert all(c.returncode == 0 and c.stdout == calls[-1].stdout for c in calls[1:]), verb
        assert calls[-1].stdout == direct[verb].stdout, (verb, calls[-1].stdout, direct[verb].stdout)
        # no discovery wait: the direct way spins DISCOVERY_WAIT_S after starting rclpy
        assert statistics.median(c.seconds for c in calls[1:]) < DISCOVERY_WAIT_S, [c.seconds for c in calls]
    assert ros2('daemon', 'stop').stdout == 'The daemon is not running\n'

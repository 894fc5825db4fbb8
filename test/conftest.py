"""Shared fixtures (helpers in capacity_testing.py): `ros2 run` processes and a private rclpy node per test."""
import os
import shutil
import signal
import tempfile

import pytest

from capacity_testing import Processes, RosProbe


def pytest_report_header(config):
    return f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}, ros2={shutil.which('ros2')}"


@pytest.fixture
def processes(request):
    tmpdir = tempfile.mkdtemp(prefix='capacity-test-')
    procs = Processes(tmpdir)
    yield procs
    codes = procs.stop_all()
    failed = getattr(request.node, 'rep_call', None) is not None and request.node.rep_call.failed
    if failed:
        print(procs.dump())
    shutil.rmtree(tmpdir, ignore_errors=True)
    # A node stopped with Ctrl-C exits 0 (or -SIGINT if it was still starting up).
    bad = {n: c for n, c in codes.items() if c not in (0, -signal.SIGINT)}
    assert not bad, f'processes exited uncleanly: {bad}\n{procs.dump()}'


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, 'rep_' + rep.when, rep)



@pytest.fixture
def ros(request):
    probe = RosProbe('test_probe_' + ''.join(c if c.isalnum() else '_' for c in request.node.name)[:40])
    yield probe
    probe.close()

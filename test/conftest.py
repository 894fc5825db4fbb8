"""Shared fixtures (helpers in capacity_testing.py): `ros2 run` processes and a private rclpy node per test."""
import os
import shutil
import tempfile

import pytest

from capacity_testing import CleanBuild, Processes, RosProbe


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
    # A node stopped with Ctrl-C exits 0, at any moment of its life (README: the Ctrl-C rule).
    bad = {n: c for n, c in codes.items() if c != 0}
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


# --- shards: run_tests.sh runs the suite as parallel pytest processes, one ROS domain each -------------
# Whole files go to one shard (their module fixtures run once), balanced by their measured wall time
# (s, the mean of the per-file tables at the end of two full runs on a fresh clone on this 2-core machine with 3
# shards, 2026-12-24 at dd06659 and cb4f4a4: 411 and 386 s wall, the shards 376 / 410 / 374 and 302 / 384 / 382 s;
# a file's time moves with what shares its shard, so one run's table over-fits; files under 5 s count
# DEFAULT_FILE_SECONDS).
FILE_SECONDS = {
    'experiment/test_experiment.py': 143, 'experiment/test_capacity_map.py': 84,
    'workspace/test_ros2_fallback.py': 59, 'ros/test_capacity_node.py': 53,
    'reliability/test_random_scenarios.py': 52, 'reliability/test_bad_input.py': 47, 'experiment/test_tf.py': 44,
    'experiment/test_ctrl_c.py': 41, 'experiment/test_posture_experiment.py': 39,
    'workspace/test_ctrl_c_any_moment.py': 39, 'experiment/test_optimal_experiment.py': 34,
    'experiment/test_max_mass.py': 34, 'ros/test_load_sharing_node.py': 33, 'experiment/test_map_kernel.py': 21,
    'ros/test_optimal_sharing.py': 20, 'experiment/test_mass_estimate.py': 19, 'reliability/test_parameters.py': 18,
    'experiment/test_map_collisions.py': 18, 'ros/test_robot_description.py': 16,
    'ros/test_load_weighing_node.py': 16, 'sim/test_node.py': 16, 'ros/test_pair_polytope_markers.py': 16,
    'core/test_kernel_cache.py': 15, 'ros/test_polytope_markers.py': 14, 'reliability/test_node_faults.py': 14,
    'experiment/test_bag_pipeline.py': 13, 'core/test_plot_polytopes.py': 12, 'ros/test_posture_node.py': 11,
    'experiment/test_plot.py': 10, 'workspace/test_ros2_daemon.py': 10, 'workspace/test_ros2_lifecycle_cli.py': 9,
    'reliability/test_load_sharing_faults.py': 9, 'ros/test_lifecycle_in_sim.py': 8, 'workspace/test_workspace.py': 8,
    'core/test_polytope.py': 8, 'ros/test_load_sharing_lifecycle.py': 7, 'sim/test_render.py': 5,
    'ros/test_free_run_ticks.py': 5,
}
DEFAULT_FILE_SECONDS = 3


def pytest_addoption(parser):
    parser.addoption('--shard', default=None, metavar='I/N',
                     help='run the I-th (0-based) of N shards of the collected files (launch_scripts/run_tests.sh '
                          'runs all N in parallel)')


def shard_of_files(files, n):
    """{file: shard}: greedy, the longest file first onto the least loaded shard (ties: the lower shard)."""
    load = [0.0] * n
    shard = {}
    for f in sorted(files, key=lambda f: (-FILE_SECONDS.get(f, DEFAULT_FILE_SECONDS), f)):
        k = min(range(n), key=lambda i: (load[i], i))
        shard[f] = k
        load[k] += FILE_SECONDS.get(f, DEFAULT_FILE_SECONDS)
    return shard


def pytest_collection_finish(session):
    """The clean-build test's colcon build starts once the selection is final, in the background
    (capacity_testing.CleanBuild): the test waits for it."""
    if not session.config.option.collectonly and any(item.nodeid == CleanBuild.NODEID for item in session.items):
        session.config.capacity_clean_build = CleanBuild()


def pytest_sessionfinish(session):
    build = getattr(session.config, 'capacity_clean_build', None)
    if build is not None:
        build.close()


@pytest.fixture(scope='session')
def clean_build(request):
    if getattr(request.config, 'capacity_clean_build', None) is None:
        request.config.capacity_clean_build = CleanBuild()
    return request.config.capacity_clean_build


def pytest_collection_modifyitems(config, items):
    spec = config.getoption('--shard')
    if not spec:
        return
    try:
        index, count = (int(v) for v in spec.split('/'))
        assert 0 <= index < count
    except (ValueError, AssertionError):
        raise pytest.UsageError(f'--shard must be I/N with 0 <= I < N, got {spec!r}') from None
    test_dir = os.path.dirname(__file__)

    def file_of(item):
        return os.path.relpath(str(item.path), test_dir)

    shard = shard_of_files({file_of(item) for item in items}, count)
    keep = [item for item in items if shard[file_of(item)] == index]
    config.hook.pytest_deselected(items=[item for item in items if shard[file_of(item)] != index])
    items[:] = keep


# --- where the time goes: seconds per test file (setup + call + teardown), printed at the end -----------
_FILE_TIMES = {}


def pytest_runtest_logreport(report):
    path = report.nodeid.split('::', 1)[0]
    _FILE_TIMES[path] = _FILE_TIMES.get(path, 0.0) + report.duration


def pytest_terminal_summary(terminalreporter):
    if not _FILE_TIMES:
        return
    ranked = sorted(_FILE_TIMES.items(), key=lambda kv: -kv[1])
    terminalreporter.write_sep('=', f'seconds per test file (setup + call + teardown), {len(ranked)} files, '
                                    f'{sum(_FILE_TIMES.values()):.0f} s in all')
    for path, seconds in ranked[:40]:
        terminalreporter.write_line(f'{seconds:8.1f}  {path}')

"""Shared fixtures (helpers in capacity_testing.py): `ros2 run` processes and a private rclpy node per test."""
import os
import shutil
import tempfile

import pytest

from capacity_testing import CleanBuild, FileQueue, Processes, RosProbe, longest_first, start_clean_build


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



@pytest.fixture(autouse=True)
def _stop_signals_restored():
    """A test that runs an entry point in this process (its main installs stop handlers: capacity_map's, a node's)
    leaves SIGINT / SIGTERM as they were: what it left behind would change how the later tests' children start (an
    ignored SIGINT is inherited across exec: the child Python installs no KeyboardInterrupt handler, a launch
    script's trap is void, and their Ctrl-C tests fail far from the cause)."""
    import signal

    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    yield
    for sig, handler in before.items():
        if handler is not None and signal.getsignal(sig) is not handler:
            signal.signal(sig, handler)


@pytest.fixture
def ros(request):
    probe = RosProbe('test_probe_' + ''.join(c if c.isalnum() else '_' for c in request.node.name)[:40])
    yield probe
    probe.close()


# --- shards: run_tests.sh's parallel pytest processes claim whole files (capacity_testing.FileQueue) ---------

def pytest_addoption(parser):
    parser.addoption('--shard-queue', default=None, metavar='DIR',
                     help='claim whole test files from DIR, shared with the other pytest processes of '
                          'launch_scripts/run_tests.sh, the longest first: each runs in exactly one process')


def _file_of(item):
    return os.path.relpath(str(item.path), os.path.dirname(__file__))


def pytest_configure(config):
    directory = config.getoption('--shard-queue')
    config.capacity_file_queue = FileQueue(directory) if directory else None


def pytest_collection_finish(session):
    """The clean-build test's colcon build starts once the selection is final, in the background
    (capacity_testing.CleanBuild): the test waits for it. With a queue, in the process that claims its file
    now (and runs it later)."""
    if session.config.option.collectonly or not any(item.nodeid == CleanBuild.NODEID for item in session.items):
        return
    queue = session.config.capacity_file_queue
    if queue is None or queue.claim(CleanBuild.NODEID.split('::', 1)[0]):
        session.config.capacity_clean_build = start_clean_build()


@pytest.hookimpl(tryfirst=True)
def pytest_runtestloop(session):
    """With --shard-queue: run the files this process claims, longest first, as pytest's own loop would
    (each item told the next one it runs, so module fixtures end with their file); the others are reported
    deselected."""
    queue = session.config.capacity_file_queue
    if queue is None or session.config.option.collectonly:
        return None                       # pytest's own loop
    if session.testsfailed and not session.config.option.continue_on_collection_errors:
        raise session.Interrupted(f'{session.testsfailed} error{"s" if session.testsfailed > 1 else ""} '
                                  'during collection')
    by_file = {}
    for item in session.items:
        by_file.setdefault(_file_of(item), []).append(item)
    units = iter(longest_first(by_file))

    def claim_next():
        """The items of the next unit this process claims (one file, or the files that share a run)."""
        for unit in units:
            if queue.claim(unit[0], together=unit[1:]):
                return [item for f in unit for item in by_file[f]]
        return []
    items = claim_next()
    while items:
        following = []
        for k, item in enumerate(items):
            if k + 1 < len(items):
                nextitem = items[k + 1]
            else:               # claim the next unit before the last item, so its teardown knows what follows
                following = claim_next()
                nextitem = following[0] if following else None
            item.config.hook.pytest_runtest_protocol(item=item, nextitem=nextitem)
            if session.shouldfail:
                raise session.Failed(session.shouldfail)
            if session.shouldstop:
                raise session.Interrupted(session.shouldstop)
        items = following
    session.config.hook.pytest_deselected(items=[item for f, file_items in by_file.items() if f not in queue.mine
                                                 for item in file_items])
    return True


@pytest.fixture(scope='session')
def clean_build(request):
    if getattr(request.config, 'capacity_clean_build', None) is None:
        request.config.capacity_clean_build = start_clean_build()
    return request.config.capacity_clean_build


def pytest_sessionfinish(session):
    build = getattr(session.config, 'capacity_clean_build', None)
    if build is not None:
        build.close()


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

"""Test helpers: real ROS 2 processes started with `ros2 run`, and a private rclpy node per test.

The pattern is launch_testing's without launch_testing: start the processes, wait until ready,
assert on messages actually received before a deadline, then check clean exit codes at teardown.
"""
import os
import random
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config'

# Network rule and isolation: loopback-only discovery, a domain of our own per test session.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(random.Random(os.getpid()).randint(30, 99)))
os.environ['PYTHONUNBUFFERED'] = '1'


def hold_mapping(position, duration, rpy=None):
    """The scenario mapping (the YAML format) of one pose held ``duration`` s: ``position`` m, ``rpy`` rad."""
    pose = {'position': list(position), **({} if rpy is None else {'rpy': list(rpy)})}
    return {'name': 'hold', 'duration': duration, 'poses': {'p': pose},
            'waypoints': [{'t': 0.0, 'pose': 'p'}, {'t': duration, 'pose': 'p'}]}


def write_hold_scenario(path, duration, position=(0.45, 0.0, 0.30)):
    """:func:`hold_mapping` as a scenario file at ``path`` (for a simulation node's ``scenario`` parameter)."""
    import yaml

    Path(path).write_text(yaml.safe_dump(hold_mapping(position, duration)))
    return path


def spare_domain(k):
    """A ROS domain id of this session's own besides ROS_DOMAIN_ID, for a second ROS graph run at the
    same time as the session's (e.g. two experiments side by side): 100 above it. Sessions and
    run_tests.sh's shards pick theirs in 30..99, so 130..199 is never another session's own domain."""
    domain = int(os.environ['ROS_DOMAIN_ID']) + 100 * k
    assert k == 1 and domain <= 232, (k, domain)    # Fast DDS's port formula: domains 0..232
    return domain


def run_experiments(outs, *args, timeout=300, domain=None):
    """`ros2 run capacity_bringup run_experiment --out OUT *args` once per OUT of ``outs``, all at the same
    time, each in a ROS domain of its own (the first in the session's, or ``domain``, the others in
    spare_domain's); an OUT may be a pair (OUT, extra args of that run). Asserts every run exits 0 (with its
    nodes' logs); returns their CompletedProcess."""
    procs, files = [], []
    outs = [out if isinstance(out, tuple) else (out, ()) for out in outs]
    for k, (out, extra) in enumerate(outs):
        first = {} if domain is None else {'ROS_DOMAIN_ID': str(domain)}
        env = {**os.environ, **({'ROS_DOMAIN_ID': str(spare_domain(k))} if k else first)}
        files.append((tempfile.TemporaryFile('w+'), tempfile.TemporaryFile('w+')))   # no pipe to fill
        procs.append(subprocess.Popen(['ros2', 'run', 'capacity_bringup', 'run_experiment', '--out', str(out), *args,
                                       *map(str, extra)], stdout=files[-1][0], stderr=files[-1][1], text=True,
                                      cwd=REPO, env=env, start_new_session=True))
    deadline = time.monotonic() + timeout
    results = []
    try:
        for proc, (stdout, stderr) in zip(procs, files):
            proc.wait(timeout=max(1.0, deadline - time.monotonic()))
            stdout.seek(0)
            stderr.seek(0)
            results.append(subprocess.CompletedProcess(proc.args, proc.returncode, stdout.read(), stderr.read()))
    finally:
        from capacity_bringup.processes import stop_process_groups

        stop_process_groups({str(k): p for k, p in enumerate(procs) if p.poll() is None})
        for pair in files:
            for f in pair:
                f.close()
    for (out, _), result in zip(outs, results):
        logs = '\n'.join(f'--- {p}\n{p.read_text()[-3000:]}' for p in sorted(out.glob('logs/*/*.log')))
        assert result.returncode == 0, result.stdout + result.stderr + logs
    return results


def grasp_file(tmp_path, name, grasp_type, **settings):
    """config/object.yaml with the grasp ``grasp_type`` (fixture or parallel_gripper) and ``settings`` of it."""
    import yaml

    obj = yaml.safe_load((REPO / 'config' / 'object.yaml').read_text())
    obj['grasp']['type'] = grasp_type
    obj['grasp'][grasp_type].update(settings)
    path = tmp_path / f'{name}.yaml'
    path.write_text(yaml.safe_dump(obj))
    return path


class CleanBuild:
    """`colcon build` of a copy of nothing but src/ and the colcon defaults, in a folder of its own
    (test_workspace's clean-build test). conftest starts it in the background when that test is
    collected, at ``nice 19`` (it takes the cores only when the other tests leave them idle; make's
    ``-l`` load limit of colcon's defaults still applies), so the test then mostly waits for its end.
    Measured here (load 2): ros/test_load_sharing_node.py + workspace/test_workspace.py in one session
    167 s with the build in the test, 101 s with it in the background (the ROS tests no slower)."""

    NODEID = 'workspace/test_workspace.py::test_colcon_build_from_clean_copy_of_src'

    def __init__(self, timeout=900):
        self.root = Path(tempfile.mkdtemp(prefix='capacity-clean-build-'))
        shutil.copytree(REPO / 'src', self.root / 'src', ignore=shutil.ignore_patterns('__pycache__', '*.pyc'))
        (self.root / 'capacity_ws').mkdir()
        shutil.copy(REPO / 'capacity_ws' / 'colcon_defaults.yaml', self.root / 'capacity_ws')
        venv = REPO / 'capacity_ws' / '.venv'
        self.env = {k: v for k, v in os.environ.items()
                    if k not in ('AMENT_PREFIX_PATH', 'PYTHONPATH', 'COLCON_PREFIX_PATH')}
        self.env['AMENT_PREFIX_PATH'] = str(venv)
        self.log = tempfile.TemporaryFile('w+')
        self.started = time.monotonic()
        self.deadline = self.started + timeout
        # a pytest killed without its session's end (SIGTERM, SIGKILL) leaves no build running: the shell
        # gets SIGTERM when pytest dies (--pdeathsig) and kills its process group, the build's every process
        wrapper = 'trap "kill -KILL 0" TERM; nice -n 19 colcon build & wait $!'
        self.proc = subprocess.Popen(['setpriv', '--pdeathsig', 'TERM', 'bash', '-c', wrapper],
                                     cwd=self.root / 'capacity_ws', env=self.env,
                                     stdout=self.log, stderr=subprocess.STDOUT, text=True, start_new_session=True)

    def wait(self):
        """(exit code, output) of the build, waiting for it (at most until the deadline: then -9)."""
        try:
            self.proc.wait(max(1.0, self.deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            from capacity_bringup.processes import stop_process_group

            stop_process_group(self.proc)
        self.log.seek(0)
        return self.proc.returncode, self.log.read()

    def close(self):
        if self.proc.poll() is None:
            from capacity_bringup.processes import stop_process_group

            stop_process_group(self.proc)
        self.log.close()
        shutil.rmtree(self.root, ignore_errors=True)


class SetupsCleanBuild:
    """The workspace's own build when launch_scripts/setup.sh made it from clean (no build/ nor install/ before it: a
    fresh clone, as in CI) and nothing has been rebuilt since: ``capacity_ws/.clean_build.sha256`` (written by that
    build only, removed by any later one) equals the build stamp and the hash of what colcon consumes now
    (``setup.sh --print-build-hash``). Then that build is the clean build of src/ with the colcon defaults the test
    checks, and building a copy again would repeat it (85 CPU s of the suite); otherwise :func:`clean_build` builds
    a copy (:class:`CleanBuild`). Same interface as CleanBuild: ``root`` (its capacity_ws/install is checked),
    ``env``, ``wait()``."""

    def __init__(self, current_hash):
        self.root = REPO
        self.env = {k: v for k, v in os.environ.items()
                    if k not in ('AMENT_PREFIX_PATH', 'PYTHONPATH', 'COLCON_PREFIX_PATH')}
        self.env['AMENT_PREFIX_PATH'] = str(REPO / 'capacity_ws' / '.venv')
        self.hash = current_hash

    @staticmethod
    def current():
        """The SetupsCleanBuild if the workspace is the setup's clean build of the current sources, else None."""
        ws = REPO / 'capacity_ws'
        try:
            clean = (ws / '.clean_build.sha256').read_text().strip()
            built = (ws / '.build.sha256').read_text().strip()
        except OSError:
            return None
        now = subprocess.run(['bash', str(REPO / 'launch_scripts' / 'setup.sh'), '--print-build-hash'],
                             capture_output=True, text=True, timeout=60).stdout.strip()
        return SetupsCleanBuild(now) if clean == built == now and len(now) == 64 else None

    def wait(self):
        return 0, f'launch_scripts/setup.sh built this workspace from clean (sources {self.hash[:12]})'

    def close(self):
        pass


def start_clean_build():
    """The clean build the clean-build test checks: the setup's own (:class:`SetupsCleanBuild`), else a copy's
    (:class:`CleanBuild`, started now in the background)."""
    return SetupsCleanBuild.current() or CleanBuild()


class Processes:
    """Starts commands in their own process group; stops them and reports their output on teardown."""

    def __init__(self, tmpdir):
        self.tmpdir = Path(tmpdir)
        self.procs = []

    def start(self, *cmd, name=None, env=None):
        name = name or Path(cmd[min(2, len(cmd) - 1)]).name
        log = open(self.tmpdir / f'{name}-{len(self.procs)}.log', 'w+')
        proc = subprocess.Popen([str(c) for c in cmd], stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True, env={**os.environ, **(env or {})}, cwd=REPO)
        proc.log, proc.name = log, name
        self.procs.append(proc)
        return proc

    def ros2_run(self, package, executable, *ros_args, name=None):
        args = ['ros2', 'run', package, executable]
        if ros_args:
            args += ['--ros-args', *ros_args]
        return self.start(*args, name=name or executable)

    @staticmethod
    def output(proc):
        proc.log.flush()
        proc.log.seek(0)
        return proc.log.read()

    def stop(self, proc, timeout=10.0):
        """SIGINT like Ctrl-C; returns the exit code (SIGKILL after ``timeout``)."""
        from capacity_bringup.processes import stop_process_group

        return stop_process_group(proc, timeout)

    def stop_all(self):
        """Stop every process like Ctrl-C, all at once (their shutdowns overlap); {name: exit code}."""
        from capacity_bringup.processes import stop_process_groups

        codes = stop_process_groups({k: proc for k, proc in enumerate(self.procs)})
        return {proc.name: codes[k] for k, proc in enumerate(self.procs)}

    def dump(self):
        return '\n'.join(f'===== {p.name} (rc={p.poll()}) =====\n{self.output(p)[-4000:]}' for p in self.procs)


class RosProbe:
    """A test-owned rclpy node in a private context, spun until a condition or a deadline."""

    def __init__(self, name):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def collect(self, msg_type, topic, qos=10):
        """Subscribe and return the list the received messages are appended to."""
        received = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def spin_until(self, predicate, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return bool(predicate())

    def spin_for(self, seconds):
        self.spin_until(lambda: False, seconds)

    def wait_for_subscribers(self, publisher, count=1, timeout=15.0):
        assert self.spin_until(lambda: publisher.get_subscription_count() >= count, timeout), \
            f'no subscriber on {publisher.topic_name} after {timeout} s'

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


# --- shards: run_tests.sh runs the suite as parallel pytest processes, one ROS domain each -------------
# Each process collects every test and claims whole test files (their module fixtures run once) from a queue
# they share (--shard-queue=DIR: a file claimed is a file created there, O_EXCL, so exactly one process runs
# it), longest first, each process taking the next unclaimed file when it is free: the processes end within
# about one file of each other whatever the machine's speed (a static split by a table of measured times left
# them 319 / 364 / 383 s apart on 2026-12-24). The order: the files' wall time (s) in a full fresh-clone run with
# 3 shards on this 2-core machine (2026-12-24 at c0f66a0, 539 s wall, the machine at about half the speed it had
# that morning: only the order matters); files under 10 s count DEFAULT_FILE_SECONDS.
FILE_SECONDS = {
    'experiment/test_experiment.py': 175, 'reliability/test_random_scenarios.py': 175,
    'workspace/test_ros2_fallback.py': 161, 'experiment/test_capacity_map.py': 148, 'reliability/test_bad_input.py': 79,
    'ros/test_capacity_node.py': 68, 'ros/test_load_sharing_node.py': 54, 'experiment/test_max_mass.py': 53,
    'workspace/test_ctrl_c_any_moment.py': 51, 'experiment/test_optimal_experiment.py': 38,
    'experiment/test_ctrl_c.py': 35, 'experiment/test_posture_experiment.py': 30, 'ros/test_optimal_sharing.py': 29,
    'reliability/test_parameters.py': 28, 'ros/test_pair_polytope_markers.py': 23, 'sim/test_node.py': 22,
    'experiment/test_map_kernel.py': 18, 'experiment/test_mass_estimate.py': 18, 'ros/test_posture_node.py': 18,
    'ros/test_robot_description.py': 18, 'reliability/test_node_faults.py': 17, 'ros/test_load_weighing_node.py': 16,
    'ros/test_polytope_markers.py': 16, 'workspace/test_ros2_daemon.py': 16, 'experiment/test_plot.py': 15,
    'workspace/test_ros2_lifecycle_cli.py': 14, 'experiment/test_bag_pipeline.py': 12, 'experiment/test_tf.py': 11,
    'sim/test_render.py': 11, 'workspace/test_workspace.py': 11,
}
DEFAULT_FILE_SECONDS = 3


class FileQueue:
    """Test files handed out to parallel pytest processes: :meth:`claim` is True in exactly one of them."""

    def __init__(self, directory):
        self.directory = directory
        os.makedirs(directory, exist_ok=True)
        self.mine = set()

    def claim(self, path, together=()):
        """True if this process runs ``path`` (and the files ``together`` with it, which share its claim)."""
        if path not in self.mine:
            try:
                os.close(os.open(os.path.join(self.directory, path.replace('/', '__')),
                                 os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            except FileExistsError:
                return False
        self.mine.update((path, *together))
        return True


#: test file -> the file it shares a session fixture's experiment run with (experiment/conftest.py): a shard that
#: claims the second runs both, one after the other, so the run is made once
SHARED_RUN_FILES = {'experiment/test_tf.py': 'experiment/test_experiment.py'}


def longest_first(files):
    """The claim units of ``files``, longest first: [[file, the files sharing its run ...], ...]."""
    units = {}
    for f in sorted(files):
        units.setdefault(SHARED_RUN_FILES.get(f, f), []).append(f)
    for lead, group in units.items():
        group.sort(key=lambda f: f != lead)

    def seconds(group):
        return sum(FILE_SECONDS.get(f, DEFAULT_FILE_SECONDS) for f in group)
    return sorted(units.values(), key=lambda group: (-seconds(group), group[0]))

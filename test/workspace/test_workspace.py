"""The workspace layer: clean build, the workspace shell, the fallback `ros2` CLI, custom messages."""
import importlib.util
import os
import subprocess
from pathlib import Path

import pytest
import yaml

from capacity_testing import REPO

VENV = REPO / 'capacity_ws' / '.venv'


def run(cmd, timeout=120, cwd=REPO, **kwargs):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=cwd, **kwargs)


@pytest.mark.slow
def test_colcon_build_from_clean_copy_of_src(clean_build):
    """The packages build from nothing but src/ and the colcon defaults, and the messages import.
    The build is the workspace's own when launch_scripts/setup.sh made it from clean for the current sources (a fresh
    clone: capacity_testing.SetupsCleanBuild), else a copy's (capacity_testing.CleanBuild: src/ and
    colcon_defaults.yaml, `colcon build`, started in the background when the session collects this test); here its end
    is awaited and checked."""
    code, output = clean_build.wait()
    assert code == 0, output
    print(output.splitlines()[-1] if output else '')
    tmp_path = clean_build.root
    for pkg in ('capacity_core', 'capacity_msgs', 'node_runtime', 'capacity_ros', 'dual_arm_sim', 'capacity_maps',
                'capacity_bringup'):
        assert (tmp_path / 'capacity_ws' / 'install' / pkg).is_dir(), pkg
    check = run(['bash', '-c', f'source {tmp_path}/capacity_ws/install/setup.bash && python -c "'
                 'from capacity_msgs.msg import ArmCapacity, LoadShare, ReflexEvent; '
                 'import capacity_msgs; print(capacity_msgs.__file__)"'], env=clean_build.env)
    assert check.returncode == 0, check.stderr
    assert str(tmp_path) in check.stdout


def _bytecode_is_current(source):
    """Whether ``source`` has a .pyc Python would load instead of compiling it (the header's source mtime and size)."""
    cached = Path(importlib.util.cache_from_source(str(source)))
    if not cached.is_file():
        return False
    header = cached.read_bytes()[:16]
    stat = source.stat()
    return (int.from_bytes(header[4:8], 'little') == 0 and int.from_bytes(header[8:12], 'little') == int(stat.st_mtime)
            and int.from_bytes(header[12:16], 'little') == stat.st_size & 0xFFFFFFFF)


def test_second_setup_run_skips_every_step():
    """A second run does nothing but check; it writes the bytecode of sources that have none (here one removed
    first): the symlink-installed sources are byte-compiled by the setup, not by every process that imports them."""
    removed = REPO / 'src' / 'capacity_core' / 'capacity_core' / 'polytope.py'
    Path(importlib.util.cache_from_source(str(removed))).unlink(missing_ok=True)
    result = run(['bash', str(REPO / 'launch_scripts' / 'setup.sh')])
    assert result.returncode == 0, result.stderr
    assert 'installing' not in result.stdout and 'colcon build' not in result.stdout, result.stdout
    assert 'numba warm-up' not in result.stdout, result.stdout
    assert 'ready' in result.stdout
    sources = sorted((REPO / 'src').rglob('*.py')) + sorted((REPO / 'launch_scripts' / 'ros2_fallback').glob('*.py'))
    stale = [str(p.relative_to(REPO)) for p in sources if not _bytecode_is_current(p)]
    assert _bytecode_is_current(removed) and not stale, stale


def test_workspace_shell_environment():
    script = f'source {REPO}/capacity_ws/setup.bash && env && command -v ros2'
    result = run(['bash', '-c', script], env={'PATH': '/usr/bin:/bin', 'HOME': os.environ.get('HOME', '/tmp')})
    assert result.returncode == 0, result.stderr
    env = dict(line.split('=', 1) for line in result.stdout.splitlines() if '=' in line)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert Path(env['FASTRTPS_DEFAULT_PROFILES_FILE']).is_file()
    assert env['VIRTUAL_ENV'] == str(VENV)
    prefixes = env['AMENT_PREFIX_PATH'].split(':')
    assert str(REPO / 'capacity_ws' / 'install' / 'capacity_msgs') in prefixes
    assert str(VENV) in prefixes
    assert result.stdout.strip().splitlines()[-1] == str(REPO / 'launch_scripts' / 'ros2_fallback' / 'ros2')


def test_ros2_run_reports_unknown_package_and_executable():
    result = run(['ros2', 'run', 'no_such_package', 'x'])
    assert result.returncode != 0 and "Package 'no_such_package' not found" in result.stderr
    result = run(['ros2', 'run', 'capacity_ros', 'no_such_node'])
    assert result.returncode != 0 and 'No executable found' in result.stderr
    assert 'capacity_node' in result.stderr   # lists what the package does have


def test_ros2_run_starts_executable_and_passes_ros_args():
    """`ros2 run` resolves the executable through the ament index and hands it --ros-args."""
    result = run(['ros2', 'run', 'capacity_ros', 'load_sharing_node', '--ros-args', '-p', 'object_mass:=-1.0'],
                 timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "parameter 'object_mass'" in result.stdout + result.stderr


def test_topic_echo_once_prints_arm_capacity(ros, processes):
    from capacity_msgs.msg import ArmCapacity

    pub = ros.node.create_publisher(ArmCapacity, '/left_arm/capacity', 10)
    msg = ArmCapacity(arm='left_arm', max_force=110.5, min_force=-73.25, limiting_joint='panda_joint6',
                      compute_time=1.5e-5)
    msg.header.frame_id = 'left_panda_link0'
    msg.header.stamp.sec = 12
    msg.direction.z = 1.0
    msg.tcp_pose.position.x, msg.tcp_pose.orientation.x = 0.5, 1.0
    echo = processes.start('ros2', 'topic', 'echo', '/left_arm/capacity', '--once', name='echo')
    ros.node.create_timer(0.05, lambda: pub.publish(msg))
    assert ros.spin_until(lambda: echo.poll() is not None, 30.0), processes.output(echo)
    assert echo.returncode == 0, processes.output(echo)
    text = processes.output(echo)
    assert text.rstrip().endswith('---')
    printed = yaml.safe_load(text.rstrip()[:-3])
    assert printed == {'header': {'stamp': {'sec': 12, 'nanosec': 0}, 'frame_id': 'left_panda_link0'},
                       'arm': 'left_arm', 'direction': {'x': 0.0, 'y': 0.0, 'z': 1.0},
                       'max_force': 110.5, 'min_force': -73.25, 'limiting_joint': 'panda_joint6',
                       'compute_time': 1.5e-5,
                       'tcp_pose': {'position': {'x': 0.5, 'y': 0.0, 'z': 0.0},
                                    'orientation': {'x': 1.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}},
                       'wrench_jacobian': [], 'residual_min': [], 'residual_max': [],
                       'measured_wrench': [], 'measured_wrench_covariance': []}


def test_topic_list_and_node_list_see_the_graph(ros):
    from std_msgs.msg import Float64

    ros.node.create_publisher(Float64, '/workspace_test/value', 10)
    topics = run(['ros2', 'topic', 'list', '-t'], timeout=30)
    assert '/workspace_test/value [std_msgs/msg/Float64]' in topics.stdout.splitlines(), topics.stdout
    nodes = run(['ros2', 'node', 'list'], timeout=30)
    assert '/' + ros.node.get_name() in nodes.stdout.splitlines(), nodes.stdout


def test_topic_echo_unknown_topic_fails_clearly():
    result = run(['ros2', 'topic', 'echo', '/does_not_exist', '--once', '--timeout', '2'], timeout=30)
    assert result.returncode != 0
    assert 'Could not determine the type for the passed topic /does_not_exist' in result.stderr

"""Bad input gives one clear line naming the file or parameter, exit code 2, no traceback (the nodes' parameters
and files, and the experiment's checks before any node starts)."""
import subprocess

import pytest

from capacity_testing import CONFIG, REPO

NODES = [('capacity_ros', 'capacity_node'), ('capacity_ros', 'load_sharing_node'),
         ('dual_arm_sim', 'dual_panda_sim'), ('capacity_bringup', 'bag_recorder')]


def run(*cmd, timeout=120):
    result = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, cwd=REPO)
    return result.returncode, result.stdout + result.stderr


def assert_one_line(code, text, *names):
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert code == 2, text
    assert 'Traceback' not in text, text
    assert len(lines) == 1, text
    for name in names:
        assert str(name) in lines[0], text
    return lines[0]


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp('bad_input')
    (d / 'malformed.yaml').write_text('node:\n  ros__parameters: {a: [1, 2\n')
    (d / 'unknown_pose.yaml').write_text('poses: {a: {position: [0.45, 0.0, 0.3]}}\n'
                                         'waypoints:\n  - {t: 0, pose: a}\n  - {t: 2, pose: b}\n')
    (d / 'malformed_scenario.yaml').write_text('poses: {a: [1, 2\n')
    (d / 'unreachable.yaml').write_text('poses: {a: {position: [3.0, 0.0, 0.3]}}\n'
                                        'waypoints:\n  - {t: 0, pose: a}\n  - {t: 2, pose: a}\n')
    return d


@pytest.mark.parametrize('package,executable', NODES)
@pytest.mark.parametrize('case', ['missing', 'malformed', 'sim.yaml'])
def test_unusable_params_file_exits_2_naming_it(files, package, executable, case):
    path = {'missing': files / 'none.yaml', 'malformed': files / 'malformed.yaml',
            'sim.yaml': CONFIG / 'sim.yaml'}[case]
    code, text = run('ros2', 'run', package, executable, '--ros-args', '--params-file', path)
    line = assert_one_line(code, text, f'--params-file {path}')
    assert ('no such file' in line) == (case == 'missing'), line
    if case != 'missing':
        assert 'not a ROS 2 parameters file' in line, line


@pytest.mark.parametrize('package,executable', NODES[:2])
def test_empty_parameter_value_exits_2_naming_it(package, executable):
    code, text = run('ros2', 'run', package, executable, '--ros-args', '-p', 'object_mass:=')
    line = assert_one_line(code, text, "'object_mass'")
    assert 'empty value' in line, line


def test_unparsable_ros_args_rule_exits_2():
    code, text = run('ros2', 'run', 'capacity_ros', 'capacity_node', '--ros-args', '-r', 'nonsense')
    assert_one_line(code, text, 'nonsense')


@pytest.mark.parametrize('case,expect', [('none.yaml', 'no such file'), ('malformed_scenario.yaml', 'malformed YAML'),
                                         ('unknown_pose.yaml', "'b' is not in poses"),
                                         ('unreachable.yaml', 'unreachable')])
def test_capacity_check_on_a_bad_scenario_exits_2_naming_it(files, case, expect):
    code, text = run('ros2', 'run', 'capacity_bringup', 'capacity_check', files / case)
    line = assert_one_line(code, text, files / case, expect)
    assert line.startswith('capacity_check: error:'), line


def test_capacity_check_on_a_bad_sim_config_exits_2_naming_it(files):
    code, text = run('ros2', 'run', 'capacity_bringup', 'capacity_check', '--config', files / 'malformed_scenario.yaml')
    assert_one_line(code, text, files / 'malformed_scenario.yaml', 'malformed YAML')


def test_replay_of_a_missing_bag_exits_2_naming_it(files):
    code, text = run('ros2', 'run', 'capacity_bringup', 'replay', files / 'no_bag')
    assert_one_line(code, text, files / 'no_bag')


@pytest.mark.parametrize('case,expect', [('malformed_scenario.yaml', 'malformed YAML'),
                                         ('unknown_pose.yaml', "'b' is not in poses"),
                                         ('unreachable.yaml', 'unreachable at pose a')])
def test_experiment_checks_the_scenario_before_any_node_starts(files, tmp_path, case, expect):
    code, text = run('ros2', 'run', 'capacity_bringup', 'run_experiment', '--scenario', files / case,
                     '--out', tmp_path / 'o')
    line = assert_one_line(code, text, files / case, expect)
    assert not (tmp_path / 'o').exists(), 'nothing is started or written'
    if case == 'unreachable.yaml':
        assert 'no strategy' in line, line


def test_experiment_refuses_a_mass_the_pair_cannot_lift(tmp_path):
    code, text = run('ros2', 'run', 'capacity_bringup', 'run_experiment', '--mass', '40', '--strategy', 'adaptive',
                     '--out', tmp_path / 'o')
    assert code == 2 and 'Traceback' not in text, text
    assert 'the pair can lift at most 16.' in text and 'kg at pose pose1' in text and '0.41 G' in text, text
    assert '--force' in text and not (tmp_path / 'o').exists(), text


def test_experiment_help_explains_duration_0_and_negative():
    code, text = run('ros2', 'run', 'capacity_bringup', 'run_experiment', '--help')
    flat = ' '.join(text.split())
    assert code == 0 and 'until Ctrl-C' in flat and '< 0 such as -1' in flat and '--force' in flat, text


@pytest.mark.parametrize('value', ['-0.001', '0.03', '0.0015', 'nan'])
def test_experiment_refuses_a_chain_latency_the_lockstep_cannot_run(tmp_path, value):
    code, text = run('ros2', 'run', 'capacity_bringup', 'run_experiment', '--chain-latency', value,
                     '--out', tmp_path / 'o')
    assert code == 2 and 'Traceback' not in text, text
    assert '--chain-latency must be a multiple of 0.001 s within [0, 0.025]' in text, text
    assert not (tmp_path / 'o').exists(), text

"""Start-up parameter validation of every node: a bad value exits non-zero at once, naming the
parameter. Adds to test/ros (unknown robot, missing frame, tau_min > tau_max, bad direction,
object_mass 0, bad strategy/shares/arms, an arm without a capacity publisher): non-finite values,
the sim node's parameters, empty lists.

The process contract (exit 2, the one FATAL line naming the parameter, no traceback) is run_node's, the same
for every bad value of a node: it is checked in real processes (four at a time, each with its own deadline)
for PROCESS_CASES, every bad file and description, and one or more values per node; the other CASES are
checked where the node raises them, its constructor in this process (a ParameterError naming the parameter),
without a process start each."""
import signal
import subprocess
import time

import pytest

from capacity_testing import REPO

pytestmark = pytest.mark.slow

CASES = {
    # capacity_node
    'cap_direction_nan': ('capacity_ros', 'capacity_node', ['-p', 'direction:=[.nan,0.0,0.0]'], 'direction'),
    'cap_tau_min_length': ('capacity_ros', 'capacity_node', ['-p', 'tau_min:=[-1.0,-1.0]'], 'tau_min'),
    'cap_tau_max_nan': ('capacity_ros', 'capacity_node',
                        ['-p', 'tau_max:=[87.0,87.0,87.0,87.0,12.0,12.0,.nan]'], 'tau_max'),
    'cap_rate_zero': ('capacity_ros', 'capacity_node', ['-p', 'rate_hz:=0.0'], 'rate_hz'),
    'cap_rate_inf': ('capacity_ros', 'capacity_node', ['-p', 'rate_hz:=.inf'], 'rate_hz'),
    'cap_timeout_zero': ('capacity_ros', 'capacity_node', ['-p', 'joint_state_timeout:=0.0'], 'joint_state_timeout'),
    'cap_urdf_missing': ('capacity_ros', 'capacity_node', ['-p', 'urdf_path:=/nonexistent/robot.urdf',
                                                           '-p', 'tip_frame:=tool0'], 'urdf_path'),
    'cap_nominal_nan': ('capacity_ros', 'capacity_node', ['-p', 'nominal_wrench:=[.nan,0.0,0.0]'], 'nominal_wrench'),
    'cap_rate_negative': ('capacity_ros', 'capacity_node', ['-p', 'rate_hz:=-5.0'], 'rate_hz'),
    'cap_rate_negative_int': ('capacity_ros', 'capacity_node', ['-p', 'rate_hz:=-5'], 'rate_hz'),
    'cap_rate_nan': ('capacity_ros', 'capacity_node', ['-p', 'rate_hz:=.nan'], 'rate_hz'),
    'cap_rate_string': ('capacity_ros', 'capacity_node', ['-p', 'rate_hz:=fast'], 'rate_hz'),
    'cap_timeout_nan': ('capacity_ros', 'capacity_node', ['-p', 'joint_state_timeout:=.nan'], 'joint_state_timeout'),
    'cap_trigger_bad': ('capacity_ros', 'capacity_node', ['-p', 'trigger:=sometimes'], 'trigger'),
    'cap_sensor_std_negative': ('capacity_ros', 'capacity_node', ['-p', 'torque_sensor_std:=-0.5'],
                                'torque_sensor_std'),
    # load_sharing_node
    'ls_mass_negative': ('capacity_ros', 'load_sharing_node', ['-p', 'object_mass:=-12.0'], 'object_mass'),
    'ls_mass_inf': ('capacity_ros', 'load_sharing_node', ['-p', 'object_mass:=.inf'], 'object_mass'),
    'ls_mass_nan': ('capacity_ros', 'load_sharing_node', ['-p', 'object_mass:=.nan'], 'object_mass'),
    'ls_gravity_zero': ('capacity_ros', 'load_sharing_node', ['-p', 'gravity:=0.0'], 'gravity'),
    'ls_timeout_zero': ('capacity_ros', 'load_sharing_node', ['-p', 'capacity_timeout:=0.0'], 'capacity_timeout'),
    'ls_margin_one': ('capacity_ros', 'load_sharing_node', ['-p', 'safety_margin:=1.0'], 'safety_margin'),
    'ls_rate_negative': ('capacity_ros', 'load_sharing_node', ['-p', 'max_share_rate:=-1.0'], 'max_share_rate'),
    'ls_rate_nan': ('capacity_ros', 'load_sharing_node', ['-p', 'max_share_rate:=.nan'], 'max_share_rate'),
    'ls_gravity_nan': ('capacity_ros', 'load_sharing_node', ['-p', 'gravity:=.nan'], 'gravity'),
    'ls_margin_nan': ('capacity_ros', 'load_sharing_node', ['-p', 'safety_margin:=.nan'], 'safety_margin'),
    'ls_margin_negative': ('capacity_ros', 'load_sharing_node', ['-p', 'safety_margin:=-0.1'], 'safety_margin'),
    'ls_timeout_inf': ('capacity_ros', 'load_sharing_node', ['-p', 'capacity_timeout:=.inf'], 'capacity_timeout'),
    'ls_bound_nan': ('capacity_ros', 'load_sharing_node', ['-p', 'hand_moment_max:=.nan'], 'hand_moment_max'),
    'ls_bound_negative': ('capacity_ros', 'load_sharing_node', ['-p', 'internal_force_max:=-1.0'],
                          'internal_force_max'),
    'ls_shares_strings': ('capacity_ros', 'load_sharing_node', ['-p', "constant_shares:=['a','b']"], 'constant_shares'),
    'ls_arms_empty': ('capacity_ros', 'load_sharing_node', ['-p', 'arms:=[]'], 'arms'),
    'ls_mass_source_bad': ('capacity_ros', 'load_sharing_node', ['-p', 'mass_source:=guess'], 'mass_source'),
    'ls_estimate_duration_nan': ('capacity_ros', 'load_sharing_node', ['-p', 'mass_estimate_duration:=.nan'],
                                 'mass_estimate_duration'),
    'ls_arms_one_unpublished': ('capacity_ros', 'load_sharing_node',
                                ['-p', "arms:=['left_arm','right_arm','third_arm']",
                                 '-p', 'arm_discovery_timeout:=2.0'],
                                'arms'),
    # dual_panda_sim
    'sim_mass_negative': ('dual_arm_sim', 'dual_panda_sim', ['-p', 'object_mass:=-1.0'], 'object_mass'),
    'sim_mass_nan': ('dual_arm_sim', 'dual_panda_sim', ['-p', 'object_mass:=.nan'], 'object_mass'),
    'sim_rtf_negative': ('dual_arm_sim', 'dual_panda_sim', ['-p', 'real_time_factor:=-1.0'], 'real_time_factor'),
    'sim_js_rate': ('dual_arm_sim', 'dual_panda_sim', ['-p', 'joint_state_rate:=3.0'], 'joint_state_rate'),
    'sim_telemetry_zero': ('dual_arm_sim', 'dual_panda_sim', ['-p', 'telemetry_rate:=0.0'], 'telemetry_rate'),
    'sim_telemetry_chunk': ('dual_arm_sim', 'dual_panda_sim', ['-p', 'lockstep:=true', '-p', 'telemetry_rate:=500.0',
                                                               '-p', 'lockstep_period:=0.025'], 'telemetry_rate'),
    'sim_period': ('dual_arm_sim', 'dual_panda_sim', ['-p', 'lockstep_period:=0.0005'], 'lockstep_period'),
    'sim_latency_over_period': ('dual_arm_sim', 'dual_panda_sim', ['-p', 'lockstep_latency:=0.03'], 'lockstep_latency'),
    'sim_latency_not_ms': ('dual_arm_sim', 'dual_panda_sim', ['-p', 'lockstep_latency:=0.0015'], 'lockstep_latency'),
    'sim_lockstep_timeout': ('dual_arm_sim', 'dual_panda_sim', ['-p', 'lockstep_timeout:=0.0'], 'lockstep_timeout'),
    'sim_scenario_missing': ('dual_arm_sim', 'dual_panda_sim', ['-p', 'scenario:=/nonexistent/s.yaml'], 'scenario'),
    'sim_start_hold_negative': ('dual_arm_sim', 'dual_panda_sim', ['-p', 'start_hold:=-0.5'], 'start_hold'),
    'sim_plant_mismatch_bad': ('dual_arm_sim', 'dual_panda_sim', ['-p', 'plant_mismatch:=sometimes'], 'plant_mismatch'),
    'sim_config_missing': ('dual_arm_sim', 'dual_panda_sim', ['-p', 'sim_config:=/nonexistent/sim.yaml'], 'sim_config'),
}
# Files that exist but cannot be run: exit non-zero (checked), but as a traceback of a
# ScenarioError / ValueError that does not name the parameter (dual_panda_sim.py, not ours).
BAD_FILES = {
    'sim_scenario_malformed': 'name: bad\nposes: {a: {position: [0.4, 0.0]}}\nwaypoints: [{t: 0.0, pose: a}]\n',
    'sim_scenario_unreachable': 'name: far\nduration: 1.0\nposes: {a: {position: [1.5, 0.0, 0.3]}}\n'
                                'waypoints: [{t: 0.0, pose: a}]\n',
}


# Honest-physics inputs that cannot be run: (sim.yaml edit, object.yaml edit) -> the node and parameter named.
SIM_YAML = (REPO / 'config' / 'sim.yaml').read_text()
OBJECT_YAML = (REPO / 'config' / 'object.yaml').read_text()
BAD_CONFIGS = {
    'sim_friction_negative': (('friction_viscous: [0.1,', 'friction_viscous: [-0.1,'), None, 'sim_config'),
    'sim_delay_not_multiple': (('actuation_delay: 0.001', 'actuation_delay: 0.0015'), None, 'sim_config'),
    'sim_grasp_outside': (None, ('position: [0.0, 0.15, 0.06]', 'position: [0.0, 0.45, 0.06]'), 'sim_config'),
    'sim_grip_force_max_above_the_hand': (None, ('grip_force_max: 140.0', 'grip_force_max: 1000.0'), 'sim_config'),
    'ls_grasp_outside': (None, ('position: [0.0, 0.15, 0.06]', 'position: [0.0, 0.45, 0.06]'), 'object_description'),
    'ls_grasp_missing_arm': (None, ('right_arm:', 'third_arm:'), 'object_description'),
    'ls_description_missing': (None, None, 'object_description'),
}


def _bad_config_case(tmp, name):
    sim_edit, obj_edit, parameter = BAD_CONFIGS[name]
    obj = tmp / f'{name}_object.yaml'
    if name != 'ls_description_missing':
        obj.write_text(OBJECT_YAML.replace(*obj_edit) if obj_edit else OBJECT_YAML)
    if parameter == 'object_description':
        return ('capacity_ros', 'load_sharing_node', ['-p', f'object_description:={obj}'], parameter)
    sim = tmp / f'{name}_sim.yaml'
    text = SIM_YAML.replace('object: object.yaml', f'object: {obj}')
    sim.write_text(text.replace(*sim_edit) if sim_edit else text)
    return ('dual_arm_sim', 'dual_panda_sim', ['-p', f'sim_config:={sim}'], parameter)


# Run as processes: per node at least one value of each kind (range, NaN, list, choice, file), and what is found
# only after start-up (ls_arms_one_unpublished: after the discovery deadline, in the spin).
PROCESS_CASES = ('cap_direction_nan', 'cap_rate_string', 'cap_urdf_missing', 'ls_mass_nan', 'ls_arms_empty',
                 'ls_shares_strings', 'ls_arms_one_unpublished', 'sim_mass_nan', 'sim_telemetry_chunk',
                 'sim_scenario_missing', 'sim_config_missing')
IN_PROCESS_CASES = tuple(sorted(set(CASES) - set(PROCESS_CASES)))


@pytest.fixture(scope='module')
def results(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('params')
    cases = {name: CASES[name] for name in PROCESS_CASES}
    for name, text in BAD_FILES.items():
        path = tmp / f'{name}.yaml'
        path.write_text(text)
        cases[name] = ('dual_arm_sim', 'dual_panda_sim', ['-p', f'scenario:={path}'],
                       'scenario')
    for name in BAD_CONFIGS:
        cases[name] = _bad_config_case(tmp, name)
    return _run_all(cases, tmp)


# At most this many start at once: ~60 nodes started together on 2 cores (beside another shard) can leave one
# in rclpy's Node() for over 90 s (seen once: exit -6 at a 90 s overall deadline).
CONCURRENT = 4
DEADLINE = 120.0  # s, per process from its own start (a few s each when the machine is not overloaded)


def _executable(pkg, exe):
    """What `ros2 run pkg exe` execs (the test is about the node's validation, not the CLI)."""
    path = REPO / 'capacity_ws' / 'install' / pkg / 'lib' / pkg / exe
    assert path.is_file(), f'{path} missing: is the workspace built?'
    return str(path)


def _run_all(cases, tmp):
    pending = list(cases.items())
    running = {}   # name -> (proc, log file, started)
    out = {}
    while pending or running:
        while pending and len(running) < CONCURRENT:
            name, (pkg, exe, args, _) = pending.pop(0)
            log = open(tmp / f'{name}.log', 'w+')
            proc = subprocess.Popen([_executable(pkg, exe), '--ros-args', *args], stdout=log,
                                    stderr=subprocess.STDOUT, text=True, cwd=REPO)
            running[name] = (proc, log, time.monotonic())
        time.sleep(0.05)
        for name, (proc, log, started) in list(running.items()):
            if proc.poll() is None and time.monotonic() - started < DEADLINE:
                continue
            if proc.poll() is None:
                # Hung: SIGABRT first, so the node's faulthandler writes where it hangs into its output.
                proc.send_signal(signal.SIGABRT)
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            log.seek(0)
            out[name] = (proc.returncode, log.read())
            log.close()
            del running[name]
    return out


@pytest.mark.parametrize('case', sorted(PROCESS_CASES))
def test_bad_parameter_exits_2_naming_it(results, case):
    code, text = results[case]
    parameter = CASES[case][3]
    assert code == 2, f'{case}: exit {code}\n{text[-2000:]}'
    assert f"'{parameter}'" in text, text[-2000:]
    assert 'Traceback' not in text, text[-2000:]


def _node_class(pkg, exe):
    if exe == 'capacity_node':
        from capacity_ros.capacity_node import CapacityNode
        return CapacityNode
    if exe == 'load_sharing_node':
        from capacity_ros.load_sharing_node import LoadSharingNode
        return LoadSharingNode
    assert (pkg, exe) == ('dual_arm_sim', 'dual_panda_sim'), (pkg, exe)
    from dual_arm_sim.dual_panda_sim import DualPandaSim
    return DualPandaSim


@pytest.mark.parametrize('case', IN_PROCESS_CASES)
def test_bad_parameter_is_refused_at_construction_naming_it(case):
    """What run_node turns into exit 2 and its one line (checked in processes above): the node's constructor,
    given the value on its command line, raises a ParameterError naming the parameter."""
    import rclpy

    from node_runtime.params import ParameterError
    from node_runtime.runtime import _destroy_half_built

    pkg, exe, args, parameter = CASES[case]
    context = rclpy.Context()
    rclpy.init(args=[exe, '--ros-args', *args], context=context)
    try:
        with pytest.raises(ParameterError) as err:
            node = _node_class(pkg, exe)(context=context)
            node.destroy_node()
        _destroy_half_built(err.value)
        assert f"'{parameter}'" in str(err.value), str(err.value)
    finally:
        context.try_shutdown()
        context.destroy()


@pytest.mark.parametrize('case', sorted(BAD_CONFIGS))
def test_unusable_hardware_or_object_description_exits_2_naming_it(results, case):
    code, text = results[case]
    assert code == 2, f'{case}: exit {code}\n{text[-2000:]}'
    assert f"'{BAD_CONFIGS[case][2]}'" in text and 'Traceback' not in text, text[-2000:]
    words = {'sim_friction_negative': 'friction_viscous', 'sim_delay_not_multiple': 'actuation_delay',
             'sim_grasp_outside': 'does not stand on the object',
             'sim_grip_force_max_above_the_hand': "grip_force_max 1000.0 N is above the Franka Hand's",
             'ls_grasp_outside': 'does not stand on the object',
             'ls_grasp_missing_arm': 'right_arm', 'ls_description_missing': 'No such file'}[case]
    assert words in text, text[-2000:]


@pytest.mark.parametrize('case', sorted(BAD_FILES))
def test_unusable_scenario_file_exits_nonzero(results, case):
    code, text = results[case]
    assert code not in (0, None), text[-2000:]


@pytest.mark.parametrize('case', sorted(BAD_FILES))
def test_unusable_scenario_file_names_the_parameter(results, case):
    code, text = results[case]
    assert code == 2 and "'scenario'" in text and 'Traceback' not in text, text[-2000:]


def _wait_for_lines(proc, texts, timeout=60.0):
    """Read the process's output until a line with each of ``texts`` has appeared; returns them."""
    import os
    import select
    import time

    deadline = time.monotonic() + timeout
    data, found = b'', {}
    fd = proc.stdout.fileno()
    while len(found) < len(texts) and time.monotonic() < deadline:
        if select.select([fd], [], [], 0.5)[0]:
            chunk = os.read(fd, 65536)
            if not chunk:
                break                                     # the process closed its output
            data += chunk
        for line in data.decode(errors='replace').split('\n')[:-1]:       # complete lines only
            found.update({t: line for t in texts if t in line and t not in found})
    assert len(found) == len(texts), f'no line with {set(texts) - set(found)} (exit {proc.poll()}):\n' + \
        data.decode(errors='replace')[-3000:]
    return found


@pytest.mark.parametrize('executable', ['capacity_node', 'load_sharing_node'])
def test_unknown_parameters_are_named_in_a_warning(tmp_path, executable):
    """Misspelt names in a params file or on -p get a warning naming them; known ones none (and an
    integer for a double parameter is taken as a double)."""
    import signal

    node = '/left_arm/capacity_node' if executable == 'capacity_node' else '/load_sharing_node'
    known = 'rate_hz: 40' if executable == 'capacity_node' else 'object_mass: 8'
    params = tmp_path / 'params.yaml'
    params.write_text(f'{node}:\n  ros__parameters:\n    {known}\n    rate_hzz: 40.0\n    use_sim_time: false\n')
    # and the load-sharing node's former grasp_margin (now the object description's) is said where it went
    args = ['-r', '__ns:=/left_arm'] if executable == 'capacity_node' else ['-p', 'arm_discovery_timeout:=0.0',
                                                                             '-p', 'grasp_margin:=0.3']
    proc = subprocess.Popen(['ros2', 'run', 'capacity_ros', executable, '--ros-args', *args,
                             '--params-file', str(params), '-p', 'no_such_parameter:=1'],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=REPO, start_new_session=True)
    try:
        # the warning, and it runs (its first tick / watchdog says what it waits for)
        spinning = 'no joint state received yet' if executable == 'capacity_node' else 'no split yet'
        moved = [] if executable == 'capacity_node' else ["'grasp_margin' is no longer a parameter"]
        found = _wait_for_lines(proc, ['unknown parameters', spinning, *moved])
        line = found['unknown parameters']
        names = 'no_such_parameter, rate_hzz' if executable == 'capacity_node' else \
            'grasp_margin, no_such_parameter, rate_hzz'
        assert 'WARN' in line and line.rstrip().endswith(names), line
        for text in moved:
            assert 'WARN' in found[text] and 'grasp.<type>.margin' in found[text], found[text]
        assert not any('Traceback' in v or 'use_sim_time' in v for v in found.values()), found
    finally:
        import os

        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
        proc.communicate(timeout=20)     # (its exit on Ctrl-C is test_ctrl_c's subject)


def test_capacity_node_parameters_are_read_only_at_run_time(ros, processes):
    """`ros2 param set capacity_node rate_hz -5` must not succeed and be ignored: every parameter of
    the capacity node is read-only (the node reads them once), and the descriptors carry the ranges."""
    from rcl_interfaces.srv import DescribeParameters, SetParameters
    from rclpy.parameter import Parameter

    from rosutil import start_capacity_node

    start_capacity_node(processes, 'left_arm')
    client = ros.node.create_client(SetParameters, '/left_arm/capacity_node/set_parameters')
    assert client.wait_for_service(timeout_sec=30.0), processes.dump()
    future = client.call_async(SetParameters.Request(parameters=[
        Parameter('rate_hz', value=-5.0).to_parameter_msg(), Parameter('rate_hz', value=80.0).to_parameter_msg(),
        Parameter('direction', value=[1.0, 0.0, 0.0]).to_parameter_msg()]))
    assert ros.spin_until(future.done, 10.0)
    results = future.result().results
    assert [r.successful for r in results] == [False, False, False]
    assert all('read-only' in r.reason for r in results), [r.reason for r in results]
    describe = ros.node.create_client(DescribeParameters, '/left_arm/capacity_node/describe_parameters')
    assert describe.wait_for_service(timeout_sec=10.0)
    future = describe.call_async(DescribeParameters.Request(names=['rate_hz', 'trigger']))
    assert ros.spin_until(future.done, 10.0)
    rate, trigger = future.result().descriptors
    assert rate.read_only and [(r.from_value, r.to_value) for r in rate.floating_point_range] == [(0.1, 10000.0)]
    assert trigger.read_only and trigger.additional_constraints == 'one of: timer, joint_state, stamp_grid'


@pytest.mark.parametrize('package, executable, service, args, name, value', [
    ('capacity_ros', 'polytope_markers', '/left_arm/polytope_markers',
     ['-r', '__ns:=/left_arm', '--params-file', str(REPO / 'config' / 'polytope_markers.yaml')], 'scale', 0.01),
    ('capacity_bringup', 'bag_recorder', '/bag_recorder', ['-p', 'output:={tmp}/bag'], 'record_markers', False),
])
def test_parameters_read_once_are_read_only(ros, processes, tmp_path, package, executable, service, args, name, value):
    """Nodes that read their parameters once refuse `ros2 param set` (read-only) instead of accepting a
    value they ignore, and name a misspelt parameter at start-up."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    proc = processes.ros2_run(package, executable, *[a.replace('{tmp}', str(tmp_path)) for a in args],
                              '-p', 'sacle:=0.5')
    client = ros.node.create_client(SetParameters, f'{service}/set_parameters')
    assert client.wait_for_service(timeout_sec=30.0), processes.dump()
    future = client.call_async(SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()]))
    assert ros.spin_until(future.done, 10.0)
    (result,) = future.result().results
    assert not result.successful and 'read-only' in result.reason, result.reason
    assert ros.spin_until(lambda: 'unknown parameters ignored' in processes.output(proc), 10.0), processes.dump()
    assert 'sacle' in processes.output(proc)

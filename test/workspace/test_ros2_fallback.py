"""The fallback `ros2` CLI (launch_scripts/ros2_fallback): param, topic pub/info, interface show, bag
info/play, verb errors and Ctrl-C, each against real processes and a test-owned rclpy node.

What a verb prints and returns is mostly checked on calls run one after another in one interpreter (ros2_batch:
the script's main() per call, its output captured at the file descriptors); `ros2 run`, the list verbs' discovery
of a fresh node, `param list` of every node, the verb check's exit status, pub / echo / hz / bag play and Ctrl-C
on real `ros2` processes.

Every wait is for an observable condition (a service, a message, a line of output, an exit) before
a deadline. Discovery stays on loopback, in this session's own domain (see capacity_testing).
"""
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
import yaml

from capacity_testing import REPO, Processes, RosProbe

# Network rule and isolation, for this process (the probes) and every command it starts.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
assert os.environ.get('ROS_DOMAIN_ID'), 'capacity_testing picks a domain id of its own per session'

FALLBACK = REPO / 'launch_scripts' / 'ros2_fallback' / 'ros2'
UNIQUE = f'fallback_{os.getpid()}'
PARAM_NODE = f'/{UNIQUE}_load_sharing'


def ros2(*args, timeout=60):
    """Run the fallback CLI (not whatever `ros2` is on PATH) and return the CompletedProcess."""
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    return subprocess.run([str(FALLBACK), *map(str, args)], capture_output=True, text=True, timeout=timeout,
                          cwd=REPO, env=env)


def ros2_concurrently(*calls, timeout=60):
    """Run fallback CLI calls (each a tuple of arguments) at the same time, for calls that do not depend
    on each other (their start-ups and discovery waits overlap); their CompletedProcess, in order."""
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    procs = [subprocess.Popen([str(FALLBACK), *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, cwd=REPO, env=env) for args in calls]
    results = []
    try:
        for proc in procs:
            stdout, stderr = proc.communicate(timeout=timeout)
            results.append(subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr))
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return results


#: Runs fallback CLI calls one after another in this one interpreter: the script's main() with each call's
#: arguments, stdout and stderr captured at the file descriptors (what the C libraries write too), the exit status
#: main's return (or SystemExit's, as the interpreter gives it; a traceback: 1). Prints the results as JSON.
_BATCH_RUNNER = r"""
import json, os, runpy, sys, tempfile, traceback
cli = runpy.run_path(sys.argv[1], run_name='ros2_fallback_batch')
results = []
for argv in json.loads(sys.argv[2]):
    sys.stdout.flush()
    sys.stderr.flush()
    saved = (os.dup(1), os.dup(2))
    with tempfile.TemporaryFile('w+') as out, tempfile.TemporaryFile('w+') as err:
        os.dup2(out.fileno(), 1)
        os.dup2(err.fileno(), 2)
        try:
            code = cli['main'](argv)
        except SystemExit as exc:
            if not isinstance(exc.code, (int, type(None))):
                print(exc.code, file=sys.stderr)
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        except BaseException:
            traceback.print_exc()
            code = 1
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
        out.seek(0)
        err.seek(0)
        results.append({'argv': argv, 'code': code, 'stdout': out.read(), 'stderr': err.read()})
print(json.dumps(results))
"""


def ros2_batch(*calls, timeout=120):
    """Run fallback CLI calls (each a tuple of arguments) one after another in one interpreter, each as
    `ros2 <args>` would (the script's main(), its output and exit status captured per call); their
    CompletedProcess, in order. For what a verb prints and returns: each `ros2` process costs an interpreter
    start, the re-exec for the ROS libraries and rclpy's import (about 0.4 CPU s of the 0.5 of a `param get`).
    A command's start-up and signals (`run`, Ctrl-C, the verb check's exit status) are tested on real `ros2`
    processes (ros2(), ros2_concurrently(), processes.start)."""
    import json

    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    argvs = [[str(a) for a in call] for call in calls]
    batch = subprocess.run([sys.executable, '-c', _BATCH_RUNNER, str(FALLBACK), json.dumps(argvs)],
                           capture_output=True, text=True, timeout=timeout, cwd=REPO, env=env)
    assert batch.returncode == 0, batch.stdout + batch.stderr
    results = json.loads(batch.stdout.splitlines()[-1])
    assert [r['argv'] for r in results] == argvs, batch.stdout
    return [subprocess.CompletedProcess(['ros2', *r['argv']], r['code'], r['stdout'], r['stderr']) for r in results]


def assert_one_line_error(result, text, code=None):
    assert result.returncode != 0, result.stdout + result.stderr
    if code is not None:
        assert result.returncode == code, result.stderr
    assert 'Traceback' not in result.stderr, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and text in lines[0], result.stderr


# ------------------------------------------------------------------------------------- param
@pytest.fixture(scope='module')
def param_node():
    """A real load_sharing_node (renamed, so it is ours alone), up once its parameter services answer."""
    from rcl_interfaces.srv import ListParameters

    tmpdir = tempfile.mkdtemp(prefix='ros2-fallback-test-')
    procs = Processes(tmpdir)
    node = procs.start(FALLBACK, 'run', 'capacity_ros', 'load_sharing_node', '--ros-args',
                       '-p', 'arm_discovery_timeout:=0.0', '-r', f'__node:={PARAM_NODE[1:]}', name='load_sharing_node')
    probe = RosProbe(f'{UNIQUE}_param_probe')
    try:
        client = probe.node.create_client(ListParameters, f'{PARAM_NODE}/list_parameters')
        assert client.wait_for_service(timeout_sec=30.0), procs.dump()
        yield PARAM_NODE
    finally:
        probe.close()
        codes = procs.stop_all()
        output = procs.dump()
        shutil.rmtree(tmpdir, ignore_errors=True)
    assert codes['load_sharing_node'] in (0, -signal.SIGINT), output
    assert node.returncode is not None


def test_param_list_get_describe_on_a_real_node(param_node):
    # read-only calls, independent of each other: in one interpreter (ros2_batch)
    listed, mass, strategy, arms, hidden, described = ros2_batch(
        ('param', 'list', param_node), ('param', 'get', param_node, 'object_mass'),
        ('param', 'get', param_node, 'strategy'), ('param', 'get', param_node, 'arms'),
        ('param', 'get', param_node.lstrip('/'), 'object_mass', '--hide-type'),
        ('param', 'describe', param_node, 'object_mass'))
    assert listed.returncode == 0, listed.stderr
    names = [line.strip() for line in listed.stdout.splitlines()]
    for name in ('arms', 'object_mass', 'strategy', 'safety_margin', 'use_sim_time'):
        assert name in names, listed.stdout
    assert all(line.startswith('  ') for line in listed.stdout.splitlines())   # the real tool's indent
    assert names == sorted(names)

    assert mass.stdout == 'Double value is: 12.0\n'
    assert strategy.stdout == 'String value is: adaptive\n'
    assert arms.stdout == "String values are: ['left_arm', 'right_arm']\n"
    assert hidden.stdout == '12.0\n'

    assert described.returncode == 0, described.stderr
    assert described.stdout.splitlines() == [
        'Parameter name: object_mass', '  Type: double', '  Description: kg, mass of the carried object',
        '  Constraints:', '    Min value: 0.001', '    Max value: 1000.0']

    # alone: with the calls above gone, every node listed is one that stays to answer
    every_node = ros2('param', 'list')   # no node: every node, each under its name
    assert f'{param_node}:' in every_node.stdout.splitlines(), every_node.stdout


def test_param_set_then_get_reads_it_back(param_node):
    # the calls in this order, in one interpreter (ros2_batch)
    (result, margin, unset, set_shares, shares, wrong_type, read_only, unknown) = ros2_batch(
        ('param', 'set', param_node, 'safety_margin', '0.25'), ('param', 'get', param_node, 'safety_margin'),
        ('param', 'get', param_node, 'constant_shares'), ('param', 'set', param_node, 'constant_shares', '[0.3, 0.7]'),
        ('param', 'get', param_node, 'constant_shares'), ('param', 'set', param_node, 'object_mass', 'heavy'),
        ('param', 'set', param_node, 'arms', '5'), ('param', 'set', param_node, 'no_such_param', '1'))
    assert result.returncode == 0 and result.stdout == 'Set parameter successful\n', result.stdout + result.stderr
    assert margin.stdout == 'Double value is: 0.25\n'

    # an unset, dynamically typed parameter takes a YAML list of floats as a double array
    assert unset.stdout == 'Parameter not set.\n'
    assert set_shares.returncode == 0, set_shares.stderr
    assert shares.stdout == 'Double values are: [0.3, 0.7]\n'

    # the node rejects the wrong type and read-only parameters: the reason, on one line, non-zero
    assert_one_line_error(wrong_type, 'Setting parameter failed: Wrong parameter type')
    assert_one_line_error(read_only, 'Setting parameter failed: Trying to set a read-only parameter: arms')
    assert_one_line_error(unknown, f"Setting parameter failed: node {param_node} has no parameter 'no_such_param'")


def test_param_bad_input_fails_clearly(param_node):
    no_node, no_param, no_description = ros2_batch(
        ('param', 'get', f'/{UNIQUE}_no_such_node', 'x'), ('param', 'get', param_node, 'no_such_param'),
        ('param', 'describe', param_node, 'no_such_param'))
    assert_one_line_error(no_node, 'Node not found')
    assert_one_line_error(no_param, "no parameter 'no_such_param'")
    assert_one_line_error(no_description, "no parameter 'no_such_param'")


# ------------------------------------------------------------------------------------- topic
def test_topic_pub_once_reaches_a_subscriber(ros, processes):
    from geometry_msgs.msg import WrenchStamped

    topic = f'/{UNIQUE}/force_setpoint'
    received = ros.collect(WrenchStamped, topic)
    pub = processes.start(FALLBACK, 'topic', 'pub', '--once', topic, 'geometry_msgs/msg/WrenchStamped',
                          '{header: {frame_id: left_panda_link0, stamp: {sec: 3}}, wrench: {force: {x: 1.5, z: -2}}}',
                          name='pub')
    assert ros.spin_until(lambda: received and pub.poll() is not None, 30.0), processes.output(pub)
    assert pub.returncode == 0, processes.output(pub)
    assert len(received) == 1
    msg = received[0]
    assert msg.header.frame_id == 'left_panda_link0' and msg.header.stamp.sec == 3
    assert (msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z) == (1.5, 0.0, -2.0)
    out = processes.output(pub)
    assert 'publishing #1: geometry_msgs.msg.WrenchStamped(' in out and 'Traceback' not in out


BAD_PUB = [
    (['geometry_msgs/msg/WrenchStamped', '{wrench: {force: {w: 1.0}}}'],
     "Failed to populate field 'wrench.force.w': geometry_msgs/msg/Vector3 has no field 'w' (fields: x, y, z)"),
    (['geometry_msgs/msg/WrenchStamped', '{wrench: {force: {x: heavy}}}'],
     "Failed to populate field 'wrench.force.x': expected a number"),
    (['std_msgs/msg/String', '{data: [unclosed'], 'The passed value is not valid YAML'),
    (['std_msgs/msg/String', '[1, 2]'], 'The passed value needs to be a dictionary in YAML format'),
    (['no_such_msgs/msg/Nothing', '{}'], "The passed message type 'no_such_msgs/msg/Nothing' is invalid"),
]


@pytest.fixture(scope='module')
def bad_pub_results():
    """{message arguments: CompletedProcess} of `topic pub --once` on each BAD_PUB case, in one ros2_batch."""
    calls = [('topic', 'pub', '--once', f'/{UNIQUE}/bad', *args) for args, _ in BAD_PUB]
    return {tuple(args): result for (args, _), result in zip(BAD_PUB, ros2_batch(*calls))}


@pytest.mark.parametrize('args, text', BAD_PUB)
def test_topic_pub_bad_input_fails_clearly(bad_pub_results, args, text):
    assert_one_line_error(bad_pub_results[tuple(args)], text)


def test_topic_info_counts_and_endpoints(ros):
    from std_msgs.msg import Float64

    topic = f'/{UNIQUE}/info'
    ros.node.create_publisher(Float64, topic, 10)
    ros.node.create_subscription(Float64, topic, lambda _m: None, 10)
    ros.node.create_subscription(Float64, topic, lambda _m: None, 10)
    info, verbose, nobody = ros2_batch(('topic', 'info', topic), ('topic', 'info', '-v', topic),
                                       ('topic', 'info', f'/{UNIQUE}/nobody'))
    assert info.returncode == 0, info.stderr
    assert info.stdout.splitlines() == ['Type: std_msgs/msg/Float64', 'Publisher count: 1', 'Subscription count: 2']

    assert verbose.returncode == 0, verbose.stderr
    lines = verbose.stdout.splitlines()
    assert lines.count(f'Node name: {ros.node.get_name()}') == 3, verbose.stdout
    assert lines.count('Endpoint type: PUBLISHER') == 1 and lines.count('Endpoint type: SUBSCRIPTION') == 2
    assert '  Reliability: RELIABLE' in lines and '  Durability: VOLATILE' in lines

    assert_one_line_error(nobody, f"Unknown topic '/{UNIQUE}/nobody'")


# --------------------------------------------------------------------------------- interface
def _installed_interface(package, kind, name):
    from ament_index_python.packages import get_package_share_directory

    return (Path(get_package_share_directory(package)) / kind / f'{name}.{kind}').read_text().splitlines()


def test_interface_show_prints_the_file_with_its_comments_and_nested_fields():
    """As the real tool: the interface file as installed (comments carry the units), each field of a
    message type followed by that type's fields one tab deeper, without their comments."""
    result, wrench, all_comments, status, service, missing = ros2_batch(
        ('interface', 'show', 'capacity_msgs/msg/ArmCapacity'),
        ('interface', 'show', 'geometry_msgs/msg/WrenchStamped', '--no-comments'),
        ('interface', 'show', 'geometry_msgs/msg/PoseStamped', '--all-comments'),
        ('interface', 'show', 'diagnostic_msgs/msg/DiagnosticStatus'),
        ('interface', 'show', 'rcl_interfaces/srv/GetParameters', '--no-comments'),
        ('interface', 'show', 'geometry_msgs/msg/NoSuchThing'))
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert [line for line in lines if not line.startswith('\t')] == _installed_interface(
        'capacity_msgs', 'msg', 'ArmCapacity')
    assert any(line.startswith('float64 max_force') and '# N,' in line for line in lines)
    nested = [line for line in lines if line.startswith('\t')]
    assert nested and not [line for line in nested if '#' in line]

    vector = ['\t\tfloat64 x', '\t\tfloat64 y', '\t\tfloat64 z']
    wrench = wrench.stdout.splitlines()
    assert wrench == ['std_msgs/Header header', '\tbuiltin_interfaces/Time stamp', '\t\tint32 sec',
                      '\t\tuint32 nanosec', '\tstring frame_id', 'Wrench wrench', '\tVector3  force', *vector,
                      '\tVector3  torque', *vector]
    all_comments = all_comments.stdout
    point_comment = next(line for line in _installed_interface('geometry_msgs', 'msg', 'Point') if '#' in line)
    assert '\t\t' + point_comment in all_comments.splitlines()
    # constants, arrays of messages, services
    status = status.stdout.splitlines()
    assert 'byte OK=0' in status and 'KeyValue[] values' in status
    service = service.stdout.splitlines()
    assert service[:2] == ['string[] names', '---'] and service[2] == 'ParameterValue[] values'

    assert_one_line_error(missing, "Could not find the interface 'geometry_msgs/msg/NoSuchThing'")


def test_topic_pub_restamps_now_for_every_message(ros, processes):
    """`header: auto` / `stamp: now` is the time of each message, not of the first (a faked driver)."""
    from sensor_msgs.msg import JointState

    topic = f'/{UNIQUE}/joint_states_stamped'
    received = ros.collect(JointState, topic)
    pub = processes.start(FALLBACK, 'topic', 'pub', '-r', '20', '-t', '6', '-w', '1', topic,
                          'sensor_msgs/msg/JointState', '{header: auto, name: [j1], position: [0.5]}', name='pub')
    assert ros.spin_until(lambda: len(received) == 6 and pub.poll() is not None, 30.0), processes.output(pub)
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in received]
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert min(gaps) > 0.02 and max(gaps) < 0.5, gaps      # 20 Hz, each stamped when published
    assert [list(m.position) for m in received] == [[0.5]] * 6


def test_topic_echo_no_arr_and_field(ros, processes):
    from sensor_msgs.msg import JointState

    topic = f'/{UNIQUE}/joint_states_echo'
    publisher = ros.node.create_publisher(JointState, topic, 10)
    msg = JointState(name=['a', 'b', 'c'], position=[1.0, 2.0, 3.0])
    msg.header.frame_id = 'base'
    ros.node.create_timer(0.05, lambda: publisher.publish(msg))
    no_arr = processes.start(FALLBACK, 'topic', 'echo', '--once', '--no-arr', topic, name='no_arr')
    field = processes.start(FALLBACK, 'topic', 'echo', '--once', '--field', 'header.frame_id', topic, name='field')
    nested = processes.start(FALLBACK, 'topic', 'echo', '--once', '--field', 'header', topic, name='nested')
    bad = ros2('topic', 'echo', '--once', '--field', 'header.nope', topic, 'sensor_msgs/msg/JointState')
    assert ros.spin_until(lambda: all(p.poll() is not None for p in (no_arr, field, nested)), 30.0), processes.dump()
    assert yaml.safe_load(processes.output(no_arr).split('---')[0]) == {
        'header': {'stamp': {'sec': 0, 'nanosec': 0}, 'frame_id': 'base'},
        'name': '<sequence type: string, length: 3>', 'position': '<sequence type: float64, length: 3>',
        'velocity': '<sequence type: float64, length: 0>', 'effort': '<sequence type: float64, length: 0>'}
    assert processes.output(field) == 'base\n---\n'
    assert yaml.safe_load(processes.output(nested).split('---')[0]) == {
        'stamp': {'sec': 0, 'nanosec': 0}, 'frame_id': 'base'}
    assert_one_line_error(bad, "Invalid field value 'header.nope'")


def test_list_verbs_find_a_node_started_just_before():
    """A node (with a topic and a service) created just before the calls is in every list, twice over with
    fresh nodes: the lists' discovery wait covers a participant that has only just started."""
    from std_msgs.msg import Float64
    from std_srvs.srv import Trigger

    for k in range(2):
        name = f'{UNIQUE}_fresh_{k}'
        probe = RosProbe(name)
        try:
            probe.node.create_publisher(Float64, f'/{name}/value', 10)
            probe.node.create_service(Trigger, f'/{name}/poke', lambda _req, res: res)
            nodes, topics, services = ros2_concurrently(('node', 'list'), ('topic', 'list'), ('service', 'list'))
        finally:
            probe.close()
        assert f'/{name}' in nodes.stdout.splitlines(), nodes.stdout + nodes.stderr
        assert f'/{name}/value' in topics.stdout.splitlines(), topics.stdout + topics.stderr
        assert f'/{name}/poke' in services.stdout.splitlines(), services.stdout + services.stderr


def test_node_info_and_services_of_a_real_node(ros, param_node):
    name = param_node[1:]
    info, no_node, listed, call = ros2_batch(
        ('node', 'info', param_node), ('node', 'info', '/no_such_node', '--spin-time', '0.5'),
        ('service', 'list', '-t'),
        ('service', 'call', f'{param_node}/get_parameters', 'rcl_interfaces/srv/GetParameters', '{names: [strategy]}'))
    assert info.returncode == 0, info.stderr
    lines = info.stdout.splitlines()
    sections = ['  Subscribers:', '  Publishers:', '  Service Servers:', '  Service Clients:', '  Action Servers:',
                '  Action Clients:']
    assert lines[0] == param_node and [line for line in lines if not line.startswith('    ')][1:] == sections
    servers = lines[lines.index('  Service Servers:') + 1:lines.index('  Service Clients:')]
    publishers = lines[lines.index('  Publishers:') + 1:lines.index('  Service Servers:')]
    # the oracle: the graph as the probe's rclpy node sees it (once it knows the node: asked before, rclpy raises)
    def services():
        known = name in ros.node.get_node_names()
        return ros.node.get_service_names_and_types_by_node(name, '/') if known else []

    assert ros.spin_until(services, 10.0)
    expected = sorted(f"    {n}: {', '.join(t)}" for n, t in services())
    assert servers == expected and f'    {param_node}/set_parameters: rcl_interfaces/srv/SetParameters' in servers
    assert '    /load_share: capacity_msgs/msg/LoadShare' in publishers
    assert_one_line_error(no_node, "Unable to find node '/no_such_node'")

    assert f'{param_node}/get_parameters [rcl_interfaces/srv/GetParameters]' in listed.stdout.splitlines()
    assert '_ros2cli_' not in listed.stdout
    assert call.returncode == 0, call.stderr
    assert "requester: making request: rcl_interfaces.srv.GetParameters_Request(names=['strategy'])" in call.stdout
    assert "response:\nrcl_interfaces.srv.GetParameters_Response(values=[rcl_interfaces.msg.ParameterValue(type=4" \
        in call.stdout and "string_value='adaptive'" in call.stdout


def test_param_load_sets_each_parameter_and_reports_it(param_node, tmp_path):
    params = tmp_path / 'params.yaml'
    params.write_text(yaml.safe_dump({'/**': {'ros__parameters': {'safety_margin': 0.05}},
                                      param_node: {'ros__parameters': {'object_mass': 11.5, 'arms': ['x', 'y'],
                                                                       'no_such_parameter': 1}}}, sort_keys=False))
    result, mass, margin, reset, missing = ros2_batch(
        ('param', 'load', param_node, params), ('param', 'get', param_node, 'object_mass'),
        ('param', 'get', param_node, 'safety_margin'), ('param', 'set', param_node, 'object_mass', '12.0'),
        ('param', 'load', param_node, tmp_path / 'missing.yaml'))
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[:2] == ['Set parameter safety_margin successful', 'Set parameter object_mass successful']
    assert (lines[2].startswith('Set parameter arms failed')
            and lines[3].startswith('Set parameter no_such_parameter failed'))
    assert mass.stdout.strip() == 'Double value is: 11.5'
    assert margin.stdout.strip() == 'Double value is: 0.05'
    assert reset.returncode == 0
    assert_one_line_error(missing, 'missing.yaml')


# --------------------------------------------------------------------------------------- bag
def _write_bag(path):
    """5 strings at 1.0-1.4 s and 3 wrenches at 1.0-1.4 s, with the project's bag writer (MCAP, v9)."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from capacity_bringup.bag import BagWriter

    topics = [(f'/{UNIQUE}/chatter', 'std_msgs/msg/String'), (f'/{UNIQUE}/wrench', 'geometry_msgs/msg/WrenchStamped')]
    writer = BagWriter(path, topics)
    for i in range(5):
        writer.write(topics[0][0], 10**9 + i * 10**8, serialize_message(String(data=f'message {i}')))
    for i in range(3):
        writer.write(topics[1][0], 10**9 + i * 2 * 10**8, serialize_message(WrenchStamped()))
    writer.close()
    return topics


def test_bag_info_summarises_a_bag(tmp_path):
    bag = tmp_path / 'bag'
    topics = _write_bag(bag)
    result, missing, not_a_bag = ros2_batch(('bag', 'info', bag), ('bag', 'info', tmp_path / 'missing'),
                                            ('bag', 'info', tmp_path))
    assert result.returncode == 0, result.stderr
    fields = {}
    for line in result.stdout.splitlines():
        if line[:19].strip():
            fields[line[:19].strip().rstrip(':')] = [line[19:]]
        elif fields:
            list(fields.values())[-1].append(line[19:])
    assert fields['Storage id'] == ['mcap']
    assert fields['Files'] == ['bag.mcap']
    assert fields['Messages'] == ['8']
    assert fields['Duration'] == ['0.400000000s']
    assert fields['Start'][0].endswith('(1.000000000)') and fields['End'][0].endswith('(1.400000000)')
    assert fields['Topic information'] == [
        f'Topic: {topics[0][0]} | Type: std_msgs/msg/String | Count: 5 | Serialization Format: cdr',
        f'Topic: {topics[1][0]} | Type: geometry_msgs/msg/WrenchStamped | Count: 3 | Serialization Format: cdr']

    assert_one_line_error(missing, 'does not exist')
    assert_one_line_error(not_a_bag, 'Could not open bag')


def test_bag_play_replays_through_dual_arm_sim_replay(ros, processes, tmp_path):
    from std_msgs.msg import String

    bag = tmp_path / 'bag'
    topics = _write_bag(bag)
    received = ros.collect(String, topics[0][0])
    # -d: wall time before the first message, for the probe's subscription to match the replay's publisher
    play = processes.start(FALLBACK, 'bag', 'play', bag, '-r', '4', '-d', '2.0', name='play')
    assert ros.spin_until(lambda: len(received) == 5 and play.poll() is not None, 40.0), processes.output(play)
    assert play.returncode == 0, processes.output(play)
    assert [m.data for m in received] == [f'message {i}' for i in range(5)]
    assert 'replayed 8 messages' in processes.output(play)


def test_bag_play_loop_starts_again_until_ctrl_c(ros, processes, tmp_path):
    from std_msgs.msg import String

    bag = tmp_path / 'bag'
    topics = _write_bag(bag)
    received = ros.collect(String, topics[0][0])
    play = processes.start(FALLBACK, 'bag', 'play', bag, '--loop', '-r', '8', '-d', '2.0', name='play')
    assert ros.spin_until(lambda: len(received) >= 12 or play.poll() is not None, 40.0), processes.output(play)
    assert play.poll() is None, processes.output(play)
    assert [m.data for m in received[:12]] == [f'message {i % 5}' for i in range(12)]
    assert processes.stop(play) == 0, processes.output(play)


# --------------------------------------------------------------------------- verbs and Ctrl-C
def test_unknown_verb_or_sub_verb_lists_what_exists():
    assert_one_line_error(ros2('frobnicate'),
                          'the verbs are: bag, daemon, interface, lifecycle, node, param, run, service, topic', code=2)
    assert_one_line_error(ros2('topic', 'frobnicate'), 'the sub-verbs are: echo, hz, info, list, pub', code=2)
    assert_one_line_error(ros2('param', 'frobnicate'),
                          'the sub-verbs are: describe, dump, get, list, load, set', code=2)
    assert_one_line_error(ros2('bag'), 'the sub-verbs are: info, play', code=2)
    assert_one_line_error(ros2('node', 'frobnicate'), 'the sub-verbs are: info, list', code=2)
    assert_one_line_error(ros2('service', 'frobnicate'), 'the sub-verbs are: call, list', code=2)


def test_ctrl_c_on_topic_pub_with_rate_exits_cleanly(ros, processes):
    from std_msgs.msg import String

    topic = f'/{UNIQUE}/pub_rate'
    received = ros.collect(String, topic)
    pub = processes.start(FALLBACK, 'topic', 'pub', '-r', '10', topic, 'std_msgs/msg/String', '{data: tick}',
                          name='pub')
    assert ros.spin_until(lambda: len(received) >= 3, 30.0), processes.output(pub)
    assert pub.poll() is None, processes.output(pub)
    assert processes.stop(pub) == 0, processes.output(pub)   # SIGINT to its group, like Ctrl-C
    assert 'Traceback' not in processes.output(pub), processes.output(pub)
    assert received[0].data == 'tick'


@pytest.mark.parametrize('verb, ready', [('echo', 'data: 2.5'), ('hz', 'average rate:')])
def test_ctrl_c_on_topic_echo_and_hz_exits_cleanly(ros, processes, verb, ready):
    from std_msgs.msg import Float64

    topic = f'/{UNIQUE}/{verb}'
    pub = ros.node.create_publisher(Float64, topic, 10)
    ros.node.create_timer(0.05, lambda: pub.publish(Float64(data=2.5)))
    proc = processes.start(FALLBACK, 'topic', verb, topic, name=verb)
    assert ros.spin_until(lambda: ready in processes.output(proc), 30.0), processes.output(proc)
    assert processes.stop(proc) == 0, processes.output(proc)
    assert 'Traceback' not in processes.output(proc), processes.output(proc)
    if verb == 'echo':
        printed = processes.output(proc).split('---')[0]
        assert yaml.safe_load(printed) == {'data': 2.5}


def test_a_hung_graph_teardown_ends_the_cli_with_one_line():
    """A verb whose output is complete must not hang its caller in the graph node's teardown (seen once in CI: a
    finished `lifecycle list` still running after 60 s): a teardown that takes longer than CLOSE_LIMIT_S (0.5 s
    here; 10 s by default) ends the process with the verb's code and one line on stderr. The hang is a
    try_shutdown that sleeps 30 s."""
    import time

    code = ('import sys, time; sys.path.insert(0, sys.argv[1]); import ros2_common as c; c.CLOSE_LIMIT_S = 0.5\n'
            'g = c.Graph("_ros2cli_hang_test"); g.rclpy.try_shutdown = lambda: time.sleep(30); print("done")\n'
            'g.close(0)\n'
            'print("not reached")\n')
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    t0 = time.monotonic()
    result = subprocess.run([sys.executable, '-c', code, str(REPO / 'launch_scripts' / 'ros2_fallback')],
                            capture_output=True, text=True, timeout=60, env=env)
    assert time.monotonic() - t0 < 20.0
    assert result.returncode == 0 and result.stdout == 'done\n', (result.stdout, result.stderr)
    assert [line for line in result.stderr.splitlines() if line] == [
        "ros2: the graph node's teardown hung for 0.5 s; exiting"], result.stderr

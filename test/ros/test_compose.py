"""node_runtime.compose (``ros2 run capacity_bringup compose``): several nodes in one process, each with its own
``--ros-args``, spun together; Ctrl-C and bad input as for a node of its own."""
import pytest

from rosutil import PANDA_JOINTS, READY, joint_state, lp_vertical_force

PAIR = ('capacity_ros.capacity_node', '--ros-args', '-r', '__ns:=/cmp_left', '-p', 'direction:=[0.0, 0.0, 1.0]',
        '--', 'capacity_ros.capacity_node', '--ros-args', '-r', '__ns:=/cmp_right', '-p',
        'direction:=[0.0, 0.0, -1.0]', '--')


@pytest.mark.parametrize('argv, members', [
    (['a.b'], [('a.b', [])]),
    (['a.b', '--ros-args', '-p', 'x:=1', '--', 'c.d'], [('a.b', ['-p', 'x:=1']), ('c.d', [])]),
    (['a.b', '--ros-args', '-r', '__ns:=/x'], [('a.b', ['-r', '__ns:=/x'])]),          # the last '--' may be left out
    (['a.b', '--ros-args', '--', 'c.d', '--ros-args', '-p', 'y:=2', '--'], [('a.b', []), ('c.d', ['-p', 'y:=2'])])])
def test_members_are_read_module_then_its_own_ros_args(argv, members):
    from node_runtime.compose import parse_members

    assert parse_members(argv) == members


@pytest.mark.parametrize('argv', [[], ['--ros-args', '-p', 'x:=1'], ['a.b', '--', '-p']])
def test_a_malformed_member_list_is_refused(argv):
    from node_runtime.compose import parse_members

    with pytest.raises(ValueError):
        parse_members(argv)


def test_two_capacity_nodes_in_one_process_each_answer_with_their_own_parameters(ros, processes):
    """One process, two capacity nodes: each in its own namespace, with its own direction (+z and -z), each answers
    its own arm's joint states with the LP oracle's capacity along its direction; Ctrl-C stops both, exit 0."""
    from capacity_msgs.msg import ArmCapacity
    from sensor_msgs.msg import JointState

    import capacity_core

    proc = processes.start('ros2', 'run', 'capacity_bringup', 'compose', *PAIR, name='compose')
    got = {arm: ros.collect(ArmCapacity, f'/{arm}/capacity') for arm in ('cmp_left', 'cmp_right')}
    pubs = {arm: ros.node.create_publisher(JointState, f'/{arm}/joint_states', 10) for arm in got}
    for pub in pubs.values():
        ros.wait_for_subscribers(pub)

    def publish():
        for pub in pubs.values():
            pub.publish(joint_state(ros.node, PANDA_JOINTS, READY))

    timer = ros.node.create_timer(0.02, publish)
    assert ros.spin_until(lambda: all(got.values()), 20.0), processes.dump()
    timer.cancel()
    robot = capacity_core.load_robot('panda')
    data = robot.model.createData()
    J, g = capacity_core.task_jacobian(robot, data, READY), capacity_core.gravity_torque(robot, data, READY)
    up, _ = lp_vertical_force(J, g, robot.tau_min, robot.tau_max, (0.0, 0.0, 1.0))
    down, _ = lp_vertical_force(J, g, robot.tau_min, robot.tau_max, (0.0, 0.0, -1.0))
    assert got['cmp_left'][-1].max_force == pytest.approx(up, rel=1e-6), processes.dump()
    assert got['cmp_right'][-1].max_force == pytest.approx(down, rel=1e-6), processes.dump()
    assert up != pytest.approx(down, rel=1e-3)          # the two directions give two answers: not one node's
    assert processes.stop(proc) == 0
    out = processes.output(proc)
    assert 'Traceback' not in out and '[cmp_left.capacity_node]' in out and '[cmp_right.capacity_node]' in out, out


def test_help_says_how_to_compose():
    import subprocess

    out = subprocess.run(['ros2', 'run', 'capacity_bringup', 'compose', '--help'], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0 and 'Usage: ``compose MODULE [--ros-args ARGS... --]' in out.stdout, out


@pytest.mark.parametrize('args, says', [
    (['capacity_ros.capacity_node', '--ros-args', '-r', '__ns:=/cmp_a', '--', 'capacity_ros.capacity_node',
      '--ros-args', '-r', '__ns:=/cmp_b', '-p', 'rate_hz:=-5.0', '--'], "parameter 'rate_hz'"),
    (['capacity_ros.capacity_node', '--ros-args', '-p', 'rate_hz:=', '--'],
     "capacity_ros.capacity_node: -p rate_hz:= : parameter 'rate_hz' has an empty value"),
    (['capacity_ros.arm_node'], 'capacity_ros.arm_node defines no COMPONENT'),
    (['capacity_ros.no_such_node'], 'no node module capacity_ros.no_such_node'),
    (['--ros-args', '-p', 'x:=1'], 'expected a node module')])
def test_bad_input_is_one_line_and_exit_2(args, says):
    """A member's bad parameter or ``--ros-args``, a module that is not a component, a malformed list: exit 2 with
    one line saying so; a member that fails after another was built ends the process too (nothing hangs)."""
    import subprocess

    out = subprocess.run(['ros2', 'run', 'capacity_bringup', 'compose', *args], capture_output=True, text=True,
                         timeout=60)
    text = out.stdout + out.stderr
    assert out.returncode == 2, text
    assert says.replace(' : ', ': ') in text and 'Traceback' not in text, text

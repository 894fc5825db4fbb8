"""Any arm from its URDF: capacity_node, polytope_markers and posture_node given an FR3-named Panda URDF (made
here from the Panda's: every ``panda_*`` joint and link renamed ``left_fr3_*``, franka_ros2's prefixed names)
through the ``robot_description`` parameter or the ``/robot_description`` topic (transient local, as
robot_state_publisher publishes it), fed ``left_fr3_joint1..7`` joint states without the fingers. What they
publish must equal capacity_core's LP oracle on the Panda model itself; bad input is one line, exit 2."""
import re

import numpy as np
import pytest

from rosutil import READY, panda_capacity_oracle, run_with_parameters, stream_until_answered

pytestmark = pytest.mark.slow

PREFIX = 'left_fr3_'
FR3_JOINTS = [f'{PREFIX}joint{i}' for i in range(1, 8)]
Q2 = np.array([0.3, 0.4, -0.2, -1.6, 0.1, 2.2, 0.0])


@pytest.fixture(scope='module')
def fr3_urdf():
    import capacity_core

    xml = open(capacity_core.load_robot('panda').urdf_path).read()
    renamed = re.sub(r'(name|link|joint)="panda_', rf'\1="{PREFIX}', xml)
    assert 'panda_joint' not in renamed and f'{PREFIX}finger_joint1' in renamed
    return renamed


def _start(processes, executable, *args, ns='/left_arm'):
    return processes.ros2_run('capacity_ros', executable, '-r', f'__ns:={ns}', '-p', f'joint_prefix:={PREFIX}', *args,
                              name=executable)


def _latched_description(ros, xml, topic='/robot_description'):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    pub = ros.node.create_publisher(String, topic, QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                                              durability=DurabilityPolicy.TRANSIENT_LOCAL))
    pub.publish(String(data=xml))
    return pub


def _capacities(ros, processes, topic):
    """Stream FR3-named joint states at READY then Q2 to ``topic``'s arm; the ArmCapacity answered to each."""
    from capacity_msgs.msg import ArmCapacity
    from sensor_msgs.msg import JointState

    received = ros.collect(ArmCapacity, f'{topic}/capacity')
    pub = ros.node.create_publisher(JointState, f'{topic}/joint_states', 10)
    ros.wait_for_subscribers(pub, timeout=30.0)
    out = []
    for q in (READY, Q2):
        cap = stream_until_answered(ros, pub, received, FR3_JOINTS, q, timeout=15.0)
        assert cap is not None, processes.dump()
        out.append(cap)
    return out


@pytest.mark.parametrize('source', ['parameter', 'topic'])
def test_capacity_node_from_robot_description_equals_the_panda(ros, processes, fr3_urdf, source):
    if source == 'parameter':
        _start(processes, 'capacity_node', '-p', f'robot_description:={fr3_urdf}')
    else:   # the URDF is published before the node starts: transient local delivers it late
        keep = _latched_description(ros, fr3_urdf)   # noqa: F841  (the publisher must live)
        _start(processes, 'capacity_node', '-p', 'robot_description_topic:=/robot_description')
    for cap, q in zip(_capacities(ros, processes, '/left_arm'), (READY, Q2)):
        (f_max, f_min), _ = panda_capacity_oracle(q)     # capacity_core's pinocchio Panda + an LP
        assert cap.max_force == pytest.approx(f_max, abs=1e-6)
        assert cap.min_force == pytest.approx(f_min, abs=1e-6)
        assert cap.limiting_joint in FR3_JOINTS
        assert cap.header.frame_id == f'{PREFIX}link0'    # base_frame default: the URDF's root link
        assert cap.arm == 'left_arm'


def test_polytope_markers_and_posture_node_from_robot_description(ros, processes, fr3_urdf):
    """The other two nodes through the same loader: the markers' vertical arrow is the oracle's capacity
    (scale 0.002 m/N), in the URDF's root frame; the posture target names the FR3 joints."""
    from sensor_msgs.msg import JointState
    from visualization_msgs.msg import MarkerArray

    keep = _latched_description(ros, fr3_urdf, '/left_arm/robot_description')   # noqa: F841
    _start(processes, 'polytope_markers', '-p', f'robot_description:={fr3_urdf}')
    _start(processes, 'posture_node', '-p', 'robot_description_topic:=robot_description')   # relative: in /left_arm
    markers = ros.collect(MarkerArray, '/left_arm/force_polytope')
    targets = ros.collect(JointState, '/left_arm/posture_target', qos=100)
    pub = ros.node.create_publisher(JointState, '/left_arm/joint_states', 10)
    ros.wait_for_subscribers(pub, count=2, timeout=30.0)
    answered = stream_until_answered(ros, pub, markers, FR3_JOINTS, Q2, timeout=15.0)
    assert answered is not None, processes.dump()
    arrow = next(m for m in answered.markers if m.ns == 'vertical_capacity')
    assert arrow.header.frame_id == f'{PREFIX}link0'
    (f_max, _), _ = panda_capacity_oracle(Q2)
    assert (arrow.points[1].z - arrow.points[0].z) / 0.002 == pytest.approx(f_max, abs=1e-6)
    assert ros.spin_until(lambda: targets, 10.0), processes.dump()
    assert list(targets[-1].name) == FR3_JOINTS and np.all(np.isfinite(targets[-1].position))


@pytest.mark.parametrize('executable', ['capacity_node', 'polytope_markers', 'posture_node'])
@pytest.mark.parametrize('case, text', [
    ('unparsable', "parameter 'robot_description': cannot parse the URDF"),
    ('unknown_tip', "parameter 'tip_frame' (robot_description): tip frame 'no_such_tcp' not found"),
    ('prefix_matches_nothing',
     "parameter 'joint_prefix' (robot_description): joint prefix 'right_fr3_' matches no joint"),
    ('fr3_builtin', "robot 'fr3': example-robot-data has no Franka Research 3 model"),
])
def test_bad_robot_input_is_one_line_and_exit_2(fr3_urdf, executable, case, text):
    args = {
        'unparsable': ['-p', 'robot_description:=<robot name="x"><link'],
        'unknown_tip': ['-p', f'robot_description:={fr3_urdf}', '-p', 'tip_frame:=no_such_tcp'],
        'prefix_matches_nothing': ['-p', f'robot_description:={fr3_urdf}', '-p', 'joint_prefix:=right_fr3_',
                                   '-p', f'tip_frame:={PREFIX}hand_tcp'],
        'fr3_builtin': ['-p', 'robot:=fr3'],
    }[case]
    code, out = run_with_parameters(executable, *args)
    assert code == 2, out
    lines = [line for line in out.splitlines() if line.strip()]
    assert len(lines) == 1 and text in lines[0] and '[FATAL]' in lines[0], out


def test_no_robot_description_on_the_topic_is_one_line_and_exit_2():
    code, out = run_with_parameters('capacity_node', '-r', '__ns:=/nobody_here', '-p',
                                    'robot_description_topic:=robot_description',
                                    '-p', 'robot_description_timeout:=1.0')
    assert code == 2, out
    assert "parameter 'robot_description_topic': no URDF on /nobody_here/robot_description within 1 s" in out, out

"""load_sharing_node with mass_source estimate (ros2 run): it weighs the object from the capacities' measured
wrenches before it splits anything, publishes the estimate once (transient local), then splits that mass.

Oracle: synthetic capacities whose hands hold a known weight (the wrenches built here); the estimate must be
their |sum of forces| / g with the covariance the messages carry, whatever the mass the node was told.
"""
import numpy as np
import pytest

from rosutil import diagnostics_matching, start_load_sharing_node
from test_load_sharing_node import ARMS, _set_parameters, capacity

pytestmark = pytest.mark.slow
FORCES = {'left_arm': (1.0, -2.0, 45.0), 'right_arm': (-1.0, 2.0, 65.0)}   # N: 110 N held, 11.213 kg
COV = np.eye(6) * 0.25


def _weighed_capacity(node, arm, stamp, with_wrench=True):
    msg = capacity(node, arm, 150.0, stamp)
    msg.tcp_pose.orientation.w = 1.0
    if with_wrench:
        msg.measured_wrench = [*FORCES[arm], 0.0, 0.0, 0.0]
        msg.measured_wrench_covariance = COV.ravel().tolist()
    return msg


def _start(ros, processes, *args):
    from capacity_msgs.msg import ArmCapacity, LoadShare, MassEstimate
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    start_load_sharing_node(processes, '-p', 'mass_source:=estimate', '-p', 'object_mass:=5.0', *args)
    shares = ros.collect(LoadShare, '/load_share')
    estimates = ros.collect(MassEstimate, '/object/mass_estimate',
                            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
    diagnostics = ros.collect(DiagnosticArray, '/diagnostics')
    pubs = {arm: ros.node.create_publisher(ArmCapacity, f'/{arm}/capacity', 10) for arm in ARMS}
    for pub in pubs.values():
        ros.wait_for_subscribers(pub)
    assert ros.spin_until(lambda: ros.node.count_publishers('/load_share') >= 1, 15.0), processes.dump()
    ros.spin_for(0.2)
    return pubs, shares, estimates, diagnostics


def _stream(ros, pubs, with_wrench=True):
    def tick():
        stamp = ros.node.get_clock().now()
        for arm in ARMS:
            pubs[arm].publish(_weighed_capacity(ros.node, arm, stamp, with_wrench))
    return ros.node.create_timer(0.025, tick)


def test_weighs_then_splits_the_weighed_mass(ros, processes):
    pubs, shares, estimates, _ = _start(ros, processes)
    _stream(ros, pubs)
    assert ros.spin_until(lambda: estimates and shares, 15.0), processes.dump()
    [est] = estimates
    total = np.sum([FORCES[a] for a in ARMS], axis=0)
    assert est.mass == pytest.approx(np.linalg.norm(total) / 9.81, rel=1e-9)
    assert est.mass_std == pytest.approx(np.sqrt(2 * 0.25) / 9.81, rel=1e-6)     # both hands' force variance
    assert est.samples >= 10 and est.duration >= 0.25 - 1e-9
    first = shares[0]
    assert (first.header.stamp.sec, first.header.stamp.nanosec) >= (est.header.stamp.sec, est.header.stamp.nanosec)
    assert all(s.demand == pytest.approx(est.mass * 9.81) for s in shares)     # the weighed mass, not the told 5 kg
    # weighed: mass_source cannot go back to estimate; given switches to object_mass
    assert _set_parameters(ros, '/load_sharing_node', mass_source='given') == {'mass_source': (True, '')}
    n = len(shares)
    assert ros.spin_until(lambda: len(shares) > n + 2 and shares[-1].demand == pytest.approx(5.0 * 9.81), 10.0)


def test_without_measured_wrenches_it_says_why_and_splits_nothing(ros, processes):
    pubs, shares, estimates, diagnostics = _start(ros, processes)
    _stream(ros, pubs, with_wrench=False)
    assert ros.spin_until(lambda: diagnostics_matching(diagnostics, 'cannot weigh the object'), 10.0), processes.dump()
    # a told mass while it weighs: taken (the node keeps running and weighing), split only with mass_source given
    assert _set_parameters(ros, '/load_sharing_node', object_mass=7.0) == {'object_mass': (True, '')}
    ros.spin_for(0.5)
    assert not shares and not estimates
    assert all(proc.poll() is None for proc in processes.procs), processes.dump()   # the node still runs
    [status] = diagnostics_matching(diagnostics, 'cannot weigh the object')[-1:]
    assert "['left_arm', 'right_arm']" in status.message and 'object_mass' in status.message
    # the operator decides: mass_source given, the told mass is split from the next tick
    assert _set_parameters(ros, '/load_sharing_node', mass_source='given') == {'mass_source': (True, '')}
    assert ros.spin_until(lambda: shares and shares[-1].demand == pytest.approx(7.0 * 9.81), 10.0)
    assert not estimates
    # splitting now: weighing needs the object still at start-up, so estimate is refused with its reason
    [(ok, reason)] = _set_parameters(ros, '/load_sharing_node', mass_source='estimate').values()
    assert not ok and 'start-up' in reason


def test_told_a_mass_the_sensors_do_not_carry_it_warns_until_told_right(ros, processes):
    """mass_source given, told 8 kg while the hands' torque sensors carry 11.21 kg: the split's margins are not the
    arms', and /diagnostics says so (a 2 s mean of the sensed mass, carried_mass_tolerance 10 %) while it splits;
    told 11.2 kg (ramped in at object_mass_rate) the warning clears."""
    from diagnostic_msgs.msg import DiagnosticStatus

    pubs, shares, _, diagnostics = _start(ros, processes, '-p', 'mass_source:=given', '-p', 'object_mass:=8.0')
    _stream(ros, pubs)
    carried = np.linalg.norm(np.sum([FORCES[a] for a in ARMS], axis=0)) / 9.81
    text = f'the arms carry {carried:.2f} kg (their torque sensors), the split is made for 8.00 kg (+40 %)'
    assert ros.spin_until(lambda: diagnostics_matching(diagnostics, text), 15.0), processes.dump()
    assert shares and shares[-1].demand == pytest.approx(8.0 * 9.81)       # it keeps splitting what it was told
    [status] = diagnostics_matching(diagnostics, text)[-1:]
    assert status.level == DiagnosticStatus.WARN
    assert _set_parameters(ros, '/load_sharing_node', object_mass=11.2) == {'object_mass': (True, '')}
    n = len(diagnostics)
    assert ros.spin_until(lambda: any(s.message.startswith('sharing load') and s.level == DiagnosticStatus.OK
                                      for a in diagnostics[n:] for s in a.status), 20.0), processes.dump()

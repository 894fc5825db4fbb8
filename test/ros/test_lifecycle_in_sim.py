"""Deactivating load_sharing_node in the real simulation (free run, as launch_scripts/run_sim.sh starts the
sim, both capacity nodes and the load-sharing node): the arms hold their last setpoints (the README's
contract), so the 12 kg box stays where it is without a reflex; on activate the splits resume, clean (no
arm judged stale because the node had not heard from it since activation)."""
import math

import pytest

from capacity_testing import CONFIG, write_hold_scenario
from rosutil import diagnostics_matching
from test_load_sharing_lifecycle import Lifecycle

pytestmark = pytest.mark.slow
ARMS = ('left_arm', 'right_arm')
INACTIVE_S = 2.0           # s of sim time the node is inactive


def _ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_deactivate_holds_the_box_and_activate_resumes_clean(processes, ros, tmp_path):
    from capacity_msgs.msg import LoadShare, ReflexEvent
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped, WrenchStamped
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    scenario = write_hold_scenario(tmp_path / 'hold.yaml', 120.0)
    reflex_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)
    reflexes = [ros.collect(ReflexEvent, f'/{a}/reflex', reflex_qos) for a in ARMS]
    shares = ros.collect(LoadShare, '/load_share')
    setpoints = ros.collect(WrenchStamped, '/left_arm/force_setpoint')
    poses = ros.collect(PoseStamped, '/object/pose')
    diagnostics = ros.collect(DiagnosticArray, '/diagnostics')
    clock = ros.collect(Clock, '/clock')

    def sim_time():
        return _ns(clock[-1].clock) if clock else 0

    processes.ros2_run('dual_arm_sim', 'dual_panda_sim', '-p', f'scenario:={scenario}')
    for arm in ARMS:
        processes.ros2_run('capacity_ros', 'capacity_node', '-r', f'__ns:=/{arm}', '--params-file',
                           CONFIG / 'capacity.yaml', '-p', 'use_sim_time:=true', '-p', 'trigger:=stamp_grid',
                           name=f'capacity_node_{arm}')
    processes.ros2_run('capacity_ros', 'load_sharing_node', '--params-file', CONFIG / 'load_sharing.yaml',
                       '-p', 'use_sim_time:=true', '-p', f'object_description:={CONFIG / "object.yaml"}')
    life = Lifecycle(ros)
    assert ros.spin_until(lambda: sum(not s.stale for s in shares) >= 40, 120.0), processes.dump()
    assert life.state() == 'active'

    assert life.set('deactivate') and life.state() == 'inactive'
    off = sim_time()
    ros.spin_for(0.3)                                       # what was in flight arrives
    n_shares, n_setpoints, z_before = len(shares), len(setpoints), poses[-1].pose.position.z
    seen = len(poses)
    assert ros.spin_until(lambda: sim_time() >= off + int(INACTIVE_S * 1e9), 60.0), processes.dump()
    held = poses[seen:]
    assert (len(shares), len(setpoints)) == (n_shares, n_setpoints), 'an inactive node published'
    assert reflexes == [[], []], 'a reflex while the arms held their last setpoints'
    # the box held where it was: its height and its tilt (the box's z axis from the world's) unchanged
    assert len(held) >= 40, len(held)
    drop_mm = max(abs(p.pose.position.z - z_before) for p in held) * 1e3
    tilt_deg = max(math.degrees(math.acos(min(1.0, 1.0 - 2.0 * (q.x ** 2 + q.y ** 2))))
                   for q in (p.pose.orientation for p in held))
    assert drop_mm < 5.0 and tilt_deg < 1.0, (drop_mm, tilt_deg)

    n_diag = len(diagnostics)
    assert life.set('activate') and life.state() == 'active'
    assert ros.spin_until(lambda: sum(not s.stale for s in shares[n_shares:]) >= 40, 60.0), processes.dump()
    resumed = shares[n_shares:]
    # clean: the first split after activation is a fresh one, no arm judged stale since
    assert not resumed[0].stale and not any(s.stale for s in resumed), [s.stale for s in resumed]
    assert diagnostics_matching(diagnostics[n_diag:], 'stale capacity') == []
    assert all(_ns(s.header.stamp) > off for s in resumed)
    assert resumed[-1].shares == pytest.approx([0.5, 0.5], abs=0.05), resumed[-1].shares
    assert len(setpoints) > n_setpoints
    assert reflexes == [[], []]

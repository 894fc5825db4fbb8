"""The dual_panda_sim node itself, headless: started with `ros2 run` in a private domain, driven
in lockstep by a test probe acting as the capacity + load-sharing chain."""
import shutil

import pytest
import yaml

pytest.importorskip('rclpy')
pytest.importorskip('capacity_msgs')

from capacity_msgs.msg import GraspState, ReflexEvent  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from capacity_testing import write_hold_scenario  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which('ros2') is None, reason='needs capacity_ws/setup.bash')


def _ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_lockstep_node_publishes_and_trips_reflex(processes, ros, tmp_path):
    from capacity_testing import REPO
    obj = yaml.safe_load((REPO / 'config' / 'object.yaml').read_text())   # the object held by 140 N grippers
    obj['grasp']['type'] = 'parallel_gripper'
    obj['grasp']['parallel_gripper']['grip_force'] = 140.0
    object_file = tmp_path / 'gripped.yaml'
    object_file.write_text(yaml.safe_dump(obj))
    grasps = {a: ros.collect(GraspState, f'/{a}/grasp_state') for a in ('left_arm', 'right_arm')}
    scenario = write_hold_scenario(tmp_path / 'hold.yaml', 0.5)
    clocks = ros.collect(Clock, '/clock')
    js = {a: ros.collect(JointState, f'/{a}/joint_states') for a in ('left_arm', 'right_arm')}
    commanded = ros.collect(JointState, '/right_arm/commanded_torque')
    reflex_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)
    reflexes = ros.collect(ReflexEvent, '/right_arm/reflex', reflex_qos)
    pubs = {a: ros.node.create_publisher(WrenchStamped, f'/{a}/force_setpoint', 10)
            for a in ('left_arm', 'right_arm')}
    answered = set()

    def answer(msg):   # the stand-in load-sharing node: 50/50, stamped with the state's time
        t = _ns(msg.header.stamp)
        if t in answered:
            return
        answered.add(t)
        for arm, pub in pubs.items():
            w = WrenchStamped()
            w.header.stamp = msg.header.stamp
            w.wrench.force.z = 0.5 * 12.0 * 9.81
            if arm == 'right_arm' and t >= 250_000_000:
                w.wrench.force.z = 400.0          # far beyond capacity: must trip the reflex
            pub.publish(w)

    ros.node.create_subscription(JointState, '/left_arm/joint_states', answer, 10)
    sim = processes.ros2_run('dual_arm_sim', 'dual_panda_sim', '-p', 'lockstep:=true',
                             '-p', f'scenario:={scenario}', '-p', 'duration:=0.5',
                             '-p', 'lockstep_timeout:=5.0', '-p', f'object_description:={object_file}')
    assert ros.spin_until(lambda: sim.poll() is not None, 90.0), processes.dump()
    ros.spin_for(0.5)
    assert sim.returncode == 0, processes.dump()
    log = processes.output(sim)
    assert 'WARN' not in log, log                 # no lockstep timeout, no missing peers
    # /clock advanced in 25 ms chunks to the end; joint states at every boundary, named
    stamps = [_ns(c.clock) for c in clocks]
    assert stamps == sorted(stamps) and stamps[-1] >= 525_000_000
    assert all(s % 25_000_000 == 0 for s in stamps)
    for arm, msgs in js.items():
        assert len(msgs) >= 21
        assert list(msgs[-1].name) == [f'panda_joint{i}' for i in range(1, 8)]
        t = [_ns(m.header.stamp) for m in msgs]
        assert t == sorted(t) and set(t) <= set(stamps)
        assert all(abs(e) <= lim for m in msgs for e, lim in zip(m.effort, [87] * 4 + [12] * 3))
    # the overload of the right arm: one reflex event, latched, on the right topic
    assert ros.spin_until(lambda: reflexes, 5.0)
    ev = reflexes[0]
    assert ev.arm == 'right_arm' and abs(ev.demanded) > abs(ev.limit) > 0
    assert 0.25 <= _ns(ev.header.stamp) * 1e-9 <= 0.30
    # motors off: the commanded torque is 0 from the trip on (joint_states effort is the link-side torque
    # sensors, tau_J: with the brakes holding the arm it is not 0)
    right_after = [m for m in commanded if _ns(m.header.stamp) > _ns(ev.header.stamp)]
    assert right_after and all(e == 0.0 for m in right_after for e in m.effort)
    # the grippers (object_description's) hold the box until the reflex: 40 Hz grasp states in the TCP frame
    for arm, msgs in grasps.items():
        assert len(msgs) >= 20 and msgs[-1].grasp_type == 'parallel_gripper'
        assert msgs[-1].header.frame_id == arm.split('_')[0] + '_panda_hand_tcp'
        assert all(m.contacts >= 4 and m.max_ratio >= m.ratio - 1e-12 for m in msgs), \
            [(m.contacts, m.ratio, m.max_ratio) for m in msgs]
        held = [m for m in msgs if _ns(m.header.stamp) <= 250_000_000]
        assert held and all(m.failure == 'none' and m.max_slip_mm < 1.0 for m in held), \
            [(m.failure, m.max_slip_mm) for m in held]
        lifting = [-m.wrench.force.z for m in msgs if 100_000_000 <= _ns(m.header.stamp) < 250_000_000]
        assert lifting and all(abs(f - 0.5 * 12.0 * 9.81) < 10.0 for f in lifting), lifting   # TCP z points down


@pytest.mark.parametrize('wait', [True, False])
def test_lockstep_waits_for_posture_targets_only_when_asked(processes, ros, tmp_path, config, wait):
    """The stand-in chain answers each boundary's joint states with setpoints at once and with posture
    targets (stamped with the boundary) 0.3 s later. wait_for_posture_targets:=true: the sim publishes
    no boundary before the previous boundary's posture targets were sent; false: it runs ahead."""
    import time

    scenario = write_hold_scenario(tmp_path / 'hold.yaml', 0.2)
    arms = ('left_arm', 'right_arm')
    setpoint_pubs = {a: ros.node.create_publisher(WrenchStamped, f'/{a}/force_setpoint', 10) for a in arms}
    posture_pubs = {a: ros.node.create_publisher(JointState, f'/{a}/posture_target', 10) for a in arms}
    events, pending, answered = [], [], set()

    def answer(msg):
        t = _ns(msg.header.stamp)
        events.append(('js', t))
        if t in answered:
            return
        answered.add(t)
        for pub in setpoint_pubs.values():
            w = WrenchStamped()
            w.header.stamp = msg.header.stamp
            w.wrench.force.z = 0.5 * 12.0 * 9.81
            pub.publish(w)
        pending.append((time.monotonic() + 0.3, msg.header.stamp))

    def publish_due():
        while pending and pending[0][0] <= time.monotonic():
            _, stamp = pending.pop(0)
            for arm, pub in posture_pubs.items():       # the posture the controllers hold anyway
                target = JointState(name=[f'panda_joint{i}' for i in range(1, 8)],
                                    position=[float(v) for v in config.q_posture[arm]])
                target.header.stamp = stamp
                pub.publish(target)
            events.append(('posture', _ns(stamp)))

    ros.node.create_subscription(JointState, '/left_arm/joint_states', answer, 10)
    ros.collect(JointState, '/right_arm/joint_states')
    sim = processes.ros2_run('dual_arm_sim', 'dual_panda_sim', '-p', 'lockstep:=true',
                             '-p', f'scenario:={scenario}', '-p', 'duration:=0.2',
                             '-p', 'lockstep_timeout:=5.0', '-p', f'wait_for_posture_targets:={str(wait).lower()}')
    assert ros.spin_until(lambda: publish_due() or sim.poll() is not None, 120.0), processes.dump()
    assert sim.returncode == 0, processes.dump()
    log = processes.output(sim)
    assert 'WARN' not in log, log                       # no lockstep timeout
    assert ('waiting for posture targets' in log) == wait
    boundaries = sorted({t for kind, t in events if kind == 'js'})
    assert boundaries[-1] >= 200_000_000 and all(t % 25_000_000 == 0 for t in boundaries)
    published = [t for kind, t in events if kind == 'posture']
    # boundaries whose previous boundary's posture target was not yet sent when they arrived
    ahead = [t for t in boundaries[2:]
             if t - 25_000_000 not in [p for p in published if events.index(('posture', p)) < events.index(('js', t))]]
    if wait:
        assert ahead == [], (ahead, events)
        assert len(published) >= len(boundaries) - 2
    else:
        assert len(ahead) >= len(boundaries) // 2, events


def test_lockstep_timeouts_are_counted_in_the_run_statistics_file(processes, ros, tmp_path):
    """The stand-in chain answers the boundaries up to 25 ms (the brakes release at 25 ms), then none: each of
    the 9 boundaries from 50 to 250 ms waits lockstep_timeout and goes on with the held setpoints. The run
    statistics file counts all 9; the warning about them, throttled to one a second, shows fewer."""
    import json

    scenario = write_hold_scenario(tmp_path / 'hold.yaml', 0.25)
    pubs = {a: ros.node.create_publisher(WrenchStamped, f'/{a}/force_setpoint', 10) for a in ('left_arm', 'right_arm')}
    answered = set()

    def answer(msg):
        t = _ns(msg.header.stamp)
        if t in answered or t > 25_000_000:
            return
        answered.add(t)
        for pub in pubs.values():
            w = WrenchStamped()
            w.header.stamp = msg.header.stamp
            w.wrench.force.z = 0.5 * 12.0 * 9.81
            pub.publish(w)

    ros.node.create_subscription(JointState, '/left_arm/joint_states', answer, 10)
    ros.collect(JointState, '/right_arm/joint_states')
    stats_file = tmp_path / 'run_stats.json'
    sim = processes.ros2_run('dual_arm_sim', 'dual_panda_sim', '-p', 'lockstep:=true', '-p', f'scenario:={scenario}',
                             '-p', 'duration:=0.25', '-p', 'lockstep_timeout:=0.02',
                             '-p', f'run_stats_file:={stats_file}')
    assert ros.spin_until(lambda: sim.poll() is not None, 90.0), processes.dump()
    assert sim.returncode == 0, processes.dump()
    stats = json.loads(stats_file.read_text())
    assert stats['lockstep_timeouts'] == 9 and stats['released'], stats
    assert stats['sim_time'] == pytest.approx(0.275) and stats['scenario_time'] == pytest.approx(0.25)
    assert stats['setpoints_applied'] == 2 * 9 and stats['setpoint_age_max_ms'] == pytest.approx(225.0)   # held ones
    warned = processes.output(sim).count('lockstep: no setpoints')
    assert 1 <= warned < 9, processes.output(sim)
    assert not (tmp_path / 'run_stats.json.tmp').exists()


def test_parameters_are_read_only_and_unknown_ones_warned_about(processes, ros):
    """Every parameter is read once: `ros2 param set` is refused (read-only); a misspelt one is named."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    sim = processes.ros2_run('dual_arm_sim', 'dual_panda_sim', '-p', 'startup_timeout:=60.0', '-p', 'duration:=0.0',
                             '-p', 'lockstep_timout:=2.0')
    assert ros.spin_until(lambda: 'waiting (up to 60 s)' in processes.output(sim) or sim.poll() is not None, 60.0)
    assert "unknown parameters ignored (misspelt? not parameters of dual_panda_sim): lockstep_timout" \
        in processes.output(sim)
    client = AsyncParameterClient(ros.node, 'dual_panda_sim')
    assert client.wait_for_services(timeout_sec=30.0)
    future = client.set_parameters([Parameter('lockstep', value=True), Parameter('object_mass', value=8.0)])
    assert ros.spin_until(future.done, 30.0)
    results = future.result().results
    assert [r.successful for r in results] == [False, False]
    assert all('read-only' in r.reason for r in results), [r.reason for r in results]
    future = client.get_parameters(['lockstep', 'object_mass'])
    assert ros.spin_until(future.done, 30.0)
    assert [v.bool_value for v in future.result().values][:1] == [False]
    assert future.result().values[1].double_value == 0.0


def test_error_recovery_service_rearms_the_stopped_pair(processes, ros, tmp_path):
    """A reflex (the right arm asked 400 N), then `error_recovery` (std_srvs/Trigger) while the lockstep waits:
    refused before, accepted after the reflex; the torque loops resume and the pair carries on without a new
    reflex. The recovered run still reports its reflex."""
    from std_srvs.srv import Trigger

    scenario = write_hold_scenario(tmp_path / 'hold.yaml', 1.5)
    reflex_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)
    reflexes = {a: ros.collect(ReflexEvent, f'/{a}/reflex', reflex_qos) for a in ('left_arm', 'right_arm')}
    commanded = ros.collect(JointState, '/right_arm/commanded_torque')
    ros.collect(JointState, '/right_arm/joint_states')   # every arm's joint states need a subscriber to start
    pubs = {a: ros.node.create_publisher(WrenchStamped, f'/{a}/force_setpoint', 10) for a in ('left_arm', 'right_arm')}
    client = ros.node.create_client(Trigger, '/error_recovery')
    state = {'answered': set(), 'waiting': None, 'paused': False, 'calls': []}

    def answer(msg):   # the stand-in chain: 50/50, 400 N on the right arm for one tick at 0.25 s
        t = _ns(msg.header.stamp)
        if t in state['answered']:
            return
        if state['paused']:
            state['waiting'] = msg
            return
        state['answered'].add(t)
        for arm, pub in pubs.items():
            w = WrenchStamped()
            w.header.stamp = msg.header.stamp
            w.wrench.force.z = 400.0 if arm == 'right_arm' and t == 250_000_000 else 0.5 * 12.0 * 9.81
            pub.publish(w)

    ros.node.create_subscription(JointState, '/left_arm/joint_states', answer, 10)
    sim = processes.ros2_run('dual_arm_sim', 'dual_panda_sim', '-p', 'lockstep:=true', '-p', f'scenario:={scenario}',
                             '-p', 'lockstep_timeout:=60.0')
    assert ros.spin_until(client.service_is_ready, 30.0), processes.dump()
    refused = client.call_async(Trigger.Request())
    assert ros.spin_until(refused.done, 30.0), processes.dump()
    assert not refused.result().success and 'nothing to recover' in refused.result().message
    assert ros.spin_until(lambda: reflexes['right_arm'], 60.0), processes.dump()
    state['paused'] = True                           # the sim waits at its next boundary while we recover
    tripped = _ns(reflexes['right_arm'][0].header.stamp)
    done = client.call_async(Trigger.Request())
    assert ros.spin_until(done.done, 30.0), processes.dump()
    assert done.result().success and 'recovered left_arm, right_arm' in done.result().message, done.result().message
    state['paused'] = False
    if state['waiting'] is not None:
        answer(state['waiting'])
    assert ros.spin_until(lambda: sim.poll() is not None, 90.0), processes.dump()
    assert sim.returncode == 0, processes.dump()
    ros.spin_for(0.3)
    # one reflex and its supervisor stop, nothing after the recovery; the right arm's motors back on 0.1 s later
    assert [len(reflexes[a]) for a in ('left_arm', 'right_arm')] == [1, 1], reflexes
    assert reflexes['right_arm'][0].reason == 'torque_limit' and reflexes['left_arm'][0].reason == 'supervisor'
    after = [m for m in commanded if _ns(m.header.stamp) >= tripped + 200_000_000]
    assert after and all(max(abs(e) for e in m.effort) > 1.0 for m in after), [m.effort for m in after[:3]]
    assert _ns(after[-1].header.stamp) >= 1_400_000_000
    assert 'error recovery at t=' in processes.output(sim)

"""Faults during a run of the real chain: the MuJoCo node in lockstep (the robots), both capacity
nodes and the load-sharing node, all started with `ros2 run` on sim time, the object held at a pose.

In order, in one run: malformed and NaN joint states injected into an arm's joint_states; the
right capacity node killed (SIGKILL) and restarted; the load-sharing node killed and restarted.
Checked throughout: no reflex, every commanded torque within its limit, nothing non-finite
published, no fresh split from a capacity older than capacity_timeout, stale splits = the last
fresh one, recovery when messages return, every fault on /diagnostics.
"""
import math
import os
import signal

import numpy as np
import pytest

from capacity_testing import write_hold_scenario
from rosutil import PANDA_JOINTS, diagnostic_value, diagnostics_matching, start_capacity_node, start_load_sharing_node

pytestmark = pytest.mark.slow
ARMS = ('left_arm', 'right_arm')
TIMEOUT = 0.075          # config/load_sharing.yaml capacity_timeout
CHUNK = 0.025            # lockstep period
LIMITS = np.array([87.0] * 4 + [12.0] * 3)


def _t(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


class Observer:
    """What the probe sees: sim time, shares (with the sim time they arrived at), capacities, ..."""

    def __init__(self, ros):
        from capacity_msgs.msg import ArmCapacity, LoadShare, ReflexEvent
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState

        node = ros.node
        self.ros = ros
        self.now = 0.0
        self.shares = []             # (probe's sim time when processed, LoadShare)
        self.capacities = {a: [] for a in ARMS}
        self.torques = {a: [] for a in ARMS}
        self.diagnostics = ros.collect(DiagnosticArray, '/diagnostics', qos=100)
        latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.reflexes = []
        self.disruptions = []        # (arm, sim time) of the capacity node kills and restarts
        self.unseen = []             # (arm, stamp, explained) of split inputs the probe never received
        node.create_subscription(Clock, '/clock', self._on_clock, 100)
        node.create_subscription(LoadShare, '/load_share', lambda m: self.shares.append((self.now, m)), 1000)
        for arm in ARMS:
            node.create_subscription(ArmCapacity, f'/{arm}/capacity', self.capacities[arm].append, 1000)
            node.create_subscription(JointState, f'/{arm}/commanded_torque',
                                     lambda m, a=arm: self.torques[a].append(list(m.effort)), 1000)
            node.create_subscription(ReflexEvent, f'/{arm}/reflex', self.reflexes.append, latched)

    def _on_clock(self, msg):
        self.now = _t(msg.clock)

    def spin_until(self, predicate, timeout=30.0):
        return self.ros.spin_until(predicate, timeout)

    def fresh_since(self, t):
        return [s for now, s in self.shares if not s.stale and _t(s.header.stamp) >= t]

    def diagnosed(self, text, after=0):
        return self.spin_until(lambda: diagnostics_matching(self.diagnostics[after:], text), 10.0)


def _kill(processes, proc):
    """SIGKILL (a crash, no clean shutdown); the fixture then does not count it as unclean."""
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(10)
    processes.procs.remove(proc)


def _used_stamps(obs, share):
    """(older, newer) stamps of the capacities a fresh split was computed from, matched by exact
    value; the split is stamped with the older. ``newer`` is a lower bound when an arm published
    the same value more than once (the earliest match not older than the split's stamp)."""
    older = _t(share.header.stamp)
    earliest = []
    for arm, value in zip(ARMS, share.capacities):
        stamps = [_t(m.header.stamp) for m in obs.capacities[arm] if m.max_force == value]
        candidates = [x for x in stamps if x >= older - 1e-9]
        if not candidates:
            # The probe missed that sample (it matched a restarted publisher late, the publisher was
            # killed while delivering it, or the probe fell behind on this 2-core machine): the
            # split's own stamp, the older of the two it used, is then the bound. Counted: a few at
            # most (checked by _check_invariants); the exact staleness rules are proven with a
            # test-driven clock in test_load_sharing_faults.py.
            obs.unseen.append((arm, older, _probe_gap(obs, arm, older) or _disrupted(obs, arm, older)))
            candidates = [older]
        earliest.append(min(candidates))
    assert min(earliest) == pytest.approx(older, abs=1e-9), (earliest, share)
    return older, max(earliest)


def _probe_gap(obs, arm, t):
    """The probe received no capacity of ``arm`` within two chunks around ``t``."""
    stamps = np.array([_t(m.header.stamp) for m in obs.capacities[arm]])
    return not np.any(np.abs(stamps - t) <= 2 * CHUNK + 1e-9)


def _disrupted(obs, arm, t):
    """The test killed or restarted ``arm``'s capacity node within a timeout and a chunk of ``t``."""
    return any(a == arm and abs(t - td) <= 2 * (TIMEOUT + CHUNK) for a, td in obs.disruptions)


def _check_invariants(obs):
    held = None
    for k, (_, s) in enumerate(obs.shares):
        assert all(math.isfinite(v) for v in (*s.shares, *s.capacities, *s.setpoints))
        if s.stale:
            assert held is not None
            np.testing.assert_array_equal(s.shares, held.shares)
        else:
            # Fresh: computed when the older capacity was at most capacity_timeout old; the node's
            # clock is at least the newer one's stamp less one chunk (a capacity stamped t can
            # arrive before /clock(t)).
            older, newer = _used_stamps(obs, s)
            assert newer - older <= TIMEOUT + CHUNK + 1e-9, (k, older, newer)
            held = s
    fresh = sum(not s.stale for _, s in obs.shares)
    unexplained = [u for u in obs.unseen if not u[2]]
    assert len(unexplained) <= max(2, fresh // 100), (len(unexplained), fresh, obs.unseen)
    for arm in ARMS:
        assert all(math.isfinite(m.max_force) for m in obs.capacities[arm])
        torques = np.array(obs.torques[arm])
        assert len(torques) > 100 and np.all(np.abs(torques) <= LIMITS), arm
    assert obs.reflexes == []


def test_faults_during_a_lockstep_run(ros, processes, tmp_path):
    """A lockstep run of the sim, both capacity nodes and the load-sharing node holding a pose, through three
    faults in turn: (1) malformed joint states beside the sim's, each refused and counted; (2) the right capacity
    node killed (the split held stale from the moment its last capacity times out) and restarted (fresh again);
    (3) the load-sharing node killed (the sim goes on, on the held setpoints) and restarted (nothing published
    until it has both capacities). Then the invariants: every stale split repeats the last fresh one, every fresh
    one from capacities within the timeout of each other, no torque over its limit, no reflex."""
    from sensor_msgs.msg import JointState

    scenario = write_hold_scenario(tmp_path / 'hold.yaml', 600.0, position=(0.45, 0.05, 0.3))
    sim_time = ('-p', 'use_sim_time:=true')
    # as the lockstep experiment runs them: one capacity per boundary joint state
    cap_args = (*sim_time, '-p', 'trigger:=joint_state')
    nodes = {arm: start_capacity_node(processes, arm, *cap_args) for arm in ARMS}
    sharing = start_load_sharing_node(processes, *sim_time)
    obs = Observer(ros)
    bad_pub = ros.node.create_publisher(JointState, '/right_arm/joint_states', 10)
    assert obs.spin_until(lambda: all(ros.node.count_subscribers(f'/{a}/joint_states') >= 1 for a in ARMS)
                          and all(ros.node.count_subscribers(f'/{a}/capacity') >= 2 for a in ARMS)), \
        processes.dump()
    sim = processes.ros2_run('dual_arm_sim', 'dual_panda_sim', '-p', 'lockstep:=true', '-p', f'scenario:={scenario}',
                       '-p', 'duration:=0.0', '-p', 'lockstep_timeout:=0.25',
                       '-p', 'min_state_subscribers:=1')
    assert obs.spin_until(lambda: obs.now > 0.5 and obs.fresh_since(0.4), 60.0), processes.dump()

    # 1. Malformed joint states on /right_arm/joint_states, beside the simulation's good ones.
    from rclpy.time import Time

    def js(names, positions):
        msg = JointState(name=list(names), position=[float(v) for v in positions])
        msg.header.stamp = Time(nanoseconds=int(obs.now * 1e9)).to_msg()
        return msg

    q = [0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8]
    bad = [js(PANDA_JOINTS, q[:3] + [math.nan] + q[4:]), js(PANDA_JOINTS, q[:6] + [math.inf]),
           js(PANDA_JOINTS, q[:5]), js(PANDA_JOINTS[:6] + ['elbow'], q), js([], []),
           js(PANDA_JOINTS[:6] + ['panda_joint1'], q)]
    diag0 = len(obs.diagnostics)
    for k, msg in enumerate(bad, start=1):   # each one seen refused: the right capacity node's own count
        bad_pub.publish(msg)
        assert obs.spin_until(lambda: any(diagnostic_value(s, 'rejected_samples') == str(k)
                                          for s in diagnostics_matching(obs.diagnostics[diag0:], 'rejected joint state')
                                          if s.name == 'capacity_node: right_arm'), 10.0), (k, processes.dump())
    assert obs.spin_until(lambda: len(diagnostics_matching(obs.diagnostics[diag0:], 'rejected joint state'))
                          >= len(bad), 10.0), [s.message for a in obs.diagnostics[diag0:] for s in a.status]
    assert nodes['right_arm'].poll() is None

    # 2. The right capacity node crashes.
    t_kill = obs.now
    obs.disruptions.append(('right_arm', t_kill))
    _kill(processes, nodes['right_arm'])
    assert obs.spin_until(lambda: any(s.stale for now, s in obs.shares if now >= t_kill), 30.0), processes.dump()
    k_stale = next(k for k, (now, s) in enumerate(obs.shares) if s.stale and now >= t_kill)
    assert obs.diagnosed("stale capacity from ['right_arm']")
    t_held = obs.now
    assert obs.spin_until(lambda: obs.now >= t_held + 0.2, 30.0)         # the sim goes on, split held
    assert all(s.stale for _, s in obs.shares[k_stale:]), 'a fresh split without the right arm'
    # Stale as soon as the right arm's last capacity is older than the timeout: the last fresh
    # split used it with a left capacity at most TIMEOUT (+ one chunk of clock skew) newer.
    t_last = max(_t(m.header.stamp) for m in obs.capacities['right_arm'])
    older, newer = _used_stamps(obs, obs.shares[k_stale - 1][1])
    # (one chunk later if the killed node's very last sample reached the load-sharing node only)
    assert t_last - 1e-9 <= older <= t_last + CHUNK + 1e-9 and newer - older <= TIMEOUT + CHUNK + 1e-9

    # ... and is restarted: fresh splits again, diagnostics back to OK.
    t_restart = obs.now
    obs.disruptions.append(('right_arm', t_restart))
    diag0 = len(obs.diagnostics)
    nodes['right_arm'] = start_capacity_node(processes, 'right_arm', *cap_args)
    assert obs.spin_until(lambda: obs.fresh_since(t_restart), 60.0), processes.dump()
    assert obs.diagnosed('sharing load', after=diag0)

    # 3. The load-sharing node crashes (the robots hold the last setpoints) and is restarted.
    _kill(processes, sharing)
    t_down = obs.now
    # the sim goes on without it (each lockstep chunk after lockstep_timeout, on the held setpoints):
    # 6 chunks of sim time, > 1.5 s of wall time, by then the killed node's last splits are in
    assert obs.spin_until(lambda: obs.now >= t_down + 6 * CHUNK - 1e-9, 30.0), processes.dump()
    n_down = len(obs.shares)
    sharing = start_load_sharing_node(processes, *sim_time)
    # (the killed node's own last splits may carry stamps past t_down: the probe's clock lags)
    assert obs.spin_until(lambda: any(not s.stale for _, s in obs.shares[n_down:]), 60.0), processes.dump()
    first = obs.shares[n_down][1]
    assert not first.stale          # a new node publishes nothing until it has both capacities
    # and runs on: 20 fresh splits (0.5 s of sim time), and enough of the run for the invariants' torque
    # check (> 100 commanded torques per arm)
    t_up = _t(first.header.stamp)
    assert obs.spin_until(lambda: len(obs.fresh_since(t_up)) >= 20 and all(len(obs.torques[a]) > 100 for a in ARMS),
                          30.0), processes.dump()

    assert all(p.poll() is None for p in processes.procs), processes.dump()
    _stop_sim(processes, sim)
    _check_invariants(obs)


def _stop_sim(processes, sim):
    """Ctrl-C the simulation node: a clean stop, exit 0, no traceback."""
    code = processes.stop(sim)
    processes.procs.remove(sim)
    out = processes.output(sim)
    assert code == 0 and 'Traceback' not in out, out[-3000:]


def test_sim_node_exits_cleanly_on_ctrl_c(processes):
    import time

    sim = processes.ros2_run('dual_arm_sim', 'dual_panda_sim',
                             '-p', 'startup_timeout:=1.0', '-p', 'duration:=0.0')
    deadline = time.monotonic() + 60.0       # interrupt it once it is running, whatever the machine's speed
    while 'waiting' not in processes.output(sim) and time.monotonic() < deadline and sim.poll() is None:
        time.sleep(0.1)
    assert 'waiting' in processes.output(sim), processes.output(sim)[-2000:]
    code = processes.stop(sim)
    processes.procs.remove(sim)
    out = processes.output(sim)
    assert code == 0 and 'Traceback' not in out, out[-2000:]

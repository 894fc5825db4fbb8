"""Faulty capacity streams into the real load-sharing node (`ros2 run`), on a test-driven sim clock.

The probe is the /clock and both capacity publishers, so every age is exact: a phase sets the
clock, then sends capacities stamped as the fault needs (delayed, dropped, out of order, from the
future, malformed, after a clock jump back, ahead of a lagging clock). Checked on every LoadShare:
nothing non-finite; a fresh (stale = false) split only from capacities at most capacity_timeout
older and at most clock_lag_tolerance newer than the node's clock; a stale split is the last fresh
one, held; one split per tick: a fresh split only once every arm's
capacity of the tick is in (never on each arrival, never mixing an arm's new capacity with the
other's previous one); every fault on /diagnostics.
"""
import math

import numpy as np
import pytest

from rosutil import diagnostic_value, diagnostics_matching, start_load_sharing_node

pytestmark = pytest.mark.slow
G = 12.0 * 9.81
TIMEOUT = 0.075          # config/load_sharing.yaml capacity_timeout
LAG_TOLERANCE = 1.0      # the node's clock_lag_tolerance (default)
ARMS = ('left_arm', 'right_arm')


def _seconds(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


class Driver:
    """The probe's clock and capacity publishers, and what the node answered."""

    def __init__(self, ros):
        from capacity_msgs.msg import ArmCapacity, LoadShare
        from diagnostic_msgs.msg import DiagnosticArray
        from rosgraph_msgs.msg import Clock

        self.ros = ros
        self.shares = ros.collect(LoadShare, '/load_share', qos=100)
        self.diagnostics = ros.collect(DiagnosticArray, '/diagnostics', qos=100)
        self.clock_pub = ros.node.create_publisher(Clock, '/clock', 10)
        self.pubs = {arm: ros.node.create_publisher(ArmCapacity, f'/{arm}/capacity', 10) for arm in ARMS}
        self.now = 0.0
        self.fresh_held = None       # the last fresh LoadShare

    def wait_ready(self):
        for pub in (self.clock_pub, *self.pubs.values()):
            self.ros.wait_for_subscribers(pub)

    def clock(self, t):
        from rclpy.time import Time
        from rosgraph_msgs.msg import Clock

        self.now = t
        self.clock_pub.publish(Clock(clock=Time(nanoseconds=int(round(t * 1e9))).to_msg()))
        # kept: the node has the new time before the next capacity. Nothing it publishes tells that it
        # has taken a /clock message, so there is no condition to wait for.
        self.ros.spin_for(0.15)

    def counter(self, key):
        """The load-sharing node's own count ``key`` in its latest status on /diagnostics (0 before any)."""
        values = [diagnostic_value(s, key) for a in self.diagnostics for s in a.status if s.name == 'load_sharing_node']
        values = [int(v) for v in values if v is not None]
        return values[-1] if values else 0

    def send(self, arm, max_force, stamp, direction=(0.0, 0.0, 1.0), answered=True, counted=None):
        """Publish one capacity; returns the LoadShares it caused (waits for one if ``answered``). With
        ``counted`` (a key of the node's status: 'rejected_capacities', ...), waits for the node to count
        it instead of for a fixed time (the caller then proves the absence of a split with a barrier)."""
        from capacity_msgs.msg import ArmCapacity
        from rclpy.time import Time

        msg = ArmCapacity(arm=arm, max_force=float(max_force), min_force=-50.0, limiting_joint='panda_joint2')
        msg.header.stamp = Time(nanoseconds=int(round(stamp * 1e9))).to_msg()
        msg.header.frame_id = f'{arm}_base'
        msg.direction.x, msg.direction.y, msg.direction.z = direction
        before = len(self.shares)
        target = self.counter(counted) + 1 if counted else None
        self.pubs[arm].publish(msg)
        if counted:
            assert self.ros.spin_until(lambda: self.counter(counted) >= target, 5.0), f'{counted} not counted'
            assert self.counter(counted) == target
        elif answered:
            assert self.ros.spin_until(lambda: len(self.shares) > before, 5.0), f'no LoadShare after {arm}'
            self.ros.spin_for(0.02)
        else:
            self.ros.spin_for(0.2)
        new = self.shares[before:]
        for s in new:
            self.check(s)
        return new

    def check(self, s):
        """Invariants of every LoadShare."""
        assert all(math.isfinite(v) for v in (*s.shares, *s.capacities, *s.setpoints, s.demand))
        assert sum(s.setpoints) == pytest.approx(G, abs=1e-9)
        if s.stale:
            assert self.fresh_held is not None
            np.testing.assert_array_equal(s.shares, self.fresh_held.shares)
            np.testing.assert_array_equal(s.setpoints, self.fresh_held.setpoints)
        else:
            age = self.now - _seconds(s.header.stamp)
            assert -LAG_TOLERANCE - 1e-9 <= age <= TIMEOUT + 1e-9, f'fresh split from a capacity {age:.3f} s old'
            self.fresh_held = s

    def expect_fresh(self, shares, capacities):
        last = shares[-1]
        assert not last.stale, 'expected a fresh split'
        np.testing.assert_allclose(last.capacities, capacities)
        np.testing.assert_allclose(last.shares, np.array(capacities) / sum(capacities), atol=1e-12)
        return last

    def expect_stale(self, shares):
        assert shares and all(s.stale for s in shares), [s.stale for s in shares]

    def diagnosed(self, text):
        return self.ros.spin_until(lambda: diagnostics_matching(self.diagnostics, text), 5.0)


def test_faulty_capacity_streams_never_give_a_fresh_split_from_stale_data(ros, processes):
    """One load_sharing_node on sim time, fed capacities by hand, through every fault of a capacity stream in turn:
    none yet, normal, the node's clock lagging its capacities, delayed within and beyond the timeout, one arm
    dropped, an older sample after a newer one, a sample from the future, malformed capacities, the clock stepping
    back (far, and less than clock_lag_tolerance). Each case: which splits are fresh, which are held stale, what
    /diagnostics says; no fresh split ever uses a stale or rejected capacity."""
    node = start_load_sharing_node(processes, '-p', 'use_sim_time:=true')
    d = Driver(ros)
    d.wait_ready()

    # No capacity yet: the node is not silent on /diagnostics.
    for k in range(1, 5):
        d.clock(1.0 + 0.1 * k)
    assert d.diagnosed('no split yet: waiting for fresh capacities'), \
        [s.message for a in d.diagnostics for s in a.status]

    # Normal: both arms at the clock's time.
    t = 10.0
    d.clock(t)
    d.send('right_arm', 90.0, t, answered=False)      # no split until both arms are there
    assert d.shares == []
    d.expect_fresh(d.send('left_arm', 60.0, t), [60.0, 90.0])
    assert d.diagnosed('sharing load')

    # The node's clock lags its capacities (its /clock samples lost or late, as rclpy subscribes /clock best
    # effort: 125 ms were seen beside a CPU hog): capacities up to clock_lag_tolerance ahead of it are fresh,
    # one split per tick, and nothing is held while the other arm's capacity of the tick is on its way.
    # (Judged stale, a lockstep run would lose that tick's split, or get an extra stale one.)
    t = 10.5
    d.clock(t)
    d.send('right_arm', 90.0, t, answered=False)
    d.expect_fresh(d.send('left_arm', 60.0, t), [60.0, 90.0])
    for k in range(1, 9):                                              # up to 0.2 s ahead, the clock stays at t
        tick = t + 0.025 * k
        assert d.send('right_arm', 90.0 + k, tick, answered=False) == []
        split = d.expect_fresh(d.send('left_arm', 60.0, tick), [60.0, 90.0 + k])
        assert _seconds(split.header.stamp) == pytest.approx(tick, abs=1e-9)

    # Delayed within the timeout (50 ms old): used.
    t = 11.0
    d.clock(t)
    d.expect_stale(d.send('right_arm', 100.0, t - 0.05))            # left (10.0) is stale now
    d.expect_fresh(d.send('left_arm', 60.0, t - 0.05), [60.0, 100.0])

    # Delayed beyond the timeout (200 ms old): never used; the last fresh split is held.
    t = 12.0
    d.clock(t)
    d.expect_stale(d.send('right_arm', 110.0, t - 0.2))
    held = d.send('left_arm', 60.0, t)
    d.expect_stale(held)
    assert list(held[-1].capacities) == [60.0, 100.0]                # not 110 from the late sample
    assert d.diagnosed("stale capacity from ['right_arm']")

    # Dropped: the right arm goes silent. The left arm's next ticks wait for it (no split mixing the
    # left's new capacity with the right's old one); stale once its last sample is older than 75 ms.
    t = 13.0
    d.clock(t)
    d.send('right_arm', 90.0, t)
    d.expect_fresh(d.send('left_arm', 60.0, t), [60.0, 90.0])
    for dt, stale in ((0.025, False), (0.05, False), (0.07, False), (0.08, True), (0.15, True)):
        d.clock(t + dt)
        out = d.send('left_arm', 61.0, t + dt, answered=stale)
        if stale:
            d.expect_stale(out)
        else:
            assert out == [], 'a split before the right arm\'s capacity of the tick'
    d.expect_fresh(d.send('right_arm', 95.0, t + 0.15), [61.0, 95.0])   # back: the tick of both, at once

    # Out of order: a delayed older sample after a newer one is dropped (and reported).
    t = 14.0
    d.clock(t)
    d.send('right_arm', 90.0, t)
    d.expect_fresh(d.send('left_arm', 60.0, t), [60.0, 90.0])
    n_shares = len(d.shares)
    d.send('right_arm', 30.0, t - 0.02, answered=False, counted='out_of_order_capacities')   # seen dropped
    assert d.send('left_arm', 60.0, t, answered=False) == []         # the same tick again: nothing new
    assert d.send('left_arm', 60.0, t + 0.025, answered=False) == []   # waits for the right arm's tick
    d.expect_fresh(d.send('right_arm', 90.0, t + 0.025), [60.0, 90.0])  # still 90, never 30
    assert len(d.shares) == n_shares + 1     # the barrier: that split is the only one since the dropped one
    assert d.diagnosed('dropped out-of-order capacity of right_arm')

    # From the future (a publisher on another clock): not fresh, and not for the next 5 s either.
    t = 15.0
    d.clock(t)
    d.send('right_arm', 90.0, t)
    d.expect_fresh(d.send('left_arm', 60.0, t), [60.0, 90.0])
    d.expect_stale(d.send('right_arm', 80.0, t + 5.0))               # never part of a fresh split: held
    d.expect_stale(d.send('left_arm', 60.0, t + 0.025))              # its tick waits for a fresh right one
    d.clock(t + 1.0)
    d.expect_stale(d.send('left_arm', 60.0, t + 1.0))

    # Malformed capacities: rejected, nothing published from them, each one on /diagnostics.
    t = 17.0
    d.clock(t)
    d.send('right_arm', 90.0, t)
    d.expect_fresh(d.send('left_arm', 60.0, t), [60.0, 90.0])
    n_rejected = len(diagnostics_matching(d.diagnostics, 'rejected capacity'))
    n_shares = len(d.shares)
    for arm, f, direction in (('right_arm', math.nan, (0.0, 0.0, 1.0)), ('right_arm', math.inf, (0.0, 0.0, 1.0)),
                              ('left_arm', -math.inf, (0.0, 0.0, 1.0)), ('right_arm', 90.0, (0.0, 0.0, 2.0)),
                              ('right_arm', 90.0, (0.0, 0.0, 0.0)), ('left_arm', 60.0, (math.nan, 0.0, 1.0))):
        d.send(arm, f, t, direction=direction, answered=False, counted='rejected_capacities')   # seen refused
    assert len(diagnostics_matching(d.diagnostics, 'rejected capacity')) >= n_rejected + 6
    assert d.send('right_arm', 90.0, t + 0.025, answered=False) == []
    d.expect_fresh(d.send('left_arm', 62.0, t + 0.025), [62.0, 90.0])
    # the barrier: that split is the only one since the malformed capacities (none came from them)
    assert len(d.shares) == n_shares + 1, [(list(s.capacities), s.stale) for s in d.shares[n_shares:]]

    # The clock jumps back (the simulation restarted): the old samples are from the "future" now,
    # so stale; the new run's samples are accepted (not dropped as out of order) and split.
    t = 2.0
    d.clock(t)
    d.expect_stale(d.send('right_arm', 70.0, t))
    d.expect_fresh(d.send('left_arm', 70.0, t), [70.0, 70.0])
    # A step back smaller than clock_lag_tolerance (restarted 0.3 s earlier): the old samples are not from
    # another clock, yet the new run's are not out of order either: the step back makes every arm start over.
    t = 1.7
    d.clock(t)
    d.expect_stale(d.send('right_arm', 75.0, t))
    d.expect_fresh(d.send('left_arm', 75.0, t), [75.0, 75.0])

    assert node.poll() is None, processes.dump()
    values = {kv.key: kv.value for a in d.diagnostics for s in a.status for kv in s.values}
    assert int(values['rejected_capacities']) >= 6 and int(values['out_of_order_capacities']) >= 1

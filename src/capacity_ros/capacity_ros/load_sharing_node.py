"""load_sharing_node: splits a carried load's weight between arms from their force capacities.

Subscribes ``/<arm>/capacity`` (capacity_msgs/ArmCapacity) for every arm; on every new capacity it
publishes ``/load_share`` (capacity_msgs/LoadShare) and each arm's ``/<arm>/force_setpoint``
(geometry_msgs/WrenchStamped: the force the hand applies on the object, in the arm's base frame,
along the capacity's direction). A capacity missing or older than ``capacity_timeout`` makes the
split stale: the last valid split is held and marked stale; nothing is ever published as NaN.
"""
import math

import numpy as np
from capacity_msgs.msg import ArmCapacity, LoadShare
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time

from capacity_core.load_sharing import STRATEGIES, evaluate_shares, limit_share_rate, split_load
from capacity_ros.diagnostics import StatusReporter
from capacity_ros.params import ParameterError, declare_parameters
from capacity_ros.runtime import run_node
from capacity_ros.spin import spin_lean

CAPACITY_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
SETPOINT_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

PARAMETERS = {
    'arms': (['left_arm', 'right_arm'], 'Arm namespaces; capacities are read from /<arm>/capacity'),
    'object_mass': (12.0, 'kg, mass of the carried object'),
    'gravity': (9.81, 'm/s^2, gravitational acceleration'),
    'strategy': ('adaptive', 'adaptive: shares proportional to capacity (the paper); constant: constant_shares'),
    'constant_shares': (None, 'Shares of the constant strategy (sum 1); unset: equal shares'),
    'capacity_timeout': (0.075, 's, a capacity older than this is stale (default: 3 periods at 40 Hz)'),
    'safety_margin': (0.0, 'In [0, 1): a setpoint counts as feasible only within (1 - margin) of capacity'),
    'max_share_rate': (0.0, '1/s, largest change of any share per second (0: no limit)'),
    'arm_discovery_timeout': (15.0, 's (wall), exit with an error if an arm has no capacity publisher by then (0: never)'),
}


class LoadSharingNode(Node):
    """Computes lambda_i and the force setpoints of all arms."""

    def __init__(self, **kwargs):
        super().__init__('load_sharing_node', **kwargs)
        p = declare_parameters(self, PARAMETERS)
        self.arms = list(p['arms'] or [])   # rclpy gives None for an empty list ('arms:=[]')
        if not self.arms or len(set(self.arms)) != len(self.arms) or not all(self.arms):
            raise ParameterError(f"parameter 'arms' must list distinct, non-empty arm names, got {self.arms}")
        # `not 0 < x < inf` also rejects NaN (every comparison with NaN is false)
        if not 0.0 < p['object_mass'] < math.inf:
            raise ParameterError(f"parameter 'object_mass' must be finite and > 0 kg, got {p['object_mass']}")
        if not 0.0 < p['gravity'] < math.inf:
            raise ParameterError(f"parameter 'gravity' must be finite and > 0, got {p['gravity']}")
        if p['strategy'] not in STRATEGIES:
            raise ParameterError(f"parameter 'strategy' must be one of {STRATEGIES}, got '{p['strategy']}'")
        if not 0.0 < p['capacity_timeout'] < math.inf:
            raise ParameterError(f"parameter 'capacity_timeout' must be finite and > 0, got {p['capacity_timeout']}")
        if not p['max_share_rate'] >= 0.0:
            raise ParameterError(f"parameter 'max_share_rate' must be >= 0, got {p['max_share_rate']}")
        self.strategy = p['strategy']
        self.demand = p['object_mass'] * p['gravity']
        self.margin = p['safety_margin']
        self.max_share_rate = p['max_share_rate']
        self.timeout = p['capacity_timeout']
        self.constant_shares = None if p['constant_shares'] is None else np.asarray(p['constant_shares'], float)
        try:   # validate shares and margin once, at start-up
            split_load(np.ones(len(self.arms)), self.demand, self.strategy, self.constant_shares, self.margin)
        except ValueError as err:
            raise ParameterError(f"parameters 'constant_shares' / 'safety_margin': {err}") from err

        self.latest = {arm: None for arm in self.arms}   # arm -> last valid ArmCapacity
        self.held = None         # (shares, setpoints, capacities, feasible, stamp, frames, directions)
        self.held_time = None    # node time the held split was computed
        self.stale_arms = []
        self.rejected = 0
        self.out_of_order = 0
        self.status = StatusReporter(self, 'load_sharing_node', hardware_id=','.join(self.arms))
        self.share_pub = self.create_publisher(LoadShare, '/load_share', 10)
        self.setpoint_pubs = {arm: self.create_publisher(WrenchStamped, f'/{arm}/force_setpoint', SETPOINT_QOS)
                              for arm in self.arms}
        for arm in self.arms:
            self.create_subscription(ArmCapacity, f'/{arm}/capacity',
                                     lambda msg, arm=arm: self.on_capacity(arm, msg), CAPACITY_QOS)
        # Detects capacities that stop arriving (no callback would fire otherwise).
        self.create_timer(self.timeout, self.on_watchdog)
        self.discovery_error = None
        if p['arm_discovery_timeout'] > 0.0:
            self.discovery_timer = self.create_timer(p['arm_discovery_timeout'], self.on_discovery_deadline,
                                                     clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'{self.strategy} split of {self.demand:.2f} N between {self.arms}')

    # --------------------------------------------------------------------------- callbacks
    def on_capacity(self, arm, msg):
        values = (msg.max_force, msg.min_force, msg.direction.x, msg.direction.y, msg.direction.z)
        if not all(np.isfinite(values)) or abs(np.linalg.norm(values[2:]) - 1.0) > 1e-6:
            self.rejected += 1
            self.status.report(DiagnosticStatus.WARN, f'rejected capacity of {arm}: non-finite value or '
                               'non-unit direction', force=True)
            return
        previous = self.latest[arm]
        if previous is not None and self._stamp_ns(msg) < self._stamp_ns(previous) \
                and not self._is_stale(previous):
            # A delayed sample arriving after a newer one: the newer one stays (the split never
            # goes back to superseded data). After a clock jump back the held one is stale.
            self.out_of_order += 1
            self.status.report(DiagnosticStatus.WARN, f'dropped out-of-order capacity of {arm} (stamped '
                               f'{self._stamp_ns(previous) - self._stamp_ns(msg)} ns before the held one)',
                               force=True)
            return
        self.latest[arm] = msg
        self.update()

    def on_discovery_deadline(self):
        """An arm named in 'arms' whose capacity topic nobody publishes is a configuration error."""
        self.discovery_timer.cancel()
        missing = [arm for arm in self.arms if self.count_publishers(f'/{arm}/capacity') == 0]
        if missing:
            self.discovery_error = ParameterError(
                f"parameter 'arms': no publisher on {[f'/{a}/capacity' for a in missing]} "
                f"(arms {self.arms}; is a capacity node running in each arm's namespace?)")

    def on_watchdog(self):
        if self.held is not None and self._stale_arms():
            self.update()
        elif self.held is None:   # no split yet: say why on /diagnostics (else the node is silent)
            waiting = self._stale_arms()
            self.status.report(DiagnosticStatus.WARN, f'no split yet: waiting for fresh capacities from {waiting}')

    # --------------------------------------------------------------------------- the split
    @staticmethod
    def _stamp_ns(msg):
        return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec

    def _age(self, msg):
        stamp = Time.from_msg(msg.header.stamp, clock_type=self.get_clock().clock_type)
        return (self.get_clock().now() - stamp).nanoseconds * 1e-9

    def _is_stale(self, msg):
        # Older than the timeout, or stamped more than the timeout in the future (a clock jump back,
        # e.g. a restarted simulation, or a publisher on another clock): such a sample would
        # otherwise count as fresh until the clock caught up with it.
        return abs(self._age(msg)) > self.timeout

    def _stale_arms(self):
        return [arm for arm, msg in self.latest.items() if msg is None or self._is_stale(msg)]

    def update(self):
        stale = self._stale_arms()
        if stale != self.stale_arms:
            if stale:
                self.status.report(DiagnosticStatus.WARN, f'stale capacity from {stale}: holding the last valid split')
            self.stale_arms = stale
        if stale:
            if self.held is not None:
                self.publish(*self.held, stale=True)
            return
        msgs = [self.latest[arm] for arm in self.arms]
        capacities = np.array([m.max_force for m in msgs])
        split = split_load(capacities, self.demand, self.strategy, self.constant_shares, self.margin)
        now = self.get_clock().now()
        shares = split.shares
        if self.held is not None and self.max_share_rate > 0.0:
            dt = (now - self.held_time).nanoseconds * 1e-9
            shares = limit_share_rate(self.held[0], split.shares, self.max_share_rate, dt)
            split = evaluate_shares(shares, capacities, self.demand, self.margin)
        setpoints, feasible = split.setpoints, split.feasible
        stamp = min((m.header.stamp for m in msgs), key=lambda s: (s.sec, s.nanosec))
        self.held = (shares, setpoints, capacities, feasible, stamp,
                     [m.header.frame_id for m in msgs], [m.direction for m in msgs])
        self.held_time = now
        self.publish(*self.held, stale=False)
        if not feasible:
            self.status.report(DiagnosticStatus.WARN,
                               f'infeasible: demand {self.demand:.1f} N, capacities {np.round(capacities, 1).tolist()} N')
        else:
            self.status.report(DiagnosticStatus.OK, 'sharing load')

    def publish(self, shares, setpoints, capacities, feasible, stamp, frames, directions, stale):
        share = LoadShare()
        share.header.stamp = stamp
        share.header.frame_id = 'world'
        share.strategy = self.strategy
        share.arms = self.arms
        share.shares = [float(v) for v in shares]
        share.capacities = [float(v) for v in capacities]
        share.setpoints = [float(v) for v in setpoints]
        share.demand = float(self.demand)
        share.total_capacity = float(np.maximum(capacities, 0.0).sum())
        share.feasible = feasible
        share.stale = stale
        self.share_pub.publish(share)
        for arm, setpoint, frame, direction in zip(self.arms, setpoints, frames, directions):
            wrench = WrenchStamped()
            wrench.header.stamp = stamp
            wrench.header.frame_id = frame
            wrench.wrench.force.x = float(setpoint * direction.x)
            wrench.wrench.force.y = float(setpoint * direction.y)
            wrench.wrench.force.z = float(setpoint * direction.z)
            self.setpoint_pubs[arm].publish(wrench)

    def diagnostic_values(self):
        values = {'strategy': self.strategy, 'demand_N': f'{self.demand:.3f}',
                  'stale_arms': ','.join(self.stale_arms), 'rejected_capacities': self.rejected,
                  'out_of_order_capacities': self.out_of_order}
        if self.held is not None:
            values.update(shares=np.round(self.held[0], 4).tolist(), feasible=self.held[3])
        return values


def spin_until_configuration_error(node):
    """Spin; a configuration problem found after discovery (see on_discovery_deadline) ends the node."""
    spin_lean(node, until=lambda: node.discovery_error is not None)
    if node.discovery_error is not None:
        raise node.discovery_error


def main(args=None):
    run_node(LoadSharingNode, 'load_sharing_node', args, spin=spin_until_configuration_error)


if __name__ == '__main__':
    main()

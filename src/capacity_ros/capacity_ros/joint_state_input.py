"""The joint-state intake every per-arm node shares (capacity_node, polytope_markers, posture_node).

:class:`ArmStateInput` turns a ``sensor_msgs/JointState`` into the model's joint order
(``capacity_core.joint_positions_from_names``: any name order; NaN, inf, a wrong length, unknown,
missing or duplicate joints are refused, the joint named), keeps the latest accepted sample with its
stamp (the sample's time: what outputs are stamped with and what staleness is measured from), and
for a refused sample logs a throttled warning and forces a WARN diagnostic; the node keeps running.
"""
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.time import Time

import capacity_core

__all__ = ['ArmStateInput']


class ArmStateInput:
    """Latest accepted joint state of one arm.

    Parameters
    ----------
    node : rclpy.node.Node
        Its clock measures the sample's age; its logger gets the warnings.
    robot : capacity_core.RobotModel
    status : capacity_ros.diagnostics.StatusReporter
        Where a refused sample is reported (WARN, forced).
    velocities : bool
        Also map ``velocity`` (rad/s) into :attr:`dq` (then a sample without valid velocities is
        refused) and differentiate it into :attr:`ddq` (rad/s², between consecutive samples).
    efforts : bool
        Also map ``effort`` (Nm, the joint torque sensors) into :attr:`tau`; a sample without usable
        efforts is still taken (``tau`` None, a throttled warning if they are present but bad).
    clock_lag_tolerance : float
        s, a sample stamped up to this far ahead of the node's clock is usable. Under ``use_sim_time``
        the node's clock is the last /clock message, which rclpy subscribes best effort with depth 1:
        on a loaded machine it lags the joint states (measured 125 ms beside a CPU hog), and judging
        such a sample "in the future" with the staleness timeout would lose a lockstep tick.
        Further ahead, the sample is from another clock.

    Attributes
    ----------
    q, dq, ddq, tau : ndarray, shape (n,), or None
        Latest accepted positions (rad), velocities, accelerations, efforts (None until known).
    stamp : rclpy.time.Time or None
        Header stamp of the latest accepted sample, on the node's clock type.
    accepted, rejected : int
        Samples taken / refused so far (a node's ``accepted_samples`` / ``rejected_samples`` on
        /diagnostics: what shows that a sample was handled when nothing else is published for it).
    """

    def __init__(self, node, robot, status, velocities=False, clock_lag_tolerance=1.0, efforts=False):
        self.node = node
        self.robot = robot
        self.status = status
        self.velocities = velocities
        self.efforts = efforts
        self.clock_lag_tolerance = float(clock_lag_tolerance)
        self.q = self.dq = self.ddq = self.tau = None
        self.stamp = None
        self.accepted = self.rejected = 0
        self._fresh = False
        self._last_now = None

    def accept(self, msg):
        """Take ``msg`` (sensor_msgs/JointState) as the latest sample, or refuse it; True if accepted."""
        try:
            q = capacity_core.joint_positions_from_names(self.robot, msg.name, msg.position)
            dq = None
            if self.velocities:
                dq = capacity_core.joint_positions_from_names(self.robot, msg.name, msg.velocity)
        except ValueError as err:
            self.rejected += 1
            text = f'rejected joint state: {err}'
            self.node.get_logger().warning(text, throttle_duration_sec=1.0)
            self.status.report(DiagnosticStatus.WARN, text, force=True)
            return False
        # The header stamp is the sample's time (0 is a valid sim time): outputs are stamped with it and
        # its age decides staleness. An unstamped driver therefore shows up as stale on /diagnostics.
        stamp = Time.from_msg(msg.header.stamp, clock_type=self.node.get_clock().clock_type)
        if dq is not None and self.dq is not None and self.stamp is not None:
            dt = (stamp - self.stamp).nanoseconds * 1e-9
            self.ddq = (dq - self.dq) / dt if dt > 0.0 else self.ddq
        self.q, self.dq, self.stamp = q, dq, stamp
        self.tau = self._efforts(msg) if self.efforts else None
        self._fresh = True
        self.accepted += 1
        return True

    def _efforts(self, msg):
        if not len(msg.effort):
            return None
        try:
            return capacity_core.joint_positions_from_names(self.robot, msg.name, msg.effort)
        except ValueError as err:
            self.node.get_logger().warning(f'joint state efforts unusable (no measured wrench): {err}',
                                           throttle_duration_sec=5.0)
            return None

    def age(self):
        """s, the node clock's now minus the latest sample's stamp (None before the first sample)."""
        if self.stamp is None:
            return None
        return (self.node.get_clock().now() - self.stamp).nanoseconds * 1e-9

    def problem(self, timeout):
        """Why the latest sample cannot be used now ('' if it can): none yet, older than ``timeout`` s,
        or stamped more than ``clock_lag_tolerance`` s ahead of the node's clock (another clock; else it
        would stay fresh until the clock got there). The node's clock stepping back (a restarted
        simulation) forgets the sample."""
        now = self.node.get_clock().now()
        stepped_back = self._last_now is not None and now < self._last_now
        self._last_now = now
        if stepped_back and self.stamp is not None:
            self.q = self.dq = self.ddq = self.tau = None
            self.stamp = None
            self._fresh = False
            return 'the clock stepped back (a restarted simulation?): the joint state before it is dropped'
        if self.stamp is None:
            return 'no joint state received yet'
        age = (now - self.stamp).nanoseconds * 1e-9
        if age > timeout:
            return (f'joint state stale ({age:.3f} s old > {timeout:g} s; '
                    'is the driver stamping its joint states, on the same clock?)')
        if -age > self.clock_lag_tolerance:
            return (f'joint state stamped {-age:.3f} s in the future (> clock_lag_tolerance '
                    f'{self.clock_lag_tolerance:g} s; a clock jump back, or a driver on another clock?)')
        return ''

    def take_fresh(self):
        """True once per accepted sample: whether one arrived since the last call."""
        fresh, self._fresh = self._fresh, False
        return fresh

"""A small diagnostics publisher: one DiagnosticStatus per node on /diagnostics.

Published once a second (steady clock, so it keeps reporting when sim time pauses) and at once
when the level changes or a caller forces it (e.g. a rejected sample).
"""
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType

__all__ = ['StatusReporter']

LEVEL_NAMES = {DiagnosticStatus.OK: 'OK', DiagnosticStatus.WARN: 'WARN',
               DiagnosticStatus.ERROR: 'ERROR', DiagnosticStatus.STALE: 'STALE'}


class StatusReporter:
    """Keeps the node's current level and message and publishes them on ``/diagnostics``.

    ``node.diagnostic_values()``, if defined, supplies key/values appended to every status.
    """

    def __init__(self, node, name, hardware_id='', period_s=1.0):
        self.node = node
        self.name = name
        self.hardware_id = hardware_id
        self.level = None
        self.message = ''
        self.publisher = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        node.create_timer(period_s, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def report(self, level, message, force=False):
        changed = level != self.level or message != self.message and level != DiagnosticStatus.OK
        self.level, self.message = level, message
        if changed or force:
            if level != DiagnosticStatus.OK:
                self.node.get_logger().warning(message, throttle_duration_sec=1.0)
            self.publish()

    def publish(self):
        if self.level is None:
            return
        status = DiagnosticStatus(level=self.level, name=self.name, message=self.message,
                                  hardware_id=self.hardware_id)
        values = getattr(self.node, 'diagnostic_values', lambda: {})()
        status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.node.get_clock().now().to_msg()
        self.publisher.publish(array)

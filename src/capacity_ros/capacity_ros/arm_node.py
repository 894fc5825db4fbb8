"""What every per-arm node of capacity_ros shares (``capacity_node``, ``polytope_markers``, ``posture_node``): the
arm's name, its status on ``/diagnostics``, its joint-state input and what an accepted sample triggers.

Each node keeps its own trigger policy (a timer on the latest sample, every sample, a grid of stamps) and its tick;
:class:`ArmNode` holds the part that was the same in all three.
"""
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from capacity_ros.diagnostics import StatusReporter
from capacity_ros.joint_state_input import ArmStateInput

__all__ = ['ArmNode', 'arm_name']


def arm_name(node, given=''):
    """The arm's name: ``given``, else the last token of the node's namespace (``/cell_b/left_arm``: left_arm)."""
    return given or node.get_namespace().rstrip('/').rsplit('/', 1)[-1] or 'arm'


class ArmNode(Node):
    """A node of one arm, in the arm's namespace. :meth:`start_arm` gives it :attr:`status` (``/diagnostics``, named
    ``'<kind>: <arm>'``), :attr:`input` (an :class:`~capacity_ros.joint_state_input.ArmStateInput` fed by
    ``joint_states``, in the robot's joint order) and :attr:`sample_trigger`: what an accepted joint state runs
    (None: nothing, the node's own timer takes the latest sample)."""

    def start_arm(self, kind, robot, *, sample_trigger=None, depth=10, **input_options):
        """Status, input and the ``joint_states`` subscription (reliable, ``depth``); ``input_options`` go to
        :class:`~capacity_ros.joint_state_input.ArmStateInput` (velocities, efforts, clock_lag_tolerance)."""
        if not getattr(self, 'arm', None):
            self.arm = arm_name(self)
        self.status = StatusReporter(self, f'{kind}: {self.arm}', hardware_id=self.arm)
        self.input = ArmStateInput(self, robot, self.status, **input_options)
        self.sample_trigger = sample_trigger
        self.create_subscription(JointState, 'joint_states', self.on_joint_state,
                                 QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE))

    def on_joint_state(self, msg):
        if self.input.accept(msg) and self.sample_trigger is not None:
            self.sample_trigger()

    def new_grid_period(self, period_ns):
        """Whether the latest accepted sample is the first of a period of ``period_ns`` of the samples' stamps (the
        stamp_grid trigger: one tick per period, from the first sample at or after each multiple; a stamp that went
        back starts a period too)."""
        index = self.input.stamp.nanoseconds // period_ns
        previous = getattr(self, '_grid_index', None)
        if index == previous:
            return False
        warn_missed_periods(self, previous, index)
        self._grid_index = index
        return True


def warn_missed_periods(node, previous, index):
    """stamp_grid: say when periods of the stamps went by without a sample (the node's output for each is missing:
    its input history overflowed, or the source skipped them), instead of leaving the gaps unexplained."""
    if previous is not None and index > previous + 1:
        node.get_logger().warning(f'stamp_grid: {index - previous - 1} period(s) without a sample before this one '
                                  '(no output for them: the node fell behind its input history, or its source '
                                  'skipped them)', throttle_duration_sec=5.0)

"""posture_node: one arm uses its redundancy to raise its own capacity and stay off its joint limits.

Subscribes ``joint_states`` (sensor_msgs/JointState, mapped by joint name) and publishes
``posture_target`` (sensor_msgs/JointState, ``position`` by joint name, stamped with the joint
state it was computed from) at ``rate_hz`` (or on every sample with ``trigger: joint_state``), and
``/diagnostics``. The arm's torque controller follows it with its null-space posture term (the
simulation: ``/<arm>/posture_target``). Run one per arm, in the arm's namespace::

    ros2 run capacity_ros posture_node --ros-args -r __ns:=/left_arm --params-file config/posture.yaml

Each update is :class:`capacity_core.posture.PostureOptimizer` at the sample's joint angles (null-space ascent of
the capacity along ``direction`` minus a joint-limit barrier; the algorithm and its parameters are documented there,
the parameters below are its arguments).

A bad joint state (NaN, missing/unknown joints) or a stale one publishes nothing (a warning, the
diagnostics say why); the controller then holds the last target.

The arm's model (:mod:`capacity_ros.robot_params`, shared by the per-arm nodes): ``robot_description`` (the
URDF string) > ``urdf_path`` > ``robot_description_topic`` > the built-in ``robot``; with a URDF the arm's
joints are the chain to ``tip_frame`` whose names start with ``joint_prefix``, the others (fingers) locked
at ``locked_position``::

    ros2 run capacity_ros posture_node --ros-args -r __ns:=/left_arm \\
        -p robot_description:="$(cat left_fr3.urdf)" -p joint_prefix:=left_fr3_
"""
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from capacity_core.posture import PostureOptimizer
from capacity_ros.arm_node import ArmNode, arm_name
from node_runtime.params import ParameterError, declare_parameters, warn_unknown_parameters
from capacity_ros.robot_params import robot_from_parameters, robot_parameters
from node_runtime.compose import Component
from node_runtime.runtime import run_node
from node_runtime.spin import spin_lean

__all__ = ['PostureNode', 'main']

TARGET_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
TRIGGERS = ('timer', 'joint_state')

# Every parameter is read-only: the node reads them once, at start-up.
PARAMETERS = {
    'arm': ('', 'Arm name for logs and diagnostics; empty: the last token of the node namespace '
                '(/cell_b/left_arm: left_arm)'),
    **robot_parameters(builtin='panda (needs one redundant joint: 7 joints, 6-D tip)', tip='Frame that must not move'),
    'direction': ([0.0, 0.0, 1.0], 'Unit direction (base frame) of the capacity to raise (default: up)'),
    'trigger': ('timer', 'timer: one posture_target per tick at rate_hz from the latest sample; '
                         'joint_state: one per accepted sample', {'choices': TRIGGERS}),
    'rate_hz': (10.0, 'Hz, timer: rate of posture_target (node clock: sim time under use_sim_time)',
                {'range': (0.1, 1000.0)}),
    'gain': (0.01, 'rad per (N/rad): step s = gain * df/ds along the unit null vector before the bound',
             {'range': (0.0, 1.0)}),
    'max_step': (0.05, 'rad, bound of |s| per update (the 2-norm of the joint step)', {'range': (0.0, 0.5)}),
    'fd_step': (0.001, 'rad, h of the central difference along the null vector', {'range': (1e-6, 0.1)}),
    'max_lead': (0.3, 'rad, bound of the target\'s lead ahead of q along the null vector: while the gradient '
                      'keeps its sign each update adds its step to the lead left by the last one, until the '
                      'posture spring overcomes the joints\' stiction (0: q_target = q + s n, no build-up)',
                 {'range': (0.0, 1.0)}),
    'limit_margin': (0.3, 'rad, the joint-limit barrier rises within this distance of a limit',
                     {'range': (0.001, 3.0)}),
    'limit_weight': (50.0, 'N, the barrier at a limit (a joint at its limit costs this much capacity)',
                     {'range': (0.0, 1e6)}),
    'limit_guard': (0.02, 'rad, a target never enters this band before a limit (unless q already is there: '
                          'then it only moves out)', {'range': (0.0, 0.5)}),
    'line_search': (4, 'Halvings of s at most until the objective rises (0: take the gradient step as is)',
                    {'range': (0, 20)}),
    'tcp_correction': (2, 'Gauss-Newton iterations putting the tip back where it was at q (0: none)',
                       {'range': (0, 10)}),
    'joint_state_timeout': (0.1, 's, a joint state older than this is stale: nothing is published',
                            {'range': (0.001, 60.0)}),
    'clock_lag_tolerance': (1.0, "s, a joint state stamped up to this much ahead of the node's clock is used (under "
                                 'use_sim_time /clock is received best effort and lags on a loaded machine); '
                                 'further ahead it is from another clock', {'range': (0.0, 60.0)}),
}


class PostureNode(ArmNode):
    """Publishes the posture target of one arm from its joint states."""

    def __init__(self, **kwargs):
        super().__init__('posture_node', **kwargs)
        p = declare_parameters(self, PARAMETERS, read_only=True)
        self.arm = arm_name(self, p['arm'])
        robot, source = robot_from_parameters(self, p)
        direction = np.asarray(p['direction'], dtype=float)
        if direction.shape != (3,) or not abs(np.linalg.norm(direction) - 1.0) <= 1e-6:   # NaN too
            raise ParameterError(f"parameter 'direction' must be a unit 3-vector, got {p['direction']}")
        if not p['limit_guard'] < p['limit_margin']:
            raise ParameterError(f"parameter 'limit_guard' ({p['limit_guard']:g} rad) must be smaller than "
                                 f"'limit_margin' ({p['limit_margin']:g} rad)")
        try:
            self.optimizer = PostureOptimizer(
                robot, direction, gain=p['gain'], max_step=p['max_step'], fd_step=p['fd_step'],
                limit_margin=p['limit_margin'], limit_weight=p['limit_weight'], limit_guard=p['limit_guard'],
                line_search=p['line_search'], tcp_correction=p['tcp_correction'], max_lead=p['max_lead'])
        except ValueError as err:
            raise ParameterError(f"parameter '{source}': {err}") from err
        self.robot = robot
        self.timeout = p['joint_state_timeout']
        self.published = 0
        self.last = None
        self.last_compute_time = 0.0

        self.target_pub = self.create_publisher(JointState, 'posture_target', TARGET_QOS)
        self.start_arm('posture_node', robot, sample_trigger=self.on_tick if p['trigger'] == 'joint_state' else None,
                       clock_lag_tolerance=p['clock_lag_tolerance'])
        if self.sample_trigger is None:
            self.create_timer(1.0 / p['rate_hz'], self.on_tick)
        trigger = f"{p['rate_hz']:g} Hz" if self.sample_trigger is None else 'on every joint state'
        self.get_logger().info(
            f"{self.arm}: {robot.name} tip '{robot.tip_frame}', raising the capacity along {direction.tolist()}, "
            f"{trigger}, gain {p['gain']:g} rad/(N/rad), max step {p['max_step']:g} rad, limit barrier "
            f"{p['limit_weight']:g} N within {p['limit_margin']:g} rad")
        warn_unknown_parameters(self)

    def on_tick(self):
        problem = self.input.problem(self.timeout)
        if problem:
            self.status.report(DiagnosticStatus.WARN, problem)
            return
        t0 = time.perf_counter()
        try:
            step = self.optimizer.step(self.input.q, None if self.last is None else self.last.q_target)
        except Exception as err:   # never let one sample stop the node
            self.status.report(DiagnosticStatus.ERROR, f'posture step failed: {err!r}', force=True)
            return
        if not np.all(np.isfinite(step.q_target)):
            self.status.report(DiagnosticStatus.WARN, 'non-finite posture target: not published', force=True)
            return
        msg = JointState()
        msg.header.stamp = self.input.stamp.to_msg()
        msg.name = list(self.robot.joint_names)
        msg.position = step.q_target.tolist()
        self.target_pub.publish(msg)
        self.last_compute_time = time.perf_counter() - t0
        self.published += 1
        self.last = step
        if step.sigma_min < 1e-3:
            self.status.report(DiagnosticStatus.WARN, f'near a singular configuration (sigma_min '
                               f'{step.sigma_min:.1e}): the null space is not one-dimensional')
        else:
            self.status.report(DiagnosticStatus.OK, 'publishing posture targets')

    def diagnostic_values(self):
        values = {'published': self.published, 'accepted_samples': self.input.accepted,
                  'rejected_samples': self.input.rejected,
                  'last_compute_time_s': f'{self.last_compute_time:.2e}'}
        if self.last is not None:
            values.update(capacity_N=f'{self.last.capacity:.2f}', barrier_N=f'{self.last.barrier:.2f}',
                          gradient_N_per_rad=f'{self.last.gradient:.2f}', step_rad=f'{self.last.s:.4f}')
        return values


COMPONENT = Component(PostureNode)   # composable: node_runtime.compose


def main(args=None):
    run_node(PostureNode, 'posture_node', args, spin=spin_lean)


if __name__ == '__main__':
    main()

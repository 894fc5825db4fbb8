"""capacity_node: one arm's residual force capacity along a task-space direction, at a fixed rate.

Subscribes ``joint_states`` (sensor_msgs/JointState, mapped by joint name), publishes ``capacity``
(capacity_msgs/ArmCapacity, stamped with the joint state's time, with the tip frame's pose from the
same forward kinematics: what the load-sharing node needs for the hand moments) and
``/diagnostics``. ``trigger`` timer: exactly one capacity per tick of ``rate_hz``, from the latest
sample, whatever the arrival order of samples and /clock; ``trigger`` joint_state: one per sample
(a lockstep simulation publishing one sample per period gets one capacity per period from exactly
that sample). Run one per arm, in the arm's namespace::

    ros2 run capacity_ros capacity_node --ros-args -r __ns:=/left_arm --params-file config/capacity.yaml

The arm's model (:mod:`capacity_ros.robot_params`, shared by the per-arm nodes): ``robot_description`` (the
URDF string) > ``urdf_path`` > ``robot_description_topic`` > the built-in ``robot``; with a URDF the arm's
joints are the chain to ``tip_frame`` whose names start with ``joint_prefix``, the others (fingers) locked
at ``locked_position``::

    ros2 run capacity_ros capacity_node --ros-args -r __ns:=/left_arm \\
        -p robot_description:="$(cat left_fr3.urdf)" -p joint_prefix:=left_fr3_
"""
import time

import numpy as np
import pinocchio as pin
from capacity_msgs.msg import ArmCapacity
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.qos import QoSProfile, ReliabilityPolicy

import capacity_core
from capacity_ros.arm_node import ArmNode, arm_name
from node_runtime.params import ParameterError, declare_parameters, warn_unknown_parameters
from capacity_ros.robot_params import base_frame_of, robot_from_parameters, robot_parameters
from node_runtime.compose import Component
from node_runtime.runtime import run_node
from node_runtime.spin import spin_lean

# 250 ms of the sim's 200 Hz samples: a node stalled that long (a loaded machine) still takes the sample of
# each stamp_grid tick, instead of finding it overwritten.
JOINT_STATE_DEPTH = 50
CAPACITY_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

TRIGGERS = ('timer', 'joint_state', 'stamp_grid')

# Every parameter is read-only: the node reads them once, at start-up (`ros2 param set` refuses them).
PARAMETERS = {
    'arm': ('', 'Arm name written into ArmCapacity.arm; empty: the last token of the node namespace '
                '(/cell_b/left_arm: left_arm)'),
    **robot_parameters(),
    'base_frame': ('', 'frame_id of ArmCapacity: the arm base frame the direction is expressed in (the URDF root '
                       'link the kinematics is computed in); empty: that root link\'s name (Panda: panda_link0)'),
    'direction': ([0.0, 0.0, 1.0], 'Unit direction of the force, in the base frame (default: up)'),
    'trigger': ('timer', 'timer: exactly one ArmCapacity per tick at rate_hz, from the latest sample (the paper: '
                         '40 Hz); joint_state: one per accepted sample, computed on arrival (the driver\'s rate; '
                         'what a lockstep simulation that publishes one sample per period uses); stamp_grid: one '
                         'per 1/rate_hz of the samples\' stamps, from the first sample at or after each multiple, '
                         'computed on arrival (stamps as even as the samples\', however they are delivered)',
                {'choices': TRIGGERS}),
    'rate_hz': (40.0, 'Hz, timer: rate of ArmCapacity (node clock: sim time under use_sim_time)',
                {'range': (0.1, 10000.0)}),
    'tau_min': (None, 'Nm, lower joint torque limits in model joint order; unset: minus the URDF effort limits'),
    'tau_max': (None, 'Nm, upper joint torque limits in model joint order; unset: the URDF effort limits'),
    'include_gravity': (True, 'Residual capacity: subtract the gravity torque g(q)'),
    'include_dynamics': (False, 'Residual capacity: subtract M(q) qdd + C(q, qd) qd '
                                '(qdd from differentiated velocities)'),
    'nominal_wrench': ([0.0, 0.0, 0.0], 'N, nominal force the hand already applies (subtracted as J^T f_n)'),
    'joint_state_timeout': (0.1, 's, a joint state older than this is stale: nothing is published',
                            {'range': (0.001, 60.0)}),
    'clock_lag_tolerance': (1.0, "s, a joint state stamped up to this much ahead of the node's clock is used (under "
                                 'use_sim_time /clock is received best effort and lags on a loaded machine); '
                                 'further ahead it is from another clock', {'range': (0.0, 60.0)}),
    'measured_wrench': (True, 'Also publish the hand wrench the joint torque sensors see (joint_states effort = the '
                              'link-side torques tau_J, as franka_ros2 publishes them; static: J^T w = tau_J - g(q)) '
                              'in ArmCapacity, for the load estimate; nothing when the joint states carry no efforts'),
    'torque_sensor_std': (0.5, 'Nm, one standard deviation of each joint torque measurement (an assumption: offsets '
                               'of a few tenths of a Nm after warm-up), the measured wrench\'s covariance',
                          {'range': (0.0, 100.0)}),
    'wrench_polytope': (True, 'Also publish the residual wrench polytope (H-rep: the 6 x n tip Jacobian and the '
                              'residual torque bounds) in ArmCapacity, for the optimal load sharing'),
}


class CapacityNode(ArmNode):
    """Publishes the residual maximum/minimum force of one arm along ``direction``."""

    def __init__(self, **kwargs):
        super().__init__('capacity_node', **kwargs)
        p = declare_parameters(self, PARAMETERS, read_only=True)
        self.arm = arm_name(self, p['arm'])
        self.robot, source = robot_from_parameters(self, p)
        self.data = self.robot.create_data()
        self.direction = np.asarray(p['direction'], dtype=float)
        if self.direction.shape != (3,) or not abs(np.linalg.norm(self.direction) - 1.0) <= 1e-6:  # NaN too
            raise ParameterError(f"parameter 'direction' must be a unit 3-vector, got {p['direction']}")
        self.include_gravity = p['include_gravity']
        self.include_dynamics = p['include_dynamics']
        self.nominal_wrench = np.asarray(p['nominal_wrench'], dtype=float)
        if self.nominal_wrench.shape != (3,) or not np.all(np.isfinite(self.nominal_wrench)):
            raise ParameterError(f"parameter 'nominal_wrench' must be 3 finite numbers, got {p['nominal_wrench']}")
        self.base_frame = base_frame_of(self.robot, p['base_frame'])
        self.wrench_polytope = p['wrench_polytope']
        self.timeout = p['joint_state_timeout']

        self.published = 0
        self.last_compute_time = 0.0

        self.measured_wrench = p['measured_wrench']
        self.torque_sensor_std = p['torque_sensor_std']
        self.capacity_pub = self.create_publisher(ArmCapacity, 'capacity', CAPACITY_QOS)
        # what an accepted joint state triggers (the timer trigger: nothing, the next tick uses it)
        self.start_arm('capacity_node', self.robot, depth=JOINT_STATE_DEPTH,
                       sample_trigger={'timer': None, 'joint_state': self.on_tick,
                                       'stamp_grid': self.on_grid_sample}[p['trigger']],
                       velocities=self.include_dynamics, clock_lag_tolerance=p['clock_lag_tolerance'],
                       efforts=self.measured_wrench)
        self.grid_period_ns = int(round(1e9 / p['rate_hz']))
        if p['trigger'] == 'timer':
            self.create_timer(1.0 / p['rate_hz'], self.on_tick)
        elif p['trigger'] == 'stamp_grid':   # no sample, no capacity: say so at the same rate
            self.create_timer(1.0 / p['rate_hz'], self.report_input_problem)
        trigger = {'timer': f"{p['rate_hz']:g} Hz", 'joint_state': 'on every joint state',
                   'stamp_grid': f"{p['rate_hz']:g} Hz of joint-state stamps"}[p['trigger']]
        self.get_logger().info(
            f"{self.arm}: {self.robot.name} ({source}), joints {', '.join(self.robot.joint_names)}"
            f"{' (locked: ' + ', '.join(self.robot.locked_joints) + ')' if self.robot.locked_joints else ''}, "
            f"tip '{self.robot.tip_frame}' in '{self.base_frame}', direction {self.direction.tolist()}, "
            f"{trigger}, limits [{', '.join(f'{v:g}' for v in self.robot.tau_max)}] Nm")
        warn_unknown_parameters(self)

    # --------------------------------------------------------------------------- callbacks
    def on_grid_sample(self):
        if self.new_grid_period(self.grid_period_ns):
            self.on_tick()

    def report_input_problem(self):
        """True (and a WARN diagnostic) if the latest sample is missing or stale."""
        problem = self.input.problem(self.timeout)
        if problem:
            self.status.report(DiagnosticStatus.WARN, problem)
        return bool(problem)

    def on_tick(self):
        if self.report_input_problem():
            return
        t0 = time.perf_counter()
        cap = self.compute_capacity()
        if not (np.isfinite(cap.max_force) and np.isfinite(cap.min_force)):
            # Exactly singular along the direction: no joint torque resists it. Never publish inf.
            self.status.report(DiagnosticStatus.WARN, 'singular configuration: the force along the direction '
                               'loads no joint (unbounded capacity); not published')
            return
        msg = ArmCapacity()
        msg.header.stamp = self.input.stamp.to_msg()
        msg.header.frame_id = self.base_frame
        msg.arm = self.arm
        msg.direction.x, msg.direction.y, msg.direction.z = (float(v) for v in self.direction)
        msg.max_force = float(cap.max_force)
        msg.min_force = float(cap.min_force)
        msg.limiting_joint = self.robot.joint_names[cap.limiting_joint_max] if cap.limiting_joint_max >= 0 else ''
        if self.wrench_polytope:
            self._fill_wrench_polytope(msg)
        if self.measured_wrench and self.input.tau is not None:
            self._fill_measured_wrench(msg)
        self._fill_tcp_pose(msg.tcp_pose)
        self.last_compute_time = msg.compute_time = time.perf_counter() - t0
        self.capacity_pub.publish(msg)
        self.published += 1
        if cap.feasible:
            self.status.report(DiagnosticStatus.OK, 'publishing capacity')
        else:
            self.status.report(DiagnosticStatus.WARN, 'the residual terms (gravity ...) alone exceed the torque '
                               f'limits: max_force {cap.max_force:.1f} N')

    def _fill_wrench_polytope(self, msg):
        """J6 (LOCAL_WORLD_ALIGNED: base axes) and tau limits minus the same bias as the capacity."""
        model, data, q = self.robot.model, self.data, self.input.q
        J6 = pin.computeFrameJacobian(model, data, q, self.robot.tip_frame_id, pin.LOCAL_WORLD_ALIGNED)
        bias = self.residual_bias()
        msg.wrench_jacobian = J6.ravel().tolist()
        msg.residual_min = (self.robot.tau_min - bias).tolist()
        msg.residual_max = (self.robot.tau_max - bias).tolist()

    def _fill_measured_wrench(self, msg):
        """The hand wrench the torque sensors see (capacity_core.measured_hand_wrench), base axes."""
        model, data, q = self.robot.model, self.data, self.input.q
        J6 = pin.computeFrameJacobian(model, data, q, self.robot.tip_frame_id, pin.LOCAL_WORLD_ALIGNED)
        g = capacity_core.gravity_torque(self.robot, data, q)
        w, cov = capacity_core.measured_hand_wrench(J6, self.input.tau, g, self.torque_sensor_std)
        msg.measured_wrench = w.tolist()
        msg.measured_wrench_covariance = cov.ravel().tolist()

    def _fill_tcp_pose(self, pose):
        """The tip frame's pose in the base frame, from the forward kinematics compute_capacity ran."""
        placement = pin.updateFramePlacement(self.robot.model, self.data, self.robot.tip_frame_id)
        pose.position.x, pose.position.y, pose.position.z = (float(v) for v in placement.translation)
        x, y, z, w = pin.Quaternion(placement.rotation).coeffs()
        pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = \
            float(x), float(y), float(z), float(w)

    def residual_bias(self):
        """The configured residual terms at the latest sample, one law for the capacity and the wrench polytope:
        [g(q)] [+ M ddq + C dq] [+ J^T f_nominal] (capacity_core.residual_bias)."""
        f_nominal = self.nominal_wrench if np.any(self.nominal_wrench) else None
        return capacity_core.residual_bias(self.robot, self.data, self.input.q, dq=self.input.dq, ddq=self.input.ddq,
                                           f_nominal=f_nominal, include_gravity=self.include_gravity)

    def compute_capacity(self):
        """The residual capacity at the latest sample, with the configured residual terms."""
        q, dq, ddq = self.input.q, self.input.dq, self.input.ddq     # dq, ddq None unless include_dynamics
        if self.include_gravity:   # the fast path: g [+ M ddq + C dq] [+ J^T f_n] in one pinocchio call
            f_nominal = self.nominal_wrench if np.any(self.nominal_wrench) else None
            return capacity_core.arm_capacity_along(self.robot, self.data, q, self.direction,
                                                    dq=dq, ddq=ddq, f_nominal=f_nominal)
        J = capacity_core.task_jacobian(self.robot, self.data, q)
        return capacity_core.max_force_along(J, self.direction, self.robot.tau_min, self.robot.tau_max,
                                             self.residual_bias())

    def diagnostic_values(self):
        return {'published': self.published, 'accepted_samples': self.input.accepted,
                'rejected_samples': self.input.rejected,
                'last_compute_time_s': f'{self.last_compute_time:.2e}'}


COMPONENT = Component(CapacityNode)   # composable: node_runtime.compose


def main(args=None):
    run_node(CapacityNode, 'capacity_node', args, spin=spin_lean)


if __name__ == '__main__':
    main()

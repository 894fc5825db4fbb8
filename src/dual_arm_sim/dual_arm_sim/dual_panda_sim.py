"""dual_panda_sim: the simulated pair of torque-controlled Pandas — what a robot driver exposes.

A thin ROS node: it wires the topics below to the run protocol (:mod:`dual_arm_sim.lockstep`: lockstep
chunk boundaries, free run, start-up, no ROS inside) and the MuJoCo simulation
(:class:`dual_arm_sim.simulation.DualArmSimulation`, 1 kHz physics and per-arm torque loops); the
messages are built and read by :mod:`dual_arm_sim.conversions`. Physics and ROS callbacks share one
thread (see :meth:`DualPandaSim.spin`): inputs are taken from their subscriptions directly whenever
the sim waits or between chunks, and an executor serves the rest of the node (parameter services
...) every 50 ms.

Publishes (sim time, ``world`` frame unless noted)
    ``/clock`` (rosgraph_msgs/Clock), ``/<arm>/joint_states`` (sensor_msgs/JointState,
    ``panda_joint1..7``; effort = the link-side joint torque sensors, a Panda's ``tau_J`` as franka_ros2
    publishes it: under the brakes they measure what the brakes hold, see :mod:`dual_arm_sim.torque_sensor`),
    ``/<arm>/commanded_torque`` (sensor_msgs/JointState, effort = the torque law's output before any
    limiting; 0 while braked or stopped),
    ``/<arm>/tracking_error`` (geometry_msgs/Vector3Stamped, grasp point minus TCP, m),
    ``/object/pose`` and ``/object/target_pose`` (geometry_msgs/PoseStamped),
    ``/object/operator_wrench`` (geometry_msgs/WrenchStamped: what the simulated person applies
    on the object, world frame, at its centre of mass — so a bag shows who carried the load),
    ``/<arm>/reflex`` (capacity_msgs/ReflexEvent, transient local; ``reason`` says which limit),
    ``/<arm>/grasp_state`` (capacity_msgs/GraspState, at the telemetry rate: the hand's wrench on the
    object against its grasp wrench set, the handle's slip in the fingers with the peaks of every 1 ms
    step since the previous message, the grasp's failure; TCP frame).
Subscribes
    ``/<arm>/force_setpoint`` (geometry_msgs/WrenchStamped: force the hand applies on the object
    and moment about its TCP, arm base frame; held until the next one; NaN/inf rejected with a
    throttled log line), ``/<arm>/posture_target`` (sensor_msgs/JointState, positions by joint
    name: the controller's null-space posture target, applied on arrival; bad ones rejected).
Services
    ``error_recovery`` (std_srvs/Trigger; franka_ros2's error recovery): after a reflex, every stopped arm is
    re-armed, its brakes stay on for ``recovery_hold`` s, then its torque loop resumes on the held setpoints
    (:meth:`dual_arm_sim.simulation.DualArmSimulation.recover`); refused, with the reason, when no arm is stopped.
    The run has failed all the same: its reflexes stay published and in the summary.

Every topic but ``/clock`` is relative to the node's namespace (``/<arm>/...`` and ``/object/...`` in the
root namespace, ``/cell_b/<arm>/...`` with ``-r __ns:=/cell_b``); ``/clock`` is global by convention,
so two simulations in one ROS domain would fight over it: one simulated cell per domain.

Start-up: the arms start with their brakes on (motors off, like a Panda before its controller
starts). The simulation waits (``startup_timeout``) until every arm's joint_states has a
subscriber and every force_setpoint a publisher (and, with ``wait_for_posture_targets``, every
posture_target a publisher), then runs; the brakes release and the torque loops start as soon as
setpoints for every arm have arrived (not before ``start_hold``: the load-sharing node's ``object_mass:
estimate`` weighs the object meanwhile through the joint torque sensors). The scenario clock starts at that moment, and
the run lasts ``duration`` s of sim time after it; then the node exits with code 0.

Modes
    free run (default): as fast as possible (``real_time_factor`` 0) or at that real-time factor.
    ``lockstep:=true`` (deterministic): the sim advances in chunks of ``lockstep_period`` (25 ms = the
    40 Hz capacity period). At each chunk boundary t it publishes joint_states(t) first, then
    /clock(t), then the telemetry; then it waits until it holds a setpoint for every arm stamped
    >= t (the capacity nodes stamp capacities with the joint-state time they used, the
    load-sharing node stamps setpoints with it) — with ``wait_for_posture_targets:=true`` also
    every arm's posture target stamped >= t (posture nodes with ``trigger:=joint_state``) —,
    applies them and steps the next chunk (with ``lockstep_latency`` L > 0: it steps L first, on the held
    inputs while the chain computes, then waits for and applies them: they act from t + L, as a real
    chain's latency makes them). A wait longer than ``lockstep_timeout`` (wall) logs a
    warning (at most one a second) and continues with the inputs held. Same inputs -> the same
    trajectory, independent of machine load.

Run statistics: when the node ends (the run's end, Ctrl-C, SIGTERM, a failure) and ``run_stats_file`` is
set, it writes the run's statistics there as one JSON object (:meth:`dual_arm_sim.lockstep.Runner.statistics`;
written to a temporary file, then renamed): ``lockstep_timeouts`` (every lockstep wait that timed out,
whatever the throttled warning shows), ``sim_time`` and ``scenario_time`` (s), ``released``, the wall
times ``physics_s``, ``publishing_s``, ``waiting_s`` after the brake release, ``setpoints_applied`` (one per
arm and boundary after the release) and ``setpoint_age_mean_ms`` / ``setpoint_age_max_ms``. The experiment reads its
``lockstep_timeouts`` from there.
"""

from __future__ import annotations

import json
import os
import sys
import time
from typing import List

from capacity_msgs.msg import ArmCapacity as ArmCapacityMsg
from capacity_msgs.msg import GraspState as GraspStateMsg
from capacity_msgs.msg import ReflexEvent as ReflexEventMsg
from geometry_msgs.msg import PoseStamped, Vector3Stamped, WrenchStamped
import rclpy.logging
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage

from node_runtime.params import ParameterError, declare_parameters, warn_unknown_parameters
from node_runtime.runtime import run_node
from node_runtime.spin import InputWait, new_executor, serve_ready

from . import conversions as conv
from .config import load_config
from .lockstep import Runner, RunSettings, is_whole_ms
from .scenario import load_scenario
from .description import prefixed_urdf
from .model import panda_urdf_path
from .simulation import DualArmSimulation, RecoveryError
from .tf_tree import TfTree

STATE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
CLOCK_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
SETPOINT_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
TF_STATIC_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
REFLEX_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)

# Every parameter is read-only (read once at start-up); ranges are in the descriptors, the checks they
# cannot express (rates dividing 1000 Hz, whole milliseconds, files) in _check_parameters.
PARAMETERS = {
    'sim_config': ('', 'Path of sim.yaml (model, gains, default scenario); empty: '
                       '<repo>/config/sim.yaml'),
    'scenario': ('', 'Path of the operator scenario YAML; empty: the one sim.yaml names'),
    'object_description': ('', 'Path of the object description (mass, size, grasp type, grasps); empty: '
                               'the one sim.yaml names (config/object.yaml)'),
    'object_mass': (0.0, 'kg, the true mass of the carried object (> 0) overriding the object '
                         'description; 0: the description\'s (the load-sharing node has its own, '
                         'nominal, object_mass: a mismatch is a model error)', {'range': (0.0, 1000.0)}),
    'ideal': (False, 'true: idealised robots for comparison (no friction, delay or torque-rate '
                     'limit, brakes of unlimited torque, ground-truth object state, no position/velocity '
                     'reflex or supervisor, operator 150 N / 25 Nm) for comparison'),
    'operator_model': ('', "the simulated operator: 'ideal' (a 1 kHz PD on the true state at the centre of mass) "
                           "or 'person' (a handle, soft intrinsic impedance, delayed voluntary correction); "
                           "empty: sim.yaml's operator.model", {'choices': ('', 'ideal', 'person')}),
    'operator_delay': (-1.0, "s, the person's reaction time (a multiple of 1 ms); negative: sim.yaml's "
                             "operator.person.delay", {'range': (-1.0, 2.0)}),
    'follow': ('', "the pair's co-manipulation (sim.yaml controller.follow: hold the box, follow a push): "
                   "'enabled', 'disabled', or empty: sim.yaml's", {'choices': ('', 'enabled', 'disabled')}),
    'plant_mismatch': ('', "the simulated links and torque sensors differ from the URDF (sim.yaml plant_mismatch, "
                           "dual_arm_sim.plant_mismatch): 'enabled', 'disabled', or empty: sim.yaml's",
                       {'choices': ('', 'enabled', 'disabled')}),
    'plant_mismatch_seed': (-1, "seed of the plant mismatch's draw; negative: sim.yaml's", {'range': (-1, 2**31 - 1)}),
    'lockstep': (False, 'true: deterministic lockstep, waits at every chunk boundary for '
                        'setpoints stamped >= it; false: free run'),
    'real_time_factor': (1.0, 'free run only: target sim time / wall time (1 = like the real '
                              'robots); 0 = as fast as possible (the 40 Hz capacity chain may '
                              'then fall behind and go stale: use lockstep for experiments)',
                         {'range': (0.0, 1000.0)}),
    'joint_state_rate': (200.0, 'Hz of sim time, free run: joint_states and /clock (must divide '
                                '1000 Hz; a multiple of the capacity nodes\' 40 Hz, so that their ticks fall '
                                'on samples, 25 ms apart). Lockstep publishes them at the chunk boundaries only',
                         {'range': (0.001, 1000.0)}),
    'telemetry_rate': (40.0, 'Hz of sim time for commanded_torque, tracking_error and the '
                              'object poses (must divide 1000 Hz and, in lockstep, the chunk)',
                       {'range': (0.001, 1000.0)}),
    'lockstep_period': (0.025, 's of sim time per lockstep chunk (the 40 Hz capacity period; a multiple of '
                               'the 1 ms step)', {'range': (0.001, 10.0)}),
    'lockstep_latency': (0.0, 's of sim time, lockstep: the capacity chain\'s latency. The inputs computed '
                              'from the state of a chunk boundary t act from t + lockstep_latency; the '
                              'physics steps that long on the held ones while the chain computes (0: at t '
                              'itself, the sim waiting for them; a multiple of the 1 ms step, at most '
                              'lockstep_period)', {'range': (0.0, 10.0)}),
    'lockstep_timeout': (1.0, 's wall to wait at a chunk boundary for setpoints before a '
                              'warning; the sim then continues with the held setpoints',
                         {'range': (0.001, 3600.0)}),
    'min_state_subscribers': (1, 'Matched subscribers each arm\'s joint_states needs before the sim '
                                 'starts (the experiment counts them in its table of nodes: capacity node, '
                                 'bag recorder, posture and marker nodes)', {'range': (0, 1000)}),
    'min_clock_subscribers': (0, 'Matched /clock subscribers needed before the sim starts (the '
                                 'experiment counts them in its table of nodes)', {'range': (0, 1000)}),
    'start_hold': (0.0, 's of sim time the arms stay on their brakes before a setpoint may release them (the '
                        "load-sharing node's object_mass: estimate weighs the object meanwhile, through the "
                        'joint torque sensors: longer than its mass_estimate_duration); lockstep: rounded up to '
                        'a chunk boundary', {'range': (0.0, 60.0)}),
    'startup_timeout': (30.0, 's wall to wait for subscribers/publishers and the first '
                              'setpoints before starting anyway (with a warning)', {'range': (0.001, 3600.0)}),
    'duration': (-1.0, 's of sim time to run after the brakes release; < 0: the scenario\'s '
                       'duration; 0: until shut down. Then the node exits with code 0',
                 {'range': (-1.0e9, 1.0e9)}),
    'pace_start_hold': (False, 'lockstep, with start_hold: wait at each boundary of the hold for every arm\'s '
                               '<arm>/capacity stamped >= it (the capacity nodes\' ArmCapacity), so the load-sharing '
                               "node's weighing sees every boundary's state whatever the machine's load"),
    'recovery_hold': (0.1, 's of sim time an error recovery keeps the brakes on (motors off) before the torque '
                           'loops resume', {'range': (0.0, 10.0)}),
    'world_frame': ('world', 'frame_id of the object poses and tracking errors'),
    'run_stats_file': ('', 'Path of a JSON file the node writes the run\'s statistics into when it ends '
                           '(lockstep_timeouts, sim and wall times, setpoint ages: see the module doc); its '
                           'folder must exist. Empty: none'),
    'wait_for_posture_targets': (False, 'lockstep only: also wait at every chunk boundary t for each arm\'s '
                                        '/<arm>/posture_target stamped >= t (posture nodes with '
                                        'trigger:=joint_state), so runs with posture nodes are reproducible; '
                                        'false: posture targets are applied when they arrive'),
}



def _sim_config(p):
    """The simulation's configuration: sim.yaml and the object description, with the parameters' overrides."""
    try:
        config = load_config(p['sim_config'] or None, p['object_description'] or None)
        if p['object_mass'] > 0.0:
            config = config.with_mass(p['object_mass'])
        if p['ideal']:
            config = config.ideal()
        config = config.with_operator(p['operator_model'] or None,
                                      p['operator_delay'] if p['operator_delay'] >= 0.0 else None)
        if p['follow']:
            config = config.with_follow(p['follow'] == 'enabled')
        if p['plant_mismatch'] or p['plant_mismatch_seed'] >= 0:
            enabled = p['plant_mismatch'] == 'enabled' if p['plant_mismatch'] else config.plant_mismatch.enabled
            config = config.with_plant_mismatch(enabled, p['plant_mismatch_seed'] if p['plant_mismatch_seed'] >= 0
                                                else None)
    except (ValueError, OSError) as err:   # ConfigError, YAML and file errors
        raise ParameterError(f"parameter 'sim_config': {err}") from err
    return config


def _check_parameters(p) -> None:
    """What the descriptors' ranges cannot express."""
    for name in ('joint_state_rate', 'telemetry_rate'):
        rate = p[name]
        if abs(1000.0 / rate - round(1000.0 / rate)) > 1e-9:
            raise ParameterError(f"parameter '{name}' must divide 1000 Hz, got {rate}")
    per = p['lockstep_period']
    if not is_whole_ms(per):
        raise ParameterError(f"parameter 'lockstep_period' must be a positive multiple of "
                             f"1 ms, got {per}")
    latency = p['lockstep_latency']
    if not is_whole_ms(latency) or latency > per + 1e-12:
        raise ParameterError(f"parameter 'lockstep_latency' must be a multiple of 1 ms within [0, lockstep_period "
                             f"= {per:g}] s, got {latency}")
    for name in ('sim_config', 'scenario', 'object_description'):
        if p[name] and not os.path.isfile(p[name]):
            raise ParameterError(f"parameter '{name}': no such file '{p[name]}'")
    folder = os.path.dirname(p['run_stats_file']) or '.'
    if p['run_stats_file'] and not os.path.isdir(folder):
        raise ParameterError(f"parameter 'run_stats_file': no such folder '{folder}'")


class DualPandaSim(Node):
    """The simulation node: ROS on one side of :class:`~dual_arm_sim.lockstep.Runner`, the physics on
    the other; the node itself is the runner's :class:`~dual_arm_sim.lockstep.Transport`."""

    # s wall: the executor serves the rest (parameter services, QoS events) this often: each
    # serve rebuilds its wait set of every entity of the node (~1 ms), 20 times a second was 1 CPU s in 8
    SERVE_PERIOD = 0.25

    @staticmethod
    def _operator_text(op) -> str:
        caps = f'≤ {op.force_max:g} N, ≤ {op.torque_max:g} Nm'
        if op.model == 'person':
            return (f'operator: a person at the handle {list(op.person.handle)} m, '
                    f'{op.person.delay * 1e3:g} ms reaction, {caps}')
        return f'operator: ideal PD, {caps}'

    def __init__(self, **kwargs):
        super().__init__('dual_panda_sim', **kwargs)
        p = declare_parameters(self, PARAMETERS, read_only=True)
        _check_parameters(p)
        self.p = p
        config = _sim_config(p)
        try:
            scenario = load_scenario(p['scenario'] or config.scenario_path)
            self.sim = DualArmSimulation(config, scenario, start_braked=True)
        except (ValueError, OSError) as err:   # ScenarioError, unreachable poses, file errors
            raise ParameterError(f"parameter 'scenario': {err}") from err
        self.arms = list(self.sim.arm_names)
        self.dt_ns = int(round(self.sim.model.opt.timestep * 1e9))
        settings = self._run_settings(p, scenario)
        self.frame = p['world_frame']
        self._log_start(p, config, scenario, settings)
        self._create_interfaces()
        self.runner = Runner(self.sim, self, settings, self.arms, _StopSafeLogger(self), clock=time.monotonic)
        self._stop = False
        self._first_states_acked = False
        self._executor = None                     # set by spin(): physics and callbacks share it
        self._capacity_subs = []
        if settings.pace_hold:   # the start hold's pacing only (a robot does not read capacities)
            self._capacity_subs = [self.create_subscription(
                ArmCapacityMsg, f'{arm}/capacity', lambda msg, a=arm: self.runner.capacities.put(
                    a, conv.stamp_ns(msg.header.stamp), None), SETPOINT_QOS) for arm in self.arms]
        self._inputs = InputWait(self, self._setpoint_subs + self._posture_subs + self._capacity_subs)
        warn_unknown_parameters(self)

    def _run_settings(self, p, scenario) -> RunSettings:
        """The run protocol's settings (steps of 1 ms) from the parameters; a ParameterError names a bad one."""
        dt = self.sim.model.opt.timestep
        chunk = int(round(p['lockstep_period'] / dt))
        tel_every = int(round(1.0 / (p['telemetry_rate'] * dt)))
        if p['lockstep'] and chunk % tel_every:
            raise ParameterError(f"parameter 'telemetry_rate' ({p['telemetry_rate']} Hz) must "
                                 f"divide the lockstep chunk ({p['lockstep_period']} s)")
        dur = scenario.duration if p['duration'] < 0 else p['duration']
        return RunSettings(
            dt_ns=self.dt_ns, lockstep=p['lockstep'], chunk=chunk, telemetry_every=tel_every,
            joint_state_every=int(round(1.0 / (p['joint_state_rate'] * dt))),
            duration_steps=int(round(dur / dt)) if dur > 0 else None,
            lockstep_timeout=p['lockstep_timeout'], startup_timeout=p['startup_timeout'],
            real_time_factor=p['real_time_factor'],
            wait_for_posture_targets=p['wait_for_posture_targets'] and p['lockstep'],
            serve_period=self.SERVE_PERIOD,
            latency_steps=int(round(p['lockstep_latency'] / dt)) if p['lockstep'] else 0,
            hold_steps=int(round(p['start_hold'] / dt)),
            pace_hold=p['pace_start_hold'] and p['lockstep'] and p['start_hold'] > 0.0)

    def _log_start(self, p, config, scenario, settings) -> None:
        self.get_logger().info(
            f"scenario '{scenario.name}' ({scenario.duration:g} s), object {config.model.obj.mass:g}"
            f" kg held by {self._grasp_text(config)}, {'lockstep' if p['lockstep'] else 'free run'}, "
            f"joint_state_rate {p['joint_state_rate']:g} Hz, "
            f"{'IDEAL hardware' if p['ideal'] else 'realistic hardware'} ({self._operator_text(config.operator)}; "
            "the pair "
            f"{'follows a push' if config.controller.follow.enabled else 'leaves position and yaw to the operator'})"
            + (f'; PLANT MISMATCH seed {config.plant_mismatch.seed}' if config.plant_mismatch.enabled else '')
            + (f", chain latency {p['lockstep_latency'] * 1e3:g} ms" if settings.latency_steps else '')
            + (', waiting for posture targets' if settings.wait_for_posture_targets else ''))

    def _create_interfaces(self) -> None:
        """The robot's topics (per arm, the object's, TF, the URDFs) and the error-recovery service."""
        self.clock_pub = self.create_publisher(Clock, '/clock', CLOCK_QOS)
        self.js_pub, self.cmd_pub, self.err_pub, self.reflex_pub, self.grasp_pub = {}, {}, {}, {}, {}
        self._setpoint_subs, self._posture_subs = [], []
        for arm in self.arms:
            self.js_pub[arm] = self.create_publisher(JointState, f'{arm}/joint_states', STATE_QOS)
            self.cmd_pub[arm] = self.create_publisher(JointState, f'{arm}/commanded_torque', STATE_QOS)
            self.err_pub[arm] = self.create_publisher(Vector3Stamped, f'{arm}/tracking_error', STATE_QOS)
            self.reflex_pub[arm] = self.create_publisher(ReflexEventMsg, f'{arm}/reflex', REFLEX_QOS)
            self.grasp_pub[arm] = self.create_publisher(GraspStateMsg, f'{arm}/grasp_state', STATE_QOS)
            self._setpoint_subs.append(self.create_subscription(
                WrenchStamped, f'{arm}/force_setpoint', lambda msg, a=arm: self.on_setpoint(a, msg),
                SETPOINT_QOS))
            self._posture_subs.append(self.create_subscription(
                JointState, f'{arm}/posture_target', lambda msg, a=arm: self.on_posture_target(a, msg),
                SETPOINT_QOS))
        self.operator_pub = self.create_publisher(WrenchStamped, 'object/operator_wrench', STATE_QOS)
        self.pose_pub = self.create_publisher(PoseStamped, 'object/pose', STATE_QOS)
        self.target_pub = self.create_publisher(PoseStamped, 'object/target_pose', STATE_QOS)
        # TF (global names by convention, like /clock): the bases once, latched; the links and the box with
        # the telemetry. Frames are the MuJoCo bodies, i.e. the URDF's links with each arm's prefix.
        self.tf_tree = TfTree(self.sim.model, root=self.frame)
        self.tf_pub = self.create_publisher(TFMessage, '/tf', TF_QOS)
        self._tf_buffer = conv.TfMessageBuffer(self.tf_tree.moving_frames)
        self.tf_static_pub = self.create_publisher(TFMessage, '/tf_static', TF_STATIC_QOS)
        self.tf_static_pub.publish(conv.tf_message(conv.stamp_msg(0), self.tf_tree.static_edges(self.sim.data)))
        # each arm's URDF with its links named as the TF frames (RViz RobotModel, Foxglove), latched
        urdf = self.sim.built.spec.urdf_path or panda_urdf_path()
        self.description_pubs = {arm: self.create_publisher(String, f'{arm}/robot_description', TF_STATIC_QOS)
                                 for arm in self.arms}
        for arm, pub in self.description_pubs.items():
            pub.publish(String(data=prefixed_urdf(urdf, self.sim.built.arms[arm].prefix)))

        # franka_ros2's error recovery, as a Trigger: after a reflex, brakes -> hold -> resume
        # (DualArmSimulation.recover)
        self.create_service(Trigger, 'error_recovery', self.on_error_recovery)

    @staticmethod
    def _grasp_text(config) -> str:
        g = config.model.grasp
        if config.model.grasp_type == 'parallel_gripper':
            return f'parallel grippers ({g.grip_force:g} N per pad, friction {g.friction:g})'
        return 'fixtures (weld)'

    # ------------------------------------------------------------------ input
    def on_setpoint(self, arm: str, msg: WrenchStamped) -> None:
        try:
            stamp, wrench = conv.wrench_from_msg(msg)
        except ValueError as err:
            self.get_logger().warning(f'rejected wrench setpoint for {arm}: {err}', throttle_duration_sec=1.0)
            return
        self.runner.setpoints.put(arm, stamp, wrench)

    def on_error_recovery(self, request, response):
        """Re-arm the stopped arms (the run's verdict keeps its reflexes); refused, with the reason, if none is."""
        try:
            arms = self.sim.recover(self.p['recovery_hold'])
        except RecoveryError as err:
            response.success, response.message = False, str(err)
            self.get_logger().warning(f'error recovery refused: {err}')
            return response
        response.success = True
        response.message = (f"recovered {', '.join(arms)} at t={self.sim.time:.3f} s: brakes on for "
                            f"{self.p['recovery_hold']:g} s, then the torque loops resume on the held setpoints")
        self.get_logger().warning(response.message)
        return response

    def on_posture_target(self, arm: str, msg: JointState) -> None:
        """A null-space posture target (positions by joint name) for ``arm``'s controller.

        Applied at once: callbacks run only between physics chunks (lockstep: at the chunk boundary,
        while the sim waits), so the latest received is the one the next chunk follows. With
        ``wait_for_posture_targets`` the lockstep boundary t also waits for one stamped >= t. Bad ones
        are rejected with a throttled warning and the previous target is held.
        """
        try:
            stamp, q = conv.posture_target_from_msg(msg)
            self.sim.set_posture_target(arm, q)
        except (KeyError, ValueError) as err:
            self.get_logger().warning(f'rejected posture target for {arm}: {err}', throttle_duration_sec=1.0)
            return
        self.runner.postures.put(arm, stamp, q)

    # ------------------------------------------------------------------ the runner's transport
    def running(self) -> bool:
        return not self._stop and self.context.ok()

    def serve(self) -> None:
        """Let the executor run what is ready besides the inputs (the runner calls it every 50 ms)."""
        serve_ready(self._executor, self.context, max_callbacks=8)

    def take(self) -> int:
        return self._inputs.take()

    def wait(self, timeout: float) -> int:
        return self._inputs.wait(timeout)

    def missing_peers(self) -> List[str]:
        # Matched readers (not just graph entries), so the first samples reach every one.
        missing = [f'{self.js_pub[a].topic_name} subscribers' for a in self.arms
                   if self.js_pub[a].get_subscription_count() < self.p['min_state_subscribers']]
        missing += [f'{sub.topic_name} publisher' for a, sub in zip(self.arms, self._setpoint_subs)
                    if sub.get_publisher_count() == 0]
        if self.runner.settings.wait_for_posture_targets:
            missing += [f'{sub.topic_name} publisher' for a, sub in zip(self.arms, self._posture_subs)
                        if sub.get_publisher_count() == 0]
        if self.clock_pub.get_subscription_count() < self.p['min_clock_subscribers']:
            missing.append('/clock subscribers')
        return missing

    def publish_clock(self, t_ns: int) -> None:
        self.clock_pub.publish(conv.clock_msg(t_ns))

    def publish_state(self, step: int, joints: bool, telemetry: bool) -> None:
        """Publish the state at ``step``: joint_states, then /clock, then telemetry.

        /clock(t) follows the joint states of t at once (the capacity nodes' tick that it
        triggers computes from them; the telemetry, which nothing in the loop waits for, goes out
        while the chain computes). The first joint states are confirmed received (acknowledged)
        by every matched reader before the first /clock: a reader that is still completing
        discovery would get them late, after /clock, and its capacity node would tick on none.
        """
        st = self.sim.state()
        stamp = conv.stamp_msg(step * self.dt_ns)
        if joints:
            for arm in self.arms:
                a = st.arms[arm]
                self.js_pub[arm].publish(conv.joint_state_msg(stamp, a.position, a.velocity, a.measured_torque))
            if not self._first_states_acked:
                self._first_states_acked = True
                timeout = Duration(seconds=self.p['startup_timeout'])
                for arm in self.arms:
                    if not self.js_pub[arm].wait_for_all_acked(timeout):
                        self.get_logger().warning(f'first /{arm}/joint_states not acknowledged by '
                                                  'every subscriber')
            self.clock_pub.publish(Clock(clock=stamp))
        if telemetry:
            self._publish_telemetry(st, stamp)

    def _publish_telemetry(self, st, stamp) -> None:
        for arm in self.arms:
            a = st.arms[arm]
            self.cmd_pub[arm].publish(conv.joint_state_msg(stamp, effort=a.commanded))
            self.err_pub[arm].publish(conv.vector_msg(stamp, self.frame, a.tracking_error))
        self.operator_pub.publish(conv.wrench_msg(stamp, self.frame, st.operator_force, st.operator_torque))
        self.pose_pub.publish(conv.pose_msg(stamp, self.frame, st.object_position, st.object_quat))
        buf = self._tf_buffer
        self.tf_tree.moving_transforms(self.sim.data, buf.positions, buf.quats)
        self.tf_pub.publish(buf.fill(stamp))
        self.target_pub.publish(conv.pose_msg(stamp, self.frame, st.target_position, st.target_quat))
        grasp_type = self.sim.built.spec.grasp_type
        for arm, reading in self.sim.take_grasp_interval().items():
            frame = self.sim.built.arms[arm].prefix + 'panda_hand_tcp'
            self.grasp_pub[arm].publish(conv.grasp_state_msg(stamp, frame, arm, grasp_type, reading))

    def publish_reflexes(self, events) -> None:
        for ev in events:
            frame = self.sim.built.arms[ev.arm].prefix + 'panda_link0'
            self.reflex_pub[ev.arm].publish(conv.reflex_msg(ev, self.dt_ns, frame))
            self.get_logger().error(f'REFLEX {ev.arm} at t={ev.time:.3f} s: {ev.describe()}; the arm stopped, '
                                    'brakes hold (up to their holding torque). The run has failed.')

    # ------------------------------------------------------------------ the run
    def spin(self, executor=None) -> int:
        """Run the simulation to its end in this thread; returns the exit code (run_node's spin).

        Physics and ROS callbacks share one thread: the executor runs while the sim waits (for
        setpoints in lockstep, for wall time when paced) and between chunks (free run). A second
        thread would only contend for the GIL, and hand-offs between the two cost more than the
        callbacks themselves.
        """
        own = executor is None
        self._executor = new_executor(self) if own else executor
        try:
            code = self._run_guarded()
        finally:
            if own:
                self._executor.remove_node(self)
                self._executor.shutdown(timeout_sec=0.0)
        return code

    def _run_guarded(self) -> int:
        try:
            self.runner.run()
        except Exception as err:   # report, then let main() exit non-zero
            if not self.context.ok():   # Ctrl-C / external shutdown while publishing: not a failure
                return 0
            self.get_logger().fatal(f'simulation failed: {err!r}')
            return 1
        return 0

    def shutdown(self) -> None:
        """run_node's cleanup: the run statistics file first, then the last samples' delivery."""
        self._stop = True
        self._write_run_stats()
        # Reliable delivery of the last samples (the recorder's tail) before the writers go away;
        # after Ctrl-C the context is already shut down and nothing more can be sent.
        if self.context.ok():
            for pub in self.publishers:
                pub.wait_for_all_acked(Duration(seconds=2.0))

    def _write_run_stats(self) -> None:
        """The runner's statistics as JSON into ``run_stats_file`` (if set): a temporary file renamed, so a
        reader finds the whole object or none."""
        path = self.p['run_stats_file']
        if not path:
            return
        try:
            with open(f'{path}.tmp', 'w') as f:
                f.write(json.dumps(self.runner.statistics(), indent=2) + '\n')
            os.replace(f'{path}.tmp', path)
        except OSError as err:
            self.runner.log.warning(f"cannot write the run statistics to '{path}': {err}")


class _StopSafeLogger:
    """The node's logger while its context is up; once Ctrl-C / SIGTERM has shut it down (the run's report comes
    after), the same line on stderr: the node's logger would print 'Failed to publish log message to rosout'.

    rclpy keys a logger's severity and throttle state by the line that calls it, and refuses a second severity
    or filter there (ValueError): every line of the runner that logs gets a logger object of its own (the
    node's name), as if it called the node's logger itself."""

    def __init__(self, node):
        self.node = node
        self.logger = node.get_logger()
        self._by_caller = {}

    def _log(self, level, message, kwargs):
        if self.node.context.ok():
            caller = sys._getframe(2)           # the runner's line (through info / warning)
            key = (caller.f_code.co_filename, caller.f_lineno, level)
            if key not in self._by_caller:
                self._by_caller[key] = rclpy.logging.get_logger(self.logger.name)
            getattr(self._by_caller[key], level.lower())(message, **kwargs)
        else:
            print(f'[{level}] [{time.time():.9f}] [{self.logger.name}]: {message}', file=sys.stderr, flush=True)

    def info(self, message, **kwargs):
        self._log('INFO', message, kwargs)

    def warning(self, message, **kwargs):
        self._log('WARN', message, kwargs)


def main(args=None):
    run_node(DualPandaSim, 'dual_panda_sim', args, spin=DualPandaSim.spin,
             cleanup=DualPandaSim.shutdown)


if __name__ == '__main__':
    main()

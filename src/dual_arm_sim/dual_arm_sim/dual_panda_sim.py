"""dual_panda_sim: the simulated pair of torque-controlled Pandas — what a robot driver exposes.

The MuJoCo simulation (:class:`dual_arm_sim.simulation.DualArmSimulation`, 1 kHz physics and
per-arm torque loops) and the ROS callbacks share one thread (see :meth:`DualPandaSim.spin`):
setpoints are taken from their subscriptions directly whenever the sim waits or between chunks,
and an executor serves the rest of the node (parameter services ...) every 50 ms.

Publishes (sim time, ``world`` frame unless noted)
    ``/clock`` (rosgraph_msgs/Clock), ``/<arm>/joint_states`` (sensor_msgs/JointState,
    ``panda_joint1..7``; effort = applied motor torque), ``/<arm>/commanded_torque``
    (sensor_msgs/JointState, effort = the torque law's output before any limiting),
    ``/<arm>/tracking_error`` (geometry_msgs/Vector3Stamped, grasp point minus TCP, m),
    ``/object/pose`` and ``/object/target_pose`` (geometry_msgs/PoseStamped),
    ``/object/operator_wrench`` (geometry_msgs/WrenchStamped: what the simulated person applies
    on the object, world frame, at its centre of mass — so a bag shows who carried the load),
    ``/<arm>/reflex`` (capacity_msgs/ReflexEvent, transient local; ``reason`` says which limit).
Subscribes
    ``/<arm>/force_setpoint`` (geometry_msgs/WrenchStamped: force the hand applies on the object
    and moment about its TCP, arm base frame; held until the next one; NaN/inf rejected with a
    throttled log line).

Start-up: the arms start with their brakes on (motors off, like a Panda before its controller
starts). The simulation waits (``startup_timeout``) until every arm's joint_states has a
subscriber and every force_setpoint a publisher, then runs; the brakes release and the torque
loops start as soon as setpoints for every arm have arrived. The scenario clock starts at that
moment, and the run lasts ``duration`` s of sim time after it; then the node exits with code 0.

Modes
    free run (default): as fast as possible (``real_time_factor`` 0) or at that real-time factor.
    ``lockstep:=true`` (deterministic): the sim advances in chunks of ``lockstep_period`` (25 ms = the
    40 Hz capacity period). At each chunk boundary t it publishes joint_states(t) first, then
    /clock(t), then the telemetry; then it waits until it holds a setpoint for every arm stamped
    >= t (the capacity nodes stamp capacities with the joint-state time they used, the
    load-sharing node stamps setpoints with the older of those), applies them and steps the
    next chunk. A wait longer than ``lockstep_timeout`` (wall) logs a warning and continues with
    the setpoints held. Same inputs -> the same trajectory, independent of machine load.
"""

from __future__ import annotations

import math
import os
import time
from typing import Dict, Optional

import numpy as np
import rclpy
from rclpy.duration import Duration
from builtin_interfaces.msg import Time as TimeMsg
from capacity_msgs.msg import ReflexEvent as ReflexEventMsg
from geometry_msgs.msg import PoseStamped, Vector3Stamped, WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from node_runtime.params import ParameterError, declare_parameters
from node_runtime.runtime import run_node

from .config import load_config
from .model import JOINT_NAMES
from .scenario import load_scenario
from .simulation import DualArmSimulation

STATE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
CLOCK_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
SETPOINT_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
REFLEX_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)

PARAMETERS = {
    'sim_config': ('', 'Path of sim.yaml (model, gains, default scenario); empty: '
                       '<repo>/config/sim.yaml'),
    'scenario': ('', 'Path of the operator scenario YAML; empty: the one sim.yaml names'),
    'object_mass': (0.0, 'kg, the true mass of the carried object (> 0) overriding the object '
                         'description; 0: the description\'s (the load-sharing node has its own, '
                         'nominal, object_mass: a mismatch is a model error)'),
    'ideal': (False, 'true: the idealised robots of the first version (no friction, delay or torque-rate '
                     'limit, brakes of unlimited torque, ground-truth object state, no position/velocity '
                     'reflex or supervisor, operator 150 N / 25 Nm) for comparison'),
    'lockstep': (False, 'true: deterministic lockstep, waits at every chunk boundary for '
                        'setpoints stamped >= it; false: free run'),
    'real_time_factor': (1.0, 'free run only: target sim time / wall time (1 = like the real '
                              'robots); 0 = as fast as possible (the 40 Hz capacity chain may '
                              'then fall behind and go stale: use lockstep for experiments)'),
    'joint_state_rate': (100.0, 'Hz of sim time, free run: joint_states and /clock (must divide '
                                '1000 Hz). Lockstep publishes them at the chunk boundaries only'),
    'telemetry_rate': (40.0, 'Hz of sim time for commanded_torque, tracking_error and the '
                              'object poses (must divide 1000 Hz and, in lockstep, the chunk)'),
    'lockstep_period': (0.025, 's of sim time per lockstep chunk (the 40 Hz capacity period)'),
    'lockstep_timeout': (1.0, 's wall to wait at a chunk boundary for setpoints before a '
                              'warning; the sim then continues with the held setpoints'),
    'min_state_subscribers': (1, 'Matched subscribers each arm\'s joint_states needs before the sim '
                                 'starts (the experiment sets 2: capacity node and bag recorder)'),
    'min_clock_subscribers': (0, 'Matched /clock subscribers needed before the sim starts (the '
                                 'experiment sets 4: two capacity nodes, load sharing, recorder)'),
    'startup_timeout': (30.0, 's wall to wait for subscribers/publishers and the first '
                              'setpoints before starting anyway (with a warning)'),
    'duration': (-1.0, 's of sim time to run after the brakes release; < 0: the scenario\'s '
                       'duration; 0: until shut down. Then the node exits with code 0'),
    'world_frame': ('world', 'frame_id of the object poses and tracking errors'),
}


class _SubscriptionWait:
    """Waits for and takes the messages of a few subscriptions, without the executor.

    The sim's hot path is the lockstep wait for the next setpoints: rclpy's Python executor
    rebuilds a wait set of every entity of the node (publishers' event handlers, parameter
    services, ...) for each message, ~0.3-0.5 ms of CPU per message on this machine, which the
    capacity chain beside it needs. This wait set holds only the setpoint subscriptions and is
    built once; messages are taken and handed to the subscription's own callback, as the
    executor would (the executor still serves everything else, see DualPandaSim._serve).
    """

    def __init__(self, node: Node, subscriptions):
        self.subs = list(subscriptions)
        self.context = node.context
        self.wait_set = _rclpy.WaitSet(len(self.subs), 0, 0, 0, 0, 0, self.context.handle)

    def take(self) -> int:
        """Run the callback of every message that has arrived; returns how many."""
        n = 0
        for sub in self.subs:
            with sub.handle:
                while True:
                    info = sub.handle.take_message(sub.msg_type, sub.raw)
                    if info is None:
                        break
                    sub.callback(info[0])
                    n += 1
        return n

    def wait(self, timeout: float) -> int:
        """Take what has arrived; if nothing, wait up to ``timeout`` s for a message and take it."""
        n = self.take()
        if n or timeout <= 0.0:
            return n
        ws = self.wait_set
        with self.context.handle:
            ws.clear_entities()
            for sub in self.subs:
                ws.add_subscription(sub.handle)
            ws.wait(int(timeout * 1e9))
        return self.take()


def _stamp(step: int, dt_ns: int) -> TimeMsg:
    ns = step * dt_ns
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class DualPandaSim(Node):
    """The simulation node; the physics runs in :meth:`_run` on its own thread."""

    def __init__(self, **kwargs):
        super().__init__('dual_panda_sim', **kwargs)
        p = declare_parameters(self, PARAMETERS)
        self._validate(p)
        self.p = p
        try:
            config = load_config(p['sim_config'] or None)
            if p['object_mass'] > 0.0:
                config = config.with_mass(p['object_mass'])
            if p['ideal']:
                config = config.ideal()
        except (ValueError, OSError) as err:   # ConfigError, YAML and file errors
            raise ParameterError(f"parameter 'sim_config': {err}") from err
        try:
            scenario = load_scenario(p['scenario'] or config.scenario_path)
            self.sim = DualArmSimulation(config, scenario, start_braked=True)
        except (ValueError, OSError) as err:   # ScenarioError, unreachable poses, file errors
            raise ParameterError(f"parameter 'scenario': {err}") from err
        self.arms = list(self.sim.arm_names)
        self.dt_ns = int(round(self.sim.model.opt.timestep * 1e9))
        dt = self.sim.model.opt.timestep
        self.js_every = int(round(1.0 / (p['joint_state_rate'] * dt)))
        self.tel_every = int(round(1.0 / (p['telemetry_rate'] * dt)))
        self.chunk = int(round(p['lockstep_period'] / dt))
        if p['lockstep'] and self.chunk % self.tel_every:
            raise ParameterError(f"parameter 'telemetry_rate' ({p['telemetry_rate']} Hz) must "
                                 f"divide the lockstep chunk ({p['lockstep_period']} s)")
        dur = scenario.duration if p['duration'] < 0 else p['duration']
        self.duration_steps = int(round(dur / self.sim.model.opt.timestep)) if dur > 0 else None
        self.frame = p['world_frame']
        self.get_logger().info(
            f"scenario '{scenario.name}' ({scenario.duration:g} s), object {config.model.obj.mass:g}"
            f" kg, {'lockstep' if p['lockstep'] else 'free run'}, joint_state_rate {p['joint_state_rate']:g} Hz, "
            f"{'IDEAL hardware' if p['ideal'] else 'realistic hardware'} (operator ≤ "
            f"{config.operator.force_max:g} N, ≤ {config.operator.torque_max:g} Nm)")

        self.clock_pub = self.create_publisher(Clock, '/clock', CLOCK_QOS)
        self.js_pub, self.cmd_pub, self.err_pub, self.reflex_pub = {}, {}, {}, {}
        self._setpoint_subs = []
        self._posture_subs = []
        for arm in self.arms:
            self.js_pub[arm] = self.create_publisher(JointState, f'/{arm}/joint_states', STATE_QOS)
            self.cmd_pub[arm] = self.create_publisher(JointState, f'/{arm}/commanded_torque',
                                                      STATE_QOS)
            self.err_pub[arm] = self.create_publisher(Vector3Stamped, f'/{arm}/tracking_error',
                                                      STATE_QOS)
            self.reflex_pub[arm] = self.create_publisher(ReflexEventMsg, f'/{arm}/reflex',
                                                         REFLEX_QOS)
            self._setpoint_subs.append(self.create_subscription(
                WrenchStamped, f'/{arm}/force_setpoint', lambda msg, a=arm: self.on_setpoint(a, msg),
                SETPOINT_QOS))
            self._posture_subs.append(self.create_subscription(
                JointState, f'/{arm}/posture_target', lambda msg, a=arm: self.on_posture_target(a, msg),
                SETPOINT_QOS))
        self.operator_pub = self.create_publisher(WrenchStamped, '/object/operator_wrench', STATE_QOS)
        self.pose_pub = self.create_publisher(PoseStamped, '/object/pose', STATE_QOS)
        self.target_pub = self.create_publisher(PoseStamped, '/object/target_pose', STATE_QOS)

        self._latest: Dict[str, Optional[tuple]] = {a: None for a in self.arms}  # (stamp_ns, f)
        self._stop = False
        self._first_states_acked = False
        self.finished = Future()
        self.rejected = 0
        self.posture_targets_applied = 0
        self._t_physics = self._t_publish = self._t_wait = 0.0
        self._wall_release = None                 # wall time (monotonic) of the brake release
        self._ages = []                           # sim-time age (ns) of the setpoints applied
        self._executor = None                     # set by spin(): physics and callbacks share it
        # posture targets are taken with the setpoints (never waited for): the latest at each boundary
        self._setpoint_wait = _SubscriptionWait(self, self._setpoint_subs + self._posture_subs)
        self._next_serve = 0.0

    # ------------------------------------------------------------------ parameters
    @staticmethod
    def _validate(p):
        if not (p['object_mass'] >= 0.0 and math.isfinite(p['object_mass'])):
            raise ParameterError(f"parameter 'object_mass' must be > 0 kg (0: the object description's), "
                                 f"got {p['object_mass']}")
        if not p['real_time_factor'] >= 0.0:
            raise ParameterError("parameter 'real_time_factor' must be >= 0, got "
                                 f"{p['real_time_factor']}")
        for name in ('joint_state_rate', 'telemetry_rate'):
            rate = p[name]
            if not rate > 0.0 or abs(1000.0 / rate - round(1000.0 / rate)) > 1e-9:
                raise ParameterError(f"parameter '{name}' must divide 1000 Hz, got {rate}")
        per = p['lockstep_period']
        if not per > 0.0 or abs(per * 1000.0 - round(per * 1000.0)) > 1e-9:
            raise ParameterError(f"parameter 'lockstep_period' must be a positive multiple of "
                                 f"1 ms, got {per}")
        for name in ('lockstep_timeout', 'startup_timeout'):
            if not p[name] > 0.0:
                raise ParameterError(f"parameter '{name}' must be > 0, got {p[name]}")
        for name in ('sim_config', 'scenario'):
            if p[name] and not os.path.isfile(p[name]):
                raise ParameterError(f"parameter '{name}': no such file '{p[name]}'")

    # ------------------------------------------------------------------ input
    def on_setpoint(self, arm: str, msg: WrenchStamped) -> None:
        w = msg.wrench
        f = (w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z)
        if not all(math.isfinite(v) for v in f):
            self.rejected += 1
            self.get_logger().warning(f'rejected non-finite wrench setpoint for {arm}: {f}',
                                      throttle_duration_sec=1.0)
            return
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self._latest[arm] = (stamp_ns, np.array(f))

    def on_posture_target(self, arm: str, msg: JointState) -> None:
        """A null-space posture target (positions by joint name) for ``arm``'s controller.

        Applied at once: callbacks run only between physics chunks (lockstep: at the chunk
        boundary, while the sim waits for the setpoints; it never waits for posture targets), so the
        latest received is the one the next chunk follows. Bad ones are rejected with a throttled
        warning and the previous target is held.
        """
        try:
            if len(msg.name) != len(msg.position):
                raise ValueError(f'{len(msg.name)} names but {len(msg.position)} positions')
            given = dict(zip(msg.name, msg.position))
            if len(given) != len(msg.name):
                raise ValueError('a joint is given twice')
            missing = [j for j in JOINT_NAMES if j not in given]
            if missing:
                raise ValueError(f'missing joint(s) {", ".join(missing)}')
            self.sim.set_posture_target(arm, [given[j] for j in JOINT_NAMES])
        except (KeyError, ValueError) as err:
            self.rejected += 1
            self.get_logger().warning(f'rejected posture target for {arm}: {err}', throttle_duration_sec=1.0)
            return
        self.posture_targets_applied += 1

    def _have_setpoints(self, min_stamp_ns: Optional[int]) -> bool:
        return all(v is not None and (min_stamp_ns is None or v[0] >= min_stamp_ns)
                   for v in self._latest.values())

    def _running(self) -> bool:
        return not self._stop and self.context.ok()

    SERVE_PERIOD = 0.05   # s wall: the executor serves the rest (parameter services ...) this often
    CLOCK_REPUBLISH_PERIOD = 0.5   # s wall: lockstep re-sends /clock(t) while it waits this long

    def _serve(self, force: bool = False) -> None:
        """Let the executor run what is ready besides the setpoints (at most every SERVE_PERIOD)."""
        now = time.monotonic()
        if force or now >= self._next_serve:
            self._next_serve = now + self.SERVE_PERIOD
            for _ in range(8):
                self._executor.spin_once(timeout_sec=0.0)

    def _spin_for(self, seconds: float) -> None:
        """Spend ``seconds`` of wall time handling setpoints and serving the node."""
        deadline = time.monotonic() + seconds
        while self._running():
            self._serve()
            left = deadline - time.monotonic()
            if left <= 0.0:
                return
            self._setpoint_wait.wait(min(left, self.SERVE_PERIOD))

    def _poll(self) -> None:
        """Handle the setpoints that have arrived (free run: between physics chunks)."""
        self._setpoint_wait.take()
        self._serve()

    def _wait_setpoints(self, min_stamp_ns: Optional[int], timeout: float) -> bool:
        t0 = time.monotonic()
        deadline = t0 + timeout
        try:
            republish = t0 + self.CLOCK_REPUBLISH_PERIOD
            while not self._have_setpoints(min_stamp_ns) and self._running():
                now = time.monotonic()
                left = deadline - now
                if left <= 0.0:
                    return False
                if min_stamp_ns is not None and now > republish:
                    # /clock subscribers are best effort (rclpy's TimeSource): a lost sample would stall
                    # the capacity nodes' tick. The same time again is harmless: no timer fires twice.
                    republish = now + self.CLOCK_REPUBLISH_PERIOD
                    self.clock_pub.publish(Clock(clock=TimeMsg(sec=min_stamp_ns // 1_000_000_000,
                                                               nanosec=min_stamp_ns % 1_000_000_000)))
                self._serve()             # may itself run the setpoint callbacks
                if self._have_setpoints(min_stamp_ns):
                    break
                self._setpoint_wait.wait(min(left, self.SERVE_PERIOD))
            return self._have_setpoints(min_stamp_ns)
        finally:
            if self.sim.released:
                self._t_wait += time.monotonic() - t0

    def _latest_stamps(self) -> Dict[str, Optional[str]]:
        return {a: (None if v is None else f'{v[0] * 1e-9:.3f}') for a, v in self._latest.items()}

    def _apply_setpoints(self) -> None:
        latest = self._latest
        now_ns = self.sim.steps * self.dt_ns
        for arm, v in latest.items():
            if v is not None:
                self.sim.set_force_setpoint(arm, v[1])
                if self.sim.released:
                    self._ages.append(now_ns - v[0])

    # ------------------------------------------------------------------ output
    def _publish(self, step: int, joints: bool = True, telemetry: bool = True) -> None:
        """Publish the state at ``step``: joint_states, then /clock, then telemetry.

        /clock(t) follows the joint states of t at once (the capacity nodes' tick that it
        triggers computes from them; the telemetry, which nothing in the loop waits for, goes out
        while the chain computes). The first joint states are confirmed received (acknowledged)
        by every matched reader before the first /clock: a reader that is still completing
        discovery would get them late, after /clock, and its capacity node would tick on none.
        """
        t0 = time.perf_counter()
        try:
            self._publish_state(step, joints, telemetry)
        finally:
            self._t_publish += time.perf_counter() - t0

    def _publish_state(self, step: int, joints: bool, telemetry: bool) -> None:
        st = self.sim.state()
        stamp = _stamp(step, self.dt_ns)
        if joints:
            for arm in self.arms:
                a = st.arms[arm]
                js = JointState()
                js.header.stamp = stamp
                js.name = list(JOINT_NAMES)
                js.position = a.position.tolist()
                js.velocity = a.velocity.tolist()
                js.effort = a.effort.tolist()
                self.js_pub[arm].publish(js)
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
            cmd = JointState()
            cmd.header.stamp = stamp
            cmd.name = list(JOINT_NAMES)
            cmd.effort = a.commanded.tolist()
            self.cmd_pub[arm].publish(cmd)
            err = Vector3Stamped()
            err.header.stamp = stamp
            err.header.frame_id = self.frame
            err.vector.x, err.vector.y, err.vector.z = (float(v) for v in a.tracking_error)
            self.err_pub[arm].publish(err)
        op = WrenchStamped()
        op.header.stamp = stamp
        op.header.frame_id = self.frame
        op.wrench.force.x, op.wrench.force.y, op.wrench.force.z = (float(v) for v in st.operator_force)
        op.wrench.torque.x, op.wrench.torque.y, op.wrench.torque.z = \
            (float(v) for v in st.operator_torque)
        self.operator_pub.publish(op)
        for pub, pos, quat in ((self.pose_pub, st.object_position, st.object_quat),
                               (self.target_pub, st.target_position, st.target_quat)):
            msg = PoseStamped()
            msg.header.stamp = stamp
            msg.header.frame_id = self.frame
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = \
                (float(v) for v in pos)
            msg.pose.orientation.w, msg.pose.orientation.x, msg.pose.orientation.y, \
                msg.pose.orientation.z = (float(v) for v in quat)
            pub.publish(msg)

    def _publish_reflex(self, events) -> None:
        for ev in events:
            msg = ReflexEventMsg()
            msg.header.stamp = _stamp(int(round(ev.time * 1e9)) // self.dt_ns, self.dt_ns)
            msg.header.frame_id = self.sim.built.arms[ev.arm].prefix + 'panda_link0'
            msg.arm, msg.joint, msg.reason = ev.arm, ev.joint, ev.reason
            msg.demanded, msg.limit = float(ev.demanded), float(ev.limit)
            self.reflex_pub[ev.arm].publish(msg)
            what = {'torque_limit': f'{ev.joint} commanded {ev.demanded:.2f} Nm exceeds the '
                                    f'{ev.limit:.2f} Nm limit',
                    'joint_position_limit': f'{ev.joint} at {ev.demanded:.4f} rad reached its '
                                            f'{ev.limit:.4f} rad position limit',
                    'joint_velocity_limit': f'{ev.joint} at {ev.demanded:.3f} rad/s exceeds its '
                                            f'{ev.limit:.3f} rad/s velocity limit',
                    'supervisor': 'the other arm stopped: the supervisor stops the pair'}[ev.reason]
            self.get_logger().error(f'REFLEX {ev.arm} at t={ev.time:.3f} s: {what}; the arm stopped, '
                                    'brakes hold (up to their holding torque). The run has failed.')

    # ------------------------------------------------------------------ the run
    def spin(self) -> int:
        """Run the simulation to its end in this thread; returns the exit code (run_node's spin).

        Physics and ROS callbacks share one thread: the executor runs while the sim waits (for
        setpoints in lockstep, for wall time when paced) and between chunks (free run). A second
        thread would only contend for the GIL, and hand-offs between the two cost more than the
        callbacks themselves.
        """
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self)
        try:
            code = self._run_guarded()
        finally:
            self._executor.remove_node(self)
            self._executor.shutdown(timeout_sec=0.0)
        return code

    def _run_guarded(self) -> int:
        try:
            self._run()
        except Exception as err:   # report, then let main() exit non-zero
            if not self.context.ok():   # Ctrl-C / external shutdown while publishing: not a failure
                return 0
            self.get_logger().fatal(f'simulation failed: {err!r}')
            self.finished.set_result(1)
            return 1
        if not self.finished.done():
            self.finished.set_result(0)
        return 0

    def _wait_for_graph(self) -> None:
        deadline = time.monotonic() + self.p['startup_timeout']
        said = None
        while self._running():
            # Matched readers (not just graph entries), so the first samples reach every one.
            missing = [f'/{a}/joint_states subscribers' for a in self.arms
                       if self.js_pub[a].get_subscription_count() < self.p['min_state_subscribers']]
            missing += [f'/{a}/force_setpoint publisher' for a, sub in zip(self.arms, self._setpoint_subs)
                        if sub.get_publisher_count() == 0]
            if self.clock_pub.get_subscription_count() < self.p['min_clock_subscribers']:
                missing.append('/clock subscribers')
            if not missing:
                if said:
                    self.get_logger().info('every subscriber and publisher is there: starting')
                return
            if missing != said:   # what the start waits for, once per change
                said = missing
                self.get_logger().info(f'waiting (up to {self.p["startup_timeout"]:g} s) for: {", ".join(missing)}')
            if time.monotonic() > deadline:
                self.get_logger().warning(f'starting without: {", ".join(missing)}')
                return
            self._spin_for(0.05)

    def _step(self, n: int, step: int) -> int:
        t0 = time.perf_counter()
        events = self.sim.step(n)
        self._t_physics += time.perf_counter() - t0
        if events:
            self._publish_reflex(events)
        return step + n

    def _run(self) -> None:
        self._wait_for_graph()
        self._t_physics = self._t_publish = self._t_wait = 0.0
        wall0 = time.monotonic()
        if self.p['lockstep']:
            self._run_lockstep()
        else:
            self._run_free()
        wall = time.monotonic() - wall0
        st = self.sim.state()
        self.get_logger().info(
            f'done at t={st.time:.3f} s sim time in {wall:.2f} s wall (real-time factor '
            f'{st.time / max(wall, 1e-9):.1f}; physics+control {self._t_physics:.2f} s, '
            f'publishing {self._t_publish:.2f} s); reflex events: '
            f'{[e.as_dict() for e in self.sim.events] or "none"}')
        if self._wall_release is not None:
            run_wall = time.monotonic() - self._wall_release
            ages = np.array(self._ages or [0]) * 1e-6
            self.get_logger().info(
                f'after the brake release: {self.sim.scenario_time:.3f} s sim in {run_wall:.3f} s '
                f'wall (RTF {self.sim.scenario_time / max(run_wall, 1e-9):.2f}); physics+control '
                f'{self._t_physics:.3f} s, publishing {self._t_publish:.3f} s, waiting for setpoints '
                f'{self._t_wait:.3f} s; setpoint age when applied: mean {ages.mean():.1f} ms, '
                f'max {ages.max():.1f} ms')

    def _release(self) -> None:
        self.sim.release_brakes()
        self._wall_release = time.monotonic()
        self._t_physics = self._t_publish = self._t_wait = 0.0

    def _end_reached(self, step: int) -> bool:
        if not self._running():
            return True
        if self.duration_steps is None or self.sim.release_time is None:
            return False
        return step >= self.sim.release_step + self.duration_steps

    def _run_lockstep(self) -> None:
        step = 0
        chunk = self.chunk
        warned_start = False
        while True:
            self._publish(step)                      # joint_states(t) first, then /clock(t)
            if self._end_reached(step):
                return
            t_ns = step * self.dt_ns
            if self.sim.released:
                if not self._wait_setpoints(t_ns, self.p['lockstep_timeout']):
                    got = self._latest_stamps()
                    self.get_logger().warning(
                        f'lockstep: no setpoints stamped >= {t_ns * 1e-9:.3f} s for every arm '
                        f'within {self.p["lockstep_timeout"]:g} s (latest stamps {got}); '
                        'continuing with the held ones', throttle_duration_sec=1.0)
                self._apply_setpoints()
            elif step > 0:                           # braked start: wait for the first split
                timeout = self.p['startup_timeout'] if not warned_start else \
                    self.p['lockstep_timeout']
                if self._wait_setpoints(t_ns, timeout):
                    self._apply_setpoints()
                    self._release()
                    self.get_logger().info(f'setpoints received; brakes released at '
                                           f'{t_ns * 1e-9:.3f} s')
                elif not warned_start:
                    warned_start = True
                    self.get_logger().warning(f'no force setpoints stamped >= {t_ns * 1e-9:.3f} s '
                                              f'yet (latest stamps {self._latest_stamps()}); '
                                              'arms stay braked (are the capacity and load-sharing '
                                              'nodes running with -p use_sim_time:=true?)')
            # Within the chunk only telemetry: a burst of intermediate joint states would queue
            # up in a capacity node, whose 40 Hz tick could then run on a stale sample.
            for k in range(0, chunk, self.tel_every):
                if k:
                    self._publish(step, joints=False)
                step = self._step(self.tel_every, step)

    def _run_free(self) -> None:
        step = 0
        rtf = self.p['real_time_factor']
        dt = self.sim.model.opt.timestep
        wall0, sim0 = time.monotonic(), 0
        self._publish(step)
        warn_at = time.monotonic() + self.p['startup_timeout']
        while not self._end_reached(step):
            if not self.sim.released:
                if time.monotonic() > warn_at:
                    warn_at = float('inf')
                    self.get_logger().warning(
                        f'no force setpoints for every arm after {self.p["startup_timeout"]:g} s (latest stamps '
                        f'{self._latest_stamps()}): the arms stay braked. Is the load-sharing node running, '
                        'and are it and the capacity nodes started with -p use_sim_time:=true?')
                if self._have_setpoints(None):
                    self._apply_setpoints()
                    self._release()
                    self.get_logger().info(f'setpoints received; brakes released at '
                                           f'{step * dt:.3f} s')
                    wall0, sim0 = time.monotonic(), step
            else:
                self._apply_setpoints()
            n = min(self.js_every - step % self.js_every, self.tel_every - step % self.tel_every)
            step = self._step(n, step)
            self._publish(step, joints=step % self.js_every == 0,
                          telemetry=step % self.tel_every == 0)
            # pacing: braked start at real time (others need wall time to answer), else rtf
            pace = 1.0 if not self.sim.released else rtf
            if pace > 0.0:
                ahead = wall0 + (step - sim0) * dt / pace - time.monotonic()
                if ahead > 0.0:
                    self._spin_for(ahead)
                    continue
            self._poll()

    def shutdown(self) -> None:
        self._stop = True
        # Reliable delivery of the last samples (the recorder's tail) before the writers go away;
        # after Ctrl-C the context is already shut down and nothing more can be sent.
        if self.context.ok():
            for pub in self.publishers:
                pub.wait_for_all_acked(Duration(seconds=2.0))


def main(args=None):
    run_node(DualPandaSim, 'dual_panda_sim', args, spin=DualPandaSim.spin,
             cleanup=DualPandaSim.shutdown)


if __name__ == '__main__':
    main()

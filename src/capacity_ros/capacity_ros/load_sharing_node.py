"""load_sharing_node: splits a carried load's weight between arms from their force capacities.

Subscribes ``<arm>/capacity`` (capacity_msgs/ArmCapacity) for every arm and publishes, once per
capacity tick, ``load_share`` (capacity_msgs/LoadShare) and each arm's ``<arm>/force_setpoint``
(geometry_msgs/WrenchStamped in the arm's base frame: ``force`` = the force the hand applies on
the object, along the capacity's direction; ``torque`` = the moment the hand applies on the object
about its TCP). With an ``object_description`` (the grasps, ``config/object.yaml``) the moments put
the object in static balance — the couple of an uneven split is shared equally between the hands
(:func:`capacity_core.balancing_moments`), each arm's view of the object's orientation coming from
its own TCP pose in ArmCapacity; without one the hands apply pure forces.

Every topic is relative (``/diagnostics`` aside): in the root namespace ``/left_arm/capacity``,
``/load_share``, ``/left_arm/force_setpoint``; started with ``-r __ns:=/cell_b`` the node serves the cell
``/cell_b/left_arm/capacity`` ... ``/cell_b/load_share``, so two cells share one ROS domain.

One split per tick, assembled by :class:`capacity_core.tick_assembly.TickAssembler` (the node only
feeds it): a split is computed when every arm's capacity of one tick is in — the samples with the same
header stamp (a lockstep simulation, synchronised drivers); arms whose stamps never coincide
(independent drivers) form a tick when every arm has sent a capacity newer than the previous split's.
A tick whose capacities are not all in by its deadline — a missing arm's last capacity older than
``capacity_timeout`` — or that holds such a capacity, or one from another clock (stamped more than
``clock_lag_tolerance`` ahead of the node's clock), gives the last valid split again, marked stale;
nothing is ever published as NaN. A capacity older than the arm's newest (delivered out of order) is
dropped; the node's clock stepping back (a restarted simulation) forgets every capacity.

Capacities ahead of the node's clock are fresh (up to ``clock_lag_tolerance``): under
``use_sim_time`` the clock is the last /clock message, which rclpy subscribes best effort with a
depth of 1 and which, on a loaded machine, lags the capacities computed from newer joint states
(measured: 125 ms, 5 ticks, beside a CPU hog). Judging those capacities stale made the lockstep
run lose a tick's split, or publish an extra stale one.

The load, weighed (``mass_source: estimate``, the default): the node first weighs the object from the arms'
joint torque sensors while the pair holds it still — every ArmCapacity's ``measured_wrench`` (the capacity
node's, from the joint states' efforts) over ``mass_estimate_duration`` s of capacity stamps, summed in the
object frame (:class:`capacity_core.LoadWeighing`) — and publishes no split until then (a simulated pair
stays on its brakes meanwhile). It then publishes ``object/mass_estimate`` (capacity_msgs/MassEstimate,
transient local) and splits that mass. ``mass_source: given``: ``object_mass`` is split from the first tick.

A lifecycle node (``ros2 lifecycle get|set /load_sharing_node ...``): ``autostart`` (default true) configures and
activates it at start-up; with ``autostart:=false`` it waits unconfigured. Inactive, it splits and publishes
nothing, and the arms hold the last setpoints they received (:class:`LoadSharingNode`).

``strategy``, ``object_mass``, ``mass_source`` (to ``given``), ``safety_margin``, ``max_share_rate``,
``constant_shares`` and the
optimal bounds can be changed at run time (``ros2 param set``): checked by the on-set callback (a
bad value is refused with its reason), used from the next split on. The others are read-only.
"""
import dataclasses
import math

import numpy as np
from capacity_msgs.msg import ArmCapacity, LoadShare, MassEstimate
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

import capacity_core
from capacity_core.load_sharing import (ADAPTIVE, CONSTANT, HELD, NEEDS_WRENCH_POLYTOPES, OPTIMAL_FALLBACKS,
                                        STRATEGIES, SplitSettings, TickInputs, TickSplit, optimal_split, split_load,
                                        split_tick)
from capacity_core.tick_assembly import HOLD, OUT_OF_ORDER, SPLIT, TickAssembler
from capacity_ros.arm_capacity_msg import load_sample, rotation_or_identity, wrench_polytope_problem
from capacity_ros.diagnostics import StatusReporter
from node_runtime.lifecycle import guard_change_state, logged_transition
from node_runtime.params import ParameterError, choice_problem, declare_parameters, warn_unknown_parameters
from node_runtime.compose import Component
from node_runtime.runtime import run_node
from node_runtime.stamps import header_ns, stamp_ns

CAPACITY_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
SETPOINT_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
ESTIMATE_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
ESTIMATE, GIVEN = 'estimate', 'given'
MASS_SOURCES = (ESTIMATE, GIVEN)
MASS_RANGE = (0.001, 1000.0)
UNBOUNDED = (0.0, math.inf)

# 'dynamic': applied at run time through the on-set callback; every other parameter is read-only.
PARAMETERS = {
    'arms': (['left_arm', 'right_arm'], "Arm namespaces, relative to the node's: capacities are read from "
                                        '<arm>/capacity, setpoints go to <arm>/force_setpoint'),
    'object_mass': (12.0, 'kg, mass of the carried object', {'range': MASS_RANGE, 'dynamic': True}),
    'mass_source': (ESTIMATE, "estimate: the arms weigh the object through their joint torque sensors while the pair "
                              'holds it still, before the first split (object/mass_estimate); given: object_mass. (One '
                              "parameter per type: rcl drops a -p override whose type differs from the params file's)",
                    {'choices': MASS_SOURCES, 'dynamic': True}),
    'mass_estimate_duration': (0.25, 's of capacity stamps the estimate averages (the simulation holds the object '
                                     'on its brakes longer: sim.yaml start_hold)', {'range': (0.0, 60.0)}),
    'mass_estimate_max_std': (0.5, 'kg, an estimate less certain than this is not taken (a diagnostic; the window '
                                   'slides on)', {'range': (0.0, 1000.0)}),
    'mass_estimate_stillness': (0.05, 'kg, the object counts as still when its window\'s samples scatter by at most '
                                      'this (one standard deviation); until then the window slides on',
                                {'range': (0.0, 1000.0)}),
    'carried_mass_tolerance': (0.1, 'fraction: warn on /diagnostics while the mass the torque sensors carry (2 s '
                                    'mean) is this far from the one split (and carried_mass_floor)',
                               {'range': (1e-6, 10.0)}),
    'carried_mass_floor': (0.25, 'kg: ... and at least this far (the torque sensing\'s own error, a large fraction of '
                                 'a light load: 0.1-0.14 kg measured at 0.5 kg)', {'range': (0.0, 1000.0)}),
    'object_mass_rate': (1.0, 'kg/s, a changed object_mass is reached at most this fast, in the capacities\' time: '
                              'the demand ramps, and the node logs the ramp (0: at once)', {'range': (0.0, 1000.0)}),
    'gravity': (9.81, 'm/s^2, gravitational acceleration', {'range': (0.01, 100.0)}),
    'strategy': (ADAPTIVE, 'adaptive: shares proportional to capacity (the paper); constant: constant_shares; '
                             'optimal: the wrench distribution over the arms\' residual wrench polytopes that '
                             'maximises the smallest torque and grasp margin (an LP per split; needs '
                             'object_description)',
                 {'choices': STRATEGIES, 'dynamic': True}),
    'constant_shares': (None, 'Shares of the constant strategy (one per arm, >= 0, sum 1); unset: equal shares',
                        {'dynamic': True}),
    'capacity_timeout': (0.075, 's, a capacity older than this is stale (default: 3 periods at 40 Hz)',
                         {'range': (0.001, 60.0)}),
    'clock_lag_tolerance': (1.0, "s, a capacity stamped up to this much ahead of the node's clock is fresh (the "
                                 'clock, /clock under use_sim_time, lags the capacities on a loaded machine); '
                                 'further ahead it is from another clock: stale', {'range': (0.0, 60.0)}),
    'torque_reserve': (1.5, 'Nm kept free on every joint for what the arm controllers add to the commanded wrench '
                            "(impedance, levelling, the motion between two splits): the arms' residual wrench "
                            'polytopes are shrunk by it, so capacities and margins leave at least this much; at '
                            "least the controllers' feedback_torque_max (config/controller.yaml), which keeps "
                            'their feedback within it',
                       {'range': (0.0, 100.0), 'dynamic': True}),
    'safety_margin': (0.0, 'A setpoint counts as feasible only within (1 - margin) of capacity',
                      {'range': (0.0, 0.99), 'dynamic': True}),
    'max_share_rate': (0.0, '1/s, largest change of any share per second of the capacities\' time (0: no limit)',
                       {'range': (0.0, 1000.0), 'dynamic': True}),
    'arm_discovery_timeout': (15.0, 's (wall), exit with an error if an arm has no capacity publisher by then '
                                    '(0: never)',
                              {'range': (0.0, 3600.0)}),
    'object_description': ('', 'Path of the object description YAML (grasps relative to the centre of mass and '
                               'how the hands hold the object, config/object.yaml): every split keeps each hand '
                               "within (1 - margin) of its grasp wrench set (the grasp type's margin: the reserve "
                               "for what the arms add at the hand); empty: the hands apply pure forces and any "
                               'wrench counts as held'),
    'hand_side_force_max': (float('inf'), 'N, optimal: an extra bound on the horizontal force of a hand, on top of '
                                          "the object description's grasp wrench set (.inf: the set alone)",
                            {'range': UNBOUNDED, 'dynamic': True}),
    'hand_moment_max': (float('inf'), 'Nm, optimal: an extra bound on a hand moment about each axis, on top of the '
                                      'grasp wrench set (.inf: the set alone)', {'range': UNBOUNDED, 'dynamic': True}),
    'internal_force_max': (float('inf'), 'N, optimal: largest squeeze/pull between two hands along their axis',
                           {'range': UNBOUNDED, 'dynamic': True}),
    'internal_moment_max': (float('inf'), 'Nm, optimal: largest twist between two hands about their axis',
                            {'range': UNBOUNDED, 'dynamic': True}),
    'autostart': (True, 'Configure and activate at start-up (the experiment, run_capacity_nodes.sh); false: start '
                        'unconfigured and wait for a lifecycle manager or `ros2 lifecycle set <node> configure` / '
                        '`activate`'),
    'hand_moments': (True, 'With an object_description: command the hand moments that balance the object '
                           '(false: pure forces)'),
}
DYNAMIC = tuple(name for name, entry in PARAMETERS.items() if len(entry) > 2 and entry[2].get('dynamic'))
BOUNDS = (('hand_side_force_max', 'hand_force_bound'), ('hand_moment_max', 'hand_moment_bound'),
          ('internal_force_max', 'max_internal_force'), ('internal_moment_max', 'max_internal_moment'))


@dataclasses.dataclass(frozen=True)
class HeldSplit:
    """A split as published: what the arms hold until the next one (re-published, marked stale, while
    the inputs are stale; the optimal strategy's first fallback when it is feasible)."""

    split: TickSplit              # the wrenches, shares, feasibility ... (capacity_core.load_sharing)
    stamp: object                 # builtin_interfaces/Time: the oldest input's stamp
    frames: tuple                 # each arm's base frame (the wrenches' frame_id)


class LoadSharingNode(LifecycleNode):
    """Computes lambda_i and the force setpoints of all arms, once per capacity tick.

    A lifecycle node (``autostart`` true: configured and activated at start-up). The parameters are declared and
    checked when the node is built, whatever ``autostart`` says (bad ones: exit 2 before anything runs).

    - unconfigured: parameters and ``/diagnostics`` only.
    - configure -> inactive: the capacity subscriptions, the setpoint, ``load_share`` and mass-estimate publishers
      and the watchdog exist; capacities that arrive are dropped, nothing is split or published.
    - activate -> active: splitting, from the first complete tick after the activation (a weighing starts with it
      if the mass is not known yet).
    - deactivate -> inactive: no further split. **What the arms receive: nothing new.** Their controllers hold the
      last setpoints they received (a wrench setpoint is held until the next one: the simulated pair's contract and
      what a real pair's controller must do), so a held load stays held at the last split, which no longer
      follows the arms' capacities; ``/diagnostics`` says so every second. On activate the split resumes from the
      held one (``max_share_rate`` counts the capacities' time since it).
    - cleanup -> unconfigured: the entities above destroyed, the held split, the ticks and the weighed mass
      forgotten (a new configure weighs again with ``mass_source: estimate``).
    """

    def __init__(self, **kwargs):
        super().__init__('load_sharing_node', **kwargs)
        guard_change_state(self)
        p = declare_parameters(self, PARAMETERS, read_only=True)
        self.arms = list(p['arms'] or [])   # rclpy gives None for an empty list ('arms:=[]')
        if not self.arms or len(set(self.arms)) != len(self.arms) or not all(self.arms):
            raise ParameterError(f"parameter 'arms' must list distinct, non-empty arm names, got {self.arms}")
        self.gravity = p['gravity']
        self.timeout = p['capacity_timeout']
        self.timeout_ns = int(round(self.timeout * 1e9))
        self.lag_ns = int(round(p['clock_lag_tolerance'] * 1e9))
        self.discovery_timeout = p['arm_discovery_timeout']
        # The grasps: for the balancing hand moments (hand_moments) and for the optimal strategy,
        # which may also be chosen at run time.
        self.object_grasps, self.grasp_set = self._load_grasps(p['object_description'], warn=p['hand_moments'])
        self.grasps = self.object_grasps if p['hand_moments'] else None
        self.estimate_duration = p['mass_estimate_duration']
        self.estimate_max_std = p['mass_estimate_max_std']
        self.estimate_stillness = p['mass_estimate_stillness']
        self.mass_rate = p['object_mass_rate']
        self.carried_tolerance, self.carried_floor = p['carried_mass_tolerance'], p['carried_mass_floor']
        self.estimated_mass = None           # kg, once weighed (mass_source: estimate)
        self.settings = self._settings({name: p[name] for name in DYNAMIC})   # capacity_core SplitSettings
        self.active = False
        self.entities = None       # what configure creates (subscriptions, publishers, timers), None unconfigured
        self.discovery_error = None
        self._forget_run()
        self.status = StatusReporter(self, 'load_sharing_node', hardware_id=','.join(self.arms))
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.add_post_set_parameters_callback(self.on_parameters_set)
        warn_unknown_parameters(self, moved={
            'grasp_margin': "the grasp margin is the object description's (object_description file, "
                            "grasp.<type>.margin)"})
        if self.object_grasps is not None:
            self._warm_up_lp()
        if p['autostart']:
            for transition in (self.trigger_configure, self.trigger_activate):
                if transition() != TransitionCallbackReturn.SUCCESS:
                    raise RuntimeError(f'load_sharing_node: autostart: {transition.__name__} failed')
        else:
            self.status.report(DiagnosticStatus.OK, 'unconfigured (autostart false): waiting for configure')
            self.get_logger().info("unconfigured (autostart false): `ros2 lifecycle set "
                                   f"{self.get_fully_qualified_name()} configure`, then `activate`")

    def _forget_run(self):
        """The state of a run: forgotten at start-up and cleanup (and the weighing restarted)."""
        self.estimated_mass = None
        if self.get_parameter('mass_source').value == ESTIMATE:
            self.settings = self._settings(self._dynamic_values())
        self.weighing = self._new_weighing() if self.get_parameter('mass_source').value == ESTIMATE else None
        # kg, the mass split now (ramping to settings.mass)
        self.mass_now = None if self.weighing else self.settings.mass
        self.ticks = TickAssembler(self.arms, self.timeout_ns, self.lag_ns)   # pairs the capacities into ticks
        self.carried_check = capacity_core.CarriedLoadCheck(self.gravity, self.object_grasps, self.carried_tolerance,
                                                            floor=self.carried_floor)
        self.last_split = None    # HeldSplit: the last split published, what the arms hold
        self.last_publish = None  # node time of the last LoadShare
        self.stale_arms = []
        self.rejected = 0
        self.out_of_order = 0
        self.splits = 0
        self.lp_failures = 0

    # --------------------------------------------------------------------------- lifecycle
    @logged_transition
    def on_configure(self, state):
        self._forget_run()
        subs = [self.create_subscription(ArmCapacity, f'{arm}/capacity',
                                         lambda msg, arm=arm: self.on_capacity(arm, msg), CAPACITY_QOS)
                for arm in self.arms]
        self.estimate_pub = self.create_lifecycle_publisher(MassEstimate, 'object/mass_estimate', ESTIMATE_QOS)
        self.share_pub = self.create_lifecycle_publisher(LoadShare, 'load_share', 10)
        self.setpoint_pubs = {arm: self.create_lifecycle_publisher(WrenchStamped, f'{arm}/force_setpoint',
                                                                   SETPOINT_QOS) for arm in self.arms}
        # Detects capacities that stop arriving (no callback would fire otherwise).
        timers = [self.create_timer(self.timeout, self.on_watchdog)]
        if self.discovery_timeout > 0.0:
            self.discovery_timer = self.create_timer(self.discovery_timeout, self.on_discovery_deadline,
                                                     clock=Clock(clock_type=ClockType.STEADY_TIME))
            timers.append(self.discovery_timer)
        self.entities = (subs, [self.estimate_pub, self.share_pub, *self.setpoint_pubs.values()], timers)
        self.status.report(DiagnosticStatus.OK, 'inactive (configured): not splitting until activated')
        self.get_logger().info('configured (inactive): not splitting until activated')
        return super().on_configure(state)

    @logged_transition
    def on_activate(self, state):
        # no tick mixes in older samples; each arm gets a capacity_timeout to deliver before it counts as stale
        self.ticks = TickAssembler(self.arms, self.timeout_ns, self.lag_ns, self.get_clock().now().nanoseconds)
        self.active = True
        result = super().on_activate(state)
        self.status.report(DiagnosticStatus.OK, f'active: splitting ({self.settings.strategy}) from the next tick')
        self.get_logger().info(f'active: splitting ({self.settings.strategy})')
        return result

    @logged_transition
    def on_deactivate(self, state):
        self.active = False
        result = super().on_deactivate(state)
        self.status.report(*self._inactive_status(), force=True)
        self.get_logger().info('deactivated: ' + self._inactive_status()[1])
        return result

    @logged_transition
    def on_cleanup(self, state):
        self.active = False
        self._destroy_entities()
        self._forget_run()
        self.status.report(DiagnosticStatus.OK, 'unconfigured (cleaned up): waiting for configure')
        self.get_logger().info('cleaned up (unconfigured): the held split and the weighed mass forgotten')
        return super().on_cleanup(state)

    @logged_transition
    def on_shutdown(self, state):
        self.active = False
        self._destroy_entities()
        return super().on_shutdown(state)

    def _destroy_entities(self):
        if self.entities is None:
            return
        subs, pubs, timers = self.entities
        for sub in subs:
            self.destroy_subscription(sub)
        for pub in pubs:
            self.destroy_lifecycle_publisher(pub)
        for timer in timers:
            self.destroy_timer(timer)
        self.entities = None

    def _inactive_status(self):
        if self.last_split is None:
            return DiagnosticStatus.OK, 'inactive: not splitting (no split published yet)'
        stamp = stamp_ns(self.last_split.stamp) * 1e-9
        shares = np.round(self.last_split.split.shares, 3).tolist()
        return (DiagnosticStatus.WARN, f'inactive: not splitting; the arms hold the last split (of t = {stamp:.3f} s, '
                f'shares {shares}), which no longer follows their capacities')

    def _warm_up_lp(self):
        """Solve one small LP at start-up: the first solve loads HiGHS and builds its solver (~0.3 s), which
        must not land on the first split of a run (strategy optimal may also be set at run time)."""
        eye = np.eye(6)
        n = len(self.object_grasps)
        optimal_split([eye] * n, [-100.0 * np.ones(6)] * n, [100.0 * np.ones(6)] * n,
                      np.array([g.rotation for g in self.object_grasps]), np.tile([0.0, 0.0, 1.0], (n, 1)),
                      self.object_grasps, 1.0, grasp_set=self.grasp_set)
        load = 'the weighed load' if self.weighing is not None else f'{self.settings.demand:.2f} N'
        self.get_logger().info(f'{self.settings.strategy} split of {load} between {self.arms}, '
                               f"{'balancing hand moments' if self.grasps else 'pure forces'}, every hand within "
                               f'{1.0 - self.grasp_margin:g} of its {self.grasp_set.kind} grasp wrench set '
                               '(the object description\'s margin)')

    # --------------------------------------------------------------------------- parameters
    def _settings(self, values):
        """Settings from the dynamic parameters' values; a ParameterError names what is wrong."""
        for name in DYNAMIC:
            problem = choice_problem(PARAMETERS, name, values[name])
            if problem:
                raise ParameterError(problem)
        strategy = values['strategy']
        if strategy in NEEDS_WRENCH_POLYTOPES and self.object_grasps is None:
            raise ParameterError(f"parameter 'object_description' is required by strategy '{strategy}' (the grasps "
                                 'locate the hands around the centre of mass)')
        shares = values['constant_shares']
        if shares is not None:
            if isinstance(shares, (str, bytes, bool, int, float)) or \
                    not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in shares):
                raise ParameterError(f"parameter 'constant_shares' must be a list of numbers, got {shares!r}")
            shares = np.asarray(list(shares), dtype=float)
        mass = self.estimated_mass if values['mass_source'] == ESTIMATE else values['object_mass']   # None: not weighed
        demand = math.nan if mass is None else mass * self.gravity
        try:   # the shares (one per arm, sum 1) whatever the strategy now: it may become 'constant' later
            split_load(np.ones(len(self.arms)), 1.0 if mass is None else demand, CONSTANT, shares,
                       values['safety_margin'])
        except ValueError as err:
            raise ParameterError(f"parameters 'constant_shares' / 'safety_margin': {err}") from err
        bounds = {key: None if math.isinf(values[name]) else values[name] for name, key in BOUNDS}
        return SplitSettings(strategy=strategy, mass=math.nan if mass is None else mass, demand=demand,
                             margin=values['safety_margin'], max_share_rate=values['max_share_rate'],
                             constant_shares=shares, grasps=self.grasps, object_grasps=self.object_grasps,
                             grasp_set=self.grasp_set, bounds=bounds, grasp_margin=self.grasp_margin,
                             torque_reserve=values['torque_reserve'])

    def _new_weighing(self):
        return capacity_core.LoadWeighing(self.estimate_duration, self.gravity, self.object_grasps,
                                          max_std=self.estimate_max_std, max_scatter=self.estimate_stillness)

    def _dynamic_values(self, changes=()):
        values = {name: self.get_parameter(name).value for name in DYNAMIC}
        for param in changes:
            if param.name in values:
                values[param.name] = None if param.type_ == Parameter.Type.NOT_SET else param.value
        return values

    def on_set_parameters(self, params):
        """Refuse a new value that the node cannot run with (ranges and read-only are rclpy's checks)."""
        if not any(param.name in DYNAMIC for param in params):
            return SetParametersResult(successful=True)
        try:
            values = self._dynamic_values(params)
            self._settings(values)
        except ParameterError as err:
            return SetParametersResult(successful=False, reason=str(err))
        if any(param.name == 'mass_source' for param in params) and values['mass_source'] == ESTIMATE \
                and self.estimated_mass is None and self.weighing is None and self.last_split is not None:
            return SetParametersResult(successful=False, reason="mass_source 'estimate' weighs the object at start-up, "
                                       'while the pair holds it still; at run time set object_mass (mass_source given)')
        return SetParametersResult(successful=True)

    def on_parameters_set(self, params):
        changed = [param.name for param in params if param.name in DYNAMIC]
        if not changed:
            return
        values = self._dynamic_values()
        if values['mass_source'] == GIVEN and self.weighing is not None:
            self.get_logger().info('mass_source given: weighing stopped, object_mass is split')
            self.weighing = None
        self.settings = self._settings(values)
        if self.mass_now is None and self.weighing is None:
            self.mass_now = self.settings.mass        # nothing split yet: no ramp from nothing
        note = ''
        if 'object_mass' in changed and values['mass_source'] == ESTIMATE:
            note = " (object_mass is split only with mass_source given)"
        mass_changed = {'object_mass', 'mass_source'} & set(changed)
        if mass_changed and self.mass_rate > 0.0 and self.mass_now is not None and self.mass_now != self.settings.mass:
            note += (f' (the mass ramps from {self.mass_now:.3f} kg at {self.mass_rate:g} kg/s: '
                     f'{abs(self.settings.mass - self.mass_now) / self.mass_rate:.2f} s)')
        load = 'the weighed load' if self.weighing is not None else f'{self.settings.demand:.2f} N'
        self.get_logger().info(f"parameters {', '.join(changed)} set: {self.settings.strategy} split of "
                               f'{load} from the next tick{note}')

    def _load_grasps(self, path, warn):
        self.grasp_margin = 0.0
        if not path:
            if warn:
                self.get_logger().warning("no 'object_description': the hands apply pure forces; the couple of "
                                          'an uneven split is not commanded')
            return None, None
        try:
            desc = capacity_core.load_object_description(path)
        except capacity_core.ObjectDescriptionError as err:
            raise ParameterError(f"parameter 'object_description': {err}") from err
        missing = [arm for arm in self.arms if arm not in desc.grasps]
        if missing:
            raise ParameterError(f"parameter 'object_description': no grasp for arms {missing} in '{path}' "
                                 f'(it has {sorted(desc.grasps)})')
        self.grasp_margin = desc.grasp.margin    # the description's: the maps and capacity_check read the same
        return [desc.grasps[arm] for arm in self.arms], capacity_core.grasp_wrench_set(desc.grasp)

    # --------------------------------------------------------------------------- callbacks
    def on_capacity(self, arm, msg):
        if not self.active:
            return                  # inactive: capacities are dropped (the class docstring)
        values = (msg.max_force, msg.min_force, msg.direction.x, msg.direction.y, msg.direction.z)
        o, t = msg.tcp_pose.orientation, msg.tcp_pose.position
        pose = (o.x, o.y, o.z, o.w, t.x, t.y, t.z)
        optimal = self.settings.strategy in NEEDS_WRENCH_POLYTOPES
        # the polytope: the optimal LP's input, and the rules' capacities at the hand moments they command
        needs_polytope = optimal or self.grasps is not None
        if not all(np.isfinite(values)) or abs(np.linalg.norm(values[2:]) - 1.0) > 1e-6 \
                or not all(np.isfinite(pose)):
            self.rejected += 1
            self.status.report(DiagnosticStatus.WARN, f'rejected capacity of {arm}: non-finite value or '
                               'non-unit direction', force=True)
            return
        if msg.arm and msg.arm != arm:
            self.rejected += 1
            self.status.report(DiagnosticStatus.WARN,
                               f"rejected capacity on {self.resolve_topic_name(f'{arm}/capacity')}: "
                               f"it is arm '{msg.arm}'", force=True)
            return
        if needs_polytope:
            problem = wrench_polytope_problem(msg)
            if problem:
                self.rejected += 1
                self.status.report(DiagnosticStatus.WARN, f'rejected capacity of {arm}: {problem}', force=True)
                return
        if (self.grasps is not None or optimal) and abs(math.sqrt(sum(v * v for v in pose[:4])) - 1.0) > 1e-3:
            self.rejected += 1
            self.status.report(DiagnosticStatus.WARN, f'rejected capacity of {arm}: tcp_pose has no unit '
                               'quaternion (needed for the hand moments)', force=True)
            return
        now = self.get_clock().now().nanoseconds
        event = self.ticks.offer(arm, header_ns(msg), msg, now, holding=self.last_split is not None)
        if event.clock_step_back_ns:
            self.get_logger().info(f'clock stepped back by {event.clock_step_back_ns * 1e-9:.3f} s: every arm '
                                   'starts over')
        if event.kind == OUT_OF_ORDER:
            self.out_of_order += 1
            self.status.report(DiagnosticStatus.WARN, f'dropped out-of-order capacity of {arm} (stamped '
                               f'{event.behind_ns} ns before the held one)', force=True)
        elif event.kind == HOLD:
            self.hold(list(event.stale_arms))
        elif event.kind == SPLIT:
            self.update(list(event.samples))

    def on_discovery_deadline(self):
        """An arm named in 'arms' whose capacity topic nobody publishes is a configuration error."""
        self.discovery_timer.cancel()
        topics = {arm: self.resolve_topic_name(f'{arm}/capacity') for arm in self.arms}
        missing = [arm for arm in self.arms if self.count_publishers(topics[arm]) == 0]
        if missing:
            self.discovery_error = ParameterError(
                f"parameter 'arms': no publisher on {[topics[a] for a in missing]} "
                f"(arms {self.arms}; is a capacity node running in each arm's namespace?)")

    def on_watchdog(self):
        """Capacities that stopped arriving: hold (stale) once nothing was published for a timeout."""
        if not self.active:
            self.status.report(*self._inactive_status())
            return
        stale = self._stale_arms()
        if self.last_split is None and self.weighing is not None and stale == []:
            pass                # weighing: _weigh reports the progress
        elif self.last_split is None and stale:   # no split yet: say why on /diagnostics (else it is silent)
            self.status.report(DiagnosticStatus.WARN, f'no split yet: waiting for fresh capacities from {stale}')
        elif stale and (self.get_clock().now() - self.last_publish).nanoseconds >= self.timeout_ns:
            self.hold(stale)

    # --------------------------------------------------------------------------- the split
    def _is_stale(self, msg):
        """See :meth:`capacity_core.tick_assembly.TickAssembler.is_stale`."""
        return self.ticks.is_stale(header_ns(msg), self.get_clock().now().nanoseconds)

    def _stale_arms(self):
        return self.ticks.stale_arms(self.get_clock().now().nanoseconds)

    def _report_stale(self, stale):
        if stale != self.stale_arms:
            if stale:
                self.status.report(DiagnosticStatus.WARN, f'stale capacity from {stale}: holding the last valid split')
            self.stale_arms = stale

    def hold(self, stale):
        """The last valid split again, marked stale (nothing before the first one)."""
        self._report_stale(stale)
        if self.last_split is not None:
            self.publish(self.last_split, stale=True)

    def update(self, msgs):
        """The split of one tick from each arm's capacity ``msgs`` (in the order of ``arms``)."""
        stale = [arm for arm, msg in zip(self.arms, msgs) if self._is_stale(msg)]
        stamp = min((m.header.stamp for m in msgs), key=stamp_ns)
        if self.weighing is not None:
            # Weighing takes every complete tick, by its stamps, unless it is from another clock (ahead): a still,
            # braked object measured a few ticks before this node's clock is still measured, and a lockstep
            # simulation's start hold may run ahead of this node (dropping those ticks made the estimate depend
            # on the machine's load).
            now = self.get_clock().now().nanoseconds
            ahead = [arm for arm, msg in zip(self.arms, msgs) if self.ticks.is_ahead(header_ns(msg), now)]
            if ahead:
                self.hold(ahead)
                return
            if not self._weigh(msgs, stamp):
                return                    # no split before the object is weighed
        if stale:
            self.hold(stale)
            return
        self._report_stale([])
        self.splits += 1
        previous = None if self.last_split is None else self.last_split.split
        # the rate limit runs in the capacities' time (their stamps), so a lockstep run is reproducible
        dt = 0.0 if self.last_split is None else (stamp_ns(stamp) - stamp_ns(self.last_split.stamp)) * 1e-9
        split = split_tick(self._tick_inputs(msgs, dt), self._ramped_settings(dt), previous)
        published = HeldSplit(split=split, stamp=stamp, frames=tuple(m.header.frame_id for m in msgs))
        if split.source != HELD:          # holding: the last feasible split stays the one to hold
            self.last_split = published
        self.publish(published, stale=False)
        if split.source in OPTIMAL_FALLBACKS:
            self.lp_failures += 1
            self.status.report(DiagnosticStatus.WARN, split.reason, force=True)
        elif not split.feasible:
            self.status.report(DiagnosticStatus.WARN, split.reason)
        else:   # the demand against what the torque sensors carry (a told mass that is off: margins that lie)
            check = self.carried_check
            warning = check.add(load_sample(msgs) if check.due() else None, self.mass_now)
            self.status.report(*((DiagnosticStatus.WARN, warning) if warning else
                                 (DiagnosticStatus.OK, f'sharing load ({self.settings.strategy})')))

    def _weigh(self, msgs, stamp):
        """Add one tick to the weighing; True once the mass is known (then published and split from)."""
        est = self.weighing.estimate
        if est is None:
            missing = [arm for arm, m in zip(self.arms, msgs) if load_sample([m]) is None]
            if missing:
                self.status.report(DiagnosticStatus.WARN, f"cannot weigh the object: no measured_wrench from {missing} "
                                   "(joint states without efforts, or capacity_node measured_wrench:=false?); give "
                                   "object_mass a number", force=True)
                return False
            try:
                est = self.weighing.add(stamp_ns(stamp), load_sample(msgs))
            except ValueError as err:
                self.status.report(DiagnosticStatus.WARN, f'cannot weigh the object: {err}', force=True)
                self.weighing = self._new_weighing()
                return False
            last = self.weighing.last
            if est is None:
                why = '' if last is None else (f'; not taken: {last.mass:.3f} +- {last.mass_std:.3f} kg, samples '
                                               f'scattered by {last.scatter:.3f} kg (mass_estimate_max_std '
                                               f'{self.estimate_max_std:g}, mass_estimate_stillness '
                                               f'{self.estimate_stillness:g} kg)')
                self.status.report(DiagnosticStatus.OK, f'weighing the object: {len(self.weighing.samples)} ticks over '
                                   f'{self.weighing.span:.3f} s of {self.estimate_duration:g} s{why}')
                return False
            lo, hi = MASS_RANGE
            if not lo <= est.mass <= hi:
                self.status.report(DiagnosticStatus.ERROR, f'object mass estimate {est.mass:.3f} kg refused (outside '
                                   f'[{lo:g}, {hi:g}] kg): weighing again', force=True)
                self.weighing = self._new_weighing()
                return False
            self._publish_estimate(est, stamp)
        self.weighing = None
        self.estimated_mass = est.mass
        self.settings = self._settings(self._dynamic_values())
        self.mass_now = self.settings.mass
        return True

    def _publish_estimate(self, est, stamp):
        msg = MassEstimate()
        msg.header.stamp = stamp
        msg.header.frame_id = 'object'
        msg.mass, msg.mass_std = float(est.mass), float(est.mass_std)
        msg.com_offset.x, msg.com_offset.y, msg.com_offset.z = (float(v) for v in est.com_offset)
        msg.com_offset_std = float(est.com_offset_std)
        msg.samples = int(est.samples)
        msg.duration = float(self.weighing.span)
        self.estimate_pub.publish(msg)
        self.get_logger().info(f'object weighed: {est.mass:.3f} +- {est.mass_std:.3f} kg, centre of mass offset '
                               f'{np.round(est.com_offset * 1000.0, 1).tolist()} mm (object frame) from {est.samples} '
                               f'ticks over {self.weighing.span:.3f} s; splitting it')

    def _ramped_settings(self, dt):
        """The settings with the mass moved toward object_mass by at most object_mass_rate * dt (a step of the
        demand on a held load would jerk the arms)."""
        target = self.settings.mass
        if self.mass_now == target:
            return self.settings
        step = self.mass_rate * max(dt, 0.0) if self.mass_rate > 0.0 else math.inf
        start = self.mass_now
        self.mass_now = target if abs(target - start) <= step else start + math.copysign(step, target - start)
        if self.mass_now == target:
            self.get_logger().info(f'object mass ramp done: {target:.3f} kg')
        return dataclasses.replace(self.settings, mass=self.mass_now, demand=self.mass_now * self.gravity)

    def _tick_inputs(self, msgs, dt):
        """capacity_core's inputs of one tick from every arm's ArmCapacity; the residual wrench polytopes when the
        strategy needs them or the rules command balancing moments (their capacities at those moments)."""
        tick = TickInputs(capacities=np.array([m.max_force for m in msgs]),
                          directions=np.array([(m.direction.x, m.direction.y, m.direction.z) for m in msgs]),
                          tcp_rotations=np.array([rotation_or_identity(m.tcp_pose.orientation) for m in msgs]), dt=dt)
        if self.settings.strategy not in NEEDS_WRENCH_POLYTOPES and self.grasps is None:
            return tick
        return dataclasses.replace(
            tick, jacobians=tuple(np.reshape(m.wrench_jacobian, (6, len(m.residual_min))) for m in msgs),
            residual_min=tuple(np.asarray(m.residual_min) for m in msgs),
            residual_max=tuple(np.asarray(m.residual_max) for m in msgs))

    def publish(self, published, stale):
        split = published.split
        share = LoadShare()
        share.header.stamp = published.stamp
        share.header.frame_id = 'world'
        share.strategy = self.settings.strategy
        share.arms = self.arms
        share.shares = [float(v) for v in split.shares]
        share.capacities = [float(v) for v in split.capacities]
        share.setpoints = [float(v) for v in split.setpoints]
        share.demand = float(self.mass_now * self.gravity)      # the ramped demand the split was made for
        share.total_capacity = float(np.maximum(split.capacities, 0.0).sum())
        share.feasible = split.feasible
        share.stale = stale
        share.moment_residual = split.moment_residual
        share.carriable_mass = float(split.carriable_mass)
        share.torque_margins = [float(v) for v in split.margins]
        share.grasp_ratios = [float(v) for v in split.grasp_ratios]
        share.solve_time = float(split.solve_time)
        for arm, frame, force, moment in zip(self.arms, published.frames, split.forces, split.moments):
            wrench = WrenchStamped()
            wrench.header.stamp = published.stamp
            wrench.header.frame_id = frame
            wrench.wrench.force.x, wrench.wrench.force.y, wrench.wrench.force.z = (float(v) for v in force)
            wrench.wrench.torque.x, wrench.wrench.torque.y, wrench.wrench.torque.z = (float(v) for v in moment)
            share.wrenches.append(wrench.wrench)
            self.setpoint_pubs[arm].publish(wrench)
        self.share_pub.publish(share)
        self.last_publish = self.get_clock().now()

    def diagnostic_values(self):
        values = {'strategy': self.settings.strategy, 'demand_N': f'{self.settings.demand:.3f}',
                  'object_mass_kg': 'weighing' if self.weighing is not None else f'{self.settings.mass:.3f}',
                  'stale_arms': ','.join(self.stale_arms), 'rejected_capacities': self.rejected,
                  'out_of_order_capacities': self.out_of_order, 'splits': self.splits,
                  'grasp_margin': self.grasp_margin}
        values['lp_failures'] = self.lp_failures
        if self.last_split is not None:
            split = self.last_split.split
            values.update(shares=np.round(split.shares, 4).tolist(), feasible=split.feasible,
                          moment_residual_Nm=f'{split.moment_residual:.2e}')
        return values


# a configuration problem found after discovery (see on_discovery_deadline) ends the node (and its process)
COMPONENT = Component(LoadSharingNode, error=lambda node: node.discovery_error)


def main(args=None):
    run_node(LoadSharingNode, 'load_sharing_node', args, spin=COMPONENT.spin)


if __name__ == '__main__':
    main()

"""What a recorded run shows: time series for the figure and the summary, computed from the bag only.

Times are sim time in s, taken from the message header stamps (the /clock the nodes ran on).
"""
import dataclasses
from dataclasses import dataclass, field

import numpy as np

from capacity_bringup.bag import read_bag
from node_runtime.stamps import header_s, stamp_s

__all__ = ['RunSeries', 'Verdict', 'load_run', 'summarize', 'missing_samples']


def _stamp(msg):
    return header_s(msg)


@dataclass
class RunSeries:
    """Time series of one run (sim time, s; forces in N; torques in Nm)."""

    bag: str
    arms: list
    strategy: str = ''
    demand: float = float('nan')
    share_t: np.ndarray = None          # LoadShare times
    shares: np.ndarray = None           # (k, N) lambda_i
    capacities: np.ndarray = None       # (k, N) f_i,max used by the split
    setpoints: np.ndarray = None        # (k, N) forces commanded to the arms
    feasible: np.ndarray = None         # (k,)
    stale: np.ndarray = None            # (k,)
    capacity: dict = field(default_factory=dict)          # arm -> (t, max_force) from /<arm>/capacity
    commanded: dict = field(default_factory=dict)         # arm -> (t, (k, n) commanded torque, names)
    reflexes: list = field(default_factory=list)          # dicts: time, arm, joint, demanded, limit, reason
    object_error: tuple = (np.zeros(0), np.zeros(0))      # (t, |p_object - p_target|)
    object_height_error: np.ndarray = None                # z_object - z_target (m), at object_error's t
    orientation_error: np.ndarray = None                  # rad, full rotation object vs target
    tilt: np.ndarray = None                               # rad, object z axis vs target z axis
    operator: tuple = (np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)))   # (t, force, torque) world
    wrenches: dict = field(default_factory=dict)          # arm -> (t, (k, 6) commanded force, moment)
    moment_residual: np.ndarray = None                    # (k,) Nm per LoadShare
    grasp: dict = field(default_factory=dict)             # arm -> GraspSeries (/<arm>/grasp_state)
    mass_estimate: tuple = None                           # (mass kg, std kg) the pair weighed, or None
    carriable_mass: np.ndarray = None                     # (k,) kg per LoadShare (what the split could carry)
    demands: np.ndarray = None                            # (k,) N per LoadShare: the weight the split was made for
    target: tuple = None                                  # (t, (k, 3) m, (k, 4) wxyz) /object/target_pose, or None
    duration: float = 0.0
    samples_missing: dict = field(default_factory=dict)   # topic -> telemetry samples missing (missing_samples)


@dataclass
class GraspSeries:
    """One hand's /<arm>/grasp_state: times (s); wrench (k, 6) N, Nm in the TCP frame; the peaks of the
    grasp wrench ratio and of the slip (mm, deg) over each message's interval; the latched failure."""

    t: np.ndarray
    grasp_type: str
    wrench: np.ndarray
    max_ratio: np.ndarray
    max_slip_mm: np.ndarray
    max_slip_deg: np.ndarray
    contacts: np.ndarray
    failure: list


# what a run's analysis reads of its bag; the rest (/tf, markers, joint states, diagnostics: two thirds of the
# messages) is not deserialised (rclpy builds a Python object per field: seconds of the orchestrator's CPU)
_GLOBAL_TOPICS = ('/load_share', '/object/pose', '/object/target_pose', '/object/operator_wrench',
                  '/object/mass_estimate', '/clock')
_ARM_TOPICS = ('capacity', 'commanded_torque', 'reflex', 'force_setpoint', 'grasp_state')


def _analysed(topic):
    return topic in _GLOBAL_TOPICS or (topic.count('/') == 2 and topic.rsplit('/', 1)[1] in _ARM_TOPICS)


def missing_samples(stamps):
    """How many samples each topic lacks, ``{topic: n}`` (only n > 0), of topics published together at the same times
    (the simulation's telemetry: every sample at every telemetry time on every topic). The times are the union of
    their stamps (s), plus those of every gap in it: a spacing of k median spacings (k >= 2, rounded) lacks k - 1
    times on every topic (a sample lost on all of them; the median spacing is that of the spacings within 1.5 times
    the smallest, so gaps do not set it); a topic lacks each of these times it has no sample at.
    Jitter (a real robot's wall-clock stamps) is no gap. Topics without any sample are not counted (the criteria
    that need them say so)."""
    present = {topic: np.unique(np.asarray(t, dtype=float)) for topic, t in stamps.items() if len(t)}
    if not present:
        return {}
    union = np.unique(np.concatenate(list(present.values())))
    if len(union) < 2:
        return {}
    spacing = np.diff(union)
    step = float(np.median(spacing[spacing <= 1.5 * spacing.min()]))   # the regular spacings' (not the gaps')
    lost_on_all = int(np.sum(np.maximum(np.round(spacing / step) - 1.0, 0.0)))
    expected = len(union) + lost_on_all
    return {topic: expected - len(t) for topic, t in present.items() if expected - len(t) > 0}


def load_run(bag_path):
    """Read a bag of a dual-arm run into a :class:`RunSeries`."""
    data = read_bag(bag_path, topics=_analysed)
    shares = [m for _, m in data.get('/load_share', [])]
    arms = list(shares[0].arms) if shares else sorted(
        {t.split('/')[1] for t in data if t.endswith('/capacity')})
    run = RunSeries(bag=str(bag_path), arms=arms)
    if shares:
        run.strategy, run.demand = shares[0].strategy, shares[0].demand
        run.share_t = np.array([_stamp(m) for m in shares])
        run.shares = np.array([list(m.shares) for m in shares])
        run.capacities = np.array([list(m.capacities) for m in shares])
        run.setpoints = np.array([list(m.setpoints) for m in shares])
        run.feasible = np.array([m.feasible for m in shares])
        run.stale = np.array([m.stale for m in shares])
        run.moment_residual = np.array([m.moment_residual for m in shares])
        run.carriable_mass = np.array([m.carriable_mass for m in shares], dtype=float)
        run.demands = np.array([m.demand for m in shares], dtype=float)
    for arm in arms:
        caps = [m for _, m in data.get(f'/{arm}/capacity', [])]
        run.capacity[arm] = (np.array([_stamp(m) for m in caps]), np.array([m.max_force for m in caps]))
        cmds = [m for _, m in data.get(f'/{arm}/commanded_torque', [])]
        names = list(cmds[0].name) if cmds else []
        run.commanded[arm] = (np.array([_stamp(m) for m in cmds]),
                              np.array([list(m.effort) for m in cmds]).reshape(len(cmds), len(names)), names)
        for _, m in data.get(f'/{arm}/reflex', []):
            run.reflexes.append({'time': _stamp(m), 'arm': m.arm, 'joint': m.joint,
                                 'demanded': m.demanded, 'limit': m.limit, 'reason': m.reason or 'torque_limit'})
        sps = [m for _, m in data.get(f'/{arm}/force_setpoint', [])]
        run.wrenches[arm] = (np.array([_stamp(m) for m in sps]), np.array(
            [[w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z]
             for w in (m.wrench for m in sps)]).reshape(len(sps), 6))
        gs = [m for _, m in data.get(f'/{arm}/grasp_state', [])]
        if gs:
            run.grasp[arm] = GraspSeries(
                t=np.array([_stamp(m) for m in gs]), grasp_type=gs[-1].grasp_type,
                wrench=np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z, m.wrench.torque.x,
                                  m.wrench.torque.y, m.wrench.torque.z] for m in gs]),
                max_ratio=np.array([m.max_ratio for m in gs]), max_slip_mm=np.array([m.max_slip_mm for m in gs]),
                max_slip_deg=np.array([m.max_slip_deg for m in gs]), contacts=np.array([m.contacts for m in gs]),
                failure=[m.failure for m in gs])
    run.reflexes.sort(key=lambda r: (r['time'], r['reason'] == 'supervisor'))
    poses = {_stamp(m): m.pose for _, m in data.get('/object/pose', [])}
    targets = {_stamp(m): m.pose for _, m in data.get('/object/target_pose', [])}
    if targets:
        run.target = (np.array(list(targets)),
                      np.array([[v.position.x, v.position.y, v.position.z] for v in targets.values()]),
                      np.array([_quat(v.orientation) for v in targets.values()]))
    common = sorted(set(poses) & set(targets))
    p = np.array([[poses[t].position.x, poses[t].position.y, poses[t].position.z] for t in common]).reshape(-1, 3)
    pt = np.array([[targets[t].position.x, targets[t].position.y, targets[t].position.z]
                   for t in common]).reshape(-1, 3)
    run.object_error = (np.array(common), np.linalg.norm(p - pt, axis=1))
    run.object_height_error = p[:, 2] - pt[:, 2]
    q = np.array([_quat(poses[t].orientation) for t in common]).reshape(-1, 4)
    qt = np.array([_quat(targets[t].orientation) for t in common]).reshape(-1, 4)
    run.orientation_error = 2.0 * np.arccos(np.clip(np.abs(np.sum(q * qt, axis=1)), 0.0, 1.0))
    run.tilt = np.arccos(np.clip(np.sum(_z_axis(q) * _z_axis(qt), axis=1), -1.0, 1.0))
    ops = [m for _, m in data.get('/object/operator_wrench', [])]
    run.operator = (np.array([_stamp(m) for m in ops]),
                    np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for m in ops]).reshape(-1, 3),
                    np.array([[m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z] for m in ops]).reshape(-1, 3))
    weighed = [m for _, m in data.get('/object/mass_estimate', [])]
    if weighed:
        run.mass_estimate = (float(weighed[-1].mass), float(weighed[-1].mass_std))
    # the verdict's inputs from the simulation's telemetry, published together at every telemetry time: a sample the
    # recorder did not get (a torque peak, the operator's push) would be missing from the verdict, so it is counted
    # (the stamps read above, not read again)
    telemetry = {'/object/pose': list(poses), '/object/target_pose': list(targets),
                 '/object/operator_wrench': run.operator[0]}
    for arm in arms:
        telemetry[f'/{arm}/commanded_torque'] = run.commanded[arm][0]
        telemetry[f'/{arm}/grasp_state'] = run.grasp[arm].t if arm in run.grasp else []
    run.samples_missing = missing_samples(telemetry)
    # the chain's outputs (one per lockstep boundary; the split may start later, after a weighing): each on its own grid
    chain = {'/load_share': run.share_t if run.share_t is not None else []}
    for arm in arms:
        chain[f'/{arm}/capacity'], chain[f'/{arm}/force_setpoint'] = run.capacity[arm][0], run.wrenches[arm][0]
    for topic, t in chain.items():
        run.samples_missing.update(missing_samples({topic: t}))
    clock = data.get('/clock', [])
    if clock:
        last = clock[-1][1].clock
        run.duration = stamp_s(last)
    return run


def _quat(o):
    q = np.array([o.w, o.x, o.y, o.z])
    return q / np.linalg.norm(q)


def _z_axis(q):
    """z axes (k, 3) of unit quaternions (k, 4) (w, x, y, z)."""
    w, x, y, z = q.T
    return np.stack((2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)), axis=1)


# What a person watching counts as carried (config/verdict.yaml; these are its defaults).
@dataclasses.dataclass(frozen=True)
class Verdict:
    """The bounds of ``success`` (config/verdict.yaml; SI units, angles in degrees, shares as fractions)."""

    settle_time: float = 0.5                # s after the first split: the arms take the load over
    max_position_error: float = 0.03        # m
    max_orientation_error_deg: float = 3.0  # deg
    drop_height: float = 0.05               # m below the target: the object has come down
    max_operator_weight_share: float = 0.05  # mean vertical operator force / true weight
    max_operator_saturation: float = 0.01   # fraction of the time the operator's force is at its cap
    max_demand_error: float = 0.05          # |split's demand - true weight| / true weight: its margins are true
    saturation_level: float = 0.99          # fraction of the cap counted as saturated

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise ValueError(f'verdict.{f.name} must be a finite number >= 0, got {v!r}')
        if not 0.0 < self.saturation_level <= 1.0:
            raise ValueError(f'verdict.saturation_level must be in (0, 1], got {self.saturation_level}')

    @classmethod
    def from_yaml(cls, path) -> 'Verdict':
        """Read a verdict file; unknown keys and bad values raise ``ValueError`` naming them."""
        import yaml
        with open(path, encoding='utf-8') as f:
            raw = yaml.safe_load(f) or {}
        if not isinstance(raw, dict):
            raise ValueError(f'{path}: expected a mapping of verdict bounds')
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(raw) - known)
        if unknown:
            raise ValueError(f'{path}: unknown verdict keys {unknown} (known: {sorted(known)})')
        try:
            return cls(**{k: float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                          for k, v in raw.items()})
        except ValueError as err:
            raise ValueError(f'{path}: {err}') from None


VERDICT = Verdict()
SETTLE_TIME = VERDICT.settle_time   # readers of the default bounds (plot)
DROP_HEIGHT = VERDICT.drop_height
# The grasp: the handle's slip in the fingers a carried object may have (the simulation's grasp_monitor bounds,
# config/sim.yaml; the experiment passes them), and the order of the grasp failures by severity.
MAX_GRASP_SLIP_MM = 2.0
MAX_GRASP_SLIP_DEG = 1.0
GRASP_FAILURES = ('none', 'slip', 'overload', 'dropped')
#: Grasp types whose simulation publishes no /<arm>/grasp_state (none: the fixture's and the parallel gripper's
#: monitors both do). A run of any other type without grasp states was not monitored, so it cannot be judged held.
UNMONITORED_GRASP_TYPES = frozenset()


def summarize_grasp(run, slip_max_mm=MAX_GRASP_SLIP_MM, slip_max_deg=MAX_GRASP_SLIP_DEG):
    """The grasp part of the summary (see :func:`summarize`); None values when the bag has no grasp states."""
    if not run.grasp:
        return {'grasp_type': None, 'max_grasp_slip_mm': float('nan'), 'max_grasp_slip_deg': float('nan'),
                'max_grasp_wrench_ratio': float('nan'), 'grasp_failure': None, 'grasp_failure_time': None,
                'grasp': {}}
    per_arm, worst, first = {}, 'none', None
    for arm, g in run.grasp.items():
        failure = max(g.failure, key=GRASP_FAILURES.index)
        slip_mm, slip_deg = float(np.max(g.max_slip_mm)), float(np.max(g.max_slip_deg))
        if failure == 'none' and (slip_mm > slip_max_mm or slip_deg > slip_max_deg):
            failure = 'slip'          # a bound tighter than the simulation's
        hit = next((t for t, f in zip(g.t, g.failure) if f != 'none'), None)
        per_arm[arm] = {'max_slip_mm': slip_mm, 'max_slip_deg': slip_deg,
                        'max_wrench_ratio': float(np.max(g.max_ratio)), 'failure': failure,
                        'failure_time': None if hit is None else float(hit),
                        'max_wrench': np.max(np.abs(g.wrench), axis=0).tolist()}
        if GRASP_FAILURES.index(failure) > GRASP_FAILURES.index(worst):
            worst = failure
        if hit is not None and (first is None or hit < first):
            first = float(hit)
    return {'grasp_type': next(iter(run.grasp.values())).grasp_type,
            'max_grasp_slip_mm': max(a['max_slip_mm'] for a in per_arm.values()),
            'max_grasp_slip_deg': max(a['max_slip_deg'] for a in per_arm.values()),
            'max_grasp_wrench_ratio': max(a['max_wrench_ratio'] for a in per_arm.values()),
            'grasp_failure': worst, 'grasp_failure_time': first, 'grasp': per_arm}


def demand_error(run, weight, t0):
    """The largest ``|demand - weight| / weight`` of the splits from ``t0`` on (NaN without splits): how far the
    weight the split was made for, so its published capacity margins, was from the weight carried."""
    if run.demands is None or run.share_t is None or not weight:
        return float('nan')
    after = run.share_t >= t0
    return float(np.max(np.abs(run.demands[after] - weight)) / weight) if after.any() else float('nan')


def _failures(run, verdict, peak, within_limits, errors, orient, grasp, share, saturation, demand=float('nan'),
              grasp_type=None):
    """Why ``success`` is false, one reason per failed criterion in words and numbers ([]: success). The criteria
    of ``success`` are these tests and no others."""
    why = []
    if run.reflexes:
        first = run.reflexes[0]
        why.append(f"reflex ({first.get('reason', 'torque_limit')}) of {first['arm']} at t={first['time']:.3f} s")
    if not peak:
        why.append('no commanded torque recorded')
    elif not within_limits:
        arm, joint, ratio = max(((a, j, r) for a, per in peak.items() for j, r in per.items()), key=lambda x: x[2])
        why.append(f'torque above its limit ({arm} {joint} at {ratio:.3f} of it)')
    if not len(errors):
        why.append('no object pose after the settle time')
    else:
        if not errors.max() <= verdict.max_position_error:
            why.append(f'object {1000 * errors.max():.1f} mm off target '
                       f'(bound {1000 * verdict.max_position_error:g} mm)')
        if not np.degrees(orient.max()) <= verdict.max_orientation_error_deg:
            why.append(f'object {np.degrees(orient.max()):.2f} deg off its orientation '
                       f'(bound {verdict.max_orientation_error_deg:g} deg)')
    if grasp['grasp_failure'] not in (None, 'none'):
        why.append(f"grasp {grasp['grasp_failure']}")
    elif not run.grasp and grasp_type not in UNMONITORED_GRASP_TYPES:
        why.append(f"no grasp state recorded (the {grasp_type or 'unknown'} grasp was not monitored: "
                   'it cannot be judged held)')
    if share > verdict.max_operator_weight_share:
        why.append(f'the operator carried {100 * share:.1f} % of the weight (bound '
                   f'{100 * verdict.max_operator_weight_share:g} %)')
    if saturation > verdict.max_operator_saturation:
        why.append(f"the operator's force at its cap {100 * saturation:.1f} % of the time (bound "
                   f'{100 * verdict.max_operator_saturation:g} %)')
    if run.samples_missing:
        why.append(f'{sum(run.samples_missing.values())} telemetry samples missing from the bag '
                   f'({", ".join(f"{t}: {n}" for t, n in sorted(run.samples_missing.items()))}): the verdict does not '
                   'see every state')
    if demand > verdict.max_demand_error:
        why.append(f'the split was made for a weight {100 * demand:.1f} % off the true one (bound '
                   f'{100 * verdict.max_demand_error:g} %): its capacity margins are not the arms\'')
    return why


def summarize(run, tau_max, weight=None, slip_max_mm=MAX_GRASP_SLIP_MM, slip_max_deg=MAX_GRASP_SLIP_DEG,
              verdict=VERDICT, operator_force_max=None, operator_torque_max=None, grasp_type=None):
    """The summary of a run.

    Parameters
    ----------
    run : RunSeries
    tau_max : dict
        joint name -> torque limit (Nm).
    weight : float, optional
        N, the object's true weight (default: the load-sharing node's demand).
    slip_max_mm, slip_max_deg : float
        the grasp's slip bounds (mm, deg).
    verdict : Verdict
        the bounds of ``success`` (config/verdict.yaml).
    operator_force_max, operator_torque_max : float, optional
        N and Nm, the operator's caps (sim.yaml ``operator.force_max``); without it the saturation is not
        measured (NaN) and does not enter ``success``.
    grasp_type : str, optional
        The grasp type of the run's object description (None: unknown). Without grasp states in the bag the run
        fails unless the type is one of :data:`UNMONITORED_GRASP_TYPES`.

    Returns
    -------
    dict
        success: no reflex, every commanded torque within its limit, and — after verdict.settle_time — the
        object within verdict.max_position_error of the operator's target and max_orientation_error_deg of its
        orientation throughout (what a person watching would count), the operator's weight share at most
        max_operator_weight_share and its force saturated at most max_operator_saturation of the time (the
        arms, not the person, carried), and, with the true ``weight`` given, every split made for a weight within
        max_demand_error of it (its capacity margins are the arms'; ``demand_error``); reflex_events;
        peak_torque_ratio (arm -> joint -> max |tau| / tau_max over the commanded torques and the
        torque reflexes' demanded torques); min_capacity_margin (N, smallest capacity minus
        setpoint of any arm over the run's fresh splits); max_object_error (m),
        max_orientation_error_deg, max_object_tilt_deg (after settle_time); object_dropped (the
        object came verdict.drop_height below its target); max_operator_force (N), max_operator_torque
        (Nm), operator_weight_share (mean vertical operator force / weight, after settle_time),
        operator_force_saturation / operator_torque_saturation (fraction of the samples after settle_time
        with the force at verdict.saturation_level of its cap; the torque's is reported only);
        max_moment_residual (Nm, of the commanded wrenches); the time (s) during which a 50/50
        split would have been infeasible for at least one arm; bag. The grasp (from /<arm>/grasp_state,
        every 1 ms step's peaks): grasp_type, max_grasp_slip_mm / _deg (the handle's motion in the fingers),
        max_grasp_wrench_ratio (the grasp wrench against its set), grasp_failure (none / slip / overload /
        dropped: the worst over the run and the arms; slip also when the slip exceeds slip_max_*),
        grasp_failure_time (s), per-arm details in grasp. success also needs grasp_failure none; a bag
        without grasp states gives None values and fails (the grasp was not monitored) unless ``grasp_type`` has
        no monitor. failures: one short reason per
        criterion of success that failed, with its number and bound ([] on success).
    """
    peak = {}
    for arm, (_, torques, names) in run.commanded.items():
        limits = np.array([tau_max[n] for n in names])
        ratio = np.max(np.abs(torques), axis=0) / limits if len(torques) else np.zeros(len(names))
        peak[arm] = {n: float(r) for n, r in zip(names, ratio)}
    for event in run.reflexes:   # the torque that tripped a reflex was commanded too
        if event.get('reason', 'torque_limit') != 'torque_limit':
            continue
        per_arm = peak.setdefault(event['arm'], {})
        ratio = abs(event['demanded']) / abs(event['limit'])
        per_arm[event['joint']] = max(per_arm.get(event['joint'], 0.0), ratio)
    within_limits = all(r <= 1.0 for per_arm in peak.values() for r in per_arm.values())
    fresh = ~run.stale if run.stale is not None else None
    margin = float(np.min(run.capacities[fresh] - run.setpoints[fresh])) \
        if fresh is not None and fresh.any() else float('nan')
    half_infeasible_s = 0.0
    stop_time = min((r['time'] for r in run.reflexes), default=None)   # the pair stops at its first reflex
    if run.share_t is not None and len(run.share_t) > 1:
        # only while the pair runs: after the stop the capacities are those of arms sagging on their brakes
        live = run.share_t[:-1] < (np.inf if stop_time is None else stop_time)
        infeasible = np.any(run.capacities < 0.5 * run.demand, axis=1)[:-1] & live
        half_infeasible_s = float(np.sum(np.diff(run.share_t)[infeasible]))
    t0 = (run.share_t[0] if run.share_t is not None and len(run.share_t) else 0.0) + verdict.settle_time
    after = run.object_error[0] >= t0
    errors = run.object_error[1][after]
    orient = run.orientation_error[after]
    tilt = run.tilt[after]
    # against the true weight only: the default, the split's own demand, would judge the split by itself
    demand = demand_error(run, weight, t0) if weight is not None else float('nan')
    weight = run.demand if weight is None else weight
    op_t, op_f, op_m = run.operator
    op_after = op_t >= t0
    residual = run.moment_residual[np.isfinite(run.moment_residual)] \
        if run.moment_residual is not None else np.zeros(0)

    def _max(x, scale=1.0):
        return float(np.max(x) * scale) if len(x) else float('nan')

    grasp = summarize_grasp(run, slip_max_mm, slip_max_deg)
    share = float(np.mean(op_f[op_after, 2]) / weight) if op_after.any() else float('nan')
    saturation = torque_saturation = float('nan')
    if operator_force_max is not None and op_after.any():
        level = verdict.saturation_level * operator_force_max
        saturation = float(np.mean(np.linalg.norm(op_f[op_after], axis=1) >= level))
    if operator_torque_max is not None and op_after.any():
        torque_saturation = float(np.mean(np.linalg.norm(op_m[op_after], axis=1)
                                          >= verdict.saturation_level * operator_torque_max))
    # success is "no criterion failed": the criteria are written once, in _failures
    failures = _failures(run, verdict, peak, within_limits, errors, orient, grasp, share, saturation, demand,
                         grasp_type)
    return {
        'success': not failures,
        'failures': failures,
        'strategy': run.strategy,
        'reflex_events': run.reflexes,
        'peak_torque_ratio': peak,
        'min_capacity_margin': margin,
        'max_object_error': _max(errors),
        'max_orientation_error_deg': _max(np.degrees(orient)),
        'max_object_tilt_deg': _max(np.degrees(tilt)),
        'object_dropped': bool(len(run.object_height_error)
                               and run.object_height_error.min() < -verdict.drop_height),
        'min_object_height_error': _max(-run.object_height_error, -1.0),
        'max_operator_force': _max(np.linalg.norm(op_f, axis=1)),
        'max_operator_torque': _max(np.linalg.norm(op_m, axis=1)),
        'operator_weight_share': share,
        'operator_force_saturation': saturation,
        'operator_torque_saturation': torque_saturation,
        'demand_error': demand,
        'max_moment_residual': _max(residual),
        'half_split_infeasible_time': half_infeasible_s,
        'stop_time': stop_time,
        'lambda_range': [float(run.shares[:, 0].min()), float(run.shares[:, 0].max())]
        if run.shares is not None else [],
        **grasp,
        'mass_estimate': None if run.mass_estimate is None else run.mass_estimate[0],
        'mass_estimate_std': None if run.mass_estimate is None else run.mass_estimate[1],
        'duration': run.duration,
        'samples_missing': dict(run.samples_missing),
        'bag': run.bag,
    }

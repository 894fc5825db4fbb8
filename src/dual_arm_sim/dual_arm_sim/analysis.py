"""What a recorded run shows: time series for the figure and the summary, computed from the bag only.

Times are sim time in s, taken from the message header stamps (the /clock the nodes ran on).
"""
from dataclasses import dataclass, field

import numpy as np

from dual_arm_sim.bag import read_bag

__all__ = ['RunSeries', 'load_run', 'summarize']


def _stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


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
    reflexes: list = field(default_factory=list)          # dicts: time, arm, joint, demanded, limit
    object_error: tuple = (np.zeros(0), np.zeros(0))      # (t, |p_object - p_target|)
    duration: float = 0.0


def load_run(bag_path):
    """Read a bag of a dual-arm run into a :class:`RunSeries`."""
    data = read_bag(bag_path)
    shares = [m for _, m in data.get('/load_share', [])]
    arms = list(shares[0].arms) if shares else sorted(
        {t.split('/')[1] for t in data if t.endswith('/joint_states')})
    run = RunSeries(bag=str(bag_path), arms=arms)
    if shares:
        run.strategy, run.demand = shares[0].strategy, shares[0].demand
        run.share_t = np.array([_stamp(m) for m in shares])
        run.shares = np.array([list(m.shares) for m in shares])
        run.capacities = np.array([list(m.capacities) for m in shares])
        run.setpoints = np.array([list(m.setpoints) for m in shares])
        run.feasible = np.array([m.feasible for m in shares])
        run.stale = np.array([m.stale for m in shares])
    for arm in arms:
        caps = [m for _, m in data.get(f'/{arm}/capacity', [])]
        run.capacity[arm] = (np.array([_stamp(m) for m in caps]), np.array([m.max_force for m in caps]))
        cmds = [m for _, m in data.get(f'/{arm}/commanded_torque', [])]
        names = list(cmds[0].name) if cmds else []
        run.commanded[arm] = (np.array([_stamp(m) for m in cmds]),
                              np.array([list(m.effort) for m in cmds]).reshape(len(cmds), len(names)), names)
        for _, m in data.get(f'/{arm}/reflex', []):
            run.reflexes.append({'time': _stamp(m), 'arm': m.arm, 'joint': m.joint,
                                 'demanded': m.demanded, 'limit': m.limit})
    run.reflexes.sort(key=lambda r: r['time'])
    poses = {_stamp(m): m.pose.position for _, m in data.get('/object/pose', [])}
    targets = {_stamp(m): m.pose.position for _, m in data.get('/object/target_pose', [])}
    common = sorted(set(poses) & set(targets))
    run.object_error = (np.array(common), np.array([
        np.linalg.norm([poses[t].x - targets[t].x, poses[t].y - targets[t].y, poses[t].z - targets[t].z])
        for t in common]))
    clock = data.get('/clock', [])
    if clock:
        last = clock[-1][1].clock
        run.duration = last.sec + last.nanosec * 1e-9
    return run


def summarize(run, tau_max):
    """The summary of a run.

    Parameters
    ----------
    run : RunSeries
    tau_max : dict
        joint name -> torque limit (Nm).

    Returns
    -------
    dict
        success (no reflex and every commanded torque within its limit), reflex_events,
        peak_torque_ratio (arm -> joint -> max |tau| / tau_max over the commanded torques and the
        reflex events' demanded torques), min_capacity_margin (N, smallest
        capacity minus setpoint of any arm over the run's fresh splits), max_object_error (m), the
        time (s) during which a 50/50 split would have been infeasible for at least one arm, bag.
    """
    peak = {}
    for arm, (_, torques, names) in run.commanded.items():
        limits = np.array([tau_max[n] for n in names])
        ratio = np.max(np.abs(torques), axis=0) / limits if len(torques) else np.zeros(len(names))
        peak[arm] = {n: float(r) for n, r in zip(names, ratio)}
    for event in run.reflexes:   # the torque that tripped a reflex was commanded too
        per_arm = peak.setdefault(event['arm'], {})
        ratio = abs(event['demanded']) / abs(event['limit'])
        per_arm[event['joint']] = max(per_arm.get(event['joint'], 0.0), ratio)
    within_limits = all(r <= 1.0 for per_arm in peak.values() for r in per_arm.values())
    fresh = ~run.stale if run.stale is not None else None
    margin = float(np.min(run.capacities[fresh] - run.setpoints[fresh])) \
        if fresh is not None and fresh.any() else float('nan')
    half_infeasible_s = 0.0
    if run.share_t is not None and len(run.share_t) > 1:
        infeasible = np.any(run.capacities < 0.5 * run.demand, axis=1)[:-1]
        half_infeasible_s = float(np.sum(np.diff(run.share_t)[infeasible]))
    errors = run.object_error[1]
    return {
        'success': bool(not run.reflexes and within_limits and bool(peak)),
        'strategy': run.strategy,
        'reflex_events': run.reflexes,
        'peak_torque_ratio': peak,
        'min_capacity_margin': margin,
        'max_object_error': float(errors.max()) if len(errors) else float('nan'),
        'half_split_infeasible_time': half_infeasible_s,
        'lambda_range': [float(run.shares[:, 0].min()), float(run.shares[:, 0].max())]
        if run.shares is not None else [],
        'duration': run.duration,
        'bag': run.bag,
    }

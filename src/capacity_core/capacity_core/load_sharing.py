"""Sharing the weight of a carried load between arms, from their force capacities.

The paper's law (Skuric et al., ICRA 2021, Sec. IV-B) for two arms, generalised to N arms:

.. math::

    \\lambda_i = \\frac{f_{i,max}}{\\sum_j f_{j,max}}, \\qquad f_i = \\lambda_i\\, G, \\qquad G = M g

so every arm works at the same fraction G / F_max of its capacity. The baseline splits with fixed
shares (0.5 / 0.5). Capacities are the residual maximum forces along the lifting direction (N).
Beyond the paper, the ``optimal`` strategy distributes the object's wrench over the arms' residual
wrench polytopes (:func:`optimal_split`, an LP).

One tick of a load-sharing loop (the ROS node's split) is :func:`split_tick`: the strategy's
function from :data:`STRATEGY_SPLITS` (name -> function, all of one signature) turns the arms'
inputs of the tick (:class:`TickInputs`) into the hand wrenches to command (:class:`TickSplit`).
The optimal strategy's fallback chain, when its LP finds no distribution within the torque
limits and gripper bounds (:data:`OPTIMAL_FALLBACKS`, in order):

1. ``held``: the last feasible split again (marked infeasible), when there is one;
2. ``least_violating``: the same LP with the torque margin free to go negative;
3. ``lambda``: the paper's rule with its balancing moments, marked infeasible.

So there is always one split per tick, balanced, never NaN.
"""
import math
from dataclasses import dataclass, field, replace
from typing import Callable, Optional

import numpy as np

__all__ = ['LoadSplit', 'split_load', 'evaluate_shares', 'limit_share_rate', 'STRATEGIES', 'ADAPTIVE', 'CONSTANT',
           'OPTIMAL', 'SHARE_RULES', 'SHARE_SUM_TOL', 'WrenchSplit', 'optimal_split', 'carriable_mass',
           'TickInputs', 'SplitSettings', 'TickSplit', 'STRATEGY_SPLITS', 'split_tick', 'OPTIMAL_FALLBACKS',
           'NEEDS_WRENCH_POLYTOPES', 'PRIMARY', 'HELD', 'LEAST_VIOLATING', 'LAMBDA', 'grasp_ratios',
           'moment_aware_shares']

#: Strategy names, named here only.
ADAPTIVE, CONSTANT, OPTIMAL = 'adaptive', 'constant', 'optimal'
STRATEGIES = (ADAPTIVE, CONSTANT, OPTIMAL)
#: How far the constant shares' sum may be from 1.
SHARE_SUM_TOL = 1e-9
#: What a tick sent: the strategy's own split (PRIMARY), or one of the optimal strategy's fallbacks (in the
#: order they are tried).
PRIMARY, HELD, LEAST_VIOLATING, LAMBDA = 'primary', 'held', 'least_violating', 'lambda'
OPTIMAL_FALLBACKS = (HELD, LEAST_VIOLATING, LAMBDA)


@dataclass(frozen=True)
class LoadSplit:
    """How a load is split.

    Attributes
    ----------
    shares : (N,) array
        lambda_i, non-negative, summing to 1.
    setpoints : (N,) array
        N, force each arm applies along the lifting direction (shares * demand).
    feasible : bool
        Every setpoint is within its arm's usable capacity ((1 - margin) * capacity).
    total_capacity : float
        N, sum of the (non-negative) capacities.
    """

    shares: np.ndarray
    setpoints: np.ndarray
    feasible: bool
    total_capacity: float


def _check_capacities(capacities):
    c = np.asarray(capacities, dtype=float)
    if c.ndim != 1 or c.size == 0:
        raise ValueError(f'capacities must be a non-empty 1-D array, got shape {c.shape}')
    if not np.all(np.isfinite(c)):
        raise ValueError(f'capacities must be finite, got {c}')
    return c


def _adaptive_shares(usable, constant_shares):
    """The paper's law: shares proportional to the (non-negative) capacities; equal when none has any."""
    total = float(usable.sum())
    return usable / total if total > 0.0 else np.full(usable.size, 1.0 / usable.size)


def _constant_shares(usable, constant_shares):
    """Fixed shares: ``constant_shares`` (non-negative, sum 1), or equal ones."""
    n = usable.size
    shares = np.full(n, 1.0 / n) if constant_shares is None else np.asarray(constant_shares, dtype=float)
    if shares.shape != (n,) or np.any(shares < 0.0) or not np.all(np.isfinite(shares)) \
            or abs(shares.sum() - 1.0) > SHARE_SUM_TOL:
        raise ValueError(f'constant_shares must be {n} non-negative numbers summing to 1, got {constant_shares}')
    return shares


#: The fixed-share rules: name -> ``(usable capacities (N,), constant_shares) -> shares (N,)``.
SHARE_RULES = {ADAPTIVE: _adaptive_shares, CONSTANT: _constant_shares}


def split_load(capacities, demand, strategy=ADAPTIVE, constant_shares=None, margin=0.0):
    """Split the weight ``demand`` between arms of the given capacities.

    Parameters
    ----------
    capacities : (N,) array_like
        N, each arm's maximum force along the lifting direction. Negative values (the arm cannot even
        hold itself) count as zero capacity.
    demand : float
        N, the weight to carry, M g (> 0).
    strategy : {'adaptive', 'constant'}
        A rule of :data:`SHARE_RULES`. 'adaptive': shares proportional to capacity (the paper's law).
        'constant': ``constant_shares``.
    constant_shares : (N,) array_like, optional
        Shares of the constant strategy (non-negative, sum 1); default equal shares.
    margin : float
        Safety margin in [0, 1): an arm counts as feasible only if its setpoint is at most
        (1 - margin) of its capacity. Proportional shares do not depend on it.

    Returns
    -------
    LoadSplit
        When no arm has positive capacity the adaptive strategy falls back to equal shares and the
        split is infeasible.
    """
    c = _check_capacities(capacities)
    if not (np.isfinite(demand) and demand > 0.0):
        raise ValueError(f'demand must be a finite positive weight in N, got {demand}')
    if not 0.0 <= margin < 1.0:
        raise ValueError(f'margin must be in [0, 1), got {margin}')
    rule = SHARE_RULES.get(strategy)
    if rule is None:
        raise ValueError(f"strategy must be one of {tuple(SHARE_RULES)} (optimal: optimal_split), got '{strategy}'")
    return evaluate_shares(rule(np.maximum(c, 0.0), constant_shares), c, demand, margin)


def evaluate_shares(shares, capacities, demand, margin=0.0):
    """Setpoints and feasibility of given ``shares`` (e.g. rate-limited ones) against ``capacities``.

    Parameters are those of :func:`split_load`; ``shares`` is an (N,) array summing to 1.
    """
    shares = np.asarray(shares, dtype=float)
    usable = np.maximum(_check_capacities(capacities), 0.0)
    total = float(usable.sum())
    setpoints = shares * demand
    feasible = bool(total > 0.0 and np.all(setpoints <= (1.0 - margin) * usable + 1e-9 * demand))
    return LoadSplit(shares=shares, setpoints=setpoints, feasible=feasible, total_capacity=total)


def limit_share_rate(previous, target, max_rate, dt):
    """Move shares from ``previous`` toward ``target`` by at most ``max_rate * dt`` per arm.

    The step is a scaled copy of ``target - previous``, so the shares keep summing to 1.

    Parameters
    ----------
    previous, target : (N,) array_like
        Shares (sum 1).
    max_rate : float
        1/s, the largest change of any share per second; ``<= 0`` disables the limit.
    dt : float
        s since ``previous`` was applied (>= 0).
    """
    target = np.asarray(target, dtype=float)
    if previous is None or max_rate <= 0.0:
        return target
    previous = np.asarray(previous, dtype=float)
    if previous.shape != target.shape:
        return target
    delta = target - previous
    largest = float(np.max(np.abs(delta)))
    step = max_rate * max(dt, 0.0)
    if largest <= step:
        return target
    return previous + delta * (step / largest)


def carriable_mass(capacities, setpoints, mass):
    """kg: the largest mass a fixed-share split could carry, ``mass * min_i capacity_i / setpoint_i``
    (arms with a zero setpoint do not limit it; 0 if some loaded arm has no capacity)."""
    c = np.maximum(_check_capacities(capacities), 0.0)
    f = np.asarray(setpoints, dtype=float)
    loaded = f > 0.0
    return float(mass * np.min(c[loaded] / f[loaded])) if loaded.any() else float('inf')


@dataclass(frozen=True)
class WrenchSplit:
    """The wrench-optimal distribution of :func:`optimal_split` (arm base frames).

    Attributes
    ----------
    forces, moments : (N, 3) arrays
        N / Nm, what each hand applies on the object (moments about its TCP), arm base frame.
    shares : (N,) array
        Each arm's part of the weight: its vertical force / the weight.
    margins : (N,) array
        Smallest normalised joint torque margin of each arm (see :mod:`capacity_core.wrench`).
    feasible : bool
    max_scale : float
        Largest scale of the weight that stays feasible (carriable mass = max_scale * M).
    status : str
    solve_time : float
        s, both LPs.
    """

    forces: np.ndarray
    moments: np.ndarray
    shares: np.ndarray
    margins: np.ndarray
    feasible: bool
    max_scale: float
    status: str
    solve_time: float


def optimal_split(jacobians, residual_min, residual_max, tcp_rotations, directions, grasps, weight, *,
                  grasp_set=None, grasp_margin=0.0, hand_force_bound=None, hand_moment_bound=None,
                  max_internal_force=None, max_internal_moment=None, min_margin=0.0):
    """Distribute the weight over the arms' residual wrench polytopes (one LP, and one for s*).

    Everything is written in the object frame, which each arm knows from its own TCP orientation
    and grasp (``base_R_obj = base_R_tcp obj_R_tcp^T``): the polytope of arm i,
    ``{w : residual_min <= J^T w <= residual_max}`` with ``J`` its (6, n) base-axes Jacobian,
    becomes ``J_obj = blockdiag(R_i, R_i)^T J``; the hands sit at the grasp points around the
    centre of mass; the weight acts along minus the mean of the arms' lifting ``directions``
    seen in the object frame. :func:`capacity_core.distribute_wrench` maximises the smallest of
    the normalised torque margins and, with ``grasp_set``, the normalised grasp margins
    (``(1 - gauge) / 2`` of each hand's wrench in its set shrunk by ``grasp_margin``: the grasps kept
    as far from their edges as the joints from their limits, not spent on internal wrenches) subject
    to balance, every hand's grasp wrench set ``grasp_set`` (:class:`capacity_core.GraspWrenchSet`,
    TCP frame, the same for every hand; ``(1 - grasp_margin)`` of it, hard) and optional extra bounds
    (horizontal hand force ``hand_force_bound`` N, per-axis hand moment ``hand_moment_bound`` Nm,
    internal squeeze/twist), and reports the carriable scale (the sets as hard bounds only). The
    returned ``margins`` are the torque margins alone.

    Parameters
    ----------
    jacobians : sequence of N (6, n) arrays
    residual_min, residual_max : sequence of N (n,) arrays, Nm
    tcp_rotations : (N, 3, 3) base_R_tcp
    directions : (N, 3) unit lifting direction (up) in each base frame
    grasps : sequence of N :class:`capacity_core.Grasp`
    weight : float, N

    Returns
    -------
    WrenchSplit (zero wrenches when infeasible: never NaN)
    """
    from .grasp import _object_rotations
    from .wrench import distribute_wrench, residual_wrench_polytope

    R = _object_rotations(tcp_rotations, grasps)
    d = np.asarray(directions, dtype=float)
    up = sum(R[i].T @ d[i] for i in range(len(grasps)))
    up = up / np.linalg.norm(up)
    polytopes = []
    for i, g in enumerate(grasps):
        blk = np.zeros((6, 6))
        blk[:3, :3] = blk[3:, 3:] = R[i]
        J = np.asarray(jacobians[i], dtype=float)
        polytopes.append(residual_wrench_polytope(blk.T @ J, residual_min[i], residual_max[i],
                                                  np.zeros(J.shape[1]), g.position))
    sets = None if grasp_set is None else [(A, (1.0 - grasp_margin) * b)
                                          for A, b in (grasp_set.in_frame(g.rotation) for g in grasps)]
    result = distribute_wrench(polytopes, np.concatenate((weight * up, np.zeros(3))), np.zeros(3), grasp_sets=sets,
                               hand_force_bounds=hand_force_bound, hand_moment_bounds=hand_moment_bound,
                               max_internal_force=max_internal_force, max_internal_moment=max_internal_moment,
                               min_margin=min_margin)
    w = np.asarray(result.wrenches, dtype=float)
    forces = np.array([R[i] @ w[i, :3] for i in range(len(grasps))])
    moments = np.array([R[i] @ w[i, 3:] for i in range(len(grasps))])
    margins = np.array([float(np.min(m)) if result.feasible else -np.inf for m in result.joint_margins])
    return WrenchSplit(forces=forces, moments=moments, shares=(w[:, :3] @ up) / weight, margins=margins,
                       feasible=bool(result.feasible), max_scale=float(result.max_scale),
                       status=str(result.status), solve_time=float(result.solve_time))


# ----------------------------------------------------------------------------------- one tick
@dataclass(frozen=True)
class TickInputs:
    """Every arm's inputs of one tick (arm order fixed by the caller), in each arm's base frame.

    Attributes
    ----------
    capacities : (N,) array
        N, maximum force along the lifting direction.
    directions : (N, 3) array
        Unit lifting directions.
    tcp_rotations : (N, 3, 3) array
        base_R_tcp (each arm's view of the object's orientation, through its grasp).
    dt : float
        s since the previous split (for the share rate limit).
    jacobians, residual_min, residual_max : tuples of N arrays
        The residual wrench polytopes ``{w : residual_min <= J^T w <= residual_max}``, J (6, n)
        base axes, Nm: needed by the optimal strategy only.
    """

    capacities: np.ndarray
    directions: np.ndarray
    tcp_rotations: np.ndarray
    dt: float = 0.0
    jacobians: tuple = ()
    residual_min: tuple = ()
    residual_max: tuple = ()


@dataclass(frozen=True)
class SplitSettings:
    """What a split is computed with.

    Attributes
    ----------
    strategy : str
        One of :data:`STRATEGIES`.
    mass : float
        kg, nominal mass of the object.
    demand : float
        N, its weight M g.
    margin : float
        Safety margin of the fixed-share rules' feasibility, [0, 1).
    max_share_rate : float
        1/s, largest change of a share per second (0: none).
    constant_shares : (N,) array or None
    grasps : tuple of N Grasp, or None
        For the fixed-share rules' balancing hand moments (None: pure forces).
    object_grasps : tuple of N Grasp, or None
        For the optimal strategy (required by it).
    grasp_set : GraspWrenchSet, or None
        What every hand's grasp transmits (:func:`capacity_core.grasp_wrench_set`, TCP frame): a constraint of
        the optimal LP, part of every split's feasibility (None: any wrench).
    bounds : dict
        :func:`optimal_split` keyword -> extra gripper bound (None: unbounded).
    grasp_margin : float
        Fraction of the grasp wrench set kept free, [0, 1): every hand's wrench must stay within
        ``(1 - grasp_margin)`` of the set (the arm controllers' feedback adds to the commanded wrench, and an LP
        would otherwise put it on the set's boundary).
    torque_reserve : float
        Nm kept free on every joint for what the arm's own torque loop adds to the commanded wrench's torques
        (its impedance and levelling feedback, the motion between two splits): the residual wrench polytopes
        are shrunk by it on both sides, so a positive published margin leaves at least this much (0: none).
    """

    strategy: str
    mass: float
    demand: float
    margin: float = 0.0
    max_share_rate: float = 0.0
    constant_shares: Optional[np.ndarray] = None
    grasps: Optional[tuple] = None
    object_grasps: Optional[tuple] = None
    grasp_set: Optional[object] = None
    bounds: dict = field(default_factory=dict)
    grasp_margin: float = 0.0
    torque_reserve: float = 0.0


@dataclass(frozen=True)
class TickSplit:
    """The split of one tick: what every hand applies on the object (arm base frames).

    Attributes
    ----------
    shares : (N,) array
        lambda_i, each arm's part of the weight.
    setpoints : (N,) array
        N, each hand's force along its lifting direction.
    capacities : (N,) array
        N, each arm's capacity along its lifting direction as the split used it: with the arms' residual
        wrench polytopes and balancing moments, the largest force the arm can add to the moment it is
        commanded (so ``capacity - setpoint`` is a true margin); else the capacity nodes' own.
    forces, moments : (N, 3) arrays
        N / Nm (moments about the TCPs).
    feasible : bool
    moment_residual : float
        Nm, norm of the object's moment imbalance (NaN: pure forces, not computed).
    carriable_mass : float
        kg, the largest mass this kind of split could carry here.
    margins : tuple
        optimal: the smallest normalised torque margin per arm.
    grasp_ratios : tuple
        Per hand, the commanded wrench against the grasp wrench set (its gauge: <= 1 held, > 1 beyond what the
        grasp transmits); empty without a grasp set.
    solve_time : float
        s, optimal: the LPs of this tick.
    source : str
        :data:`PRIMARY`: the strategy's own split (a rule's, or the optimal LP's when feasible); else
        the optimal strategy's fallback (:data:`OPTIMAL_FALLBACKS`).
    reason : str
        Why it is infeasible ('' when feasible).
    """

    shares: np.ndarray
    setpoints: np.ndarray
    capacities: np.ndarray
    forces: np.ndarray
    moments: np.ndarray
    feasible: bool
    moment_residual: float
    carriable_mass: float
    margins: tuple = ()
    grasp_ratios: tuple = ()
    solve_time: float = 0.0
    source: str = PRIMARY
    reason: str = ''


def _balancing(forces, tick, grasps):
    """Balancing hand moments (N, 3) and the moment residual (Nm) of the hand forces (NaN without grasps)."""
    from .grasp import balancing_moments, moment_balance_residual

    if grasps is None:
        return np.zeros_like(forces), float('nan')
    moments = balancing_moments(forces, tick.tcp_rotations, grasps)
    return moments, float(np.linalg.norm(moment_balance_residual(forces, moments, tick.tcp_rotations, grasps)))


def grasp_ratios(forces, moments, tcp_rotations, grasp_set):
    """Per hand, the gauge of its wrench (base frames, moment about the TCP) in ``grasp_set`` (TCP frame);
    ``()`` without a set."""
    if grasp_set is None:
        return ()
    R = np.asarray(tcp_rotations, dtype=float)
    w = np.hstack([np.einsum('kji,kj->ki', R, np.asarray(forces, dtype=float)),
                   np.einsum('kji,kj->ki', R, np.asarray(moments, dtype=float))])    # base_R_tcp^T, per hand
    return tuple(float(v) for v in grasp_set.ratio(w))


@dataclass(frozen=True)
class _ArmRows:
    """Every arm's joint rows along its lifting direction with the balancing moments of the shares ``s``:
    ``lo[i] <= a[i] f + P[i] @ s <= hi[i]`` (arm ``i``: n rows; ``P[i]`` (n, N): joint torques per unit share
    of every arm). The arrays of :mod:`capacity_core.sharing_law` (C-contiguous float64)."""

    a: np.ndarray    # (N, n)
    P: np.ndarray    # (N, n, N)
    lo: np.ndarray   # (N, n)
    hi: np.ndarray   # (N, n)

    def lists(self):
        """(a, P, lo, hi) as nested lists of floats: what the law runs on in Python (cached)."""
        cached = self.__dict__.get('_lists')
        if cached is None:
            cached = (self.a.tolist(), self.P.tolist(), self.lo.tolist(), self.hi.tolist())
            object.__setattr__(self, '_lists', cached)
        return cached


def _arm_rows(tick, grasps, demand):
    """Every arm's rows (:class:`_ArmRows`; the moments are linear in the forces, so in the shares)."""
    from .grasp import balancing_moments

    n_arms = len(grasps)
    unit = np.zeros((n_arms, n_arms, 3))          # [i, k]: hand i's moment per unit share of arm k
    for k in range(n_arms):
        forces = np.zeros((n_arms, 3))
        forces[k] = demand * tick.directions[k]
        unit[:, k] = balancing_moments(forces, tick.tcp_rotations, grasps)
    J = [np.asarray(tick.jacobians[i], dtype=float) for i in range(n_arms)]
    return _ArmRows(a=np.ascontiguousarray([J[i][:3].T @ tick.directions[i] for i in range(n_arms)]),
                    P=np.ascontiguousarray([J[i][3:].T @ unit[i].T for i in range(n_arms)]),
                    lo=np.ascontiguousarray(tick.residual_min, dtype=float),
                    hi=np.ascontiguousarray(tick.residual_max, dtype=float))


def _capacities(rows, shares):
    """N, per arm: its capacity at the moments of ``shares`` (-inf: that moment alone breaks a limit)."""
    from .sharing_law import arm_capacity

    s = [float(v) for v in shares]
    a, P, lo, hi = rows.lists()
    return np.array([arm_capacity(a, P, lo, hi, i, s) for i in range(len(a))])


def moment_aware_shares(rows, tol=1e-14, max_iter=200):
    """The paper's shares ``lambda_i = c_i / sum c_j`` with each capacity ``c_i`` taken at the balancing moment
    the shares themselves command — a fixed point. Two arms: bisection on ``lambda_1`` (``lambda - c_1 / sum c``
    is <= 0 at 0 and >= 0 at 1, so a root exists and bisection finds it to ``tol``); more arms: damped iteration.
    The shares returned are ``max(c, 0) / sum max(c, 0)`` of the capacities returned (exactly the paper's law for
    them); with more than two arms an iteration that does not converge (strong couplings cycle) returns its last
    shares with the capacities at them (true margins, not the law's shares). The one implementation is
    :func:`capacity_core.sharing_law.moment_aware_shares`, run as Python here (no numba import in the node) and
    compiled by the capacity maps. Returns (shares, capacities at the commanded moments, fixed-point residual:
    0.0 when converged)."""
    from .sharing_law import moment_aware_shares as kernel

    n = rows.a.shape[0]
    shares, capacities = [0.0] * n, [0.0] * n
    residual = kernel(*rows.lists(), float(tol), int(max_iter), shares, capacities)
    return np.array(shares), np.array(capacities), float(residual)


def _wrench_scale(rows_J, lo, hi, forces, moments, tcp_rotations, grasp_set, grasp_margin=0.0):
    """Largest sigma >= 0 with every arm's ``lo <= sigma J^T w <= hi`` and ``sigma w`` within ``1 - grasp_margin``
    of the grasp set."""
    best = math.inf
    for J, lo_i, hi_i, f, m in zip(rows_J, lo, hi, forces, moments):
        t = np.asarray(J, dtype=float).T @ np.concatenate([f, m])
        if np.any(lo_i > 0.0) or np.any(hi_i < 0.0):
            return 0.0
        pos, neg = t > 1e-12, t < -1e-12
        if pos.any():
            best = min(best, float(np.min(hi_i[pos] / t[pos])))
        if neg.any():
            best = min(best, float(np.min(lo_i[neg] / t[neg])))
    if grasp_set is not None:
        ratio = max(grasp_ratios(forces, moments, tcp_rotations, grasp_set))
        if ratio > 0.0:
            best = min(best, (1.0 - grasp_margin) / ratio)
    return best


def _rule_split(rule, tick, settings, previous, infeasible=''):
    """A fixed-share split by ``rule`` (rate-limited from ``previous``) with its balancing moments;
    ``infeasible``: the reason to mark it infeasible whatever the rule says (the optimal's last resort).

    With the arms' residual wrench polytopes (``tick.jacobians``) and grasps, the capacities are those at the
    moments the split commands (:func:`moment_aware_shares` for the adaptive rule), and the split is feasible only
    if every arm's commanded wrench is within its torque limits and every hand's within the grasp set."""
    rows = (_arm_rows(tick, settings.grasps, settings.demand)
            if settings.grasps is not None and len(tick.jacobians) == len(settings.grasps) else None)
    capacities = np.asarray(tick.capacities, dtype=float)
    if rows is None:
        split = split_load(capacities, settings.demand, rule, settings.constant_shares, settings.margin)
    elif rule == ADAPTIVE:
        shares, capacities, _ = moment_aware_shares(rows)
        split = evaluate_shares(shares, np.where(np.isfinite(capacities), capacities, 0.0), settings.demand,
                                settings.margin)
    else:
        shares = SHARE_RULES[rule](np.maximum(capacities, 0.0), settings.constant_shares)
        capacities = _capacities(rows, shares)
        split = evaluate_shares(shares, np.where(np.isfinite(capacities), capacities, 0.0), settings.demand,
                                settings.margin)
    shares = split.shares
    if previous is not None and settings.max_share_rate > 0.0:
        shares = limit_share_rate(previous.shares, split.shares, settings.max_share_rate, tick.dt)
        if rows is not None:
            capacities = _capacities(rows, shares)
        split = evaluate_shares(shares, np.where(np.isfinite(capacities), capacities, 0.0), settings.demand,
                                settings.margin)
    forces = split.setpoints[:, None] * tick.directions
    moments, residual = _balancing(forces, tick, settings.grasps)
    ratios = grasp_ratios(forces, moments, tick.tcp_rotations, settings.grasp_set)
    feasible, reason = split.feasible, ''
    if not feasible:
        reason = (f'infeasible: demand {settings.demand:.1f} N, capacities '
                  f'{np.round(capacities, 1).tolist()} N')
    elif ratios and max(ratios) > 1.0 - settings.grasp_margin:
        feasible, reason = False, (f'infeasible: grasp wrench ratios {np.round(ratios, 3).tolist()} > '
                                   f'{1.0 - settings.grasp_margin:g}')
    if rows is not None:
        scale = _wrench_scale(tick.jacobians, tick.residual_min, tick.residual_max, forces, moments,
                              tick.tcp_rotations, settings.grasp_set, settings.grasp_margin)
        carriable = settings.mass * scale
        if feasible and scale < 1.0 - 1e-9:     # a joint's lower limit, which the capacities do not bound
            feasible, reason = False, 'infeasible: a commanded wrench breaks a joint torque limit'
    else:
        carriable = carriable_mass(capacities, split.setpoints, settings.mass)
        if ratios and max(ratios) > 0.0:
            carriable = min(carriable, settings.mass * (1.0 - settings.grasp_margin) / max(ratios))
    return TickSplit(shares=shares, setpoints=split.setpoints, capacities=capacities,
                     forces=forces, moments=moments, feasible=feasible and not infeasible,
                     moment_residual=residual, carriable_mass=float(carriable), grasp_ratios=ratios,
                     source=LAMBDA if infeasible else PRIMARY, reason=infeasible or reason)


def _adaptive_split(tick, settings, previous):
    return _rule_split(ADAPTIVE, tick, settings, previous)


def _constant_split(tick, settings, previous):
    return _rule_split(CONSTANT, tick, settings, previous)


def _from_wrenches(split, tick, settings, feasible, carriable, source, reason, solve_time):
    from .grasp import moment_balance_residual

    residual = moment_balance_residual(split.forces, split.moments, tick.tcp_rotations, settings.object_grasps)
    return TickSplit(shares=split.shares, setpoints=np.sum(split.forces * tick.directions, axis=1),
                     capacities=np.asarray(tick.capacities, dtype=float), forces=split.forces,
                     moments=split.moments, feasible=feasible, moment_residual=float(np.linalg.norm(residual)),
                     carriable_mass=carriable, margins=tuple(split.margins),
                     grasp_ratios=grasp_ratios(split.forces, split.moments, tick.tcp_rotations, settings.grasp_set),
                     solve_time=solve_time, source=source, reason=reason)


def _optimal_split(tick, settings, previous):
    """The LP's distribution that maximises the smallest torque and grasp margin, else the fallback chain
    (:data:`OPTIMAL_FALLBACKS`): hold the last feasible split, the least-violating distribution, the
    lambda split, each marked infeasible."""
    if settings.object_grasps is None:
        raise ValueError("strategy 'optimal' needs the object's grasps (settings.object_grasps)")
    args = (tick.jacobians, tick.residual_min, tick.residual_max, tick.tcp_rotations, tick.directions,
            settings.object_grasps, settings.demand)
    lp = optimal_split(*args, grasp_set=settings.grasp_set, grasp_margin=settings.grasp_margin, **settings.bounds)
    if lp.feasible:
        return _from_wrenches(lp, tick, settings, True, lp.max_scale * settings.mass, PRIMARY, '', lp.solve_time)
    carriable = lp.max_scale * settings.mass if math.isfinite(lp.max_scale) else 0.0
    why = f'optimal: no feasible distribution ({lp.status})'
    if previous is not None and previous.feasible:
        return replace(previous, feasible=False, carriable_mass=carriable, solve_time=lp.solve_time, source=HELD,
                       reason=f'{why}; holding the last feasible one')
    least = optimal_split(*args, grasp_set=settings.grasp_set, grasp_margin=settings.grasp_margin, **settings.bounds,
                          min_margin=-math.inf)
    solve_time = lp.solve_time + least.solve_time
    if least.feasible:          # only the gripper bounds or a solver error can make this fail
        return _from_wrenches(least, tick, settings, False, carriable, LEAST_VIOLATING,
                              f'{why}; sending the least-violating one (margin {min(least.margins):.3f})', solve_time)
    lam = _rule_split(ADAPTIVE, tick, settings, previous,
                      infeasible=f'{why}; no least-violating one either ({least.status}): sending the lambda split')
    # the optimal rule's ceiling, as for every other fallback: not the lambda split's own
    return replace(lam, solve_time=solve_time, carriable_mass=carriable)


#: name -> ``(TickInputs, SplitSettings, previous TickSplit or None) -> TickSplit``: one per strategy.
STRATEGY_SPLITS = {ADAPTIVE: _adaptive_split, CONSTANT: _constant_split, OPTIMAL: _optimal_split}
#: The strategies that need each arm's residual wrench polytope and the object's grasps.
NEEDS_WRENCH_POLYTOPES = frozenset({OPTIMAL})


def split_tick(tick, settings, previous=None):
    """The split of one tick by ``settings.strategy`` (:data:`STRATEGY_SPLITS`).

    Parameters
    ----------
    tick : TickInputs
    settings : SplitSettings
    previous : TickSplit, optional
        The split the arms hold: the start of the share rate limit, and the optimal strategy's first
        fallback when it is feasible. A split whose ``source`` is :data:`HELD` repeats it: keep
        ``previous`` then (the last feasible one stays the one to hold).

    Returns
    -------
    TickSplit
        Never NaN in the wrenches; ``feasible`` False with a ``reason`` when the demand does not fit.
    """
    split: Callable = STRATEGY_SPLITS.get(settings.strategy)
    if split is None:
        raise ValueError(f'strategy must be one of {STRATEGIES}, got {settings.strategy!r}')
    if settings.torque_reserve > 0.0 and tick.jacobians:
        r = float(settings.torque_reserve)
        tick = replace(tick, residual_min=tuple(np.asarray(lo, dtype=float) + r for lo in tick.residual_min),
                       residual_max=tuple(np.asarray(hi, dtype=float) - r for hi in tick.residual_max))
    return split(tick, settings, previous)

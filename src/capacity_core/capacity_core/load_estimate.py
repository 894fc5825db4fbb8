"""The carried load weighed by the arms: hand wrenches from joint torque sensors, the mass and its centre.

Conventions as in the package docstring: ``w = (f, m)`` is the wrench the hand applies **on** the object
(moment about the TCP), ``J`` the 6 x n tip Jacobian in the base axes, and statically
``J^T w = tau_J - g(q)`` with ``tau_J`` the link-side joint torques a Panda measures (its joint-state effort).

:func:`measured_hand_wrench` solves that in least squares for one arm and propagates the sensors'
uncertainty (independent, ``sensor_std`` Nm per joint: ``cov = sensor_std^2 (J J^T)^-1``).
:func:`estimate_load` weighs the object from every arm's wrench over a few samples: the hands together
hold its weight, ``|sum_i f_i| = m g``; with the grasps (the object description) each wrench is turned into
the object frame through the arm's TCP orientation (``base_R_obj = base_R_tcp obj_R_tcp^T``), so the arms'
base frames may be oriented any way, and the moments about the described centre of mass give the true
centre's offset across the weight, ``c x F = sum_i (r_i x f_i + m_i)``. Statics only: valid while the
object is still (the braked start of a run). Whatever else holds the object (a person's hand) is not seen:
the estimate is the load the arms carry.
"""

from __future__ import annotations

import dataclasses
from typing import Optional, Sequence

import numpy as np

__all__ = ['measured_hand_wrench', 'LoadSample', 'LoadEstimate', 'estimate_load', 'LoadWeighing', 'CarriedLoadCheck']


def measured_hand_wrench(J: np.ndarray, tau_measured: np.ndarray, tau_gravity: np.ndarray,
                         sensor_std: float) -> tuple:
    """``(w, cov)``: the static hand wrench (6,) and its covariance (6, 6) from one arm's joint torques.

    Parameters
    ----------
    J : (6, n) tip Jacobian, base axes, linear rows first
    tau_measured : (n,) Nm, the link-side joint torques (tau_J)
    tau_gravity : (n,) Nm, g(q) of the arm's own links at the same state
    sensor_std : Nm, one standard deviation of each joint's torque measurement
    """
    J = np.asarray(J, dtype=float)
    r = np.asarray(tau_measured, dtype=float) - np.asarray(tau_gravity, dtype=float)
    if J.ndim != 2 or J.shape[0] != 6 or r.shape != (J.shape[1],):
        raise ValueError(f'measured_hand_wrench: J must be 6 x n and the torques n, got {J.shape} and {r.shape}')
    normal = J @ J.T
    w = np.linalg.solve(normal, J @ r)
    cov = sensor_std ** 2 * np.linalg.inv(normal)
    return w, 0.5 * (cov + cov.T)


@dataclasses.dataclass(frozen=True)
class LoadSample:
    """Every arm's measured hand wrench at one instant (base axes; see :func:`measured_hand_wrench`)."""

    wrenches: np.ndarray          # (k, 6) force N, moment Nm about the TCP
    covariances: np.ndarray       # (k, 6, 6)
    tcp_rotations: np.ndarray     # (k, 3, 3) base_R_tcp


@dataclasses.dataclass(frozen=True)
class LoadEstimate:
    """The load the arms carry (SI units; see :func:`estimate_load`)."""

    mass: float                   # kg
    mass_std: float               # kg, one standard deviation
    com_offset: np.ndarray        # (3,) m, object frame, across the weight (zero without grasps)
    com_offset_std: float         # m
    samples: int
    scatter: float                # kg, standard deviation of the samples' masses (0 for a still object)
    weight_direction: np.ndarray  # (3,) unit, object frame (base axes without grasps): where the weight pulls


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _one(sample: LoadSample, gravity: float, grasps):
    """(mass, var_mass, com (3,), var_com, weight direction) of one sample."""
    F, M = np.zeros(3), np.zeros(3)
    cov_F, cov_M = np.zeros((3, 3)), np.zeros((3, 3))
    for i, (w, C, R_tcp) in enumerate(zip(sample.wrenches, sample.covariances, sample.tcp_rotations)):
        if grasps is None:
            R, r = np.eye(3), np.zeros(3)             # base axes taken as common
        else:
            R = (np.asarray(R_tcp, dtype=float) @ np.asarray(grasps[i].rotation, dtype=float).T).T   # obj_R_base
            r = np.asarray(grasps[i].position, dtype=float)
        A_f = np.hstack([R, np.zeros((3, 3))])           # object-frame force from the base-axes wrench
        A_m = np.hstack([_skew(r) @ R, R])              # its moment about the described centre of mass
        F += A_f @ w
        M += A_m @ w
        cov_F += A_f @ C @ A_f.T
        cov_M += A_m @ C @ A_m.T
    norm = float(np.linalg.norm(F))
    if not norm > 0.0:
        raise ValueError('estimate_load: the hands measure no force (nothing carried?)')
    u = F / norm
    mass, var_mass = norm / gravity, float(u @ cov_F @ u) / gravity ** 2
    if grasps is None:
        return mass, var_mass, np.zeros(3), 0.0, u
    com = np.cross(F, M) / norm ** 2
    # first order: |c| ~ |M_perp| / |F|; its variance from the moments' and the force's
    var_com = (float(np.trace(cov_M)) + float(np.linalg.norm(com)) ** 2 * float(u @ cov_F @ u)) / norm ** 2
    return mass, var_mass, com, var_com, -u


def estimate_load(samples: Sequence[LoadSample], gravity: float, grasps: Optional[Sequence] = None) -> LoadEstimate:
    """The mass and centre-of-mass offset the hands hold, averaged over ``samples`` (at least one).

    ``grasps``: per arm (the samples' order) the :class:`capacity_core.grasp.Grasp` of the object description;
    ``None``: the forces are summed in the base axes as given (every arm's base oriented alike) and the
    centre of mass is not estimated. The standard deviations combine the sensors' (systematic: not reduced
    by averaging) with the samples' scatter over their mean.
    """
    if not samples:
        raise ValueError('estimate_load: no samples')
    if not gravity > 0.0:
        raise ValueError(f'estimate_load: gravity must be > 0, got {gravity}')
    rows = [_one(s, gravity, grasps) for s in samples]
    masses = np.array([r[0] for r in rows])
    coms = np.array([r[2] for r in rows])
    n = len(rows)
    scatter_mass = masses.var() / n if n > 1 else 0.0
    scatter_com = float(coms.var(axis=0).sum()) / n if n > 1 else 0.0
    direction = np.mean([r[4] for r in rows], axis=0)
    return LoadEstimate(mass=float(masses.mean()),
                        mass_std=float(np.sqrt(np.mean([r[1] for r in rows]) + scatter_mass)),
                        com_offset=coms.mean(axis=0), com_offset_std=float(np.sqrt(np.mean([r[3] for r in rows])
                                                                                     + scatter_com)),
                        samples=n, scatter=float(masses.std()), weight_direction=direction / np.linalg.norm(direction))


class LoadWeighing:
    """Weighs the object over a sliding window of ``duration`` s of sample stamps.

    ``add(stamp_ns, sample)`` returns the :class:`LoadEstimate` of the window once its samples span
    ``duration``, the object is still (the samples' masses scatter by at most ``max_scatter`` kg, one
    standard deviation: they do while the brakes settle) and the estimate is certain enough
    (``mass_std <= max_std``), else None; a window that is not slides on (its oldest sample dropped).
    A stamp not after the previous one starts
    over (a restarted clock). After completion it keeps returning the estimate. :attr:`last` is the latest
    window's estimate (accepted or not), for diagnostics.
    """

    def __init__(self, duration: float, gravity: float, grasps: Optional[Sequence] = None,
                 max_std: float = float('inf'), max_scatter: float = float('inf')):
        if not duration >= 0.0:
            raise ValueError(f'LoadWeighing: duration must be >= 0 s, got {duration}')
        self.duration_ns = int(round(duration * 1e9))
        self.gravity = gravity
        self.grasps = grasps
        self.max_std = max_std
        self.max_scatter = max_scatter
        self.stamps, self.samples = [], []
        self.last: Optional[LoadEstimate] = None
        self.estimate: Optional[LoadEstimate] = None

    @property
    def span(self) -> float:
        """s between the window's first and last sample."""
        return (self.stamps[-1] - self.stamps[0]) * 1e-9 if self.stamps else 0.0

    def add(self, stamp_ns: int, sample: LoadSample) -> Optional[LoadEstimate]:
        if self.estimate is not None:
            return self.estimate
        if self.stamps and stamp_ns <= self.stamps[-1]:
            self.stamps, self.samples = [], []
        self.stamps.append(stamp_ns)
        self.samples.append(sample)
        while len(self.stamps) > 1 and self.stamps[-1] - self.stamps[1] >= self.duration_ns:
            del self.stamps[0], self.samples[0]        # the window: the newest samples spanning duration
        if self.stamps[-1] - self.stamps[0] < self.duration_ns:
            return None
        self.last = estimate_load(self.samples, self.gravity, self.grasps)
        if self.last.mass_std <= self.max_std and self.last.scatter <= self.max_scatter:
            self.estimate = self.last
        return self.estimate


class CarriedLoadCheck:
    """Whether the split is made for the load the arms carry, on-line: the mass every ``every``-th sample holds
    (:func:`estimate_load` of that sample), and the mean of the last ``window`` of them against the mass the split
    is made for. A split told too little publishes capacity margins that are not the arms' (their feedback carries
    the rest); :meth:`add` returns the warning while the mean is more than ``tolerance`` (a fraction) and more than
    ``floor`` kg off, else None (the floor: the torque sensing's own error, which a light load would otherwise make
    a large fraction: 0.59-0.64 kg sensed for 0.5 kg held by the 140 N gripper).
    The mean spans ``window * every`` samples (default 80: 2 s at 40 Hz), so a person's push or an acceleration for
    a moment does not trip it."""

    def __init__(self, gravity: float, grasps: Optional[Sequence] = None, tolerance: float = 0.1,
                 window: int = 10, every: int = 8, floor: float = 0.0):
        if not tolerance > 0.0 or window < 1 or every < 1 or not floor >= 0.0:
            raise ValueError(f'CarriedLoadCheck: tolerance > 0, window and every >= 1, floor >= 0, got {tolerance}, '
                             f'{window}, {every}, {floor}')
        self.gravity, self.grasps, self.tolerance, self.floor = gravity, grasps, tolerance, float(floor)
        self.window, self.every = window, every
        self.masses: list = []
        self.carried: Optional[float] = None    # kg, the window's mean once full
        self.warning: Optional[str] = None
        self._count = 0

    def due(self) -> bool:
        """Whether the next :meth:`add` takes its sample (a caller builds one only then)."""
        return (self._count + 1) % self.every == 0

    def add(self, sample: Optional[LoadSample], told_mass: float) -> Optional[str]:
        """One tick: ``sample`` is used on every ``every``-th (None: none measured), the warning returned."""
        self._count += 1
        if self._count % self.every or sample is None:
            return self.warning
        try:
            self.masses.append(estimate_load([sample], self.gravity, self.grasps).mass)
        except ValueError:           # the hands measure no force: nothing to compare
            return self.warning
        del self.masses[:-self.window]
        if len(self.masses) < self.window:
            return None
        self.carried = float(np.mean(self.masses))
        off = (self.carried - told_mass) / told_mass
        within = abs(off) <= self.tolerance or abs(self.carried - told_mass) <= self.floor
        self.warning = None if within else (
            f'the arms carry {self.carried:.2f} kg (their torque sensors), the split is made for {told_mass:.2f} kg '
            f"({100 * off:+.0f} %): its capacity margins are not the arms' (weigh the object, mass_source: "
            'estimate, or set object_mass)')
        return self.warning

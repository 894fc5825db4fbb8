"""The controller's gains (``config/controller.yaml``, section ``controller:``) and their checks.

Every bad value is a ``ValueError`` naming its key (``controller.kp``, ``controller.follow.mass`` ...).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional, Sequence, Union

import numpy as np

__all__ = ['AUTO', 'ControllerGains', 'FollowGains', 'PUSH_ESTIMATES', 'gains_from_dict', 'load_gains']

N_JOINTS = 7
PUSH_ESTIMATES = ('torque_sensors', 'impedance')   # FollowGains.push_estimate
#: ``feedback_wrench_max: auto``: the box in the grasp's margin (:meth:`ControllerGains.for_grasp`)
AUTO = 'auto'


@dataclasses.dataclass(frozen=True)
class FollowGains:
    """Co-manipulation: the pair holds the object where it is and follows a push (SI units).

    A box impedance (``stiffness``, ``damping``; ``yaw_stiffness``, ``yaw_damping``) pulls the estimated object
    to a setpoint, and an admittance (virtual ``mass`` and ``admittance_damping`` per world axis x, y, z;
    ``yaw_inertia``, ``yaw_admittance_damping``) moves the setpoint with the estimated push: a steady push F
    moves the object at F / admittance_damping. ``push_estimate``: ``torque_sensors`` (the hands' wrenches on
    the object from the joint torque sensors ``tau_J`` and the model, less the links' own inertial torque with
    ``arm_inertia``, minus the wrench setpoints' sum, the object's modelled weight; plus its modelled ``m a``
    with ``box_inertia``; the accelerations low-passed with the time constant ``acceleration_filter``; less its
    bias, the mean of its first ``tare_time`` s, during which the setpoint holds) or ``impedance`` (what the box
    impedance resists; also the fallback of a cycle given no ``tau_J``). Off (``enabled: false``), position and
    yaw are the operator's alone.
    """

    enabled: bool = False
    stiffness: float = 4000.0                 # N/m
    damping: float = 300.0                    # N s/m
    yaw_stiffness: float = 200.0              # Nm/rad
    yaw_damping: float = 20.0                 # Nm s/rad
    mass: Sequence[float] = (15.0, 15.0, 15.0)                   # kg, virtual, per world axis (impedance: 6)
    admittance_damping: Sequence[float] = (110.0, 110.0, 110.0)  # N s/m (impedance estimate: 20, 20, 30)
    yaw_inertia: float = 0.3                  # kg m^2 (impedance estimate: 1)
    yaw_admittance_damping: float = 2.5       # Nm s/rad (impedance estimate: 10)
    handle: Sequence[float] = (0.10, 0.0, 0.0)   # m, object frame: where the person holds (their couple turns it)
    push_estimate: str = 'torque_sensors'     # PUSH_ESTIMATES
    box_inertia: bool = True                  # add the object's modelled m a to the sensed push
    arm_inertia: bool = True                  # subtract the arms' own link inertia (M qdd + C qd) from tau_J - g
    acceleration_filter: float = 0.02         # s, low pass of the accelerations (box_inertia, arm_inertia)
    tare_time: float = 0.5                    # s, the sensed push's first cycles: its bias (0: no tare)

    def validate(self) -> None:
        """``ValueError`` naming the first bad field."""
        if self.push_estimate not in PUSH_ESTIMATES:
            raise ValueError(f'controller.follow.push_estimate must be one of {list(PUSH_ESTIMATES)}, '
                             f'got {self.push_estimate!r}')
        for f in dataclasses.fields(self):
            if f.name in _FLAGS + ('push_estimate',):
                continue
            v = np.asarray(getattr(self, f.name), dtype=float).reshape(-1)
            if f.name == 'handle':
                if v.shape != (3,) or not np.all(np.isfinite(v)):
                    raise ValueError(f'controller.follow.handle must be 3 finite numbers (m), got {v.tolist()}')
                continue
            if f.name in ('mass', 'admittance_damping') and v.shape != (3,):
                raise ValueError(f'controller.follow.{f.name} must be 3 numbers (x, y, z), got {v.tolist()}')
            if not np.all(np.isfinite(v)) or np.any(v < 0.0):
                raise ValueError(f'controller.follow.{f.name} must be finite and >= 0, got {v.tolist()}')
        if np.any(np.asarray(self.mass) <= 0.0) or self.yaw_inertia <= 0.0:
            raise ValueError('controller.follow.mass and yaw_inertia must be > 0 (the admittance divides by them)')


_FLAGS = ('enabled', 'box_inertia', 'arm_inertia')     # FollowGains' true / false keys


@dataclasses.dataclass(frozen=True)
class ControllerGains:
    """Gains of the torque law of each arm (SI units)."""

    kp: float = 1000.0        # N/m, TCP position stiffness w.r.t. the grasp point
    dp: float = 30.0          # N s/m
    kr: float = 30.0          # Nm/rad, TCP orientation stiffness w.r.t. the grasp frame
    dr: float = 1.0           # Nm s/rad
    kn: Sequence[float] = (4.0, 4.0, 4.0, 4.0, 1.0, 1.0, 1.0)   # Nm/rad null-space posture
    dn: Sequence[float] = (2.0, 2.0, 2.0, 2.0, 0.3, 0.3, 0.3)   # Nm s/rad null-space damping
    null_torque_max: float = 3.0   # Nm, norm bound of the posture torque before projection
    damping_pinv: float = 1e-9     # Tikhonov term of J^+ (J J^T + d I)^-1
    k_level: float = 200.0    # Nm/rad, the pair keeps the object level (split between the arms)
    d_level: float = 20.0     # Nm s/rad
    # Nm per joint (one number: every joint), the most the feedback may add to the feed-forward g(q) + J^T w of
    # the wrench setpoint (and co-manipulation's follow wrench, when on): impedance, levelling and posture torques
    # together are clipped to it joint by joint. It is the controller's half of a contract with the load-sharing
    # law, whose torque_reserve leaves at least this much free on every joint: a split published with a positive
    # margin then cannot drive a joint past its limit through the feedback (inf: unbounded, no such promise). The
    # follow wrench (the pair moving the box where a person pushes it) is commanded motion, outside the reserve.
    feedback_torque_max: Sequence[float] = (math.inf,) * N_JOINTS
    # N, N, N, Nm, Nm, Nm in the TCP's axes: the most the impedance and levelling feedback may add to the wrench
    # setpoint at the hand, per axis (applied before J^T; the posture torque is in the null space and adds no hand
    # wrench). The laws keep every commanded hand wrench within (1 - margin) of the grasp wrench set; bounded so, the
    # feedback fits in the rest (the arms' joint friction, which the box drags through the grasp, still comes on
    # top: measured in README, "Grasps"). AUTO ('auto'): that box for the grasp held (for_grasp(); a controller
    # built from unresolved gains refuses them); inf (config/controller.yaml's): unbounded.
    feedback_wrench_max: Union[str, Sequence[float]] = (math.inf,) * 6
    follow: FollowGains = FollowGains()   # co-manipulation: hold the object, follow a push

    def for_grasp(self, grasp) -> 'ControllerGains':
        """These gains for the grasp held (a ``capacity_core.GraspSpec``): ``feedback_wrench_max`` :data:`AUTO`
        becomes the box that fills the grasp's margin of its wrench set
        (``capacity_core.GraspWrenchSet.feedback_box``); any other value is kept. ``ValueError`` for a margin of 0
        (no wrench left to the feedback: the impedance could not hold the object)."""
        if not self.wrench_bound_is_auto:
            return self
        import capacity_core

        if not grasp.margin > 0.0:
            raise ValueError(f'controller.feedback_wrench_max: auto needs a grasp margin > 0 (the part of the '
                             f'{grasp.type} grasp wrench set left to the feedback), got {grasp.margin:g}')
        box = capacity_core.grasp_wrench_set(grasp).feedback_box(grasp.margin)
        return dataclasses.replace(self, feedback_wrench_max=tuple(float(v) for v in box))

    @property
    def wrench_bound_is_auto(self) -> bool:
        """True while ``feedback_wrench_max`` is :data:`AUTO` (not yet resolved by :meth:`for_grasp`)."""
        return isinstance(self.feedback_wrench_max, str)

    @property
    def feedback_budget(self) -> np.ndarray:
        """(7,) Nm: :attr:`feedback_torque_max` per joint."""
        return np.broadcast_to(np.asarray(self.feedback_torque_max, dtype=float).reshape(-1), (N_JOINTS,)).copy()

    def validate(self) -> None:
        """``ValueError`` naming the first bad field (the follow gains included)."""
        for f in dataclasses.fields(self):
            if f.name == 'follow':
                continue
            if f.name == 'feedback_wrench_max' and self.wrench_bound_is_auto:
                v = None
            else:
                v = np.asarray(getattr(self, f.name), dtype=float).reshape(-1)
            if f.name in ('kn', 'dn') and v.shape != (N_JOINTS,):
                raise ValueError(f'controller.{f.name} must be {N_JOINTS} numbers (one per joint), got {v.tolist()}')
            if f.name == 'feedback_wrench_max':
                if self.wrench_bound_is_auto:
                    if self.feedback_wrench_max != AUTO:
                        raise ValueError(f'controller.feedback_wrench_max must be {AUTO!r} or 6 numbers, got '
                                         f'{self.feedback_wrench_max!r}')
                    continue
                if v.shape != (6,) or np.any(np.isnan(v)) or np.any(v <= 0.0):
                    raise ValueError('controller.feedback_wrench_max must be 6 numbers (N, N, N, Nm, Nm, Nm, TCP '
                                     f'axes), each > 0 (inf: unbounded), got {v.tolist()}')
                continue
            if f.name == 'feedback_torque_max':
                if v.shape not in ((1,), (N_JOINTS,)) or np.any(np.isnan(v)) or np.any(v <= 0.0):
                    raise ValueError(f'controller.feedback_torque_max must be one number or {N_JOINTS} (Nm per '
                                     f'joint), each > 0 (inf: unbounded), got {v.tolist()}')
                continue
            if not np.all(np.isfinite(v)) or np.any(v < 0.0):
                raise ValueError(f'controller.{f.name} must be finite and >= 0, got {v.tolist()}')
        self.follow.validate()


def _numbers(raw: dict, where: str, names) -> dict:
    unknown = set(raw) - set(names)
    if unknown:
        raise ValueError(f'{where}: unknown key(s) {sorted(unknown)}; known: {sorted(names)}')
    out = {}
    for k, v in raw.items():
        try:
            out[k] = tuple(float(x) for x in v) if isinstance(v, (list, tuple)) else float(v)
        except (TypeError, ValueError):
            raise ValueError(f'{where}.{k} must be a number or a list of numbers, got {v!r}') from None
    return out


def gains_from_dict(raw: Optional[dict], where: str = 'controller') -> ControllerGains:
    """:class:`ControllerGains` from the mapping of the ``controller:`` section (missing keys: the defaults);
    ``ValueError`` naming the key of a bad or unknown value."""
    if raw is not None and not isinstance(raw, dict):
        raise ValueError(f'{where}: expected a mapping, got {raw!r}')
    raw = dict(raw or {})
    follow = raw.pop('follow', None)
    if follow is not None and not isinstance(follow, dict):
        raise ValueError(f'{where}.follow: expected a mapping, got {follow!r}')
    follow = dict(follow or {})
    flags = {}
    for key in _FLAGS:
        if key in follow or key == 'enabled':
            flags[key] = follow.pop(key, False)
            if not isinstance(flags[key], bool):
                raise ValueError(f'{where}.follow.{key} must be true or false, got {flags[key]!r}')
    if 'push_estimate' in follow:
        flags['push_estimate'] = follow.pop('push_estimate')
        if flags['push_estimate'] not in PUSH_ESTIMATES:
            raise ValueError(f'{where}.follow.push_estimate must be one of {list(PUSH_ESTIMATES)}, '
                             f'got {flags["push_estimate"]!r}')
    names = [f.name for f in dataclasses.fields(FollowGains) if f.name not in _FLAGS + ('push_estimate',)]
    fgains = FollowGains(**flags, **_numbers(follow, f'{where}.follow', names))
    names = [f.name for f in dataclasses.fields(ControllerGains) if f.name != 'follow']
    auto = {}
    if raw.get('feedback_wrench_max') == AUTO:
        auto['feedback_wrench_max'] = raw.pop('feedback_wrench_max')
    gains = ControllerGains(follow=fgains, **_numbers(raw, where, names), **auto)
    gains.validate()
    return gains


def load_gains(path: str) -> ControllerGains:
    """The gains of a controller file (``config/controller.yaml``: a top-level ``controller:`` mapping);
    ``ValueError`` naming the file and the key of a bad value."""
    import yaml

    with open(path, 'r', encoding='utf-8') as f:
        raw = yaml.safe_load(f)
    if not isinstance(raw, dict) or set(raw) - {'controller'}:
        raise ValueError(f'{path}: expected one top-level key controller:, got '
                         f'{sorted(raw) if isinstance(raw, dict) else raw!r}')
    try:
        return gains_from_dict(raw.get('controller'))
    except ValueError as err:
        raise ValueError(f'{path}: {err}') from None

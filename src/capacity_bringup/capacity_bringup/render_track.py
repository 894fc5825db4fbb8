"""What the video of one run shows, read from its bag: signals of sim time (:class:`RunTrack`).

Every frame's state comes from the bag alone: ``/<arm>/joint_states`` positions of every arm and
``/object/pose`` (and the operator's ``/object/target_pose``), linearly interpolated to the frame
time (held before the first and after the last sample; quaternions normalised, kept in one
hemisphere); ``/<arm>/capacity`` max_force, ``/<arm>/force_setpoint`` force.z and ``/load_share``
shares[0] are held (the last value at or before the frame time); ``/<arm>/reflex`` events are
listed with their times. Time base: the message header stamps; :func:`frame_times` gives the
frames of a span.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

# render_gl before dual_arm_sim.model (which imports mujoco): mujoco imported without a GL backend
from . import render_gl  # noqa: F401
from dual_arm_sim.model import JOINT_NAMES
from node_runtime.stamps import header_s

__all__ = ['RenderError', 'OBJECT_TOPIC', 'TARGET_TOPIC', 'SHARE_TOPIC', 'Signal', 'RunTrack',
           'load_track', 'frame_times']

OBJECT_TOPIC, TARGET_TOPIC, SHARE_TOPIC = '/object/pose', '/object/target_pose', '/load_share'


class RenderError(Exception):
    """Bad input: the message is the one line the command prints (exit 2)."""


def _unit(q):
    """Quaternion ``q`` (wxyz) normalised; the identity for a zero ``q``."""
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q)
    return q / n if n > 0 else np.array([1.0, 0.0, 0.0, 0.0])


@dataclasses.dataclass
class Signal:
    """Samples ``values`` (k, d) at sorted times ``t`` (k,) in s."""

    t: np.ndarray
    values: np.ndarray

    def __len__(self):
        return len(self.t)

    def interp(self, t: float) -> np.ndarray:
        """Linear interpolation, held before the first and after the last sample."""
        i = int(np.searchsorted(self.t, t, side='right'))
        if i == 0:
            return self.values[0].copy()
        if i >= len(self.t):
            return self.values[-1].copy()
        t0, t1 = self.t[i - 1], self.t[i]
        w = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
        return (1.0 - w) * self.values[i - 1] + w * self.values[i]

    def hold(self, t: float):
        """The last sample at or before ``t`` (None before the first)."""
        i = int(np.searchsorted(self.t, t, side='right')) - 1
        return None if i < 0 else self.values[i]


def _signal(times, rows, width):
    t = np.asarray(times, dtype=float)
    v = np.asarray(rows, dtype=float).reshape(len(t), width)
    order = np.argsort(t, kind='stable')
    return Signal(t[order], v[order])


def _stamp(msg):
    return header_s(msg)


def _pose_signal(msgs):
    rows = []
    for m in msgs:
        p, o = m.pose.position, m.pose.orientation
        rows.append([p.x, p.y, p.z, o.w, o.x, o.y, o.z])
    sig = _signal([_stamp(m) for m in msgs], rows, 7)
    quats = sig.values[:, 3:]
    for i in range(1, len(quats)):          # one hemisphere, so interpolating never flips
        if np.dot(quats[i], quats[i - 1]) < 0:
            quats[i] *= -1.0
    return sig


@dataclasses.dataclass
class RunTrack:
    """What the video of one run shows, as signals of sim time (s)."""

    bag: str
    arms: List[str]
    strategy: str
    joints: Dict[str, Signal]              # arm -> (k, 7) positions, panda_joint1..7
    object_pose: Optional[Signal]          # (k, 7) position, quaternion wxyz
    target_pose: Optional[Signal]
    capacity: Dict[str, Signal]            # arm -> (k, 1) max_force, N
    setpoint: Dict[str, Signal]            # arm -> (k, 1) force.z, N
    share: Optional[Signal]                # (k, 1) lambda of arms[0]
    reflexes: List[dict]                   # time, arm, joint, reason
    t_start: float
    t_end: float
    force_scale: float                     # N, full scale of the capacity bars

    def state(self, t: float):
        """(q per arm, object pose or None, target pose or None) at sim time ``t``."""
        q = {a: s.interp(t) for a, s in self.joints.items()}
        obj = tgt = None
        if self.object_pose is not None and len(self.object_pose):
            v = self.object_pose.interp(t)
            obj = (v[:3], _unit(v[3:]))
        if self.target_pose is not None and len(self.target_pose):
            v = self.target_pose.interp(t)
            tgt = (v[:3], _unit(v[3:]))
        return q, obj, tgt


def load_track(bag_path, arms: Optional[Sequence[str]] = None) -> RunTrack:
    """Read the topics a video needs from a bag (raises :class:`RenderError` naming the problem)."""
    path = Path(bag_path)
    if not path.exists():
        raise RenderError(f'bag {path}: no such file or directory')
    if not path.is_dir() or not (path / 'metadata.yaml').is_file():
        raise RenderError(f'bag {path}: not a rosbag2 bag directory (no metadata.yaml)')
    try:
        from rosbags.rosbag2 import Reader
        with Reader(path) as reader:
            topics = {c.topic for c in reader.connections}
    except Exception as err:  # noqa: BLE001 - any reader failure is a bad bag
        raise RenderError(f'bag {path}: unreadable ({" ".join(str(err).split())})') from None
    if arms is None:
        arms = sorted(t.split('/')[1] for t in topics
                      if t.count('/') == 2 and t.endswith('/joint_states'))
    if not arms:
        raise RenderError(f'bag {path}: no /<arm>/joint_states topic')
    wanted = [OBJECT_TOPIC, TARGET_TOPIC, SHARE_TOPIC]
    for arm in arms:
        wanted += [f'/{arm}/{n}' for n in ('joint_states', 'capacity', 'force_setpoint', 'reflex')]
    from .bag import read_bag
    try:
        data = read_bag(path, topics=set(wanted) & topics)
    except Exception as err:  # noqa: BLE001
        raise RenderError(f'bag {path}: unreadable ({" ".join(str(err).split())})') from None
    shares = [m for _, m in data.get(SHARE_TOPIC, [])]
    if shares and set(shares[0].arms) == set(arms):
        arms = list(shares[0].arms)          # lambda is shares[0]: the load-sharing node's order
    joints, capacity, setpoint, reflexes = {}, {}, {}, []
    for arm in arms:
        msgs = [m for _, m in data.get(f'/{arm}/joint_states', []) if len(m.position)]
        if not msgs:
            raise RenderError(f'bag {path}: no /{arm}/joint_states messages')
        rows = []
        for m in msgs:
            index = {n: i for i, n in enumerate(m.name)}
            missing = [n for n in JOINT_NAMES if n not in index]
            if missing:
                raise RenderError(f'bag {path}: /{arm}/joint_states lacks joint {missing[0]}')
            rows.append([m.position[index[n]] for n in JOINT_NAMES])
        joints[arm] = _signal([_stamp(m) for m in msgs], rows, 7)
        caps = [m for _, m in data.get(f'/{arm}/capacity', [])]
        capacity[arm] = _signal([_stamp(m) for m in caps], [m.max_force for m in caps], 1)
        sps = [m for _, m in data.get(f'/{arm}/force_setpoint', [])]
        setpoint[arm] = _signal([_stamp(m) for m in sps], [m.wrench.force.z for m in sps], 1)
        for _, m in data.get(f'/{arm}/reflex', []):
            reflexes.append({'time': _stamp(m), 'arm': m.arm or arm, 'joint': m.joint,
                             'reason': m.reason or 'torque_limit'})
    reflexes.sort(key=lambda r: (r['time'], r['reason'] == 'supervisor'))
    poses = [m for _, m in data.get(OBJECT_TOPIC, [])]
    targets = [m for _, m in data.get(TARGET_TOPIC, [])]
    share = _signal([_stamp(m) for m in shares],
                    [m.shares[0] if len(m.shares) else math.nan for m in shares], 1) \
        if shares else None
    t_start = min(float(s.t[0]) for s in joints.values())
    t_end = max(float(s.t[-1]) for s in joints.values())
    peak = max([float(np.nanmax(np.abs(s.values))) for s in list(capacity.values()) +
                list(setpoint.values()) if len(s) and np.isfinite(s.values).any()] + [1.0])
    return RunTrack(bag=str(path), arms=list(arms),
                    strategy=shares[0].strategy if shares else '',
                    joints=joints, object_pose=_pose_signal(poses) if poses else None,
                    target_pose=_pose_signal(targets) if targets else None,
                    capacity=capacity, setpoint=setpoint, share=share, reflexes=reflexes,
                    t_start=t_start, t_end=t_end,
                    force_scale=50.0 * math.ceil(peak * 1.1 / 50.0))


def frame_times(t_start: float, t_end: float, fps: float) -> np.ndarray:
    """t_start + k / fps for every k with that time <= t_end (at least one frame)."""
    n = int(math.floor((t_end - t_start) * fps + 1e-6)) + 1
    return t_start + np.arange(max(n, 1)) / fps

"""Operator scenarios: timed object target poses, loaded from YAML (``config/scenarios/``).

File format::

    name: fig3_four_poses
    description: free text
    duration: 20.0                   # s of sim time
    poses:                           # object COM poses, world frame
      pose1: {position: [0.40, -0.25, 0.25], rpy: [0.0, 0.0, 0.0]}
      ...
    waypoints:                       # the operator's target over time
      - {t: 0.0, pose: pose1}        # consecutive waypoints with the same pose = hold
      - {t: 3.0, pose: pose1}
      - {t: 5.5, pose: pose2}        # different poses = minimum-jerk move between them
      ...

Between two waypoints the target moves along a minimum-jerk profile (position linear in the
profile, orientation slerped), so it starts and stops with zero velocity and acceleration.
"""

from __future__ import annotations

import dataclasses
from typing import Dict, List, Tuple

import mujoco
import numpy as np
import yaml

from .model import rpy_to_quat

__all__ = ['ScenarioError', 'Pose', 'Scenario', 'load_scenario', 'scenario_from_dict',
           'hold_and_move', 'write_scenario', 'min_jerk']


class ScenarioError(ValueError):
    """A scenario file is malformed (the message names the field)."""


@dataclasses.dataclass(frozen=True)
class Pose:
    """An object pose: position (m) and quaternion (w, x, y, z), world frame."""

    name: str
    position: np.ndarray
    quat: np.ndarray


def min_jerk(s: float) -> Tuple[float, float]:
    """Minimum-jerk profile and its derivative at normalised time ``s`` in [0, 1]."""
    s = min(1.0, max(0.0, s))
    return (s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s),
            30.0 * s * s * (1.0 - s) ** 2)


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A timed sequence of object target poses (the simulated operator's plan)."""

    name: str
    description: str
    duration: float
    poses: Dict[str, Pose]
    times: Tuple[float, ...]
    pose_names: Tuple[str, ...]

    def target(self, t: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Target at time ``t``: position, quaternion, linear velocity, angular velocity (world)."""
        times = self.times
        if t <= times[0]:
            p = self.poses[self.pose_names[0]]
            return p.position.copy(), p.quat.copy(), np.zeros(3), np.zeros(3)
        if t >= times[-1]:
            p = self.poses[self.pose_names[-1]]
            return p.position.copy(), p.quat.copy(), np.zeros(3), np.zeros(3)
        k = int(np.searchsorted(times, t, side='right')) - 1
        t0, t1 = times[k], times[k + 1]
        a, b = self.poses[self.pose_names[k]], self.poses[self.pose_names[k + 1]]
        if a.name == b.name or t1 <= t0:
            return a.position.copy(), a.quat.copy(), np.zeros(3), np.zeros(3)
        s, ds = min_jerk((t - t0) / (t1 - t0))
        ds /= (t1 - t0)
        pos = a.position + s * (b.position - a.position)
        vel = ds * (b.position - a.position)
        # orientation: q(s) = a * exp(s * log(a^-1 b)); omega_world = R_a (axis * angle) * ds
        rel = np.zeros(4)
        a_inv = np.zeros(4)
        mujoco.mju_negQuat(a_inv, a.quat)
        mujoco.mju_mulQuat(rel, a_inv, b.quat)
        rotvec = np.zeros(3)
        mujoco.mju_quat2Vel(rotvec, rel, 1.0)          # axis * angle, in a's frame
        quat = a.quat.copy()
        mujoco.mju_quatIntegrate(quat, rotvec, s)
        omega_local = rotvec * ds
        rot_a = np.zeros(9)
        mujoco.mju_quat2Mat(rot_a, a.quat)
        return pos, quat, vel, rot_a.reshape(3, 3) @ omega_local

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Targets at the times ``t`` (k,), vectorised: (k, 13) = position, quaternion (w, x, y,
        z), linear velocity, angular velocity (world) — the same values as :meth:`target`."""
        t = np.asarray(t, dtype=float).reshape(-1)
        times = np.asarray(self.times)
        names = self.pose_names
        pos = np.array([self.poses[n].position for n in names])
        quat = np.array([self.poses[n].quat for n in names])
        n_seg = max(1, len(times) - 1)
        rotvec = np.zeros((n_seg, 3))
        rot_a = np.zeros((n_seg, 3, 3))
        for k in range(len(times) - 1):
            rel, a_inv, rv, mat = np.zeros(4), np.zeros(4), np.zeros(3), np.zeros(9)
            mujoco.mju_negQuat(a_inv, quat[k])
            mujoco.mju_mulQuat(rel, a_inv, quat[k + 1])
            mujoco.mju_quat2Vel(rv, rel, 1.0)
            mujoco.mju_quat2Mat(mat, quat[k])
            rotvec[k], rot_a[k] = rv, mat.reshape(3, 3)
        k = np.clip(np.searchsorted(times, t, side='right') - 1, 0, len(times) - 1)
        out = np.zeros((t.size, 13))
        last = k >= len(times) - 1
        ks = np.minimum(k, n_seg - 1)
        span = np.where(last, 1.0, times[np.minimum(ks + 1, len(times) - 1)] - times[ks])
        span = np.where(span > 0, span, 1.0)
        sn = np.clip((t - times[ks]) / span, 0.0, 1.0)
        moving = ~last & (np.array([names[i] != names[min(i + 1, len(names) - 1)]
                                    for i in ks]) if t.size else np.zeros(0, bool))
        moving &= t > times[0]
        s = np.where(moving, sn ** 3 * (10.0 - 15.0 * sn + 6.0 * sn * sn), 0.0)
        ds = np.where(moving, 30.0 * sn * sn * (1.0 - sn) ** 2 / span, 0.0)
        a_pos = np.where(last[:, None], pos[-1], pos[ks])
        b_pos = pos[np.minimum(ks + 1, len(times) - 1)]
        out[:, 0:3] = a_pos + s[:, None] * (b_pos - a_pos)
        out[:, 7:10] = ds[:, None] * (b_pos - a_pos)
        # q = a * exp(s * rotvec): half-angle quaternion of s * rotvec, multiplied on the right
        rv = rotvec[ks] * s[:, None]
        ang = np.linalg.norm(rv, axis=1)
        half = 0.5 * ang
        sinc = np.where(ang > 1e-15, np.sin(half) / np.where(ang > 1e-15, ang, 1.0), 0.5)
        ew, ev = np.cos(half), rv * sinc[:, None]
        a_q = np.where(last[:, None], quat[-1], quat[ks])
        aw, av = a_q[:, 0], a_q[:, 1:]
        out[:, 3] = aw * ew - np.sum(av * ev, axis=1)
        out[:, 4:7] = aw[:, None] * ev + ew[:, None] * av + np.cross(av, ev)
        out[:, 10:13] = np.einsum('kij,kj->ki', rot_a[ks], rotvec[ks]) * ds[:, None]
        return out

    def pose_times(self) -> List[Tuple[str, float, float]]:
        """Hold intervals: (pose name, start, end) for each run of equal consecutive poses."""
        out = []
        for k in range(len(self.times) - 1):
            if self.pose_names[k] == self.pose_names[k + 1]:
                out.append((self.pose_names[k], self.times[k], self.times[k + 1]))
        return out


def scenario_from_dict(raw: dict, source: str = '<dict>') -> Scenario:
    """Validate and build a :class:`Scenario` from its YAML mapping."""
    def fail(msg):
        raise ScenarioError(f'{source}: {msg}')

    if not isinstance(raw, dict):
        fail('top level must be a mapping')
    for key in ('poses', 'waypoints'):
        if key not in raw:
            fail(f'missing field {key!r}')
    poses = {}
    for name, p in raw['poses'].items():
        try:
            pos = np.asarray(p['position'], dtype=float)
            rpy = np.asarray(p.get('rpy', (0.0, 0.0, 0.0)), dtype=float)
        except (KeyError, TypeError, ValueError):
            fail(f'poses.{name} needs position: [x, y, z] and optional rpy: [r, p, y]')
        if pos.shape != (3,) or rpy.shape != (3,) or not np.all(np.isfinite(pos)) \
                or not np.all(np.isfinite(rpy)):
            fail(f'poses.{name}: position and rpy must be 3 finite numbers')
        poses[str(name)] = Pose(str(name), pos, rpy_to_quat(rpy))
    times, names = [], []
    for k, w in enumerate(raw['waypoints']):
        try:
            t, pname = float(w['t']), str(w['pose'])
        except (KeyError, TypeError, ValueError):
            fail(f'waypoints[{k}] needs t and pose')
        if pname not in poses:
            fail(f'waypoints[{k}].pose {pname!r} is not in poses')
        if times and t < times[-1]:
            fail(f'waypoints[{k}].t = {t} goes back in time')
        times.append(t)
        names.append(pname)
    if not times:
        fail('waypoints is empty')
    if times[0] != 0.0:
        fail('waypoints[0].t must be 0')
    duration = float(raw.get('duration', times[-1]))
    if duration <= 0:
        fail(f'duration must be > 0, got {duration}')
    return Scenario(name=str(raw.get('name', source)), description=str(raw.get('description', '')),
                    duration=duration, poses=poses, times=tuple(times), pose_names=tuple(names))


def load_scenario(path: str) -> Scenario:
    """Load a scenario YAML file (see the module docstring for the format)."""
    with open(path, 'r', encoding='utf-8') as f:
        raw = yaml.safe_load(f)
    return scenario_from_dict(raw, source=path)


def hold_and_move(poses, hold: float, move: float, first_hold: float, name: str, description: str) -> dict:
    """The scenario mapping (the YAML format, for :func:`scenario_from_dict`) of a path through ``poses``
    ((position m, rpy rad) pairs, named ``p0``, ``p1``, ...): the first pose held ``first_hold`` s, then each
    next one reached in ``move`` s (minimum jerk) and held ``hold`` s; times rounded to 1 ms."""
    names = [f'p{k}' for k in range(len(poses))]
    waypoints, t = [{'t': 0.0, 'pose': names[0]}], first_hold
    waypoints.append({'t': round(t, 3), 'pose': names[0]})
    for pose in names[1:]:
        t += move
        waypoints.append({'t': round(t, 3), 'pose': pose})
        t += hold
        waypoints.append({'t': round(t, 3), 'pose': pose})
    return {
        'name': name,
        'description': description,
        'duration': round(t, 3),
        'poses': {n: {'position': [float(v) for v in p], 'rpy': [float(v) for v in r]}
                  for n, (p, r) in zip(names, poses)},
        'waypoints': waypoints,
    }


def write_scenario(raw: dict, path: str, header: str = '') -> str:
    """Write the scenario mapping ``raw`` as a YAML file (``header``: a first comment line); returns ``path``."""
    with open(path, 'w', encoding='utf-8') as f:
        if header:
            f.write(f'# {header}\n')
        f.write(yaml.safe_dump(raw, sort_keys=False))
    return path

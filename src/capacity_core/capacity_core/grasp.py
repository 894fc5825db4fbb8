"""A rigidly grasped object: its description and the hand wrenches that keep it in static balance.

Conventions
-----------
- **Object frame**: origin at the object's centre of mass (COM). A grasp is the pose of an arm's
  TCP in the object frame (``position`` (3,) m, ``rotation`` (3, 3) = obj_R_tcp).
- **Hand wrench**: ``(F_i, m_i)``, the force and the moment the hand applies **on** the object, the
  moment taken about the TCP (the grasp point), both expressed in the arm's base frame (what
  ``/<arm>/force_setpoint`` carries). Lifting needs ``sum F_i = M g`` upward.
- **Static balance** of the object under its weight and the hands alone:

  .. math::

      \\sum_i F_i = M g\\,\\hat z, \\qquad \\sum_i \\big(m_i + p_i \\times F_i\\big) = 0

  with ``p_i`` the grasp points relative to the COM (object frame, all terms rotated into it).

Each arm knows the object's orientation from its own TCP orientation (forward kinematics of its
joint states) and its grasp: ``base_R_obj = base_R_tcp · obj_R_tcp^T``, so the balancing moments
need no world frame and no simulator ground truth.
"""
from dataclasses import dataclass
from typing import Dict

import numpy as np

from .exceptions import CapacityError, InputShapeError, NonFiniteInputError

__all__ = ['Grasp', 'GraspSpec', 'ObjectDescription', 'ObjectDescriptionError', 'load_object_description',
           'object_description_from_dict', 'grasp_spec_from_dict', 'rpy_matrix', 'balancing_moments',
           'moment_balance_residual', 'MOMENT_ALLOCATIONS', 'GRASP_TYPES', 'FIXTURE', 'PARALLEL_GRIPPER',
           'FRANKA_HAND_GRIP_FORCE_MAX', 'DEFAULT_GRASP_MARGIN']

MOMENT_ALLOCATIONS = ('equal',)
#: How the hands hold the object (``grasp.type`` of the object description).
FIXTURE, PARALLEL_GRIPPER = 'fixture', 'parallel_gripper'
GRASP_TYPES = (FIXTURE, PARALLEL_GRIPPER)
#: N, the Franka Hand's maximum grasping force (datasheet: 70 N continuous, 140 N peak): the parallel gripper's
#: ``grip_force_max`` cannot be set above it (the hand's motor, not a setting).
FRANKA_HAND_GRIP_FORCE_MAX = 140.0
#: the grasp margin of a grasp type section without ``margin`` (the load-sharing law's historical 0.1)
DEFAULT_GRASP_MARGIN = 0.1


class ObjectDescriptionError(CapacityError):
    """An object description (``config/object.yaml``) is malformed; the message names the key."""


@dataclass(frozen=True)
class Grasp:
    """An arm's TCP pose in the object frame (m; rotation obj_R_tcp)."""

    position: np.ndarray
    rotation: np.ndarray


@dataclass(frozen=True)
class GraspSpec:
    """How every hand holds the object: the ``grasp:`` section of the object description.

    Frame: the TCP (``panda_hand_tcp``): z the approach axis (into the object), y the fingers' closing
    axis, x the third axis. All hands hold the object the same way.

    Attributes
    ----------
    type : str
        :data:`FIXTURE` (the object bolted to the flange through an adapter: a rigid joint with a declared
        wrench limit) or :data:`PARALLEL_GRIPPER` (two finger pads squeezing a handle: friction only).
    force_max, moment_max : (3,) arrays
        fixture: N / Nm, the adapter's limit per TCP axis, ``|F_k| <= force_max_k``, ``|m_k| <= moment_max_k``.
    grip_force : float
        parallel gripper: N, normal force of each pad on the handle (the fingers' actuator force).
    grip_force_max : float
        N, the hand's largest grip force (Franka Hand: 140 N peak, 70 N continuous).
    friction : float
        Coulomb coefficient between pad and handle.
    torsional_friction : float
        m, torsion a contact resists per newton of normal force (MuJoCo's condim-4 coefficient).
    pad_size : (2,) array
        m, pad extent along TCP x and TCP z (the centre of pressure lies anywhere in it).
    handle_width, handle_length, handle_height : float
        m, the handle's extent along TCP y (= the pads' separation), x and z; centred at the TCP.
    margin : float
        The fraction of the grasp wrench set the load-sharing laws keep free (``grasp.<type>.margin`` of the
        active type, in [0, 1)): every commanded hand wrench lies within ``(1 - margin)`` of the set; the rest is
        the reserve for what the arms add at the hand (their feedback, which ``controller.feedback_wrench_max:
        auto`` can bound to it, :meth:`capacity_core.GraspWrenchSet.feedback_box`; and the joint friction the box
        drags through the grasp as it moves, which nothing bounds: for a friction grasp the margin is a measured
        reserve, not a guarantee). One number per grasp type because the grasps differ: a friction grasp's set is
        small beside what the levelling and the arms' friction need.
    """

    type: str
    force_max: np.ndarray
    moment_max: np.ndarray
    grip_force: float
    grip_force_max: float
    friction: float
    torsional_friction: float
    pad_size: np.ndarray
    handle_width: float
    handle_length: float
    handle_height: float
    margin: float = DEFAULT_GRASP_MARGIN

    @property
    def handle_size(self):
        """(3,) m, the handle's extents along TCP x, y, z."""
        return np.array([self.handle_length, self.handle_width, self.handle_height])


@dataclass(frozen=True)
class ObjectDescription:
    """The carried box: ``mass`` (kg), ``size`` (3,) full edges (m), ``grasps`` arm -> Grasp, and how the
    hands hold it (``grasp``)."""

    name: str
    mass: float
    size: np.ndarray
    grasps: Dict[str, Grasp]
    grasp: GraspSpec


def rpy_matrix(rpy):
    """Rotation matrix of fixed-axis roll, pitch, yaw (rad): ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _finite(where, value, n):
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ObjectDescriptionError(f'{where} must be {n} numbers, got {value!r}') from None
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ObjectDescriptionError(f'{where} must be {n} finite numbers, got {value!r}')
    return arr


_FIXTURE_KEYS = {'force_max': 3, 'moment_max': 3}
_GRIPPER_KEYS = {'grip_force': 1, 'grip_force_max': 1, 'friction': 1, 'torsional_friction': 1, 'pad_size': 2,
                 'handle_width': 1, 'handle_length': 1, 'handle_height': 1}


def _margin(where, raw):
    """The section's optional ``margin`` (removed from ``raw``): a number in [0, 1)."""
    if not isinstance(raw, dict) or 'margin' not in raw:
        return DEFAULT_GRASP_MARGIN
    raw = raw.pop('margin')
    try:
        value = float('nan') if isinstance(raw, bool) else float(raw)
    except (TypeError, ValueError):
        value = float('nan')
    if not 0.0 <= value < 1.0:
        raise ObjectDescriptionError(f'{where}.margin must be a number in [0, 1) (the fraction of the grasp wrench '
                                     f'set the laws keep free), got {raw!r}')
    return value


def _section(where, raw, keys):
    if not isinstance(raw, dict):
        raise ObjectDescriptionError(f'{where} must be a mapping with {sorted(keys)}')
    unknown = set(raw) - set(keys)
    if unknown:
        raise ObjectDescriptionError(f'{where}: unknown key(s) {sorted(unknown)}')
    missing = set(keys) - set(raw)
    if missing:
        raise ObjectDescriptionError(f'{where}: missing key(s) {sorted(missing)}')
    out = {}
    for key, n in keys.items():
        value = _finite(f'{where}.{key}', raw[key], n)
        if not np.all(value > 0.0):
            raise ObjectDescriptionError(f'{where}.{key} must be > 0, got {raw[key]!r}')
        out[key] = value if n > 1 else float(value[0])
    return out


def grasp_spec_from_dict(raw, where='grasp'):
    """Build a :class:`GraspSpec` from the ``grasp:`` mapping (``type``, ``fixture``, ``parallel_gripper``).

    Both sections are read and checked whatever the type (a file switches type by one word); each may give its
    ``margin`` (default :data:`DEFAULT_GRASP_MARGIN`), the active type's is the spec's. Raises
    :class:`ObjectDescriptionError` naming the key: an unknown type, a missing or unknown key, a value that is
    not positive and finite (friction, grip force, limits, sizes), a ``grip_force_max`` above
    :data:`FRANKA_HAND_GRIP_FORCE_MAX`, a grip force above ``grip_force_max``, pads
    larger than the handle.
    """
    if not isinstance(raw, dict):
        raise ObjectDescriptionError(f'{where} must be a mapping with type, fixture, parallel_gripper')
    unknown = set(raw) - {'type', 'fixture', 'parallel_gripper'}
    if unknown:
        raise ObjectDescriptionError(f'{where}: unknown key(s) {sorted(unknown)}')
    kind = raw.get('type')
    if kind not in GRASP_TYPES:
        raise ObjectDescriptionError(f'{where}.type must be one of {list(GRASP_TYPES)}, got {kind!r}')
    sections = {name: dict(raw[name]) if isinstance(raw.get(name), dict) else raw.get(name)
                for name in ('fixture', 'parallel_gripper')}
    margins = {name: _margin(f'{where}.{name}', section) for name, section in sections.items()}
    fixture = _section(f'{where}.fixture', sections['fixture'], _FIXTURE_KEYS)
    gripper = _section(f'{where}.parallel_gripper', sections['parallel_gripper'], _GRIPPER_KEYS)
    if gripper['grip_force_max'] > FRANKA_HAND_GRIP_FORCE_MAX:
        raise ObjectDescriptionError(f"{where}.parallel_gripper.grip_force_max {gripper['grip_force_max']} N is above "
                                     f"the Franka Hand's datasheet maximum {FRANKA_HAND_GRIP_FORCE_MAX:g} N")
    if gripper['grip_force'] > gripper['grip_force_max']:
        raise ObjectDescriptionError(f"{where}.parallel_gripper.grip_force {gripper['grip_force']} N is above the "
                                     f"hand's maximum grip_force_max {gripper['grip_force_max']} N")
    if gripper['pad_size'][0] > gripper['handle_length'] + 1e-12 or \
            gripper['pad_size'][1] > gripper['handle_height'] + 1e-12:
        raise ObjectDescriptionError(f"{where}.parallel_gripper.pad_size {gripper['pad_size'].tolist()} m is larger "
                                     f"than the handle ({gripper['handle_length']} x {gripper['handle_height']} m): "
                                     'the pads would not lie on it')
    return GraspSpec(type=kind, **fixture, **gripper, margin=margins[kind])


def object_description_from_dict(raw, where='object description'):
    """Build an :class:`ObjectDescription` from the YAML mapping (keys name, mass, size, grasp, grasps).

    Raises :class:`ObjectDescriptionError` naming the key: a non-positive mass or edge, a grasp
    without position, a bad ``grasp`` section (:func:`grasp_spec_from_dict`), or a handle that does not
    touch the box (the handle, centred at the grasp point, more than 1 mm away from the box or inside it).
    """
    if not isinstance(raw, dict):
        raise ObjectDescriptionError(f'{where}: the top level must be a mapping')
    unknown = set(raw) - {'name', 'mass', 'size', 'grasp', 'grasps'}
    if unknown:
        raise ObjectDescriptionError(f'{where}: unknown key(s) {sorted(unknown)}')
    mass = _finite(f'{where}: mass', raw.get('mass'), 1)[0]
    size = _finite(f'{where}: size', raw.get('size'), 3)
    if not mass > 0.0 or not np.all(size > 0.0):
        raise ObjectDescriptionError(f'{where}: mass and size must be > 0, got {mass}, {size.tolist()}')
    if 'grasp' not in raw:
        raise ObjectDescriptionError(f'{where}: missing key grasp (how the hands hold the object: '
                                     f'type {" or ".join(GRASP_TYPES)})')
    spec = grasp_spec_from_dict(raw['grasp'], where=f'{where}: grasp')
    grasps_raw = raw.get('grasps')
    if not isinstance(grasps_raw, dict) or not grasps_raw:
        raise ObjectDescriptionError(f'{where}: grasps must map arm names to {{position, rpy}}')
    grasps = {}
    for arm, g in grasps_raw.items():
        key = f'{where}: grasps.{arm}'
        if not isinstance(g, dict) or 'position' not in g or set(g) - {'position', 'rpy'}:
            raise ObjectDescriptionError(f'{key} must be a mapping with position [and rpy]')
        pos = _finite(f'{key}.position', g['position'], 3)
        rot = rpy_matrix(_finite(f'{key}.rpy', g.get('rpy', (0.0, 0.0, 0.0)), 3))
        _check_handle(key, pos, rot, spec.handle_size, size)
        grasps[str(arm)] = Grasp(position=pos, rotation=rot)
    return ObjectDescription(name=str(raw.get('name', '')), mass=float(mass), size=size, grasps=grasps, grasp=spec)


def _check_handle(key, pos, rot, handle_size, size):
    """The handle (a box of ``handle_size`` TCP axes, centred at the grasp point) must stand on the box: it
    touches the box (within 1 mm) without its centre lying inside the box."""
    half = np.abs(rot) @ (handle_size / 2)          # the handle's half extents along the object axes
    gap = np.abs(pos) - size / 2 - half              # > 0: apart along that axis
    if np.any(gap > 1e-3) or np.all(np.abs(pos) < size / 2 - 1e-9):
        raise ObjectDescriptionError(f'{key}.position {pos.tolist()} m: the handle there ({handle_size.tolist()} m, '
                                     f'centred at the grasp point) does not stand on the object (half edges '
                                     f'{(size / 2).tolist()} m)')


def load_object_description(path):
    """Read an object description YAML file (see ``config/object.yaml``)."""
    import yaml

    try:
        with open(path, 'r', encoding='utf-8') as f:
            raw = yaml.safe_load(f)
    except OSError as err:
        raise ObjectDescriptionError(f"object description '{path}': {err.strerror}") from None
    except yaml.YAMLError as err:
        raise ObjectDescriptionError(f"object description '{path}': not valid YAML ({err})") from None
    return object_description_from_dict(raw, where=f"object description '{path}'")


def _object_rotations(tcp_rotations, grasps):
    R = np.asarray(tcp_rotations, dtype=float)
    n = len(grasps)
    if R.shape != (n, 3, 3):
        raise InputShapeError(f'tcp_rotations must have shape ({n}, 3, 3), got {R.shape}')
    if not np.all(np.isfinite(R)):
        raise NonFiniteInputError('tcp_rotations contains NaN or inf')
    return np.array([R[i] @ g.rotation.T for i, g in enumerate(grasps)])   # base_R_obj per arm


def _forces(forces, n):
    F = np.asarray(forces, dtype=float)
    if F.shape != (n, 3):
        raise InputShapeError(f'forces must have shape ({n}, 3), got {F.shape}')
    if not np.all(np.isfinite(F)):
        raise NonFiniteInputError('forces contains NaN or inf')
    return F


def _cross(a, b):
    """``np.cross`` of two 3-vectors, written out: numpy's general one costs ~10 us a call, a dozen calls per split
    tick of the load-sharing node."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def balancing_moments(forces, tcp_rotations, grasps, allocation='equal'):
    """Hand moments that, with the given hand forces, leave the object in moment balance.

    Parameters
    ----------
    forces : (N, 3) array_like
        N, force each hand applies on the object, in its arm's base frame.
    tcp_rotations : (N, 3, 3) array_like
        base_R_tcp of each arm (forward kinematics of its joint state).
    grasps : sequence of N :class:`Grasp`
    allocation : {'equal'}
        How the balancing couple ``C = -sum_i p_i x F_i`` (object frame) is shared: 'equal' gives
        every hand ``C / N`` — the split of least Euclidean norm, and zero moments when the
        forces are already balanced (the 0.5 / 0.5 split of symmetric grasps).

    Returns
    -------
    (N, 3) ndarray
        Nm, moment each hand applies on the object about its TCP, in its arm's base frame.
    """
    if allocation not in MOMENT_ALLOCATIONS:
        raise ValueError(f'allocation must be one of {MOMENT_ALLOCATIONS}, got {allocation!r}')
    R = _object_rotations(tcp_rotations, grasps)
    F = _forces(forces, len(grasps))
    couple = -sum(_cross(g.position, R[i].T @ F[i]) for i, g in enumerate(grasps))
    return np.array([R[i] @ (couple / len(grasps)) for i in range(len(grasps))])


def moment_balance_residual(forces, moments, tcp_rotations, grasps):
    """``sum_i (m_i + p_i x F_i)`` in the object frame (Nm): zero when the moments balance."""
    R = _object_rotations(tcp_rotations, grasps)
    F = _forces(forces, len(grasps))
    M = _forces(moments, len(grasps))
    return sum(R[i].T @ M[i] + _cross(g.position, R[i].T @ F[i]) for i, g in enumerate(grasps))

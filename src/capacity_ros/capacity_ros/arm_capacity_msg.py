"""capacity_msgs/ArmCapacity -> numpy: the residual wrench polytope and the TCP pose it carries.

An ArmCapacity (capacity_node) holds, in the arm's base frame (``header.frame_id``): ``wrench_jacobian``
(the 6 x n TCP Jacobian, LOCAL_WORLD_ALIGNED, row-major, rows (v, omega)), ``residual_min/max`` (n,
the torque limits minus the bias, Nm) and ``tcp_pose``. The residual wrench polytope is
``{w : residual_min <= J6^T w <= residual_max}``; its force section (moments zero) is the residual
force polytope ``{f : residual_min <= J6[:3]^T f <= residual_max}``.
"""
import math

import numpy as np

__all__ = ['force_jacobian', 'load_sample', 'quaternion_matrix', 'rotation_or_identity', 'tcp_pose',
           'wrench_polytope_problem']


def wrench_polytope_problem(msg):
    """Why an ArmCapacity's wrench polytope is unusable ('' if it is fine)."""
    n = len(msg.residual_min)
    if n == 0 or len(msg.residual_max) != n or len(msg.wrench_jacobian) != 6 * n:
        return (f'no residual wrench polytope (wrench_jacobian {len(msg.wrench_jacobian)} values, residual bounds '
                f'{n} / {len(msg.residual_max)}; is the capacity node publishing wrench_polytope?)')
    values = np.concatenate((msg.wrench_jacobian, msg.residual_min, msg.residual_max))
    if not np.all(np.isfinite(values)):
        return 'non-finite wrench polytope'
    return ''


def force_jacobian(msg):
    """(3, n) force rows of ``wrench_jacobian``: the residual force polytope is ``{f : rmin <= J^T f <= rmax}``."""
    n = len(msg.residual_min)
    return np.asarray(msg.wrench_jacobian, dtype=float).reshape(6, n)[:3]


def quaternion_matrix(q, tol=1e-3):
    """Rotation matrix of a geometry_msgs/Quaternion; ValueError unless it is finite and of unit norm (± tol)."""
    x, y, z, w = q.x, q.y, q.z, q.w
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not abs(norm - 1.0) <= tol:    # NaN too
        raise ValueError(f'tcp_pose.orientation is not a unit quaternion (norm {norm:g})')
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def tcp_pose(msg):
    """(position (3,) m, rotation (3, 3)) of ``msg.tcp_pose`` in the base frame; ValueError if unusable."""
    t = msg.tcp_pose.position
    p = np.array([t.x, t.y, t.z], dtype=float)
    if not np.all(np.isfinite(p)):
        raise ValueError('tcp_pose.position is not finite')
    return p, quaternion_matrix(msg.tcp_pose.orientation)


def load_sample(msgs):
    """capacity_core.LoadSample of every arm's ArmCapacity (their measured hand wrenches, covariances and TCP
    rotations; an unusable orientation counts as identity); None if a message has no measured wrench."""
    import capacity_core

    if any(len(m.measured_wrench) != 6 or len(m.measured_wrench_covariance) != 36 for m in msgs):
        return None
    return capacity_core.LoadSample(
        wrenches=np.array([m.measured_wrench for m in msgs], dtype=float),
        covariances=np.array([np.reshape(m.measured_wrench_covariance, (6, 6)) for m in msgs], dtype=float),
        tcp_rotations=np.array([rotation_or_identity(m.tcp_pose.orientation) for m in msgs]))


def rotation_or_identity(q):
    """Rotation matrix of a TCP orientation, identity if it is unusable. load_sharing_node refuses a non-unit
    quaternion wherever the rotations matter (hand moments, optimal); elsewhere an unusable one is ignored."""
    try:
        return quaternion_matrix(q)
    except ValueError:
        return np.eye(3)

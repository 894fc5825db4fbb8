"""Kinematic helpers on the compiled model: grasp poses, TCP Jacobians, gravity torques, IK.

All functions take ``(model, data, …)`` explicitly and write nothing but ``data``.
"""

from __future__ import annotations

from typing import Mapping, Optional, Sequence, Tuple

import mujoco
import numpy as np

from .model import ArmIndex, BuiltModel

__all__ = [
    'quat_to_mat',
    'grasp_target',
    'tcp_jacobian',
    'gravity_torque',
    'orientation_error',
    'solve_arm_ik',
    'place_object_and_arms',
]


def quat_to_mat(quat: Sequence[float]) -> np.ndarray:
    """3×3 rotation matrix of a (w, x, y, z) quaternion."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return mat.reshape(3, 3)


def grasp_target(obj_pos: np.ndarray, obj_rot: np.ndarray,
                 arm: ArmIndex) -> Tuple[np.ndarray, np.ndarray]:
    """World pose (position, 3×3 rotation) where ``arm``'s TCP sits for an object pose."""
    return obj_pos + obj_rot @ arm.grasp_position, obj_rot @ quat_to_mat(arm.grasp_quat)


def tcp_jacobian(model: mujoco.MjModel, data: mujoco.MjData, arm: ArmIndex,
                 jacp: np.ndarray, jacr: np.ndarray) -> np.ndarray:
    """6×7 TCP Jacobian of ``arm`` (linear rows first, world-aligned, at the TCP origin).

    ``jacp``/``jacr`` are 3×nv scratch arrays. Needs ``mj_kinematics`` + ``mj_comPos`` done.
    """
    mujoco.mj_jacBody(model, data, jacp, jacr, arm.tcp_body)
    return np.vstack((jacp[:, arm.dof_adr], jacr[:, arm.dof_adr]))


def gravity_torque(model: mujoco.MjModel, data: mujoco.MjData, arm: ArmIndex,
                   jac: np.ndarray) -> np.ndarray:
    """Joint torques g(q) (7,) that hold ``arm`` against gravity (its own links only).

    .. math:: g(q) = -m_{sub} J_{com,sub}(q)^T \\mathbf{g}

    with the subtree rooted at link1 (everything that moves), whose COM Jacobian is the
    mass-weighted mean of its bodies' COM Jacobians. ``jac`` is a 3×nv scratch array. Needs
    ``mj_kinematics`` + ``mj_comPos`` done (as after ``mj_step1`` / ``mj_forward``).
    """
    mujoco.mj_jacSubtreeCom(model, data, jac, arm.root_body)
    mass = model.body_subtreemass[arm.root_body]
    return -mass * (model.opt.gravity @ jac[:, arm.dof_adr])


def orientation_error(rot_target: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """World-frame rotation vector taking ``rot`` to ``rot_target`` (small-angle exact axis)."""
    rel = rot_target @ rot.T
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rel.reshape(-1))
    vel = np.zeros(3)
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel


def solve_arm_ik(model: mujoco.MjModel, data: mujoco.MjData, arm: ArmIndex,
                 pos_target: np.ndarray, rot_target: np.ndarray, q_start: np.ndarray,
                 q_posture: np.ndarray, posture_weights: Optional[np.ndarray] = None,
                 tol: float = 1e-10, null_tol: float = 1e-8,
                 max_iter: int = 300) -> Tuple[np.ndarray, float]:
    """TCP pose IK that, among all solutions, settles where the null-space posture torque is 0.

    Iterates :math:`\\Delta q = J^+ e + (I - J^+ J) K (q_0 - q)` from ``q_start`` (damped
    pseudo-inverse, joint limits respected). Its fixed point is the static equilibrium of the
    controller's null-space posture term :math:`(I - J^+ J) K (q_0 - q) = 0` with the TCP on
    target, i.e. the configuration the simulated arm settles in.

    Returns
    -------
    q : (7,) joint angles; err : final pose error norm (m and rad combined).
    """
    k = np.ones(7) if posture_weights is None else np.asarray(posture_weights, dtype=float)
    k = k / k.max()
    lo = model.jnt_range[arm.joint_ids, 0]
    hi = model.jnt_range[arm.joint_ids, 1]
    q = np.clip(np.array(q_start, dtype=float), lo, hi)
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    err = np.inf
    for it in range(max_iter):
        data.qpos[arm.qpos_adr] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        e = np.concatenate((pos_target - data.xpos[arm.tcp_body],
                            orientation_error(rot_target, data.xmat[arm.tcp_body].reshape(3, 3))))
        jac = tcp_jacobian(model, data, arm, jacp, jacr)
        pinv = jac.T @ np.linalg.solve(jac @ jac.T + 1e-12 * np.eye(6), np.eye(6))
        null = np.eye(7) - pinv @ jac
        step_null = null @ (k * (q_posture - q))
        err = float(np.linalg.norm(e))
        if err < tol and np.linalg.norm(step_null) < null_tol:
            break
        dq = pinv @ e + step_null
        scale = min(1.0, 0.2 / max(1e-12, np.abs(dq).max()))
        q = np.clip(q + scale * dq, lo, hi)
    data.qpos[arm.qpos_adr] = q
    mujoco.mj_kinematics(model, data)
    return q, err


def place_object_and_arms(built: BuiltModel, data: mujoco.MjData, obj_pos: np.ndarray,
                          obj_quat: np.ndarray, q_start: Mapping[str, np.ndarray],
                          q_posture: Mapping[str, np.ndarray],
                          posture_weights: Optional[np.ndarray] = None,
                          tol: float = 1e-10) -> dict:
    """Put the object at a pose and every arm's TCP on its grasp (posture-regularised IK).

    Returns the per-arm joint angles and IK errors; ``data`` holds the resulting state (zero
    velocity) with kinematics computed.
    """
    model = built.model
    adr = built.object_qpos_adr
    data.qpos[adr:adr + 3] = obj_pos
    data.qpos[adr + 3:adr + 7] = obj_quat / np.linalg.norm(obj_quat)
    data.qvel[:] = 0.0
    rot = quat_to_mat(obj_quat)
    out = {}
    for name, arm in built.arms.items():
        pos_t, rot_t = grasp_target(np.asarray(obj_pos, dtype=float), rot, arm)
        q, err = solve_arm_ik(model, data, arm, pos_t, rot_t, q_start[name], q_posture[name],
                              posture_weights, tol=tol)
        out[name] = (q, err)
    mujoco.mj_forward(model, data)
    return out

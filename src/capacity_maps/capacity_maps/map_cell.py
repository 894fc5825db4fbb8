"""Capacity maps of the dual-arm cell, one grid line at a time: the numerical kernel.

For object poses (level, position and yaw) visited in order, every arm's configuration as the
controller settles it (the TCP on its grasp, the null-space posture torque zero: the fixed point of
:func:`dual_arm_sim.kinematics.solve_arm_ik`, warm-started from the previous reachable pose), each
arm's vertical (world +z) residual force capacity (``capacity_core.arm_capacity_along``) and the
mass the pair can carry per load-sharing strategy.

Carriable mass, two criteria
----------------------------
``mass_vertical``: the paper's (and ``LoadShare.carriable_mass``'s) criterion: shares lambda_i of
the weight, ``lambda_i M g <= f_i,max`` for every arm (:func:`capacity_core.carriable_mass`).

``mass`` (the honest one): the largest M for which the strategy's *full* commanded wrenches, the
vertical shares of M g plus the equal split of the balancing couple
(:func:`capacity_core.balancing_moments`), keep every joint of every arm within its torque limits
with gravity (bias convention of ``capacity_core``: ``tau = g(q) + J^T w``, w applied by the hand on
the load). The wrench is linear in M, so this is a per-joint ratio (closed form):

.. math:: M^* = \\min_{i,j} \\frac{\\tau_{lim,j} - g_{i,j}(q_i)}{(J_i^T \\tilde w_i)_j},\\quad
          \\tilde w_i = \\partial w_i / \\partial M

with the upper limit where the denominator is positive, the lower one where it is negative.
``mass['optimal']`` (``optimal=True``): the wrench-optimal LP of the load-sharing node
(:func:`capacity_core.load_sharing.optimal_split`, its gripper bounds), ``max_scale * M``.

:func:`map_line` runs compiled kernels (:mod:`._map_kernels`, no MuJoCo, no pinocchio, releases
the GIL); :func:`map_line_reference` is the slow oracle built from the project's existing pieces
(MuJoCo IK of ``dual_arm_sim``, pinocchio capacities of ``capacity_core``).
"""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Dict, Optional, Tuple

import capacity_core
import mujoco
import numpy as np
import pinocchio as pin
import yaml
from capacity_core.load_sharing import (ADAPTIVE, OPTIMAL, SplitSettings, TickInputs, carriable_mass, optimal_split,
                                        split_load, split_tick)
from dual_arm_sim.config import load_config, repo_root
from dual_arm_sim.kinematics import grasp_target, quat_to_mat, solve_arm_ik, tcp_jacobian
from dual_arm_sim.model import ArmSpec, ModelSpec, ObjectSpec, build_model, yaw_quat

from .grid import STRATEGIES, VERTICAL_STRATEGIES

__all__ = ['CellModel', 'LineResult', 'cell_from_config', 'law_settings', 'model_spec', 'map_line',
           'map_line_reference', 'STRATEGIES', 'REACH_TOL', 'DEFAULT_SETTINGS']

REACH_TOL = 1e-5
"""Largest final pose error (m and rad combined) of a reachable pose (as ``capacity_check``)."""


@dataclasses.dataclass(frozen=True, eq=False)
class CellModel:
    """Everything about the cell a map needs, as plain numpy arrays and floats (picklable).

    Per arm (A arms, index order of ``arms``): upright base pose, grasp (TCP pose in the object
    frame), posture target. Shared by the arms (one robot model): the kinematic chain (pinocchio's
    joint placements of the URDF, all joints revolute about their local z), link masses and
    centres of mass (the hand and locked fingers merged into link 7), limits.
    """

    arms: Tuple[str, ...]
    base_pos: np.ndarray          # (A, 3) m, world
    base_yaw: np.ndarray          # (A,) rad about world z
    prefixes: Tuple[str, ...]     # MuJoCo name prefixes (the reference builds the model)
    grasp_pos: np.ndarray         # (A, 3) m, TCP position in the object frame
    grasp_rpy: np.ndarray         # (A, 3) rad, TCP orientation in the object frame
    grasp_rot: np.ndarray         # (A, 3, 3) obj_R_tcp
    q_posture: np.ndarray         # (A, 7) rad, the controller's null-space target
    kn: np.ndarray                # (7,) Nm/rad, null-space posture stiffness (the IK's weights)
    q_min: np.ndarray             # (7,) rad
    q_max: np.ndarray             # (7,) rad
    tau_min: np.ndarray           # (7,) Nm
    tau_max: np.ndarray           # (7,) Nm
    joint_pos: np.ndarray         # (7, 3) m, joint placement in the parent joint frame
    joint_rot: np.ndarray         # (7, 3, 3)
    link_mass: np.ndarray         # (7,) kg
    link_com: np.ndarray          # (7, 3) m, centre of mass in the joint frame
    tip_pos: np.ndarray           # (3,) m, TCP in the joint-7 frame
    tip_rot: np.ndarray           # (3, 3)
    mass: float                   # kg, the object
    gravity: float                # m/s^2 (gravity is -gravity along world z)
    object_size: np.ndarray       # (3,) m, full edges (the reference's MuJoCo model)
    constant_shares: np.ndarray   # (A,) the constant strategy's shares
    hand_force_bound: Optional[float] = None    # N, optimal: an extra horizontal hand force bound (None: inf)
    hand_moment_bound: Optional[float] = None   # Nm, optimal: an extra per-axis hand moment bound (None: inf)
    grasp_A: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 6)))   # (k, 6) grasp wrench set,
    grasp_b: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))        # TCP frame: A w <= b
    # (cell_from_config: the object's set less the grasp's margin, as the load-sharing node applies it)
    grasp_type: str = ''                        # the object description's grasp type (the masses are per grasp)
    torque_reserve: float = 0.0                 # Nm per joint the law keeps free (the masses and shares leave it)

    @property
    def grasp_set(self):
        """The grasp wrench set as ``capacity_core.GraspWrenchSet`` (None when the cell has none)."""
        if self.grasp_b.size == 0:
            return None
        return capacity_core.GraspWrenchSet(self.grasp_type, self.grasp_A, self.grasp_b, np.zeros((0, 6)))

    @property
    def n_arms(self) -> int:
        return len(self.arms)

    @property
    def base_rot(self) -> np.ndarray:
        """(A, 3, 3) world_R_base."""
        c, s = np.cos(self.base_yaw), np.sin(self.base_yaw)
        rot = np.zeros((self.n_arms, 3, 3))
        rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1] = c, -s, s, c
        rot[:, 2, 2] = 1.0
        return rot

    def with_bases(self, base_pos, base_yaw) -> 'CellModel':
        """The same cell with other (upright) base poses: ``base_pos`` (A, 3) m, ``base_yaw`` (A,)
        rad. Raises ValueError naming the argument on a wrong shape or a non-finite value."""
        pos = np.array(base_pos, dtype=float)
        yaw = np.array(base_yaw, dtype=float).reshape(-1)
        if pos.shape != (self.n_arms, 3) or not np.all(np.isfinite(pos)):
            raise ValueError(f'base_pos must be {self.n_arms}x3 finite numbers (m), got {base_pos!r}')
        if yaw.shape != (self.n_arms,) or not np.all(np.isfinite(yaw)):
            raise ValueError(f'base_yaw must be {self.n_arms} finite numbers (rad), got {base_yaw!r}')
        return dataclasses.replace(self, base_pos=pos, base_yaw=yaw)

    @property
    def grasps(self):
        """The grasps as ``capacity_core.Grasp`` (what balancing_moments / optimal_split take)."""
        return [capacity_core.Grasp(position=self.grasp_pos[i], rotation=self.grasp_rot[i])
                for i in range(self.n_arms)]


def law_settings(path: Optional[str] = None) -> Dict[str, Optional[float]]:
    """The load-sharing node's law settings that static studies must share with it: ``hand_force_bound``,
    ``hand_moment_bound`` (from ``hand_side_force_max``, ``hand_moment_max``; None when unbounded) and
    ``torque_reserve`` (Nm), from ``path`` (default ``config/load_sharing.yaml``) where set there, else the node's
    defaults. (The grasp margin is the object description's, ``GraspSpec.margin``.)"""
    from capacity_ros.load_sharing_node import PARAMETERS   # the node's defaults (imports rclpy: only here)

    names = {'hand_side_force_max': 'hand_force_bound', 'hand_moment_max': 'hand_moment_bound',
             'torque_reserve': 'torque_reserve'}
    values = {k: PARAMETERS[k][0] for k in names}
    path = path or os.path.join(repo_root(), 'config', 'load_sharing.yaml')
    if os.path.isfile(path):
        with open(path, 'r', encoding='utf-8') as f:
            raw = yaml.safe_load(f) or {}
        from node_runtime.params import params_file_section
        params = params_file_section(raw, '/load_sharing_node')
        values.update({k: float(params[k]) for k in values if k in params})
    out = {names[k]: (None if not np.isfinite(v) else float(v)) for k, v in values.items()}
    out['torque_reserve'] = out['torque_reserve'] or 0.0
    return out


def cell_from_config(config, load_sharing_path: Optional[str] = None) -> CellModel:
    """The :class:`CellModel` of a simulation configuration (``dual_arm_sim.config.SimConfig``).

    Kinematics, inertias and torque limits come from ``capacity_core.load_robot('panda')`` (the
    URDF MuJoCo is built from), the grasp wrench set less its margin from the object description, the law's extra hand
    bounds and torque reserve from ``load_sharing_path`` (:func:`law_settings`).
    """

    robot = capacity_core.load_robot('panda')
    model = robot.model
    if model.nq != 7 or any(model.joints[j].shortname() != 'JointModelRZ' for j in range(1, 8)):
        raise ValueError('cell_from_config: the kernels need a 7-joint arm of revolute-z joints')
    tip = model.frames[robot.tip_frame_id]
    if tip.parentJoint != 7:
        raise ValueError(f'cell_from_config: tip frame {robot.tip_frame} is not on joint 7')
    arms = config.model.arms
    names = tuple(a.name for a in arms)
    law = law_settings(load_sharing_path)
    reserve = law['torque_reserve']
    rpy = np.array([a.grasp_rpy for a in arms], dtype=float)
    spec = capacity_core.load_object_description(config.object_path).grasp
    grasp = capacity_core.grasp_wrench_set(spec)
    return CellModel(
        arms=names,
        base_pos=np.array([a.base_position for a in arms], dtype=float),
        base_yaw=np.array([a.base_yaw for a in arms], dtype=float),
        prefixes=tuple(a.prefix for a in arms),
        grasp_pos=np.array([a.grasp_position for a in arms], dtype=float),
        grasp_rpy=rpy,
        grasp_rot=np.array([capacity_core.rpy_matrix(r) for r in rpy]),
        q_posture=np.array([config.q_posture[n] for n in names], dtype=float),
        kn=np.array(config.controller.kn, dtype=float),
        q_min=np.array(robot.q_min, dtype=float), q_max=np.array(robot.q_max, dtype=float),
        tau_min=np.array(robot.tau_min, dtype=float), tau_max=np.array(robot.tau_max, dtype=float),
        joint_pos=np.array([model.jointPlacements[j].translation for j in range(1, 8)]),
        joint_rot=np.array([model.jointPlacements[j].rotation for j in range(1, 8)]),
        link_mass=np.array([model.inertias[j].mass for j in range(1, 8)]),
        link_com=np.array([model.inertias[j].lever for j in range(1, 8)]),
        tip_pos=np.array(tip.placement.translation), tip_rot=np.array(tip.placement.rotation),
        mass=float(config.model.obj.mass), gravity=float(-model.gravity.linear[2]),
        object_size=np.array(config.model.obj.size, dtype=float),
        constant_shares=np.full(len(arms), 1.0 / len(arms)),
        hand_force_bound=law['hand_force_bound'], hand_moment_bound=law['hand_moment_bound'], torque_reserve=reserve,
        grasp_A=grasp.A, grasp_b=(1.0 - spec.margin) * grasp.b, grasp_type=grasp.kind)


@dataclasses.dataclass
class LineResult:
    """One map line: arrays of length N, one entry per pose in the order given.

    Every per-pose value but ``reachable``, ``ik_error``, ``null_residual`` and ``iterations`` is
    NaN where the pose is unreachable. :func:`map_line` stops at the first arm that fails (the
    others get ``null_residual`` NaN, 0 iterations), and a target beyond an arm's reach bound
    (the sum of its link lengths from joint 1 to joint 7) is not iterated: its ``ik_error`` is
    the distance beyond that bound.
    """

    reachable: np.ndarray        # (N,) bool: IK converged, posture fixed point, no joint on a limit
    q: np.ndarray                # (N, A, 7) rad
    ik_error: np.ndarray         # (N,) largest final pose error norm over the arms (m, rad)
    f_max: np.ndarray            # (N, A) N, max vertical (world +z) force, gravity residual
    share_adaptive: np.ndarray   # (N, A) the load-sharing node's adaptive shares at the cell's mass (capacities at
                                 # the balancing moments they command, capacity_core.moment_aware_shares)
    mass: Dict[str, np.ndarray]  # strategy -> (N,) kg, full wrenches within the torque limits
    mass_vertical: Dict[str, np.ndarray]   # 'constant', 'adaptive' -> (N,) kg, lambda_i M g <= f_i
    null_residual: np.ndarray    # (N, A) rad, |(I - J^+ J) k (q_posture - q)| at the final q
    iterations: np.ndarray       # (N, A) IK iterations


# --------------------------------------------------------------------------- input checks


def _check_line(cell: CellModel, positions, yaws, q_start):
    pos = np.ascontiguousarray(positions, dtype=float)
    yaw = np.ascontiguousarray(yaws, dtype=float).reshape(-1)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f'positions must have shape (N, 3) (m), got {pos.shape}')
    if yaw.shape != (pos.shape[0],):
        raise ValueError(f'yaws must have shape ({pos.shape[0]},) (rad), got {yaw.shape}')
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(yaw))):
        raise ValueError('positions and yaws must be finite')
    if q_start is None:
        q0 = cell.q_posture.copy()
    else:
        q0 = np.array(q_start, dtype=float)
        if q0.shape != (cell.n_arms, 7) or not np.all(np.isfinite(q0)):
            raise ValueError(f'q_start must be {cell.n_arms}x7 finite joint angles (rad), '
                             f'got shape {q0.shape}')
    return pos, yaw, q0


def _empty_result(n: int, a: int, optimal: bool) -> LineResult:
    nan = np.full(n, np.nan)
    mass = {s: nan.copy() for s in VERTICAL_STRATEGIES}
    if optimal:
        mass[OPTIMAL] = nan.copy()
    return LineResult(reachable=np.zeros(n, dtype=bool), q=np.full((n, a, 7), np.nan),
                      ik_error=np.full(n, np.inf), f_max=np.full((n, a), np.nan),
                      share_adaptive=np.full((n, a), np.nan), mass=mass,
                      mass_vertical={s: nan.copy() for s in VERTICAL_STRATEGIES},
                      null_residual=np.full((n, a), np.nan),
                      iterations=np.zeros((n, a), dtype=np.int64))


def _optimal_mass(cell: CellModel, jac_base, g, tcp_rot_base) -> float:
    """kg: the load-sharing node's wrench-optimal LP at one pose (``optimal_split(...).max_scale``
    times M), from each arm's (6, 7) base-frame Jacobian, gravity torque and base_R_tcp."""

    a = cell.n_arms
    r = cell.torque_reserve
    split = optimal_split(list(jac_base), [cell.tau_min + r - g[i] for i in range(a)],
                          [cell.tau_max - r - g[i] for i in range(a)], np.asarray(tcp_rot_base),
                          np.tile([0.0, 0.0, 1.0], (a, 1)), cell.grasps, cell.mass * cell.gravity,
                          grasp_set=cell.grasp_set, hand_force_bound=cell.hand_force_bound,
                          hand_moment_bound=cell.hand_moment_bound)
    return float(split.max_scale * cell.mass) if np.isfinite(split.max_scale) else 0.0


def _mass_of_wrenches(jac, g, w_unit, tau_min, tau_max, tcp_rot=None, grasp_set=None) -> float:
    """kg: largest M >= 0 with ``tau_min <= g_i + M J_i^T w_unit_i <= tau_max`` for all arms
    (``w_unit``: the wrenches per kg; 0 when the bias alone violates a limit) and, with a grasp set,
    every hand's ``M w_unit_i`` (TCP frame: ``tcp_rot_i^T``) within it."""
    best = np.inf
    if grasp_set is not None:
        for R, w in zip(tcp_rot, w_unit):
            a = grasp_set.A @ np.concatenate([R.T @ w[:3], R.T @ w[3:]])
            if np.any(a > 0.0):
                best = min(best, float(np.min(grasp_set.b[a > 0.0] / a[a > 0.0])))
    for J, gi, w in zip(jac, g, w_unit):
        a = J.T @ w
        for j in range(a.size):
            if gi[j] > tau_max[j] or gi[j] < tau_min[j]:
                return 0.0
            if a[j] > 0.0:
                best = min(best, (tau_max[j] - gi[j]) / a[j])
            elif a[j] < 0.0:
                best = min(best, (tau_min[j] - gi[j]) / a[j])
    return float(best)


def _strategy_masses(cell: CellModel, f_max, jac_base, g, tcp_rot_base, optimal: bool):
    """The masses of every strategy at one reachable pose (Python; the reference's and the
    optimal path's). Returns (lambda, {strategy: kg}, {strategy: kg vertical})."""

    weight = cell.mass * cell.gravity
    grasps = cell.grasps
    mass, vertical = {}, {}
    # the node's adaptive shares (capacities at the moments they command), from its own law
    tick = TickInputs(capacities=np.asarray(f_max, dtype=float), directions=np.tile([0.0, 0.0, 1.0], (cell.n_arms, 1)),
                      tcp_rotations=np.asarray(tcp_rot_base), jacobians=tuple(jac_base),
                      residual_min=tuple(cell.tau_min - gi for gi in g),
                      residual_max=tuple(cell.tau_max - gi for gi in g))
    lam = split_tick(tick, SplitSettings(strategy=ADAPTIVE, mass=cell.mass, demand=weight, grasps=tuple(grasps),
                                         torque_reserve=cell.torque_reserve)).shares
    for strategy in VERTICAL_STRATEGIES:
        shares = lam if strategy == ADAPTIVE else split_load(f_max, weight, strategy, cell.constant_shares).shares
        vertical[strategy] = carriable_mass(f_max, shares * weight, cell.mass)
        forces = np.zeros((cell.n_arms, 3))
        forces[:, 2] = shares * cell.gravity             # per kg, +z of each (upright) base
        moments = capacity_core.balancing_moments(forces, tcp_rot_base, grasps)
        w = np.hstack((forces, moments))
        mass[strategy] = _mass_of_wrenches(jac_base, g, w, cell.tau_min + cell.torque_reserve,
                                           cell.tau_max - cell.torque_reserve, tcp_rot_base, cell.grasp_set)
    if optimal:
        mass[OPTIMAL] = _optimal_mass(cell, jac_base, g, tcp_rot_base)
    return lam, mass, vertical


# --------------------------------------------------------------------------- reference


def model_spec(cell: CellModel) -> ModelSpec:
    """The ``dual_arm_sim`` model description of ``cell`` (what the reference builds its MuJoCo model from)."""
    arms = tuple(ArmSpec(name=n, prefix=cell.prefixes[i],
                         base_position=tuple(float(v) for v in cell.base_pos[i]),
                         base_yaw=float(cell.base_yaw[i]),
                         grasp_position=tuple(float(v) for v in cell.grasp_pos[i]),
                         grasp_rpy=tuple(float(v) for v in cell.grasp_rpy[i]))
                 for i, n in enumerate(cell.arms))
    return ModelSpec(arms=arms, obj=ObjectSpec(mass=cell.mass,
                                               size=tuple(float(v) for v in cell.object_size)))


def map_line_reference(cell: CellModel, positions, yaws, q_start=None, *, optimal: bool = False,
                       tol: float = 1e-10, ik_null_tol: float = 1e-10, max_iter: int = 300,
                       limit_tol: float = 1e-6, null_tol: float = 1e-6) -> LineResult:
    """:func:`map_line` in slow pure Python from the project's existing pieces: the oracle.

    MuJoCo model of ``dual_arm_sim.model.build_model`` and its IK
    (:func:`dual_arm_sim.kinematics.solve_arm_ik` on each arm's grasp target, pose tolerance
    ``tol``, posture-step tolerance ``ik_null_tol``, ``max_iter`` iterations), pinocchio
    capacities (``capacity_core.arm_capacity_along``), and
    ``capacity_core.balancing_moments`` / ``split_load`` / ``carriable_mass`` /
    ``optimal_split`` for the masses. A pose is reachable when every arm's final pose error is
    <= :data:`REACH_TOL`, its posture residual <= ``null_tol`` and every joint is more than
    ``limit_tol`` rad inside its limits.
    """

    pos, yaw, q0 = _check_line(cell, positions, yaws, q_start)
    n, a = pos.shape[0], cell.n_arms
    out = _empty_result(n, a, optimal)
    built = build_model(model_spec(cell))
    data = mujoco.MjData(built.model)
    robot = capacity_core.load_robot('panda')
    pin_data = robot.model.createData()
    posture = {name: cell.q_posture[i] for i, name in enumerate(cell.arms)}
    k_post = cell.kn / cell.kn.max()
    jacp = np.zeros((3, built.model.nv))
    jacr = np.zeros((3, built.model.nv))
    start = {name: q0[i] for i, name in enumerate(cell.arms)}
    for p in range(n):
        rot_obj = quat_to_mat(yaw_quat(yaw[p]))
        ok = True
        q = np.zeros((a, 7))
        for i, name in enumerate(cell.arms):
            arm = built.arms[name]
            pos_t, rot_t = grasp_target(pos[p], rot_obj, arm)
            q[i], err = solve_arm_ik(built.model, data, arm, pos_t, rot_t, start[name],
                                     posture[name], cell.kn, tol=tol, null_tol=ik_null_tol,
                                     max_iter=max_iter)
            data.qpos[arm.qpos_adr] = q[i]
            mujoco.mj_kinematics(built.model, data)
            mujoco.mj_comPos(built.model, data)
            J = tcp_jacobian(built.model, data, arm, jacp, jacr)
            null = np.eye(7) - np.linalg.pinv(J) @ J
            out.null_residual[p, i] = np.linalg.norm(null @ (k_post * (cell.q_posture[i] - q[i])))
            out.ik_error[p] = err if i == 0 else max(out.ik_error[p], err)
            ok &= bool(err <= REACH_TOL and out.null_residual[p, i] <= null_tol
                       and np.all(q[i] > cell.q_min + limit_tol)
                       and np.all(q[i] < cell.q_max - limit_tol))
        if not ok:
            start = {name: cell.q_posture[i] for i, name in enumerate(cell.arms)}
            continue
        start = {name: q[i] for i, name in enumerate(cell.arms)}
        out.reachable[p] = True
        out.q[p] = q
        jac, g, rot = np.zeros((a, 6, 7)), np.zeros((a, 7)), np.zeros((a, 3, 3))
        for i in range(a):
            # the base frame is upright: world +z is +z of every base
            out.f_max[p, i] = capacity_core.arm_capacity_along(robot, pin_data, q[i], (0.0, 0.0, 1.0)).max_force
            jac[i] = pin.computeFrameJacobian(robot.model, pin_data, q[i], robot.tip_frame_id,
                                              pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            pin.framesForwardKinematics(robot.model, pin_data, q[i])
            rot[i] = pin_data.oMf[robot.tip_frame_id].rotation
            g[i] = pin.computeGeneralizedGravity(robot.model, pin_data, q[i])
        lam, mass, vertical = _strategy_masses(cell, out.f_max[p], jac, g, rot, optimal)
        out.share_adaptive[p] = lam
        for s, v in mass.items():
            out.mass[s][p] = v
        for s, v in vertical.items():
            out.mass_vertical[s][p] = v
    return out


DEFAULT_SETTINGS = {'tol': 1e-10, 'null_tol': 1e-9, 'limit_tol': 1e-6, 'null_reach_tol': 1e-6,
                    'max_iter': 300, 'switch_err': 1e-2, 'switch_null': 1e-2, 'stall_iter': 40,
                    'stall_iter_cold': 120}
"""Keyword arguments of :func:`map_line`: pose / posture tolerances of the IK's stop (m+rad, rad),
how far inside its limits a joint must end (rad), the posture residual of a reachable pose, the
iteration cap, when the IK switches from solve_arm_ik's iteration to Newton's method, and after
how many iterations without a 1 % gain on its best pose error (above 1 mm) an IK gives up (out
of reach; 0: never, run to max_iter like solve_arm_ik), warm-started or from the posture (whose
path can wander for longer before it converges)."""


def _settings(kwargs) -> np.ndarray:
    from . import _map_kernels as kernels     # numba: loaded when a map is computed, not on import

    unknown = set(kwargs) - set(DEFAULT_SETTINGS)
    if unknown:
        raise TypeError(f'map_line: unknown keyword(s) {sorted(unknown)}; '
                        f'known: {sorted(DEFAULT_SETTINGS)}')
    opts = {**DEFAULT_SETTINGS, **kwargs}
    out = np.zeros(kernels.N_SETTINGS)
    out[kernels.S_TOL], out[kernels.S_NULL_TOL] = opts['tol'], opts['null_tol']
    out[kernels.S_LIMIT_TOL], out[kernels.S_REACH_TOL] = opts['limit_tol'], REACH_TOL
    out[kernels.S_NULL_REACH_TOL], out[kernels.S_MAX_ITER] = opts['null_reach_tol'], opts['max_iter']
    out[kernels.S_SWITCH_ERR], out[kernels.S_SWITCH_NULL] = opts['switch_err'], opts['switch_null']
    out[kernels.S_STALL_ITER], out[kernels.S_STALL_ITER_COLD] = opts['stall_iter'], opts['stall_iter_cold']
    return out


def map_line(cell: CellModel, positions, yaws, q_start=None, *, optimal: bool = False,
             **kwargs) -> LineResult:
    """The map along one line of object poses (visited in order, IK warm-started); compiled.

    Parameters
    ----------
    cell : CellModel
    positions : (N, 3) array_like, m, object centre of mass, world
    yaws : (N,) array_like, rad, object yaw (the object is level)
    q_start : (A, 7) array_like, optional
        Start of the first pose's IK (default: the posture); later poses start from the
        previous reachable pose, or from the posture after an unreachable one.
    optimal : bool
        Also the wrench-optimal LP's mass (about 1 ms per pose, Python).
    **kwargs
        IK settings, see :data:`DEFAULT_SETTINGS`.

    Returns
    -------
    LineResult
        A pose is reachable when every arm's IK ends with a pose error <= :data:`REACH_TOL`, a
        posture residual <= ``null_reach_tol`` and every joint more than ``limit_tol`` inside
        its limits. The numba kernels release the GIL: threads run lines in parallel.
    """
    from . import _map_kernels as kernels     # numba: loaded when a map is computed, not on import

    pos, yaw, q0 = _check_line(cell, positions, yaws, q_start)
    settings = _settings(kwargs)
    n, a = pos.shape[0], cell.n_arms
    out = _empty_result(n, a, optimal)
    reach = np.zeros(n, dtype=np.uint8)
    mass = np.empty((n, 2))
    vertical = np.empty((n, 2))
    shape = (n, a) if optimal else (0, a)
    jac = np.empty(shape + (6, 7))
    grav = np.empty(shape + (7,))
    rot = np.empty(shape + (3, 3))
    f = [np.ascontiguousarray(v, dtype=float) for v in (
        cell.base_pos, cell.base_rot, cell.grasp_pos, cell.grasp_rot, cell.q_posture, cell.kn,
        cell.q_min, cell.q_max, cell.tau_min, cell.tau_max, cell.joint_pos, cell.joint_rot,
        cell.link_mass, cell.link_com, cell.tip_pos, cell.tip_rot)]
    kernels.map_line_kernel(*f, float(cell.gravity), np.ascontiguousarray(cell.constant_shares, float),
                      pos, yaw, q0, q_start is not None, settings, out.q, out.ik_error, reach,
                      out.null_residual, out.iterations, out.f_max, out.share_adaptive, mass,
                      vertical, bool(optimal), jac, grav, rot, np.ascontiguousarray(cell.grasp_A, float),
                      np.ascontiguousarray(cell.grasp_b, float), float(cell.mass), float(cell.torque_reserve))
    out.reachable = reach.astype(bool)
    for s, name in enumerate(VERTICAL_STRATEGIES):
        out.mass[name] = mass[:, s]
        out.mass_vertical[name] = vertical[:, s]
    if optimal:
        for p in np.flatnonzero(out.reachable):
            out.mass[OPTIMAL][p] = _optimal_mass(cell, jac[p], grav[p], rot[p])
    return out


def warmup() -> float:
    """Compile (or load from the cache) the map kernel for the argument types ``capacity_map`` passes, so no map
    pays it in its first line (the setup calls this). Returns the seconds spent."""

    t0 = time.perf_counter()
    cell = cell_from_config(load_config())
    positions = np.array([[0.5, 0.0, 0.4], [0.55, 0.0, 0.4]])
    for optimal in (False, True):
        line = map_line(cell, positions, np.zeros(len(positions)), optimal=optimal)
        map_line(cell, positions, np.zeros(len(positions)), q_start=line.q[0], optimal=optimal)
    return time.perf_counter() - t0

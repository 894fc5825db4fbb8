"""Capacity-aware redundancy of one 7-joint arm: a posture target up its own capacity, off its joint limits.

The posture node (``capacity_ros.posture_node``) runs it on every joint state; the benchmarks and the simulation
tests run it directly. No ROS.

Each update (:meth:`PostureOptimizer.step`), at the sample's joint angles q:

- ``n``: the unit null vector of the 6 x 7 tip Jacobian (the Panda's one self-motion direction:
  ``q + s n`` leaves the hand where it is, to first order);
- objective ``f(q) = F_max(q) - limit_weight * sum_j max(0, 1 - d_j / limit_margin)^2``:
  ``F_max`` the residual capacity along ``direction`` (``capacity_core.arm_capacity_along``,
  gravity included, N), ``d_j`` joint j's distance to its nearer position limit (rad);
- gradient ``df/ds`` by central differences ``(f(q + h n) - f(q - h n)) / 2h`` (``fd_step`` h);
- step ``s = clip(gain * df/ds, +-max_step)``, shortened so no joint enters the last
  ``limit_guard`` rad before its limit, halved (``line_search`` times at most) until ``f`` rises,
  else 0;
- the lead: while the gradient keeps its sign, ``s`` adds to the lead the last target had ahead of
  q along n (``n . (q_target_prev - q)``), bounded by ``max_lead``: the controller's posture spring
  (20 Nm/rad on joints 1-4 in ``sim.yaml``) needs ~0.1 rad of offset to overcome the joints'
  uncompensated stiction, more than one bounded step; a sign change or ``s = 0`` drops it;
- ``q_target = q + lead n``, then ``tcp_correction`` Gauss-Newton iterations that put the tip frame back
  exactly where it was at q (the second-order drift of a finite step along the curved
  self-motion manifold).
"""
import dataclasses
import math

import numpy as np
import pinocchio as pin

from capacity_core.capacity import arm_capacity_along

__all__ = ['PostureOptimizer', 'PostureStep']


@dataclasses.dataclass(frozen=True)
class PostureStep:
    """One update of :class:`PostureOptimizer` (arrays in the robot's joint order)."""

    q: np.ndarray              # the sample's joint angles (rad)
    q_target: np.ndarray       # the posture target (rad)
    null_vector: np.ndarray    # unit null vector of the 6 x n tip Jacobian at q
    s: float                   # rad, this update's gradient step along null_vector (0: none)
    lead: float                # rad, q_target - q along null_vector (s plus the previous lead)
    gradient: float            # df/ds at q (N/rad)
    objective: float           # f(q) (N)
    objective_target: float    # f(q_target) (N)
    capacity: float            # F_max(q) along the direction (N)
    barrier: float             # the joint-limit penalty at q (N, >= 0)
    sigma_min: float           # smallest singular value of the 6 x n Jacobian (near 0: singular)
    tcp_drift: float           # m, |tip position(q_target) - tip position(q)|


class PostureOptimizer:
    """Null-space ascent of capacity minus a joint-limit barrier (see the module doc); no ROS."""

    def __init__(self, robot, direction=(0.0, 0.0, 1.0), gain=0.01, max_step=0.05, fd_step=1e-3,
                 limit_margin=0.3, limit_weight=50.0, limit_guard=0.02, line_search=4, tcp_correction=2,
                 max_lead=0.3):
        self.robot = robot
        self.data = robot.create_data()
        if robot.n != robot.model.nq or robot.n < 7:
            raise ValueError(f'robot {robot.name!r} has {robot.n} joints: a null space of the 6-D tip '
                             'Jacobian needs at least 7')
        self.direction = tuple(float(v) for v in direction)
        self.gain, self.max_step, self.fd_step = float(gain), float(max_step), float(fd_step)
        self.limit_margin, self.limit_weight = float(limit_margin), float(limit_weight)
        self.limit_guard = float(limit_guard)
        self.line_search, self.tcp_correction = int(line_search), int(tcp_correction)
        self.max_lead = float(max_lead)
        self.q_min = np.asarray(robot.q_min, dtype=float)
        self.q_max = np.asarray(robot.q_max, dtype=float)
        self._frame = robot.tip_frame_id

    # ------------------------------------------------------------------ the objective
    def capacity(self, q):
        return float(arm_capacity_along(self.robot, self.data, q, self.direction).max_force)

    def barrier(self, q):
        d = np.minimum(q - self.q_min, self.q_max - q)
        x = np.clip(1.0 - d / self.limit_margin, 0.0, None)
        return float(self.limit_weight * np.sum(x * x))

    def objective(self, q):
        """f(q) = F_max(q) - barrier(q) (N)."""
        q = np.asarray(q, dtype=float)
        return self.capacity(q) - self.barrier(q)

    # ------------------------------------------------------------------ kinematics
    def jacobian(self, q, frame=pin.LOCAL_WORLD_ALIGNED):
        return pin.computeFrameJacobian(self.robot.model, self.data, q, self._frame, frame)

    def tip_placement(self, q):
        pin.framesForwardKinematics(self.robot.model, self.data, q)
        return pin.SE3(self.data.oMf[self._frame])

    def null_vector(self, q):
        """Unit null vector of the 6 x n tip Jacobian at q (sign: its largest entry > 0) and sigma_min."""
        _, sv, vt = np.linalg.svd(self.jacobian(q))
        n = vt[-1].copy()
        if n[np.argmax(np.abs(n))] < 0.0:
            n = -n
        return n, float(sv[-1])

    def correct_tip(self, q_target, placement):
        """Gauss-Newton on the tip pose error (LOCAL frame) back to ``placement``."""
        q = np.array(q_target, dtype=float)
        for _ in range(self.tcp_correction):
            err = pin.log6(self.tip_placement(q).actInv(placement)).vector
            if not np.linalg.norm(err) > 1e-13:
                break
            J = pin.computeFrameJacobian(self.robot.model, self.data, q, self._frame, pin.LOCAL)
            q = q + np.linalg.lstsq(J, err, rcond=None)[0]
        return q

    def _step_bounds(self, q, n):
        """The s interval keeping every joint out of its guard band (or, if in it, not deeper)."""
        lo_q = np.minimum(self.q_min + self.limit_guard, q)
        hi_q = np.maximum(self.q_max - self.limit_guard, q)
        s_lo, s_hi = -math.inf, math.inf
        for j in range(q.size):
            if abs(n[j]) < 1e-12:
                continue
            a, b = (lo_q[j] - q[j]) / n[j], (hi_q[j] - q[j]) / n[j]
            a, b = min(a, b), max(a, b)
            s_lo, s_hi = max(s_lo, a), min(s_hi, b)
        return min(s_lo, 0.0), max(s_hi, 0.0)

    # ------------------------------------------------------------------ one update
    def step(self, q, previous_target=None):
        """The posture target for the sample q (ValueError for a wrong shape or non-finite q).

        ``previous_target``: the last target published (None: none), whose lead along the null
        vector ahead of q the new step adds to (see the module doc).
        """
        q = np.array(q, dtype=float).reshape(-1)
        if q.shape != (self.robot.n,) or not np.all(np.isfinite(q)):
            raise ValueError(f'q must be {self.robot.n} finite joint angles, got {q.tolist()}')
        n, sigma_min = self.null_vector(q)
        cap = self.capacity(q)
        bar = self.barrier(q)
        f0 = cap - bar
        h = self.fd_step
        grad = (self.objective(q + h * n) - self.objective(q - h * n)) / (2.0 * h)
        s = 0.0
        f1 = f0
        if math.isfinite(grad) and math.isfinite(f0):
            s_lo, s_hi = self._step_bounds(q, n)
            s = min(max(self.gain * grad, -self.max_step, s_lo), self.max_step, s_hi)
            for k in range(self.line_search + 1):
                if s == 0.0:
                    break
                f1 = self.objective(q + s * n)
                if f1 > f0 or self.line_search == 0:
                    break
                if k == self.line_search:
                    s, f1 = 0.0, f0
                    break
                s *= 0.5
        lead = s
        if s != 0.0 and previous_target is not None and self.max_lead > 0.0:
            lead0 = float(n @ (np.asarray(previous_target, dtype=float) - q))
            if math.isfinite(lead0) and lead0 * s > 0.0:     # same direction: the lead builds up
                s_lo, s_hi = self._step_bounds(q, n)
                lead = min(max(lead0 + s, -self.max_lead, s_lo), self.max_lead, s_hi)
                if abs(lead) < abs(s):
                    lead = s
        q_target = q + lead * n
        if lead != 0.0 and self.tcp_correction > 0:
            placement = self.tip_placement(q)
            q_target = np.clip(self.correct_tip(q_target, placement), self.q_min, self.q_max)
            f1 = self.objective(q_target)
        drift = float(np.linalg.norm(self.tip_placement(q_target).translation - self.tip_placement(q).translation))
        return PostureStep(q=q, q_target=q_target, null_vector=n, s=float(s), lead=float(lead), gradient=float(grad),
                           objective=float(f0), objective_target=float(f1), capacity=cap, barrier=bar,
                           sigma_min=sigma_min, tcp_drift=drift)

"""How the hands hold the object, measured every step: the grasp wrench, its ratio to the grasp
wrench set, the handle's slip in the fingers, and the grasp's failure.

Per arm and per 1 ms step (:func:`dual_arm_sim._kernels.grasp_monitor`, compiled):

- **grasp wrench**: what the hand applies on the object — the object free joint's part of
  ``J_efc^T f_efc`` over the rows of that hand's grasp (the fixture's weld, or the gripper's pad
  contacts) — in the TCP frame (z approach, y the fingers' closing axis), the moment about the TCP;
- **ratio**: ``max_k A_k w / b_k`` over the grasp wrench set of the object description
  (:func:`capacity_core.grasp_wrench_set`; <= 1 inside);
- **slip**: the handle frame (the object's pose times the grasp pose) relative to the TCP, against
  the same relative pose when the grasp closed (mm, deg).

Failures (``GraspMonitorSpec`` bounds, ``sim.yaml`` ``grasp_monitor:``), latched, a worse one
replacing a milder one: ``slip`` (beyond ``slip_max_mm`` or ``slip_max_deg``), ``overload`` (the
fixture only: ratio > 1, the adapter's declared limit broken; a gripper's contacts cannot carry more
than their friction, they slip), ``dropped`` (slip beyond ``drop_slip_mm``, or no pad contact for
``drop_time``).
"""

from __future__ import annotations

import dataclasses
from typing import Dict, Optional, Sequence

import mujoco
import numpy as np

from . import _kernels as K
from .kinematics import quat_to_mat
from .model import FIXTURE, PARALLEL_GRIPPER, BuiltModel

__all__ = ['GraspMonitorSpec', 'GraspMonitor', 'GraspReading', 'FAILURES', 'NONE', 'SLIP', 'OVERLOAD',
           'DROPPED', 'close_grippers']

NONE, SLIP, OVERLOAD, DROPPED = 'none', 'slip', 'overload', 'dropped'
FAILURES = (NONE, SLIP, OVERLOAD, DROPPED)     # index = the kernel's GRASP_* code (severity)


@dataclasses.dataclass(frozen=True)
class GraspMonitorSpec:
    """When a grasp has failed (``sim.yaml`` ``grasp_monitor:``)."""

    slip_max_mm: float = 2.0       # mm, the handle's motion in the fingers a carried object may have
    slip_max_deg: float = 1.0      # deg, its rotation in the fingers
    drop_slip_mm: float = 20.0     # mm: beyond this the handle has left the fingers (dropped)
    drop_time: float = 0.05        # s without any pad contact: dropped

    def validate(self) -> None:
        for name in ('slip_max_mm', 'slip_max_deg', 'drop_slip_mm', 'drop_time'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f'grasp_monitor.{name} must be > 0, got {value}')
        if self.drop_slip_mm <= self.slip_max_mm:
            raise ValueError(f'grasp_monitor.drop_slip_mm ({self.drop_slip_mm}) must exceed slip_max_mm '
                             f'({self.slip_max_mm})')


@dataclasses.dataclass(frozen=True)
class GraspReading:
    """One arm's grasp now: ``wrench`` (6,) N, Nm (TCP frame, about the TCP), ``ratio``, slip (mm,
    deg), the pads' contact points (0 with the fixture), and, since the last
    :meth:`GraspMonitor.take_interval`, the max ratio and slip; ``failure``: the latched failure."""

    wrench: np.ndarray
    ratio: float
    slip_mm: float
    slip_deg: float
    contacts: int
    max_ratio: float
    max_slip_mm: float
    max_slip_deg: float
    failure: str


def close_grippers(built: BuiltModel, data: mujoco.MjData) -> None:
    """Fingers on the handles (each finger at half the handle's width) and the grip motors on."""
    grasp = built.spec.grasp
    if built.spec.grasp_type != PARALLEL_GRIPPER:
        return
    for arm in built.arms.values():
        data.qpos[arm.finger_qpos_adr] = 0.5 * float(grasp.handle_width)
        data.qvel[arm.finger_dof_adr] = 0.0
        data.ctrl[arm.grip_actuator] = -float(grasp.grip_force)


class GraspMonitor:
    """Measures every arm's grasp each step (see the module doc); arrays stacked over ``arm_names``.

    Parameters
    ----------
    built : the compiled model (its ``spec.grasp``: the object description's grasp)
    arm_names : the arms in the order of the stacked arrays
    spec : failure bounds
    wrench_set : object with ``A`` (k, 6), ``b`` (k,) — the grasp wrench set in the TCP frame
        (``capacity_core.grasp_wrench_set``); None: no set (ratio reported as 0)
    """

    def __init__(self, built: BuiltModel, arm_names: Sequence[str], spec: GraspMonitorSpec = GraspMonitorSpec(),
                 wrench_set=None):
        m = built.model
        self.built, self.model = built, m
        self.arm_names = tuple(arm_names)
        self.spec = spec
        self.grasp_type = built.spec.grasp_type
        arms = [built.arms[n] for n in self.arm_names]
        na = len(arms)
        self._eq_arm = np.full(max(1, m.neq), -1, dtype=np.int64)
        self._geom_arm = np.full(max(1, m.ngeom), -1, dtype=np.int64)
        for k, a in enumerate(arms):
            if a.weld_eq >= 0:
                self._eq_arm[a.weld_eq] = k
            self._geom_arm[a.pad_geoms] = k
        self._gripper = self.grasp_type == PARALLEL_GRIPPER
        self._no_geoms = np.zeros((0, 2), dtype=np.int32)
        self._tcp = np.array([a.tcp_body for a in arms], dtype=np.int64)
        self._gpos = np.array([a.grasp_position for a in arms])
        self._grot = np.array([quat_to_mat(a.grasp_quat) for a in arms])
        self._ref_pos = np.zeros((na, 3))
        self._ref_rot = np.tile(np.eye(3), (na, 1, 1))
        if wrench_set is None:
            self.A, self.b = np.zeros((1, 6)), np.ones(1)
        else:
            self.A = np.ascontiguousarray(wrench_set.A, dtype=float)
            self.b = np.ascontiguousarray(wrench_set.b, dtype=float)
        dt = m.opt.timestep
        self._params = np.zeros(K.N_GRASP_PARAMS)
        self._params[K.G_SLIP_MM] = spec.slip_max_mm
        self._params[K.G_SLIP_DEG] = spec.slip_max_deg
        self._params[K.G_DROP_MM] = spec.drop_slip_mm
        self._params[K.G_DROP_STEPS] = round(spec.drop_time / dt) if self._gripper else 0.0
        self._params[K.G_OVERLOAD] = 1.0 if (self.grasp_type == FIXTURE and wrench_set is not None) else 0.0
        self.wrench = np.zeros((na, 6))
        self.ratio = np.zeros(na)
        self.slip_mm = np.zeros(na)
        self.slip_deg = np.zeros(na)
        self.contacts = np.zeros(na, dtype=np.int64)
        self._no_contact = np.zeros(na, dtype=np.int64)
        self.interval_max = np.zeros((na, 3))
        self.run_max = np.zeros((na, 3))
        self.failure = np.zeros(na, dtype=np.int64)
        self.failure_time = np.full(na, np.nan)
        self._last_failure = np.zeros(na, dtype=np.int64)

    def set_reference(self, data: mujoco.MjData) -> None:
        """The grasp has closed: slip is measured from the handles' poses in the fingers now."""
        po, Ro = data.xpos[self.built.object_body], data.xmat[self.built.object_body].reshape(3, 3)
        for k, tcp in enumerate(self._tcp):
            Rt = data.xmat[tcp].reshape(3, 3)
            self._ref_pos[k] = Rt.T @ (po + Ro @ self._gpos[k] - data.xpos[tcp])
            self._ref_rot[k] = Rt.T @ Ro @ self._grot[k]

    def update(self, data: mujoco.MjData, monitoring: bool = True) -> bool:
        """Measure after a physics step (``efc_force`` of that step); returns True when a failure
        got worse in it (its time is kept in :attr:`failure_time`)."""
        con = data.contact.geom if (self._gripper and data.ncon) else self._no_geoms
        K.grasp_monitor(data.efc_type, data.efc_id, data.efc_force, data.efc_J, self.model.nv, con,
                        self._eq_arm, self._geom_arm, data.xpos, data.xmat, self.built.object_body,
                        self.built.object_dof_adr, self._tcp, self._gpos, self._grot, self._ref_pos,
                        self._ref_rot, self.A, self.b, self._params, monitoring, self.wrench, self.ratio,
                        self.slip_mm, self.slip_deg, self.contacts, self._no_contact, self.interval_max,
                        self.run_max, self.failure)
        if monitoring and (self.failure != self._last_failure).any():
            changed = self.failure != self._last_failure
            self.failure_time[changed] = data.time
            self._last_failure[:] = self.failure
            return True
        return False

    def failure_name(self, k: int) -> str:
        return FAILURES[int(self.failure[k])]

    def reading(self, k: int) -> GraspReading:
        return GraspReading(wrench=self.wrench[k].copy(), ratio=float(self.ratio[k]),
                            slip_mm=float(self.slip_mm[k]), slip_deg=float(self.slip_deg[k]),
                            contacts=int(self.contacts[k]), max_ratio=float(self.interval_max[k, 0]),
                            max_slip_mm=float(self.interval_max[k, 1]),
                            max_slip_deg=float(self.interval_max[k, 2]), failure=self.failure_name(k))

    def take_interval(self) -> Dict[str, GraspReading]:
        """Every arm's reading, then the interval maxima restart from the current values."""
        out = {n: self.reading(k) for k, n in enumerate(self.arm_names)}
        self.interval_max[:, 0] = self.ratio
        self.interval_max[:, 1] = self.slip_mm
        self.interval_max[:, 2] = self.slip_deg
        return out


def wrench_set_of(grasp) -> Optional[object]:
    """The grasp wrench set of an object description's grasp (None without one)."""
    if grasp is None:
        return None
    import capacity_core
    return capacity_core.grasp_wrench_set(grasp)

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

from . import _kernels as kernels
from .grasp_monitor_spec import GraspMonitorSpec
from .kinematics import quat_to_mat
from .model import FIXTURE, PARALLEL_GRIPPER, BuiltModel

__all__ = ['GraspMonitorSpec', 'GraspMonitor', 'GraspReading', 'FAILURES', 'NONE', 'SLIP', 'OVERLOAD',
           'DROPPED', 'close_grippers']

NONE, SLIP, OVERLOAD, DROPPED = 'none', 'slip', 'overload', 'dropped'
FAILURES = (NONE, SLIP, OVERLOAD, DROPPED)     # index = the kernel's GRASP_* code (severity)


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
        # owner: equality id -> arm, then geom id -> arm (the pads), -1: none
        self._owner = np.full(m.neq + m.ngeom, -1, dtype=np.int64)
        for k, a in enumerate(arms):
            if a.weld_eq >= 0:
                self._owner[a.weld_eq] = k
            self._owner[m.neq + a.pad_geoms] = k
        self._gripper = self.grasp_type == PARALLEL_GRIPPER
        self._no_geoms = np.zeros((0, 2), dtype=np.int32)
        if wrench_set is None:
            self.A, self.b = np.zeros((1, 6)), np.ones(1)
        else:
            self.A = np.ascontiguousarray(wrench_set.A, dtype=float)
            self.b = np.ascontiguousarray(wrench_set.b, dtype=float)
        dt = m.opt.timestep
        self._params = np.zeros(kernels.N_GRASP_PARAMS)
        self._params[kernels.G_SLIP_MM] = spec.slip_max_mm
        self._params[kernels.G_SLIP_DEG] = spec.slip_max_deg
        self._params[kernels.G_DROP_MM] = spec.drop_slip_mm
        self._params[kernels.G_DROP_STEPS] = round(spec.drop_time / dt) if self._gripper else 0.0
        self._params[kernels.G_OVERLOAD] = 1.0 if (self.grasp_type == FIXTURE and wrench_set is not None) else 0.0
        self._params[kernels.G_NEQ] = m.neq
        # the kernel's state: per-arm float rows (kernels.GS_*) and int rows (kernels.GI_*); the attributes are views
        self._fs = np.zeros((na, kernels.N_GS))
        self._ints = np.zeros((na, kernels.N_GI), dtype=np.int64)
        self._ints[:, kernels.GI_TCP] = [a.tcp_body for a in arms]
        self._fs[:, kernels.GS_GRASP_POS:kernels.GS_GRASP_POS + 3] = [a.grasp_position for a in arms]
        self._fs[:, kernels.GS_GRASP_ROT:kernels.GS_GRASP_ROT + 9] = [quat_to_mat(a.grasp_quat).reshape(-1)
                                                                      for a in arms]
        self._fs[:, kernels.GS_REF_ROT:kernels.GS_REF_ROT + 9] = np.eye(3).reshape(-1)
        self.wrench = self._fs[:, kernels.GS_WRENCH:kernels.GS_WRENCH + 6]
        self.ratio = self._fs[:, kernels.GS_RATIO]
        self.slip_mm = self._fs[:, kernels.GS_SLIP_MM]
        self.slip_deg = self._fs[:, kernels.GS_SLIP_DEG]
        self.interval_max = self._fs[:, kernels.GS_INTERVAL_MAX:kernels.GS_INTERVAL_MAX + 3]
        self.run_max = self._fs[:, kernels.GS_RUN_MAX:kernels.GS_RUN_MAX + 3]
        self.contacts = self._ints[:, kernels.GI_CONTACTS]
        self.failure = self._ints[:, kernels.GI_FAILURE]
        self.failure_time = np.full(na, np.nan)
        self._last_failure = np.zeros(na, dtype=np.int64)
        self._sparse = bool(mujoco.mj_isSparse(m))
        self._index = np.zeros(kernels.N_GX, dtype=np.int64)
        self._index[[kernels.GX_SPARSE, kernels.GX_NV, kernels.GX_OBJ, kernels.GX_ODOF]] = (
            self._sparse, m.nv, built.object_body, built.object_dof_adr)
        self._scratch = np.zeros((na, 6))
        self._no_index = np.zeros(0, dtype=np.int32)     # the sparse rows' tables, unread with a dense Jacobian
        self._views = None      # (data, its xpos, xmat): fixed for an MjData's life
        self._obj = int(built.object_body)

    def set_reference(self, data: mujoco.MjData) -> None:
        """The grasp has closed: slip is measured from the handles' poses in the fingers now."""
        po, Ro = data.xpos[self._obj], data.xmat[self._obj].reshape(3, 3)
        for k in range(len(self.arm_names)):
            tcp = self._ints[k, kernels.GI_TCP]
            Rt = data.xmat[tcp].reshape(3, 3)
            gp = self._fs[k, kernels.GS_GRASP_POS:kernels.GS_GRASP_POS + 3]
            Rg = self._fs[k, kernels.GS_GRASP_ROT:kernels.GS_GRASP_ROT + 9].reshape(3, 3)
            self._fs[k, kernels.GS_REF_POS:kernels.GS_REF_POS + 3] = Rt.T @ (po + Ro @ gp - data.xpos[tcp])
            self._fs[k, kernels.GS_REF_ROT:kernels.GS_REF_ROT + 9] = (Rt.T @ Ro @ Rg).reshape(-1)

    def update(self, data: mujoco.MjData, monitoring: bool = True) -> bool:
        """Measure after a physics step (``efc_force`` of that step); returns True when a failure
        got worse in it (its time is kept in :attr:`failure_time`)."""
        con = data.contact.geom if (self._gripper and data.ncon) else self._no_geoms
        views = self._views
        if views is None or views[0] is not data:
            views = self._views = (data, data.xpos, data.xmat)
        index = self._index
        if index[kernels.GX_MONITORING] != monitoring:
            index[kernels.GX_MONITORING] = monitoring
        if self._sparse:
            rownnz, rowadr, colind = data.efc_J_rownnz, data.efc_J_rowadr, data.efc_J_colind
        else:
            rownnz = rowadr = colind = self._no_index
        if not kernels.grasp_monitor(data.efc_type, data.efc_id, data.efc_force, data.efc_J, rownnz, rowadr, colind,
                                     con, views[1], views[2], self._owner, self.A, self.b, self._params, index,
                                     self._scratch, self._fs, self._ints):
            return False
        changed = self.failure != self._last_failure
        self.failure_time[changed] = data.time
        self._last_failure[:] = self.failure
        return True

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

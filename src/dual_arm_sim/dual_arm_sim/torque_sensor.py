"""The joints' link-side torque sensors: what a Panda's ``tau_J`` measures, from the simulation's forces.

A Panda measures each joint's torque between its gearbox and the link it drives (franka_ros2 publishes it
as ``joint_states`` effort). That torque is everything the drive side applies to the link: the motor's
torque, less the rotor's own inertia (MuJoCo's ``armature``, on the motor side) and the gearbox friction
(``frictionloss`` rows and the viscous ``damping``), plus the brakes (the start-up hold's joint equalities
and the reflex's raised friction). What the sensor does *not* include is exactly what an estimator wants
to see through it: gravity and inertia of the links and the wrench the grasped object applies on the
hand. Statically, ``tau_J = g(q) - J^T f_ext`` with ``f_ext`` the wrench on the hand, i.e. with the
core's convention (``J^T f = tau - tau_bias``, ``f`` the wrench the hand applies on the object)
``J^T f = tau_J - g(q)``.

:func:`link_torque` reads it from a MuJoCo state after ``mj_step`` / ``mj_forward`` (the constraint
forces of that state): ``qfrc_actuator + qfrc_passive - armature * qacc`` plus the constraint rows that
act on the drive (equalities in ``brake_eqs``, dof friction of the arm's dofs). A sensor offset (the
plant-mismatch case) is added by the caller. :func:`link_torques_all` is the same for every arm in one compiled
call (the simulation's 1 kHz sensing for the pair's controller), the offsets added; :class:`TorqueSensors` holds
its index tables.
"""

from __future__ import annotations

import mujoco
import numpy as np
from capacity_core.kernel_cache import KernelCache

# the cache rule of every kernel module (capacity_core.kernel_cache): keyed on this file alone
KERNEL_CACHE = KernelCache(__file__)
njit = KERNEL_CACHE.njit

__all__ = ['TorqueSensors', 'link_torque', 'link_torques_all']

_EQUALITY = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)
_FRICTION_DOF = int(mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF)


def _efc_jacobian(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """The constraint Jacobian (nefc, nv), dense whatever MuJoCo chose."""
    if mujoco.mj_isSparse(model):
        dense = np.zeros((data.nefc, model.nv))
        mujoco.mju_sparse2dense(dense, data.efc_J, data.efc_J_rownnz, data.efc_J_rowadr, data.efc_J_colind)
        return dense
    return data.efc_J.reshape(data.nefc, model.nv)


def link_torque(model: mujoco.MjModel, data: mujoco.MjData, dof_adr: np.ndarray, brake_eqs: np.ndarray,
                out: np.ndarray = None) -> np.ndarray:
    """(7,) Nm, the link-side joint torques of one arm (``dof_adr`` its dofs, ``brake_eqs`` its brake
    equalities) in the state ``data`` holds."""
    out = np.zeros(len(dof_adr)) if out is None else out
    dof_adr = np.asarray(dof_adr)
    out[:] = (data.qfrc_actuator[dof_adr] + data.qfrc_passive[dof_adr]
              - model.dof_armature[dof_adr] * data.qacc[dof_adr])
    n = data.nefc
    if n:
        kind, ident = data.efc_type[:n], data.efc_id[:n]
        rows = np.concatenate([_rows_of(kind, ident, _EQUALITY, brake_eqs, model.neq),
                               _rows_of(kind, ident, _FRICTION_DOF, dof_adr, model.nv)])
        if rows.size:
            out += _efc_jacobian(model, data)[rows][:, dof_adr].T @ data.efc_force[rows]
    return out


def _rows_of(kind, ident, constraint, ids, size):
    """The constraint rows of type ``constraint`` whose id is one of ``ids`` (< ``size``), in order (a lookup
    table, not np.isin: this runs at every state the sim reports)."""
    of_kind = np.flatnonzero(kind == constraint)
    if not of_kind.size or not len(ids):
        return of_kind[:0]
    wanted = np.zeros(size, dtype=bool)
    wanted[ids] = True
    return of_kind[wanted[ident[of_kind]]]


@njit(cache=True)
def link_torques_all(qfrc_actuator, qfrc_passive, armature, qacc, nefc, efc_type, efc_id, efc_force, efc_j,
                     rownnz, rowadr, colind, sparse, nv, dof_adr, eq_arm, dof_arm, dof_joint, offset, out):
    """:func:`link_torque` of every arm (``dof_adr`` (n, 7) their dofs) plus ``offset`` (n, 7) into ``out`` (n, 7):
    the constraint rows of the arm's brake equalities (``eq_arm[eq]`` = its arm, -1 none) and of its dofs'
    friction (``dof_arm[dof]``, ``dof_joint[dof]``: the dof's arm and joint, -1 none) projected on its dofs;
    ``efc_j`` MuJoCo's constraint Jacobian as stored (dense ``nefc * nv``, or ``sparse`` rows)."""
    for k in range(dof_adr.shape[0]):
        for j in range(dof_adr.shape[1]):
            d = dof_adr[k, j]
            out[k, j] = qfrc_actuator[d] + qfrc_passive[d] - armature[d] * qacc[d] + offset[k, j]
    for i in range(nefc):
        if efc_type[i] == _EQUALITY:
            arm = eq_arm[efc_id[i]]
        elif efc_type[i] == _FRICTION_DOF:
            arm = dof_arm[efc_id[i]]
        else:
            continue
        if arm < 0:
            continue
        f = efc_force[i]
        if sparse:
            for p in range(rowadr[i], rowadr[i] + rownnz[i]):
                c = colind[p]
                if dof_arm[c] == arm:
                    out[arm, dof_joint[c]] += efc_j[p] * f
        else:
            for j in range(dof_adr.shape[1]):
                out[arm, j] += efc_j[i * nv + dof_adr[arm, j]] * f


class TorqueSensors:
    """Every arm's link-side joint torque sensors, read in one compiled call (:func:`link_torques_all`).

    ``dof_adr`` (n, 7) the arms' dofs, ``brake_eqs`` their brake equalities (one sequence per arm), ``offset``
    (n, 7) Nm added to the readings (the plant mismatch's sensor offsets)."""

    def __init__(self, model: mujoco.MjModel, dof_adr, brake_eqs, offset):
        self.model = model
        self.dof_adr = np.ascontiguousarray(dof_adr, dtype=np.int64)
        self.eq_arm = np.full(max(model.neq, 1), -1, dtype=np.int64)
        self.dof_arm = np.full(model.nv, -1, dtype=np.int64)
        self.dof_joint = np.full(model.nv, -1, dtype=np.int64)
        for k, (dofs, eqs) in enumerate(zip(self.dof_adr, brake_eqs)):
            self.eq_arm[np.asarray(eqs, dtype=np.int64)] = k
            self.dof_arm[dofs] = k
            self.dof_joint[dofs] = np.arange(len(dofs))
        self.offset = np.ascontiguousarray(offset, dtype=float)
        self.sparse = bool(mujoco.mj_isSparse(model))
        self.out = np.zeros(self.dof_adr.shape)

    def read(self, data: mujoco.MjData, out: np.ndarray = None) -> np.ndarray:
        """(n, 7) Nm, the readings in the state ``data`` holds (after ``mj_step`` / ``mj_forward``), into ``out``
        ((n, 7) float64 C array; default :attr:`out`, overwritten by the next read)."""
        m = self.model
        out = self.out if out is None else out
        link_torques_all(data.qfrc_actuator, data.qfrc_passive, m.dof_armature, data.qacc, data.nefc, data.efc_type,
                         data.efc_id, data.efc_force, data.efc_J, data.efc_J_rownnz, data.efc_J_rowadr,
                         data.efc_J_colind, self.sparse, m.nv, self.dof_adr, self.eq_arm, self.dof_arm,
                         self.dof_joint, self.offset, out)
        return out

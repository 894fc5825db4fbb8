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
plant-mismatch case) is added by the caller.
"""

from __future__ import annotations

import mujoco
import numpy as np

__all__ = ['link_torque']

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

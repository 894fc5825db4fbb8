"""Franka-style safety reflex: an arm that breaks a limit stops, and its brakes engage.

Triggers (``ReflexEvent.reason``), checked every 1 ms control cycle:

- ``torque_limit``: a commanded joint torque above its limit (or NaN);
- ``joint_position_limit``: a joint at or beyond its URDF position limit (a real Panda stops there:
  the end stop must not carry the load for free);
- ``joint_velocity_limit``: a joint faster than its velocity limit;
- ``supervisor``: another arm of the pair stopped (one arm alone cannot carry a shared load, so a
  reflex on one stops both, as a dual-arm supervisor does).

On trigger the motors switch off (applied torque 0) and the brakes engage. Real brakes are
finite: the joint's friction torque is raised to the brake's holding torque (MuJoCo
``dof_frictionloss``), so a joint loaded beyond it slips — a stopped pair can let the object sink
onto the operator. The ideal hardware's brakes (``brake_torque`` inf) are joint equality
constraints that hold any torque. The arm stays stopped for the rest of the run (a real Panda
needs an error recovery); the run counts as failed.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional, Sequence

import mujoco
import numpy as np

from .model import JOINT_NAMES, N_JOINTS, ArmIndex

__all__ = ['ReflexEvent', 'Reflex', 'REASONS', 'TORQUE_LIMIT', 'JOINT_POSITION_LIMIT', 'JOINT_VELOCITY_LIMIT',
           'SUPERVISOR']

# ReflexEvent.reason (and capacity_msgs/ReflexEvent.reason on /<arm>/reflex)
TORQUE_LIMIT = 'torque_limit'
JOINT_POSITION_LIMIT = 'joint_position_limit'
JOINT_VELOCITY_LIMIT = 'joint_velocity_limit'
SUPERVISOR = 'supervisor'
REASONS = (TORQUE_LIMIT, JOINT_POSITION_LIMIT, JOINT_VELOCITY_LIMIT, SUPERVISOR)


@dataclasses.dataclass(frozen=True)
class ReflexEvent:
    """One reflex: when, which arm, which joint, the offending value and the limit it broke.

    ``demanded`` / ``limit`` are in Nm (torque_limit), rad (joint_position_limit) or rad/s
    (joint_velocity_limit); a supervisor stop names no joint (``''``, values 0).
    """

    time: float          # s, sim time of the control cycle that tripped
    arm: str
    joint: str           # URDF joint name, e.g. 'panda_joint2'
    demanded: float
    limit: float         # signed like ``demanded``
    reason: str = TORQUE_LIMIT

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)

    def describe(self) -> str:
        """What happened, in words with units (for the log)."""
        return {TORQUE_LIMIT: f'{self.joint} commanded {self.demanded:.2f} Nm exceeds the {self.limit:.2f} Nm limit',
                JOINT_POSITION_LIMIT: f'{self.joint} at {self.demanded:.4f} rad reached its {self.limit:.4f} rad '
                                        'position limit',
                JOINT_VELOCITY_LIMIT: f'{self.joint} at {self.demanded:.3f} rad/s exceeds its {self.limit:.3f} '
                                        'rad/s velocity limit',
                SUPERVISOR: 'the other arm stopped: the supervisor stops the pair'}[self.reason]


class Reflex:
    """Monitors one arm and brakes it on the first violation.

    Parameters
    ----------
    model, arm : the compiled model and the arm's index table
    brake_torque : (7,) Nm holding torque of the brakes (inf: ideal brakes, joint equalities)
    coulomb : (7,) Nm the joints' own Coulomb friction (kept when the brakes release)
    """

    def __init__(self, model: mujoco.MjModel, arm: ArmIndex,
                 brake_torque: Sequence[float] = (math.inf,) * N_JOINTS,
                 coulomb: Sequence[float] = (0.0,) * N_JOINTS):
        self.model = model
        self.arm = arm
        self.brake_torque = np.asarray(brake_torque, dtype=float)
        self.coulomb = np.asarray(coulomb, dtype=float)
        self.ideal_brakes = bool(np.all(np.isinf(self.brake_torque)))
        self.tripped = False
        self.holding = False      # recovered, its brakes not yet released (motors off)
        self.event: Optional[ReflexEvent] = None

    def check(self, data: mujoco.MjData, tau_cmd: np.ndarray, t: float) -> Optional[ReflexEvent]:
        """Trip (and brake) if any ``|tau_cmd| > tau_max``; returns the event when it trips now.

        The reported joint is the one with the largest ``|tau| / tau_max`` among the violators.
        """
        if self.tripped:
            return None
        ratio = np.abs(tau_cmd) / self.arm.tau_max
        j = int(np.argmax(ratio))
        if not ratio[j] > 1.0:          # also False for NaN: a NaN command trips below
            if np.all(np.isfinite(tau_cmd)):
                return None
            j = int(np.flatnonzero(~np.isfinite(tau_cmd))[0])
        demanded = float(tau_cmd[j])
        limit = float(np.copysign(self.arm.tau_max[j], demanded if np.isfinite(demanded) else 1.0))
        return self.trip(data, t, TORQUE_LIMIT, JOINT_NAMES[j], demanded, limit)

    def check_position(self, data: mujoco.MjData, j: int, t: float) -> ReflexEvent:
        """Trip: joint ``j`` is at or beyond its position limit."""
        q = float(data.qpos[self.arm.qpos_adr[j]])
        lo, hi = float(self.arm.q_min[j]), float(self.arm.q_max[j])
        return self.trip(data, t, JOINT_POSITION_LIMIT, JOINT_NAMES[j], q,
                         hi if abs(q - hi) < abs(q - lo) else lo)

    def check_velocity(self, data: mujoco.MjData, j: int, limit: float, t: float) -> ReflexEvent:
        """Trip: joint ``j`` moves faster than ``limit`` rad/s."""
        qd = float(data.qvel[self.arm.dof_adr[j]])
        return self.trip(data, t, JOINT_VELOCITY_LIMIT, JOINT_NAMES[j], qd, math.copysign(limit, qd))

    def trip(self, data: mujoco.MjData, t: float, reason: str, joint: str = '',
             demanded: float = 0.0, limit: float = 0.0) -> Optional[ReflexEvent]:
        """Stop the arm now for ``reason``; returns the event (None if already stopped)."""
        if self.tripped:
            return None
        self.event = ReflexEvent(time=float(t), arm=self.arm.name, joint=joint,
                                 demanded=float(demanded), limit=float(limit), reason=reason)
        self.engage_brakes(data)
        return self.event

    def engage_brakes(self, data: mujoco.MjData) -> None:
        """Trip: the brakes hold every joint (up to their holding torque); motors stop for good."""
        if self.ideal_brakes:
            self.hold(data)
        else:
            self.model.dof_frictionloss[self.arm.dof_adr] = np.maximum(self.brake_torque,
                                                                       self.coulomb)
        self.tripped = True

    def hold(self, data: mujoco.MjData) -> None:
        """Hold every joint at its current angle, any torque (the start-up hold; ideal brakes)."""
        m, arm = self.model, self.arm
        for eq, adr in zip(arm.brake_eqs, arm.qpos_adr):
            m.eq_data[eq, :] = 0.0
            m.eq_data[eq, 0] = data.qpos[adr] - m.qpos0[adr]   # q1 = qpos0 + polycoef[0]
            data.eq_active[eq] = 1

    def release(self, data: mujoco.MjData) -> None:
        """Brakes off: the end of the start-up hold or of a recovery's; refused after a reflex not recovered."""
        if self.tripped:
            raise RuntimeError(f'{self.arm.name} stopped by its reflex; brakes stay on')
        data.eq_active[self.arm.brake_eqs] = 0
        self.model.dof_frictionloss[self.arm.dof_adr] = self.coulomb   # a trip's friction brake, if any, off
        self.holding = False

    def recover(self) -> bool:
        """Error recovery after a trip: the reflex is re-armed; the brakes stay on (as they tripped: finite
        ones hold up to their torque) and the motors off until :meth:`release`. False if not tripped."""
        if not self.tripped:
            return False
        self.tripped = False
        self.event = None
        self.holding = True
        return True

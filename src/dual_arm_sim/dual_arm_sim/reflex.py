"""Franka-style safety reflex: a commanded joint torque above its limit stops the arm.

On trigger the arm's brakes engage — seven joint equality constraints, created inactive with the
model, are set to hold the current joint angles and activated through ``data.eq_active`` — the
motors are switched off (applied torque 0) and a :class:`ReflexEvent` is recorded. The arm stays
stopped for the rest of the run (a real Panda needs an error recovery); the run counts as failed.
"""

from __future__ import annotations

import dataclasses
from typing import Optional

import mujoco
import numpy as np

from .model import JOINT_NAMES, ArmIndex

__all__ = ['ReflexEvent', 'Reflex']


@dataclasses.dataclass(frozen=True)
class ReflexEvent:
    """One reflex: when, which arm, which joint, the commanded torque and the limit it broke."""

    time: float          # s, sim time of the control cycle that commanded the torque
    arm: str
    joint: str           # URDF joint name, e.g. 'panda_joint2'
    demanded: float      # Nm, the commanded torque
    limit: float         # Nm, the joint's limit, signed like ``demanded``

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


class Reflex:
    """Monitors one arm's commanded torques and brakes the arm on the first violation."""

    def __init__(self, model: mujoco.MjModel, arm: ArmIndex):
        self.model = model
        self.arm = arm
        self.tripped = False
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
        self.event = ReflexEvent(time=float(t), arm=self.arm.name, joint=JOINT_NAMES[j],
                                 demanded=demanded, limit=limit)
        self.engage_brakes(data)
        return self.event

    def engage_brakes(self, data: mujoco.MjData) -> None:
        """Trip: hold every joint of the arm at its current angle; the motors stop for good."""
        self.hold(data)
        self.tripped = True

    def hold(self, data: mujoco.MjData) -> None:
        """Brakes on at the current joint angles (also the braked start, which is no reflex)."""
        m, arm = self.model, self.arm
        for eq, adr in zip(arm.brake_eqs, arm.qpos_adr):
            m.eq_data[eq, :] = 0.0
            m.eq_data[eq, 0] = data.qpos[adr] - m.qpos0[adr]   # q1 = qpos0 + polycoef[0]
            data.eq_active[eq] = 1

    def release(self, data: mujoco.MjData) -> None:
        """Brakes off (end of the braked start); refused after a reflex."""
        if self.tripped:
            raise RuntimeError(f'{self.arm.name} stopped by its reflex; brakes stay on')
        data.eq_active[self.arm.brake_eqs] = 0

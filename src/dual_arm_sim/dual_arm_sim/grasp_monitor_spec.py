"""When a grasp has failed (``sim.yaml`` ``grasp_monitor:``); :mod:`dual_arm_sim.grasp` is the monitor itself.
Apart from it so that reading a config does not load the compiled kernels (numba: ~0.5 s of CPU in every process
that parses ``sim.yaml``)."""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ['GraspMonitorSpec']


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

"""The operator's settings (``sim.yaml`` ``operator:``): which model, the ideal PD's gains, the person's, the
saturation; :mod:`dual_arm_sim.operator` is the model itself. Apart from it so that reading a config does not
load the compiled kernels (numba: ~0.5 s of CPU in every process that parses ``sim.yaml``)."""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

__all__ = ['OperatorGains', 'PersonGains', 'OPERATOR_MODELS']

OPERATOR_MODELS = ('ideal', 'person')


@dataclasses.dataclass(frozen=True)
class PersonGains:
    """A person guiding the box by a handle (SI units). Sources, or assumptions where marked:

    - intrinsic (reflex-free) endpoint stiffness of a relaxed human arm 200-800 N/m, damping 10-50 N s/m
      (Mussa-Ivaldi, Hogan, Bizzi 1985; Tee, Burdet et al. 2004): 300 N/m, 30 N s/m. Rotational (the
      wrist holding a handle): 5 Nm/rad, 0.5 Nm s/rad (assumption, of the order of relaxed wrist stiffness).
    - reaction time to a haptic / visual error 150-250 ms, voluntary correction bandwidth ~1-2 Hz
      (textbook motor control; e.g. Mielke, Townsend, Killpack 2017 on leaders signalling by force):
      180 ms, 2 Hz.
    - voluntary correction gains: 600 N/m, 60 N s/m, 10 Nm/rad, 1 Nm s/rad (assumption: what keeps this
      model's own loop stable with the delay; a person corrects a 5 cm error with the 30 N cap).
    """

    intrinsic_stiffness: float = 300.0       # N/m
    intrinsic_damping: float = 30.0          # N s/m
    intrinsic_rot_stiffness: float = 5.0     # Nm/rad
    intrinsic_rot_damping: float = 0.5       # Nm s/rad
    voluntary_stiffness: float = 600.0       # N/m, on the delayed error
    voluntary_damping: float = 60.0          # N s/m
    voluntary_rot_stiffness: float = 10.0    # Nm/rad
    voluntary_rot_damping: float = 1.0       # Nm s/rad
    delay: float = 0.18                      # s, reaction time (a multiple of the time step)
    bandwidth: float = 2.0                   # Hz, first-order low pass of the voluntary correction
    handle: Sequence[float] = (0.10, 0.0, 0.0)   # m, where the person holds the box, object frame (its +x face)

    def validate(self, dt: float) -> None:
        """``ValueError`` naming the first bad field."""
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == 'handle':
                if len(v) != 3 or not all(np.isfinite(v)):
                    raise ValueError(f'operator.person.handle must be 3 finite numbers (m), got {list(v)}')
            elif not (np.isfinite(v) and v >= 0.0):
                raise ValueError(f'operator.person.{f.name} must be a finite number >= 0, got {v}')
        if self.bandwidth <= 0.0:
            raise ValueError(f'operator.person.bandwidth must be > 0 Hz, got {self.bandwidth}')
        steps = self.delay / dt
        if abs(steps - round(steps)) > 1e-6:
            raise ValueError(f'operator.person.delay must be a multiple of the time step {dt:g} s, got {self.delay}')


@dataclasses.dataclass(frozen=True)
class OperatorGains:
    """The operator's model, the ideal PD's gains, the person's, and the saturation of either (SI units)."""

    model: str = 'ideal'       # ideal | person (OPERATOR_MODELS)
    kp: float = 2500.0         # N/m, ideal PD
    dp: float = 250.0          # N s/m
    kr: float = 600.0          # Nm/rad
    dr: float = 30.0           # Nm s/rad
    force_max: float = 30.0    # N, norm bound (a person guiding, not a crane)
    torque_max: float = 2.0    # Nm, norm bound
    person: PersonGains = PersonGains()

    def validate(self, dt: float) -> None:
        """``ValueError`` naming the first bad field."""
        if self.model not in OPERATOR_MODELS:
            raise ValueError(f'operator.model must be one of {list(OPERATOR_MODELS)}, got {self.model!r}')
        for name in ('kp', 'dp', 'kr', 'dr', 'force_max', 'torque_max'):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0.0):
                raise ValueError(f'operator.{name} must be a finite number >= 0, got {v}')
        self.person.validate(dt)

"""The simulated human operator: moves the object by applying a wrench to it, never by teleporting.

Two models (``sim.yaml`` ``operator: model:``), both saturated at what a person applies with one hand
(default 30 N, 2 Nm: a guide, not a crane), both toward the scenario's current target (minimum-jerk
between poses):

- ``ideal``: a 6-D PD at the object's centre of mass on its true state, at 1 kHz, with velocity
  feed-forward — a servo, the comparison case.
- ``person``: a person holding a handle of the box (:class:`PersonGains`): the arm's intrinsic
  impedance (undelayed, soft: ~300 N/m) about the intended handle path, plus a voluntary correction
  of the error the person saw a reaction time ago (default 180 ms) through a ~2 Hz low pass.

The arms carry the weight (their setpoints sum to M g) and the balancing couple (hand moments, and
the pair's levelling), so at rest the operator's vertical force is ~0 unless the load-sharing node's
mass is wrong. Its wrench is published (``/object/operator_wrench``: for ``ideal`` at the centre of
mass, for ``person`` the force and torque the person applies at the handle), so a bag shows who
carried the load.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence, Tuple

import mujoco
import numpy as np

from . import _kernels as kernels
from .scenario import Scenario

__all__ = ['OperatorGains', 'PersonGains', 'Operator', 'OPERATOR_MODELS']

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


class Operator:
    """Applies the operator's wrench to the object body via ``xfrc_applied``, once per physics step.

    The scenario's target is tabulated once at the physics rate (``dt``); the wrench is computed in the
    compiled kernels :func:`dual_arm_sim._kernels.operator_wrench` (ideal) or
    :func:`dual_arm_sim._kernels.person_wrench` (person, with its delay line and low pass).
    """

    def __init__(self, scenario: Scenario, gains: OperatorGains, object_body: int,
                 object_dof_adr: int, dt: float = 0.001):
        self.scenario = scenario
        self.gains = gains
        self._obj = object_body
        self._dof = object_dof_adr
        self._dt = dt
        t_end = max(scenario.duration, scenario.times[-1]) + dt
        self._table = np.ascontiguousarray(
            scenario.sample(np.arange(int(np.ceil(t_end / dt)) + 1) * dt))
        self._gains = np.array([gains.kp, gains.dp, gains.kr, gains.dr, gains.force_max,
                                gains.torque_max])
        self._row = self._table[0]
        self._wrench = np.zeros(6)
        self.person = gains.model == 'person'
        pg = gains.person
        self._delay_steps = int(round(pg.delay / dt))
        self._history = np.zeros((self._delay_steps + 1, kernels.PERSON_ERR))
        self._head = 0
        self._voluntary = np.zeros(6)
        self._person_out = np.zeros(12)
        c = dt * 2.0 * np.pi * pg.bandwidth
        pp = np.zeros(kernels.N_PERSON_PARAMS)
        pp[[kernels.PP_KI, kernels.PP_DI, kernels.PP_KRI, kernels.PP_DRI,
            kernels.PP_KV, kernels.PP_DV, kernels.PP_KRV, kernels.PP_DRV]] = (
            pg.intrinsic_stiffness, pg.intrinsic_damping, pg.intrinsic_rot_stiffness, pg.intrinsic_rot_damping,
            pg.voluntary_stiffness, pg.voluntary_damping, pg.voluntary_rot_stiffness, pg.voluntary_rot_damping)
        pp[kernels.PP_ALPHA] = c / (1.0 + c)
        pp[kernels.PP_FMAX], pp[kernels.PP_TMAX] = gains.force_max, gains.torque_max
        pp[kernels.PP_HANDLE:kernels.PP_HANDLE + 3] = pg.handle
        self._person_params = pp

    @property
    def target_pos(self) -> np.ndarray:
        return self._row[0:3]

    @property
    def target_quat(self) -> np.ndarray:
        return self._row[3:7]

    @property
    def force(self) -> np.ndarray:
        return self._wrench[:3]

    @property
    def torque(self) -> np.ndarray:
        return self._wrench[3:]

    def target_row(self, t: float) -> np.ndarray:
        """Tabulated target at ``t``: position, quaternion, velocity, angular velocity (13,)."""
        k = int(round(t / self._dt))
        return self._table[min(max(k, 0), len(self._table) - 1)]

    def apply(self, data: mujoco.MjData, t: float, advance: bool = True) -> Tuple[np.ndarray, np.ndarray]:
        """Set the operator's force/torque on the object for time ``t``; returns them (world; the person's
        at the handle). Call it once per physics step: the person's delay line and low pass advance by one
        step (``advance=False``: the same wrench, their state left as it was)."""
        self._row = self.target_row(t)
        if self.person:
            out = self._person_out
            if not advance:
                saved = self._history[self._head].copy(), self._voluntary.copy()
            kernels.person_wrench(data.xpos, data.xquat, data.xmat, data.qvel, self._obj, self._dof, self._row,
                            self._person_params, self._history, self._head, self._delay_steps,
                            self._voluntary, out)
            if advance:
                self._head = (self._head + 1) % len(self._history)
            else:
                self._history[self._head], self._voluntary[:] = saved
            self._wrench[:] = out[:6]
            data.xfrc_applied[self._obj] = out[6:]
        else:
            kernels.operator_wrench(data.xpos, data.xquat, data.xmat, data.qvel, self._obj, self._dof,
                              self._row, self._gains, self._wrench)
            data.xfrc_applied[self._obj] = self._wrench
        return self.force, self.torque

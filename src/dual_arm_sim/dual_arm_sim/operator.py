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

from typing import Tuple

import mujoco
import numpy as np

from . import _kernels as kernels
from .operator_gains import OPERATOR_MODELS, OperatorGains, PersonGains
from .scenario import Scenario

__all__ = ['OperatorGains', 'PersonGains', 'Operator', 'OPERATOR_MODELS']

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
        self._index = np.zeros(kernels.N_OP_INDEX, dtype=np.int64)
        self._index[[kernels.OP_BODY, kernels.OP_DOF, kernels.OP_DELAY]] = (object_body, object_dof_adr,
                                                                            self._delay_steps)
        self._voluntary = np.zeros(6)
        self._last = len(self._table) - 1
        self._views = None      # (data, its xpos, xquat, xmat, qvel, xfrc_applied): fixed for an MjData's life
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
        return self._table[min(max(k, 0), self._last)]

    def apply(self, data: mujoco.MjData, t: float, advance: bool = True) -> Tuple[np.ndarray, np.ndarray]:
        """Set the operator's force/torque on the object for time ``t``; returns them (world; the person's
        at the handle). Call it once per physics step: the person's delay line and low pass advance by one
        step (``advance=False``: the same wrench, their state left as it was)."""
        self._row = target = self.target_row(t)
        views = self._views
        if views is None or views[0] is not data:
            views = self._views = (data, data.xpos, data.xquat, data.xmat, data.qvel, data.xfrc_applied)
        _, xpos, xquat, xmat, qvel, xfrc = views
        if self.person:
            index, history = self._index, self._history
            head = index[kernels.OP_HEAD]
            if not advance:
                saved = history[head].copy(), self._voluntary.copy()
            kernels.person_wrench(xpos, xquat, xmat, qvel, index, target, self._person_params, history,
                                  self._voluntary, self._wrench, xfrc)
            if advance:
                index[kernels.OP_HEAD] = (head + 1) % len(history)
            else:
                history[head], self._voluntary[:] = saved
        else:
            kernels.operator_wrench(xpos, xquat, xmat, qvel, self._index, target, self._gains, self._wrench, xfrc)
        return self.force, self.torque

"""From a commanded torque to the motor torque: what a Panda's joint loop does between the two.

Per 1 ms cycle and arm (the compiled kernel :func:`dual_arm_sim._kernels.actuate`)::

    pending[delay] = tau_cmd                       the command waits `delay` cycles (actuation delay)
    tau_app += clip(pending[0] - tau_app, ±max_step)   rate limit: at most max_step Nm per cycle
    shift pending by one cycle
    tau_app = clip(tau_app, ±tau_max)              the motor's own limit
    ctrl = clip(tau_app + fc_coulomb tanh(qd / fc_speed) + fc_viscous qd, ±tau_max)
                                                   plus the robot's (imperfect) friction compensation

On the first cycle after the start-up hold (``primed`` False) the buffer and the motor torque start
at the command: a Panda whose brakes open already holds its own weight.

:func:`actuate_reference` is the same in numpy (the per-step Python code the kernel replaced), kept as
the tests' oracle and the benchmark's reference: ``DualArmSimulation(..., actuation=actuate_reference)``.
The two differ only in ``tanh``: numpy's (SIMD) and the C library's (the kernel's) differ by one ulp
in about a quarter of the arguments; with the C library's (``tanh=`` argument) the trajectories are
bit-identical (``test/sim/test_actuation.py``).
"""

from __future__ import annotations

import numpy as np

from ._kernels import actuate

__all__ = ['actuate', 'actuate_reference']


def actuate_reference(tau_cmd, pending, tau_app, primed, max_step, tau_max, qvel, dof_adr, fc_coulomb,
                      fc_viscous, fc_speed, fc_on, ctrl, actuator_ids, tanh=np.tanh):
    """:func:`dual_arm_sim._kernels.actuate` in numpy (same arguments, same updates); ``tanh``: the
    vectorised tanh of the friction compensation."""
    delay = pending.shape[0] - 1
    if not primed:
        pending[:] = tau_cmd
        tau_app[:] = tau_cmd
    pending[delay] = tau_cmd
    step = pending[0] - tau_app
    np.clip(step, -max_step, max_step, out=step)
    tau_app += step
    if delay:
        pending[:-1] = pending[1:]
    np.clip(tau_app, -tau_max, tau_max, out=tau_app)
    if fc_on:
        qd = qvel[dof_adr]
        ctrl[actuator_ids] = np.clip(tau_app + fc_coulomb * tanh(qd / fc_speed) + fc_viscous * qd,
                                     -tau_max, tau_max)
    else:
        ctrl[actuator_ids] = tau_app


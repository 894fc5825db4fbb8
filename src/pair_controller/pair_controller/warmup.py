"""Compile (or load from the cache) the controller's kernels before a control loop needs them.

numba compiles a kernel for the argument types of its first call; a 1 kHz loop cannot pay that (seconds) in its
first cycle. This drives the controller through every path a host takes: the FK estimate and the given truth,
co-manipulation on and off, with and without the joint torques ``tau_J``, a preview (``advance=False``), some
arms inactive, the model alone.
"""
import time

import numpy as np

__all__ = ['warmup']


def warmup() -> float:
    """Run every code path of :class:`pair_controller.PairController` once; returns the seconds spent."""
    import dataclasses

    from .controller import ArmSetup, PairController
    from .gains import ControllerGains

    t0 = time.perf_counter()
    ready = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
    arms = [ArmSetup('a', (0.0, 0.5, 0.0), np.eye(3), (0.0, 0.15, 0.0), np.eye(3), ready),
            ArmSetup('b', (0.0, -0.5, 0.0), np.eye(3), (0.0, -0.15, 0.0), np.eye(3), ready)]
    q = np.array([ready, ready])
    dq = np.zeros((2, 7))
    truth = np.zeros(18)
    truth[3:12] = np.eye(3).reshape(-1)
    for follow in (False, True):
        gains = ControllerGains()
        gains = dataclasses.replace(gains, follow=dataclasses.replace(gains.follow, enabled=follow))
        ctrl = PairController(arms, gains, position_limits=True, velocity_limit=np.full(7, 2.0))
        ctrl.set_wrench_setpoint('a', np.array([0.0, 0.0, 50.0, 0.0, 0.0, 1.0]))
        ctrl.control(q, dq, advance=False)
        ctrl.control(q, dq)
        ctrl.control(q, dq, active=np.array([True, False]))
        ctrl.control(q, dq, object_state=truth)
        ctrl.control(q, dq, ctrl.gravity.copy())
        ctrl.kinematics(q)
    return time.perf_counter() - t0

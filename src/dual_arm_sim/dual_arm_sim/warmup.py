"""Compile (or load from the cache) every kernel signature a simulation run uses, before any run needs it.

numba compiles a kernel for the argument types of its first call; the setup calls :func:`warmup` so
that no run pays that at t = 0 (a fresh clone's first run stalled ~10 s in its first steps). It drives
the simulation through the paths a run takes — braked start, setpoints and posture targets, the
brake release, the state a node publishes, a reflex that stops the pair — with the default hardware
and with ``--ideal``'s, so whatever the kernels' signatures become, the warm-up follows them. The pair's
controller (``pair_controller``, which the simulation calls every step) is compiled on the way, with the
argument types the simulation gives it.
"""
import logging
import time

import numpy as np

__all__ = ['warmup']


def warmup() -> float:
    """Run the simulation's code paths briefly (honest and ideal hardware); returns the seconds spent."""
    from .config import load_config
    from .scenario import load_scenario
    from .simulation import DualArmSimulation

    t0 = time.perf_counter()
    log = logging.getLogger('dual_arm_sim')
    level = log.level
    log.setLevel(logging.CRITICAL)   # the warm-up's own reflex is no news
    try:
        base = load_config()
        # the default, --ideal's, and the person with the pair following them (person_wrench, pair_follow)
        for config in (base, base.ideal(), base.with_operator('person').with_follow(True)):
            sim = DualArmSimulation(config, load_scenario(config.scenario_path), start_braked=True)
            weight = config.model.obj.mass * 9.81
            arms = list(sim.arm_names)
            sim.step(25)
            sim.state()
            for arm, share in zip(arms, np.linspace(0.3, 0.7, len(arms))):   # about the adaptive split at pose 1
                sim.set_force_setpoint(arm, np.array([0.0, 0.0, share * weight, 0.0, 0.0, 0.5]))
                sim.set_posture_target(arm, sim.posture_target(arm))
            sim.release_brakes()
            for _ in range(4):
                sim.step(25)
                sim.state()
            sim.object_tilt()
            # a reflex: one arm pushed far beyond its torque limits stops the pair
            sim.set_force_setpoint(arms[0], np.array([0.0, 0.0, 20.0 * weight]))
            sim.step(100)
            sim.state()
    finally:
        log.setLevel(level)
    return time.perf_counter() - t0

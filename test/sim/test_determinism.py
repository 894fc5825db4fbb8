"""Same scenario and setpoint sequence -> bit-identical trajectories."""
import numpy as np

from dual_arm_sim.simulation import DualArmSimulation

from simutil import SetpointLaw


def _run(config, scenario, robot, duration=5.0):
    law = SetpointLaw(robot, 'adaptive')
    sim = DualArmSimulation(config, scenario)
    for name, f in law(sim).items():
        sim.set_force_setpoint(name, f)
    return sim.run(duration, record_rate=1000.0, setpoint_fn=law)


def test_two_runs_identical(config, default_scenario, robot):
    a = _run(config, default_scenario, robot)    # 0-3 s hold, 3-5 s move towards pose 2
    b = _run(config, default_scenario, robot)
    moved = np.linalg.norm(a.object_position[-1] - a.object_position[0])
    assert moved > 0.1                            # the runs do move the object
    for name in a.q:
        np.testing.assert_array_equal(a.q[name], b.q[name])
        np.testing.assert_array_equal(a.qd[name], b.qd[name])
        np.testing.assert_array_equal(a.effort[name], b.effort[name])
    np.testing.assert_array_equal(a.object_position, b.object_position)
    np.testing.assert_array_equal(a.object_quat, b.object_quat)


def test_different_setpoints_differ(config, default_scenario, robot):
    a = _run(config, default_scenario, robot, duration=1.0)
    law = SetpointLaw(robot, 'adaptive')
    sim = DualArmSimulation(config, default_scenario)
    def shifted(s):
        return {n: f + np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0]) for n, f in law(s).items()}
    for name, f in shifted(sim).items():
        sim.set_force_setpoint(name, f)
    b = sim.run(1.0, record_rate=1000.0, setpoint_fn=shifted)
    assert not np.array_equal(a.object_position, b.object_position)


def test_run_steps_in_blocks_as_if_one_step_at_a_time(config, default_scenario, robot):
    """run() steps the physics in blocks between its sample and setpoint instants: the trajectory of 2 s (samples
    every 5 ms, setpoints every 25 ms, the last block cut at the end) is the one of a loop of step(1), bit for bit;
    so are the measured torques of state() and the reflex events of a pair loaded beyond its limits."""
    for scale, duration in ((1.0, 2.0), (1.8, 1.2)):           # carried; 1.8 x the split: a torque reflex
        law = SetpointLaw(robot, 'adaptive')

        def setpoints(s, law=law, scale=scale):
            return {n: scale * f for n, f in law(s).items()}

        sims = [DualArmSimulation(config, default_scenario) for _ in range(2)]
        for sim in sims:
            for name, f in setpoints(sim).items():
                sim.set_force_setpoint(name, f)
        fast = sims[0].run(duration + 0.0023, record_rate=200.0, setpoint_fn=setpoints)
        ref = []
        sim = sims[1]
        n_total = int(round((duration + 0.0023) / 0.001))
        for k in range(n_total + 1):                # run()'s loop as it was: one step at a time
            if k % 25 == 0 and k < n_total:
                for name, f in setpoints(sim).items():
                    sim.set_force_setpoint(name, f)
            if k % 5 == 0:
                st = sim.state()
                ref.append(st)
            if k < n_total:
                sim.step(1)
        assert len(ref) == len(fast.t)
        np.testing.assert_array_equal(fast.t, [r.time for r in ref])
        for name in fast.q:
            np.testing.assert_array_equal(fast.q[name], [r.arms[name].position for r in ref])
            np.testing.assert_array_equal(fast.commanded[name], [r.arms[name].commanded for r in ref])
            np.testing.assert_array_equal(fast.effort[name], [r.arms[name].effort for r in ref])
        np.testing.assert_array_equal(fast.object_position, [r.object_position for r in ref])
        assert sims[0].events == sims[1].events
        assert bool(sims[0].events) == (scale > 1.0), sims[0].events
        for name in fast.q:
            np.testing.assert_array_equal(sims[0].state().arms[name].measured_torque,
                                          sims[1].state().arms[name].measured_torque)

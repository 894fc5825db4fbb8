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

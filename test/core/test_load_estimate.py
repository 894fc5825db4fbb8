"""capacity_core.load_estimate: hand wrenches from joint torques, the load's mass and centre, the weighing window.

Oracles: wrenches put into torques through the arm's own Jacobian (tau = g + J^T w), a Monte Carlo of the
sensor noise for the covariance, and an object of known mass and centre of mass held by two hands whose
wrenches balance it (its static equilibrium built here, from the weight, not from the estimator).
"""
import numpy as np
import pinocchio as pin
import pytest

import capacity_core
from capacity_core import Grasp, LoadSample, LoadWeighing, estimate_load, measured_hand_wrench, rpy_matrix

G = 9.81


@pytest.fixture(scope='module')
def panda():
    return capacity_core.load_robot('panda')


def _jacobian(robot, q):
    data = robot.create_data()
    return pin.computeFrameJacobian(robot.model, data, q, robot.tip_frame_id, pin.LOCAL_WORLD_ALIGNED)


def test_the_wrench_put_into_the_torques_comes_back(panda):
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = capacity_core.random_configuration(panda, rng)
        J = _jacobian(panda, q)
        g = capacity_core.gravity_torque(panda, panda.create_data(), q)
        w = rng.uniform(-50.0, 50.0, 6)
        got, cov = measured_hand_wrench(J, g + J.T @ w, g, 0.5)
        np.testing.assert_allclose(got, w, atol=1e-8)
        assert np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) > 0.0)


def test_the_covariance_is_the_sensor_noise_through_the_jacobian(panda):
    rng = np.random.default_rng(4)
    q = capacity_core.random_configuration(panda, rng)
    J = _jacobian(panda, q)
    g = np.zeros(7)
    w = np.array([5.0, -3.0, 60.0, 0.5, -1.0, 0.2])
    std = 0.5
    draws = np.array([measured_hand_wrench(J, J.T @ w + rng.normal(0.0, std, 7), g, std)[0] for _ in range(20000)])
    _, cov = measured_hand_wrench(J, J.T @ w, g, std)
    assert np.all(np.abs(draws.mean(axis=0) - w) <= 4.0 * np.sqrt(np.diag(cov) / 20000))
    d = np.diag(cov)
    sampling = np.sqrt((np.outer(d, d) + cov ** 2) / len(draws))   # std of a sample covariance entry
    assert np.all(np.abs(np.cov(draws.T) - cov) <= 5.0 * sampling)
    assert not np.all(np.abs(np.cov(draws.T) - 2.0 * cov) <= 5.0 * sampling)   # the test can tell a factor 2


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match='6 x n'):
        measured_hand_wrench(np.zeros((3, 7)), np.zeros(7), np.zeros(7), 0.5)


def _held_object(mass, com, grasps, base_R_obj, split=0.3):
    """Wrenches (each hand's base axes: here one world frame, per-arm base rotations below) that hold an object
    of ``mass`` whose centre of mass is at ``com`` (object frame) in static balance; ``grasps`` are relative to
    the described centre (the object frame origin)."""
    weight = base_R_obj.T @ np.array([0.0, 0.0, -mass * G])          # object frame
    f = [-(split if i == 0 else 1.0 - split) * weight for i in range(2)]
    # moment balance about the described centre: sum(r_i x f_i + m_i) + com x weight = 0; share the rest
    rest = -(np.cross(grasps[0].position, f[0]) + np.cross(grasps[1].position, f[1]) + np.cross(com, weight))
    m = [0.5 * rest, 0.5 * rest]
    return f, m


@pytest.mark.parametrize('yaw_right', [0.0, np.pi, 0.7])
def test_an_object_of_known_mass_and_centre_is_weighed(yaw_right):
    """The bases may be turned any way: each hand's wrench reaches the object frame through its TCP pose."""
    mass, com = 11.3, np.array([0.02, -0.015, 0.01])
    obj_R_tcp = [rpy_matrix([np.pi / 2, 0.0, 0.0]), rpy_matrix([-np.pi / 2, 0.0, np.pi])]
    grasps = [Grasp(np.array([0.0, 0.15, 0.06]), obj_R_tcp[0]), Grasp(np.array([0.0, -0.15, 0.06]), obj_R_tcp[1])]
    world_R_obj = rpy_matrix([0.05, -0.03, 0.4])                     # tilted a little: the weight not along z
    f_obj, m_obj = _held_object(mass, com, grasps, world_R_obj)
    bases = [np.eye(3), rpy_matrix([0.0, 0.0, yaw_right])]           # world_R_base per arm
    wrenches, rotations = [], []
    for i in range(2):
        base_R_obj = bases[i].T @ world_R_obj
        wrenches.append(np.concatenate([base_R_obj @ f_obj[i], base_R_obj @ m_obj[i]]))
        rotations.append(base_R_obj @ grasps[i].rotation)           # base_R_tcp
    cov = np.tile(np.eye(6) * 0.01, (2, 1, 1))
    est = estimate_load([LoadSample(np.array(wrenches), cov, np.array(rotations))], G, grasps)
    assert est.mass == pytest.approx(mass, rel=1e-12)
    # along the weight the centre is unobservable: compare the component across it
    down = world_R_obj.T @ np.array([0.0, 0.0, -1.0])
    np.testing.assert_allclose(est.com_offset, com - (com @ down) * down, atol=1e-12)
    np.testing.assert_allclose(est.weight_direction, down, atol=1e-12)
    assert 0.0 < est.mass_std < 0.1 and est.scatter == 0.0


def test_without_grasps_the_forces_add_in_the_base_axes():
    f = np.array([[1.0, 2.0, 40.0, 0.0, 0.0, 0.0], [-1.0, -2.0, 60.0, 0.0, 0.0, 0.0]])
    est = estimate_load([LoadSample(f, np.zeros((2, 6, 6)), np.tile(np.eye(3), (2, 1, 1)))], G)
    assert est.mass == pytest.approx(100.0 / G) and np.all(est.com_offset == 0.0) and est.mass_std == 0.0


def _sample(mass):
    f = np.array([[0.0, 0.0, 0.4 * mass * G, 0, 0, 0], [0.0, 0.0, 0.6 * mass * G, 0, 0, 0]])
    return LoadSample(f, np.tile(np.eye(6) * 0.04, (2, 1, 1)), np.tile(np.eye(3), (2, 1, 1)))


def test_the_window_waits_for_a_still_object_and_slides():
    """Brakes settling: 2.6, 14.0, 11.7 kg, then still at 11.9 kg. 0.1 s windows at 25 ms: the first windows
    scatter and are not taken; the first still one is, and it holds only still samples."""
    masses = [2.6, 14.0, 11.7] + [11.9] * 10
    weighing = LoadWeighing(0.1, G, max_std=0.5, max_scatter=0.05)
    got = [weighing.add(k * 25_000_000, _sample(m)) for k, m in enumerate(masses)]
    first = next(k for k, e in enumerate(got) if e is not None)
    assert first == 3 + 4        # samples 3..7 (0.075..0.175 s) are the first still window spanning 0.1 s
    est = got[first]
    assert est.mass == pytest.approx(11.9) and est.scatter < 1e-12 and est.samples == 5
    assert weighing.last.scatter < 1e-12 and all(e is est for e in got[first:])
    assert weighing.add(10**12, _sample(3.0)) is est       # done: later samples change nothing


def test_the_window_refuses_an_uncertain_estimate_and_a_clock_going_back_starts_over():
    noisy = LoadWeighing(0.05, G, max_std=0.01)             # sensors 0.2 N through both hands: ~0.03 kg
    assert all(noisy.add(k * 25_000_000, _sample(10.0)) is None for k in range(10))
    assert noisy.last.mass == pytest.approx(10.0) and noisy.last.mass_std > 0.01
    weighing = LoadWeighing(0.05, G)
    assert weighing.add(100_000_000, _sample(5.0)) is None
    assert weighing.add(50_000_000, _sample(7.0)) is None   # back in time: only this sample is left
    assert weighing.add(75_000_000, _sample(7.0)) is None
    assert weighing.add(100_000_000, _sample(7.0)).mass == pytest.approx(7.0)
    with pytest.raises(ValueError, match='duration'):
        LoadWeighing(-1.0, G)


def test_the_carried_load_check_warns_while_the_told_mass_is_off():
    """CarriedLoadCheck: the sensed mass (estimate_load of every 8th sample, the mean of the last 10) against the
    mass the split is made for; a single sample off (a push, a jolt) does not trip it, a told mass 20 % off does."""
    import capacity_core

    def sample(kg):
        w = np.zeros((2, 6))
        w[:, 2] = kg * 9.81 / 2.0
        return capacity_core.LoadSample(wrenches=w, covariances=np.tile(np.eye(6) * 0.01, (2, 1, 1)),
                                        tcp_rotations=np.tile(np.eye(3), (2, 1, 1)))

    check = capacity_core.CarriedLoadCheck(9.81, tolerance=0.1)
    out = [check.add(sample(12.0), 12.0) for _ in range(80)]
    assert out == [None] * 80 and check.carried == pytest.approx(12.0)
    check.add(sample(20.0), 12.0)              # one sample of 20 kg, not even taken (every 8th)
    for k in range(7):
        check.add(sample(20.0 if k == 6 else 12.0), 12.0)   # the 8th: taken, in a mean of 10
    assert check.warning is None and check.carried == pytest.approx(12.8)
    told = [check.add(sample(12.0), 10.0) for _ in range(8)]
    assert told[-1].startswith('the arms carry 12.80 kg (their torque sensors), the split is made for 10.00 kg (+28 %)')
    assert told[:-1] == [None] * 7             # judged on the samples it takes
    with pytest.raises(ValueError):
        capacity_core.CarriedLoadCheck(9.81, tolerance=0.0)
    with pytest.raises(ValueError):
        capacity_core.CarriedLoadCheck(9.81, floor=-0.1)
    # a light load: 0.62 kg sensed for 0.5 told is 24 % off but 0.12 kg, the sensing's own error (the floor); 0.8 kg is
    # beyond it as well
    for sensed, floor, warns in ((0.62, 0.25, False), (0.62, 0.0, True), (0.8, 0.25, True)):
        light = capacity_core.CarriedLoadCheck(9.81, tolerance=0.1, floor=floor)
        last = [light.add(sample(sensed), 0.5) for _ in range(80)][-1]
        assert (last is not None) == warns, (sensed, floor, last)

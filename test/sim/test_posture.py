"""Capacity-aware redundancy in the simulation: the controller follows a posture target in its null
space (the hand stays on the grasp), and the posture optimizer's steps do what they claim."""
import numpy as np
import pytest

import capacity_core
from capacity_core.posture import PostureOptimizer
from capacity_bringup.capacity_check import scenario_capacities
from dual_arm_sim.simulation import DualArmSimulation

from simutil import SYMMETRIC_POSE, hold_scenario

POSE1 = (0.45, -0.25, 0.22)      # fig3 pose 1: the left arm stretched, its capacity ~50 N


@pytest.fixture(scope='module')
def optimizer():
    return PostureOptimizer(capacity_core.load_robot('panda'))


@pytest.fixture(scope='module')
def settled(config, default_scenario):
    """The settled configurations of the default scenario's held poses."""
    return scenario_capacities(config, default_scenario).poses


# ------------------------------------------------------------------ the optimizer (no simulation)
def test_small_step_is_in_the_null_space_the_tcp_does_not_move(optimizer, settled):
    for pose in settled:
        for arm, q in pose.q.items():
            n, sigma = optimizer.null_vector(q)
            assert sigma > 1e-3 and np.linalg.norm(optimizer.jacobian(q) @ n) < 1e-9
            for s in (1e-3, -1e-3):          # a small raw null-space step (no tip correction)
                drift = np.linalg.norm(optimizer.tip_placement(q + s * n).translation
                                       - optimizer.tip_placement(q).translation)
                assert drift < 1e-6, (pose.pose, arm, drift)
            st = optimizer.step(q)           # the optimizer's own (corrected) target
            assert st.tcp_drift < 1e-6, (pose.pose, arm, st)
            rot = optimizer.tip_placement(st.q_target).rotation.T @ optimizer.tip_placement(q).rotation
            assert np.linalg.norm(capacity_core_log3(rot)) < 1e-6


def capacity_core_log3(rot):
    import pinocchio as pin
    return pin.log3(rot)


def test_objective_increases_where_the_capacity_can_rise(optimizer, settled):
    weak = [(p.pose, a, q) for p in settled for a, q in p.q.items() if p.capacity[a] < 60.0]
    assert len(weak) == 2                                   # left at pose 1, right at pose 4
    for pose, arm, q in weak:
        st = optimizer.step(q)
        assert st.s != 0.0 and st.objective_target > st.objective, (pose, arm, st)
        qq = q.copy()
        prev = None
        for _ in range(60):                                  # iterated on a static arm
            prev = optimizer.step(qq, prev.q_target if prev else None)
            qq = prev.q_target
        assert optimizer.capacity(qq) > optimizer.capacity(q) + 10.0, (pose, arm)   # ~50 -> ~65 N
        assert np.linalg.norm(optimizer.tip_placement(qq).translation
                              - optimizer.tip_placement(q).translation) < 1e-6


@pytest.mark.parametrize('joint, value', [(6, 2.75), (6, -2.80), (0, 2.70), (2, -2.75)])
def test_a_joint_near_its_limit_is_pushed_away(joint, value):
    """The ready pose with one joint 0.1-0.2 rad from its limit: the barrier moves it out (joint 4,
    the elbow, is not among them: the Panda's self-motion barely changes it, its distance to the
    limit is set by the hand's pose)."""
    robot = capacity_core.load_robot('panda')
    opt = PostureOptimizer(robot)
    q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    q[joint] = value
    dist = lambda x: min(x[joint] - robot.q_min[joint], robot.q_max[joint] - x[joint])   # noqa: E731
    assert 0.05 < dist(q) < 0.3
    st = opt.step(q)
    assert st.barrier > 0.0 and st.s != 0.0 and st.objective_target > st.objective
    assert dist(st.q_target) > dist(q) + 1e-3, (joint, st)
    assert np.all(st.q_target >= robot.q_min) and np.all(st.q_target <= robot.q_max)
    assert st.tcp_drift < 1e-6
    prev = st
    for _ in range(30):                                      # iterated: out of the barrier's band
        prev = opt.step(prev.q_target, prev.q_target)
    assert dist(prev.q_target) > 0.25, (joint, prev.q_target)


def test_a_target_never_enters_the_guard_band():
    robot = capacity_core.load_robot('panda')
    opt = PostureOptimizer(robot, limit_weight=0.0, max_step=0.5, gain=1.0)   # capacity only, big steps
    q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 2.85])
    st = opt.step(q)
    assert st.q_target[6] <= robot.q_max[6] - opt.limit_guard + 1e-6 or st.q_target[6] < q[6]


def test_bad_input_raises(optimizer):
    with pytest.raises(ValueError):
        optimizer.step([0.0] * 6)
    with pytest.raises(ValueError):
        optimizer.step([0.0, -0.785, np.nan, -2.356, 0.0, 1.571, 0.785])


# ------------------------------------------------------------------ the simulation
def _hold(sim, law, seconds):
    sim.run(seconds, record_rate=10.0, setpoint_fn=law)


def test_set_posture_target_changes_the_settled_configuration_tcp_stays_on_grasp(config, adaptive):
    """Hold pose 1; a posture target along the null space moves the elbow, not the hand."""
    sim = DualArmSimulation(config, hold_scenario(POSE1, 8.0))
    _hold(sim, adaptive, 3.0)
    st0 = sim.state()
    q0 = st0.arms['left_arm'].position
    opt = PostureOptimizer(capacity_core.load_robot('panda'))
    n, _ = opt.null_vector(q0)
    target = opt.correct_tip(q0 + 0.4 * n, opt.tip_placement(q0))
    sim.set_posture_target('left_arm', target)
    assert np.allclose(sim.posture_target('left_arm'), target)
    errs = []
    sim.run(5.0, record_rate=50.0, setpoint_fn=lambda s: (errs.append(np.linalg.norm(
        s.state().arms['left_arm'].tracking_error)), adaptive(s))[1])
    assert not sim.events
    q1 = sim.state().arms['left_arm'].position
    moved = (q1 - q0) @ n
    assert moved > 0.2, (q0, q1)                          # settled far along the self-motion
    assert np.linalg.norm(q1 - target) < np.linalg.norm(q0 - target) / 3
    tcp0, tcp1 = st0.arms['left_arm'].tcp_position, sim.state().arms['left_arm'].tcp_position
    assert np.linalg.norm(tcp1 - tcp0) < 3e-3              # the hand stays where the object is
    assert max(errs) < 2e-3                                # on the grasp throughout
    assert np.linalg.norm(sim.state().object_position - np.asarray(POSE1)) < 5e-3


def test_set_posture_target_validates(config):
    sim = DualArmSimulation(config, hold_scenario(SYMMETRIC_POSE, 1.0))
    good = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    before = sim.posture_target('left_arm')
    for bad, what in (([0.0] * 6, '7'), (np.r_[good[:3], np.nan, good[4:]], 'panda_joint4'),
                      (np.r_[good[:3], 0.5, good[4:]], 'panda_joint4'),       # q4 max is -0.07
                      (np.r_[good[:5], -0.5, good[6:]], 'panda_joint6')):
        with pytest.raises(ValueError, match=what):
            sim.set_posture_target('left_arm', bad)
    with pytest.raises(KeyError):
        sim.set_posture_target('third_arm', good)
    assert np.array_equal(sim.posture_target('left_arm'), before)
    sim.set_posture_target('left_arm', good + 0.01)
    assert np.allclose(sim.posture_target('left_arm'), good + 0.01)


def test_posture_optimizer_in_the_loop_raises_the_weak_arm_capacity(config, adaptive):
    """The node's law at 10 Hz in the loop at pose 1: the stretched arm gains capacity, no reflex,
    the hand on its grasp."""
    sim = DualArmSimulation(config, hold_scenario(POSE1, 6.0))
    robot = capacity_core.load_robot('panda')
    opt = PostureOptimizer(robot)
    data = robot.model.createData()
    cap = lambda: capacity_core.arm_capacity_along(robot, data, sim.state().arms['left_arm'].position).max_force  # noqa: E731
    _hold(sim, adaptive, 0.5)
    c0 = cap()
    prev = None
    for _ in range(50):                       # 5 s at 10 Hz
        prev = opt.step(sim.state().arms['left_arm'].position, prev.q_target if prev else None)
        sim.set_posture_target('left_arm', prev.q_target)
        _hold(sim, adaptive, 0.1)
    assert not sim.events
    assert cap() > c0 + 10.0, (c0, cap())
    assert np.linalg.norm(sim.state().arms['left_arm'].tracking_error) < 2e-3

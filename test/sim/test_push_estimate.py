"""The co-manipulation's push estimate from the joint torque sensors (pair_controller, follow.push_estimate:
torque_sensors): the hand wrenches from tau_J - g(q) - the links' own inertial torque through J^T's least
squares, their sum at the centre of mass less the wrench setpoints' sum, the tare; a known push on a simulated
held box recovered; the pair holding the box where nobody pushes, with the plant's sensor offsets and link
errors (plant_mismatch)."""
import dataclasses
import logging

import numpy as np
import pinocchio as pin
import pytest

import capacity_core
from dual_arm_sim.controller import make_controller
from dual_arm_sim.simulation import DualArmSimulation

from simutil import SYMMETRIC_POSE, SetpointLaw, hold_scenario


def _follow(config, **changes):
    """``config`` with co-manipulation on and its FollowGains changed."""
    cfg = config.with_follow(True)
    return dataclasses.replace(cfg, controller=dataclasses.replace(
        cfg.controller, follow=dataclasses.replace(cfg.controller.follow, **changes)))


def test_the_links_inertial_torque_equals_pinocchio(config, robot):
    """M(q) qdd + C(q, qd) qd of the controller's flattened chain (world-frame Newton-Euler, link inertias from
    the URDF) equals pinocchio's rnea less its gravity torque at random states, to 1e-9 Nm."""
    ctrl = make_controller(_follow(config))
    data = robot.model.createData()
    rng = np.random.default_rng(11)
    for _ in range(20):
        q = np.array([capacity_core.random_configuration(robot, rng) for _ in ctrl.arm_names])
        dq, qdd = rng.normal(0, 1.0, q.shape), rng.normal(0, 5.0, q.shape)
        tau = ctrl.inertial_torque(q, dq, qdd)
        for k in range(ctrl.n_arms):
            ref = pin.rnea(robot.model, data, q[k], dq[k], qdd[k]) - pin.computeGeneralizedGravity(robot.model, data,
                                                                                                   q[k])
            np.testing.assert_allclose(tau[k], ref, atol=1e-9, rtol=0)


def test_known_hand_wrenches_give_the_push_they_imply(config):
    """The pure-model case: tau_J = g(q) + J^T f_k for known hand wrenches f_k (arms at rest, so no inertia) is
    read back as f_k (1e-6), and the push is minus the hands' wrench beyond the setpoints at the centre of mass:
    force -sum(f_k - f_sp,k), couple its moment about the vertical less that of the force at the handle."""
    cfg = _follow(config, tare_time=0.0)
    ctrl = make_controller(cfg)
    sim = DualArmSimulation(cfg)
    q = np.array([sim.initial_q[n] for n in sim.arm_names])
    dq = np.zeros_like(q)
    rng = np.random.default_rng(5)
    w_sp = np.array([[0.0, 0.0, 58.9, 0.0, 0.0, 0.0], [0.0, 0.0, 58.9, 0.0, 0.0, 0.0]]) + rng.normal(0, 2.0, (2, 6))
    hand = w_sp + rng.normal(0, 5.0, (2, 6))
    ctrl.kinematics(q)
    tau_J = np.array([ctrl.gravity[k] + ctrl.jacobian(k).T @ hand[k] for k in range(ctrl.n_arms)])
    for k in range(ctrl.n_arms):
        R = ctrl.arms[k].base_rotation
        ctrl.set_wrench_setpoint(k, np.concatenate((R.T @ w_sp[k, :3], R.T @ w_sp[k, 3:])))
    ctrl.control(q, dq, tau_J)
    assert ctrl.push_from_sensors
    np.testing.assert_allclose(ctrl.hand_wrench, hand, atol=1e-6, rtol=0)
    Ro = ctrl.object_estimate[3:12].reshape(3, 3)
    beyond = hand - w_sp
    force = -beyond[:, :3].sum(axis=0)
    moment = -sum(beyond[k, 3:] + np.cross(Ro @ np.asarray(ctrl.arms[k].grasp_position), beyond[k, :3])
                  for k in range(ctrl.n_arms))
    r_h = Ro @ np.asarray(cfg.controller.follow.handle)
    couple = moment[2] - np.cross(r_h, force)[2]
    np.testing.assert_allclose(ctrl.estimated_push, np.append(force, couple), atol=1e-6, rtol=0)
    # without tau_J the cycle falls back to what the box impedance resists (nothing, at the setpoint)
    ctrl.reset()
    ctrl.control(q, dq)
    assert not ctrl.push_from_sensors
    np.testing.assert_allclose(ctrl.estimated_push, 0.0, atol=1e-9)


def test_the_tare_takes_the_first_cycles_mean_as_the_bias(config):
    """A constant sensor offset (tau_J = g + J^T f_sp + offset): during the tare the push is zero and the setpoint
    holds; after it the offset's push is gone (its bias found), a push on top of it read as such."""
    cfg = _follow(config, tare_time=0.01)
    ctrl = make_controller(cfg)
    sim = DualArmSimulation(cfg)
    q = np.array([sim.initial_q[n] for n in sim.arm_names])
    dq = np.zeros_like(q)
    ctrl.kinematics(q)
    w_sp = np.array([[0.0, 0.0, 58.9, 0.0, 0.0, 0.0]] * 2)
    for k in range(ctrl.n_arms):
        ctrl.set_wrench_setpoint(k, ctrl.arms[k].base_rotation.T @ w_sp[k, :3])
    offset = np.array([0.5, -0.5, 0.3, 0.5, -0.4, 0.5, 0.5])
    tau_J = np.array([ctrl.gravity[k] + ctrl.jacobian(k).T @ w_sp[k] + offset for k in range(ctrl.n_arms)])
    for _ in range(10):
        ctrl.control(q, dq, tau_J)
        np.testing.assert_allclose(ctrl.estimated_push, 0.0, atol=1e-9)
    assert np.linalg.norm(ctrl.push_bias[:3]) > 1.0              # the offset's push, N
    ctrl.control(q, dq, tau_J)
    np.testing.assert_allclose(ctrl.estimated_push, 0.0, atol=1e-9)
    extra = np.array([3.0, -2.0, 1.0])                          # the hands yield 3, -2, 1 N: a push of -that
    tau_J[0] += ctrl.jacobian(0)[:3].T @ extra
    ctrl.control(q, dq, tau_J)
    np.testing.assert_allclose(ctrl.estimated_push[:3], -extra, atol=1e-6)


def _hold(config, robot, seconds, push=None, couple=0.0, after=0.0):
    """The box held at the symmetric pose, the operator's wrench capped at 0 (nobody pushes) or replaced by a
    constant ``push`` (N, world) at the handle plus ``couple`` (Nm about the vertical) from ``after`` s: rows
    of (time, object position, yaw, estimated push) at 100 Hz."""
    cfg = dataclasses.replace(config, operator=dataclasses.replace(config.operator, force_max=0.0, torque_max=0.0))
    sim = DualArmSimulation(cfg, hold_scenario(SYMMETRIC_POSE, seconds))
    if push is not None:
        obj, handle, apply = sim.built.object_body, np.asarray(cfg.controller.follow.handle), sim.operator.apply

        def apply_push(data, t, advance=True):
            out = apply(data, t, advance)
            if t >= after:
                r_h = data.xmat[obj].reshape(3, 3) @ handle
                data.xfrc_applied[obj] = np.concatenate((push, np.cross(r_h, push) + [0.0, 0.0, couple]))
            return out

        sim.operator.apply = apply_push
    law = SetpointLaw(robot, 'adaptive')
    for name, w in law(sim).items():
        sim.set_force_setpoint(name, w)
    rows = []

    def fn(s):
        st = s.state()
        rows.append((st.time, st.object_position.copy(), 2 * np.arctan2(st.object_quat[3], st.object_quat[0]),
                     st.estimated_push.copy()))
        return law(s)

    sim.run(seconds, record_rate=100.0, setpoint_fn=fn)
    return sim, rows


def test_a_known_push_on_the_held_box_is_recovered(config, robot):
    """A constant 6 N push (and a 0.3 Nm couple) on the simulated box at the handle, after the tare: the pair's
    estimate from its joint torque sensors reads it within 0.3 N / 0.03 Nm once the admittance moves the box at
    a steady speed, and the box goes the way it is pushed; the impedance's estimate misses most of it (the joints'
    friction and the arms' inertia)."""
    push, couple = np.array([0.0, 5.0, -3.0]), 0.3
    errors = {}
    for estimate in ('torque_sensors', 'impedance'):
        sim, rows = _hold(_follow(config, push_estimate=estimate), robot, 2.0, push, couple, after=0.6)
        assert not sim.events, sim.events
        late = np.array([r[3] for r in rows if r[0] > 1.5])
        errors[estimate] = (np.abs(late[:, :3] - push).max(), np.abs(late[:, 3] - couple).max())
        moved = rows[-1][1] - rows[0][1]
        if estimate == 'torque_sensors':
            assert moved @ push / np.linalg.norm(push) > 0.02, moved           # m, along the push
    assert errors['torque_sensors'][0] < 0.3 and errors['torque_sensors'][1] < 0.03, errors
    assert errors['impedance'][0] > 1.0, errors


@pytest.mark.parametrize('mismatch', [False, True])
def test_the_pair_holds_the_box_where_nobody_pushes(config, robot, mismatch):
    """Nobody pushes: with the push from the torque sensors the pair holds the box (drift < 2 mm and < 0.1 deg
    over 6 s), also when the plant's torque sensors are offset and its links differ from the URDF (the tare
    takes their bias); without the tare that plant's bias (several N) walks the box away."""
    cfg = _follow(config.with_plant_mismatch(mismatch))
    sim, rows = _hold(cfg, robot, 6.0)
    assert not sim.events, sim.events
    p0, y0 = rows[0][1], rows[0][2]
    drift = max(np.linalg.norm(p - p0) for _, p, _, _ in rows), max(abs(np.degrees(y - y0)) for _, _, y, _ in rows)
    assert drift[0] < 0.002 and drift[1] < 0.1, drift
    if mismatch:
        logging.getLogger('dual_arm_sim').disabled = True        # the untared run's reflex is expected
        try:
            sim, rows = _hold(_follow(config.with_plant_mismatch(True), tare_time=0.0), robot, 3.0)
        finally:
            logging.getLogger('dual_arm_sim').disabled = False
        assert max(np.linalg.norm(p - p0) for _, p, _, _ in rows) > 0.02

"""The simulated grasps against their wrench sets: the measured hand wrench closes Newton's law on the
object, a single parallel gripper holds a known wrench just inside its set and lets go just outside it (in
torsion: outside the set, at its pads' contact model), a weak grip drops the object, a fixture loaded beyond
its declared limit fails with overload."""
import copy
import logging

import mujoco
import numpy as np
import pytest

import capacity_core
from dual_arm_sim.grasp import DROPPED, NONE, OVERLOAD, SLIP
from dual_arm_sim.kinematics import quat_to_mat
from dual_arm_sim.simulation import DualArmSimulation

ARMS = ('left_arm', 'right_arm')
G = 9.81
# the paper's lambda split of the 12 kg weight at the default scenario's first pose (within both arms' capacities)
SPLIT = {'left_arm': [0.0, 0.0, 36.0], 'right_arm': [0.0, 0.0, 12.0 * G - 36.0]}


def _gripper(config, **changes):
    return config.with_grasp(type='parallel_gripper', **changes)


def _hand_wrenches_world(sim, data):
    """Each hand's measured wrench on the object as (force, moment about the COM), world frame."""
    po = data.xpos[sim.built.object_body]
    out = []
    for k, name in enumerate(sim.arm_names):
        tcp = sim.built.arms[name].tcp_body
        R = data.xmat[tcp].reshape(3, 3)
        F, m = R @ sim.grasp.wrench[k, :3], R @ sim.grasp.wrench[k, 3:]
        out.append((F, m + np.cross(data.xpos[tcp] - po, F)))
    return out


def _newton_residual(sim):
    """|sum of the measured hand wrenches + weight + operator - (m a, I w' + w x I w)| after the last step."""
    m, d = sim.model, sim.data
    ob, dof = sim.built.object_body, sim.built.object_dof_adr
    R = d.xmat[ob].reshape(3, 3)
    mass, inertia = m.body_mass[ob], m.body_inertia[ob]
    hands = _hand_wrenches_world(sim, d)
    force = sum(F for F, _ in hands) + mass * m.opt.gravity + d.xfrc_applied[ob, :3]
    moment = sum(M for _, M in hands) + d.xfrc_applied[ob, 3:]
    w = d.qvel[dof + 3:dof + 6]                     # body frame
    euler = R @ (inertia * d.qacc[dof + 3:dof + 6] + np.cross(w, inertia * w))
    return np.linalg.norm(force - mass * d.qacc[dof:dof + 3]), np.linalg.norm(moment - euler), hands


@pytest.mark.parametrize('grasp_type', ['fixture', 'parallel_gripper'])
def test_measured_grasp_wrench_closes_newton_on_the_object(config, grasp_type):
    cfg = config.with_grasp(type=grasp_type, grip_force=140.0)
    half = 0.5 * cfg.model.obj.mass * G
    sim = DualArmSimulation(cfg, initial_setpoints=SPLIT)
    # the solver converged tightly, so that its residual (M qacc - forces, 0.07 N at the default 1e-8) is not
    # mistaken for a missing force
    sim.model.opt.tolerance, sim.model.opt.iterations = 1e-12, 1000
    worst_f = worst_m = 0.0
    for _ in range(300):
        sim.step(1)
        res_f, res_m, hands = _newton_residual(sim)
        worst_f, worst_m = max(worst_f, res_f), max(worst_m, res_m)
    assert worst_f < 1e-4 * half and worst_m < 1e-4 * half       # every force on the object is accounted for
    lift = sum(F[2] for F, _ in hands)                           # the hands carry the weight
    assert lift == pytest.approx(cfg.model.obj.mass * G, rel=0.05)
    assert sim.grasp.failure.tolist() == [0, 0]
    if grasp_type == 'parallel_gripper':
        assert all(c >= 4 for c in sim.grasp.contacts)          # both pads on each handle


def _one_hand_hold(config, grip_force):
    """A held box (arms braked) in the left hand only: the right fingers opened. Returns the sim."""
    cfg = _gripper(config, grip_force=grip_force)
    sim = DualArmSimulation(cfg, start_braked=True)
    d, right = sim.data, sim.built.arms['right_arm']
    d.ctrl[right.grip_actuator] = 0.0
    d.qpos[right.finger_qpos_adr] = 0.04          # fully open: 8 cm apart around a 3 cm handle
    mujoco.mj_forward(sim.model, d)
    return sim


def _push(sim, data, hand_wrench_tcp, ramp=0.2, hold=0.5):
    """Make the left hand carry ``hand_wrench_tcp`` (TCP frame, about the TCP) against gravity: the object
    gets the external wrench that leaves exactly that for the hand, ramped in over ``ramp`` s. Returns the
    handle's slip (mm, deg) over the hold, from the end of the ramp."""
    m, ob = sim.model, sim.built.object_body
    mass = m.body_mass[ob]
    tcp = sim.built.arms['left_arm'].tcp_body
    k = sim.arm_names.index('left_arm')
    dt = m.opt.timestep
    start = None
    for i in range(int(round((ramp + hold) / dt))):
        s = min(1.0, i * dt / ramp)
        R = data.xmat[tcp].reshape(3, 3)
        F = R @ hand_wrench_tcp[:3] * s
        M = R @ hand_wrench_tcp[3:] * s + np.cross(data.xpos[tcp] - data.xpos[ob], F)
        data.xfrc_applied[ob, :3] = -F - mass * m.opt.gravity
        data.xfrc_applied[ob, 3:] = -M
        mujoco.mj_step(m, data)
        sim.grasp.update(data, monitoring=False)
        if s >= 1.0 and start is None:
            start = (sim.grasp.slip_mm[k], sim.grasp.slip_deg[k])
    return sim.grasp.slip_mm[k] - start[0], sim.grasp.slip_deg[k] - start[1]


@pytest.mark.parametrize('grip_force', [70.0, 140.0])
def test_one_gripper_holds_inside_its_set_and_slips_outside(config, grip_force):
    """Pull-out along the approach axis (-z of the TCP: lifting), shear along TCP x and bending about TCP x and
    about the approach axis z, where the set's linearised friction cones are exact: 0.9 of the set's boundary
    holds, 1.1 slips (in bending the handle turns in the fingers: the slip is an angle)."""
    sim = _one_hand_hold(config, grip_force)
    g = sim.config.model.grasp
    wset = capacity_core.grasp_wrench_set(g)
    bound_mm, bound_deg = sim.config.grasp_monitor.slip_max_mm, sim.config.grasp_monitor.slip_max_deg
    (px, pz), d, mu = g.pad_size, g.handle_width, g.friction
    # bending about x (z): each pad's centre of pressure at its edge (pz / 2, px / 2) plus the pads' opposite
    # shear over d
    bending = {3: 2 * grip_force * pz / 2 + d * mu * grip_force, 5: 2 * grip_force * px / 2 + d * mu * grip_force}
    for direction in ([0, 0, -1, 0, 0, 0], [1, 0, 0, 0, 0, 0], [0, 0, 0, 1, 0, 0], [0, 0, 0, -1, 0, 0],
                      [0, 0, 0, 0, 0, 1]):
        u = np.array(direction, dtype=float)
        edge = u / wset.ratio(u)                  # on the set's boundary
        if direction[2]:
            assert edge[2] == pytest.approx(-2 * mu * grip_force)   # pull-out: mu (n1 + n2)
        for axis, moment in bending.items():
            if direction[axis]:
                assert abs(edge[axis]) == pytest.approx(moment)
        inside = _push(sim, copy.copy(sim.data), 0.9 * edge)
        outside = _push(sim, copy.copy(sim.data), 1.1 * edge)
        assert inside[0] < 0.25 * bound_mm and inside[1] < 0.5 * bound_deg, (direction, inside)
        if any(direction[:3]):
            assert outside[0] > 5 * bound_mm, (direction, outside)
        else:
            assert outside[1] > 2 * bound_deg, (direction, outside)


@pytest.mark.parametrize('grip_force', [70.0, 140.0])
def test_one_gripper_holds_torsion_beyond_its_set_up_to_the_pads_contact_model(config, grip_force):
    """Torsion about the grip axis y. The set is conservative there: it takes, per pad, the better of its
    soft-finger torsion ``mu_t n`` and the moment of the linearised corner friction (``mu n pz / 2`` along the
    pad's edges), 0.70 Nm at 70 N. MuJoCo's pad is an area contact of four corner points at ``r`` from its
    centre, each an elliptic condim-4 cone that turns its friction along the circle's tangent and adds its own
    torsion: ``2 F sqrt((mu r)^2 + mu_t^2)``, 1.09 Nm at 70 N (1.56 x the set). 0.9 of the set and 0.95 of the
    contact model's torsion hold; 1.1 of the contact model slips."""
    sim = _one_hand_hold(config, grip_force)
    g = sim.config.model.grasp
    wset = capacity_core.grasp_wrench_set(g)
    bound_mm, bound_deg = sim.config.grasp_monitor.slip_max_mm, sim.config.grasp_monitor.slip_max_deg
    (px, pz), mu, mu_t = g.pad_size, g.friction, g.torsional_friction
    set_edge = 2 * grip_force * max(mu * px / 2, mu * pz / 2, mu_t)
    contact_model = 2 * grip_force * np.hypot(mu * np.hypot(px / 2, pz / 2), mu_t)
    for sign in (1.0, -1.0):
        u = np.array([0.0, 0.0, 0.0, 0.0, sign, 0.0])
        edge = u / wset.ratio(u)
        assert abs(edge[4]) == pytest.approx(set_edge)
        for torque in (0.9 * set_edge, 0.95 * contact_model):
            held = _push(sim, copy.copy(sim.data), u * torque)
            assert held[0] < 0.25 * bound_mm and held[1] < 0.5 * bound_deg, (sign, torque, held)
        slipped = _push(sim, copy.copy(sim.data), u * 1.1 * contact_model)
        assert slipped[1] > 2 * bound_deg, (sign, slipped)


def test_weak_grip_drops_the_object(config, caplog):
    """20 N per pad (mu 0.5: 20 N of pull-out per hand) cannot hold 12 kg: the grasp fails at once."""
    cfg = _gripper(config, grip_force=20.0)
    with caplog.at_level(logging.CRITICAL, logger='dual_arm_sim'):
        sim = DualArmSimulation(cfg, initial_setpoints=SPLIT)
        sim.step(400)
    failures = {sim.grasp.failure_name(k) for k in range(2)}
    assert failures <= {SLIP, DROPPED} and DROPPED in failures, failures
    assert sim.grasp.run_max[:, 1].max() > cfg.grasp_monitor.drop_slip_mm
    assert [w for _, _, w in sim.grasp_events][:1] == [SLIP]        # it slipped before it fell
    z0 = sim.scenario.target(0.0)[0][2]
    assert sim.data.qpos[sim.built.object_qpos_adr + 2] < z0 - 0.05   # and it has come down


def test_fixture_beyond_its_limit_overloads(config, caplog):
    """A fixture rated 20 N per axis carrying 36 / 82 N fails with overload; within its limits not."""
    for force_max, expected in ((20.0, OVERLOAD), (200.0, NONE)):
        cfg = config.with_grasp(type='fixture', force_max=[force_max] * 3)
        with caplog.at_level(logging.CRITICAL, logger='dual_arm_sim'):
            sim = DualArmSimulation(cfg, initial_setpoints=SPLIT)
            sim.step(100)
        assert {sim.grasp.failure_name(k) for k in range(2)} == {expected}
        assert not sim.events
        if expected == OVERLOAD:   # the ratio is the hand's lift (about its setpoint) over the rating
            np.testing.assert_allclose(sim.grasp.ratio, [36.0 / force_max, SPLIT['right_arm'][2] / force_max],
                                       rtol=0.1)
        else:
            assert sim.grasp.run_max[:, 0].max() < 0.5


def test_gripper_holds_the_box_statically_with_little_creep(config):
    """Both grippers at 70 N, arms braked, the 12 kg box at rest: after the grasp has settled the handles
    creep less than 0.1 mm in a second (MuJoCo's soft friction; elliptic cones, impratio)."""
    sim = DualArmSimulation(_gripper(config, grip_force=70.0), start_braked=True)
    sim.step(200)
    before = sim.grasp.slip_mm.copy()
    sim.step(1000)
    assert np.all(sim.grasp.slip_mm - before < 0.1), (before, sim.grasp.slip_mm)
    assert np.all(sim.grasp.slip_mm < 0.5) and np.all(sim.grasp.slip_deg < 0.3)
    assert sim.grasp.failure.tolist() == [0, 0]
    R = quat_to_mat(sim.data.qpos[sim.built.object_qpos_adr + 3:sim.built.object_qpos_adr + 7])
    assert R[2, 2] > np.cos(np.radians(0.5))

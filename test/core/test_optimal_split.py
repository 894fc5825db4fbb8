"""capacity_core.optimal_split (the load-sharing node's 'optimal' strategy) against the same LP written
in the world frame from pinocchio directly: two Pandas holding the default object at configurations
the simulation's IK puts them in, bases and object yawed so that every frame change matters."""
import dataclasses

import numpy as np
import pinocchio as pin
import pytest

import capacity_core
from capacity_core.load_sharing import optimal_split, split_load
from dual_arm_sim.config import load_config
from dual_arm_sim.kinematics import place_object_and_arms
from dual_arm_sim.model import build_model, rpy_to_quat

from capacity_testing import REPO

from _core_oracles import max_min_margin

G = 12.0 * 9.81



def _published(robot, data, q):
    """What a capacity node publishes of an arm at ``q``: its base-frame TCP Jacobian (6, 7), gravity torque and
    base_R_tcp."""
    J6 = pin.computeFrameJacobian(robot.model, data, q, robot.tip_frame_id, pin.LOCAL_WORLD_ALIGNED)
    bias = capacity_core.gravity_torque(robot, data, q)
    pin.updateFramePlacement(robot.model, data, robot.tip_frame_id)
    return J6, bias, data.oMf[robot.tip_frame_id].rotation.copy()

def _published_pair(robot, data, q, names):
    """:func:`_published` of every arm in ``names`` as the tick's lists: J, residual_min, residual_max (gravity only),
    base_R_tcp, and per arm (gravity torque, base-frame TCP position)."""
    J, rmin, rmax, rot, extra = [], [], [], [], []
    for n in names:
        J6, bias, R = _published(robot, data, q[n])
        J.append(J6)
        rmin.append(robot.tau_min - bias)
        rmax.append(robot.tau_max - bias)
        rot.append(R)
        extra.append((bias, data.oMf[robot.tip_frame_id].translation.copy()))
    return J, rmin, rmax, rot, extra


def _cell(object_pos, object_rpy, base_yaws):
    """Joint configurations (and the cell) with the object at a pose, TCPs on their grasps."""
    import mujoco

    config = load_config()
    arms = tuple(dataclasses.replace(a, base_yaw=y) for a, y in zip(config.model.arms, base_yaws))
    built = build_model(dataclasses.replace(config.model, arms=arms))
    data = mujoco.MjData(built.model)
    res = place_object_and_arms(built, data, np.asarray(object_pos, float), rpy_to_quat(object_rpy),
                                config.q_posture, config.q_posture, config.controller.kn)
    assert all(err < 1e-8 for _, err in res.values())
    return built, {n: q for n, (q, _) in res.items()}


@pytest.mark.parametrize('object_pos, object_rpy, base_yaws', [
    ((0.45, -0.25, 0.22), (0.0, 0.0, 0.0), (0.0, 0.0)),       # pose 1: the left arm is weak
    ((0.42, 0.05, 0.30), (0.0, 0.0, 0.3), (0.2, -0.25)),       # yawed object and bases
    ((0.40, 0.10, 0.25), (0.05, -0.04, -0.2), (0.0, 0.1)),     # slightly tilted
])
def test_optimal_split_equals_the_world_frame_lp(object_pos, object_rpy, base_yaws):
    built, q = _cell(object_pos, object_rpy, base_yaws)
    robot = capacity_core.load_robot('panda')
    data = robot.create_data()
    desc = capacity_core.load_object_description(REPO / 'config' / 'object.yaml')
    names = list(built.arms)
    grasps = [desc.grasps[n] for n in names]
    # what each capacity node publishes: base-frame J6, residual bounds, TCP rotation, 'up'
    J, rmin, rmax, rot, world_polys = [], [], [], [], []
    for n in names:
        arm = built.arms[n]
        J6, bias, R = _published(robot, data, q[n])
        J.append(J6)
        rmin.append(robot.tau_min - bias)
        rmax.append(robot.tau_max - bias)
        rot.append(R)
        world_polys.append(capacity_core.arm_wrench_polytope(robot, robot.create_data(), q[n],
                                                             base_position=arm.base_position,
                                                             base_yaw=float(np.arctan2(arm.base_rotation[1, 0],
                                                                                       arm.base_rotation[0, 0]))))
    split = optimal_split(J, rmin, rmax, np.array(rot), np.tile([0.0, 0.0, 1.0], (2, 1)), grasps, G)
    # the independent formulation: world frame, hands at their TCPs, the COM where the IK put it
    com = np.asarray(object_pos, float)
    oracle = capacity_core.distribute_wrench(world_polys, [0.0, 0.0, G, 0.0, 0.0, 0.0], com)
    assert split.feasible and oracle.feasible
    assert min(split.margins) == pytest.approx(oracle.min_margin, abs=1e-6)
    assert split.max_scale == pytest.approx(oracle.max_scale, rel=1e-6)
    # the returned wrenches, rotated into the world, balance the weight about the true COM
    F = np.array([built.arms[n].base_rotation @ f for n, f in zip(names, split.forces)])
    M = np.array([built.arms[n].base_rotation @ m for n, m in zip(names, split.moments)])
    tcp = [p.tcp_position for p in world_polys]
    np.testing.assert_allclose(F.sum(axis=0), [0.0, 0.0, G], atol=1e-6)
    np.testing.assert_allclose(sum(M[i] + np.cross(tcp[i] - com, F[i]) for i in range(2)), 0.0, atol=1e-6)
    # and they respect the torque limits with the margin reported
    for i, n in enumerate(names):
        tau = J[i].T @ np.concatenate((split.forces[i], split.moments[i])) + (robot.tau_max - rmax[i])
        margin = np.min(np.minimum(robot.tau_max - tau, tau - robot.tau_min) / (robot.tau_max - robot.tau_min))
        assert margin == pytest.approx(split.margins[i], abs=1e-6)
    assert split.shares.sum() == pytest.approx(1.0, abs=1e-6)


def test_optimal_carries_more_than_the_paper_rule_at_the_weak_pose():
    """Pose 1 of the default scenario: the lambda rule's carriable mass is F_max / g; the wrench LP's
    (hands <= 40 N sideways, <= 10 Nm) is larger: a static ceiling of 21.8 kg."""
    built, q = _cell((0.45, -0.25, 0.22), (0.0, 0.0, 0.0), (0.0, 0.0))
    robot = capacity_core.load_robot('panda')
    data = robot.create_data()
    desc = capacity_core.load_object_description(REPO / 'config' / 'object.yaml')
    names = list(built.arms)
    J, rmin, rmax, rot, caps = [], [], [], [], []
    for n in names:
        J.append(pin.computeFrameJacobian(robot.model, data, q[n], robot.tip_frame_id, pin.LOCAL_WORLD_ALIGNED))
        bias = capacity_core.gravity_torque(robot, data, q[n])
        rmin.append(robot.tau_min - bias)
        rmax.append(robot.tau_max - bias)
        pin.updateFramePlacement(robot.model, data, robot.tip_frame_id)
        rot.append(data.oMf[robot.tip_frame_id].rotation.copy())
        caps.append(capacity_core.arm_capacity_along(robot, data, q[n]).max_force)
    split = optimal_split(J, rmin, rmax, np.array(rot), np.tile([0.0, 0.0, 1.0], (2, 1)),
                          [desc.grasps[n] for n in names], G, hand_force_bound=40.0, hand_moment_bound=10.0)
    lam = split_load(caps, G)
    lambda_mass = capacity_core.load_sharing.carriable_mass(caps, lam.setpoints, 12.0)
    half_mass = capacity_core.load_sharing.carriable_mass(caps, split_load(caps, G, 'constant').setpoints, 12.0)
    assert half_mass == pytest.approx(10.2, abs=0.1) and lambda_mass == pytest.approx(16.4, abs=0.1)
    assert split.max_scale * 12.0 == pytest.approx(21.8, abs=0.3)
    assert split.feasible and min(split.margins) > 0.0


def test_infeasible_weight_gives_zero_wrenches_not_nan():
    built, q = _cell((0.45, -0.25, 0.22), (0.0, 0.0, 0.0), (0.0, 0.0))
    robot = capacity_core.load_robot('panda')
    data = robot.create_data()
    desc = capacity_core.load_object_description(REPO / 'config' / 'object.yaml')
    args = []
    for n in built.arms:
        bias = capacity_core.gravity_torque(robot, data, q[n])
        J6 = pin.computeFrameJacobian(robot.model, data, q[n], robot.tip_frame_id, pin.LOCAL_WORLD_ALIGNED)
        pin.updateFramePlacement(robot.model, data, robot.tip_frame_id)
        args.append((J6, robot.tau_min - bias, robot.tau_max - bias, data.oMf[robot.tip_frame_id].rotation.copy()))
    split = optimal_split([a[0] for a in args], [a[1] for a in args], [a[2] for a in args],
                          np.array([a[3] for a in args]), np.tile([0.0, 0.0, 1.0], (2, 1)),
                          [desc.grasps[n] for n in built.arms], 60.0 * 9.81)
    assert not split.feasible and split.max_scale < 1.0
    assert np.all(split.forces == 0.0) and np.all(split.moments == 0.0)
    assert np.all(np.isfinite(split.shares))


def test_a_light_load_keeps_the_friction_grasps_as_far_from_their_edges_as_the_joints():
    """0.5 kg at pose 1 held by Franka Hands at 140 N (the node's bounds: grasp_margin 0.1, 40 N / 10 Nm). The LP
    maximises the smallest of the torque margins and the grasp margins (1 - gauge) / 2 (gauge in the set less its
    margin): its optimum t* is the world-frame max-min LP's (``_core_oracles.max_min_margin``, linprog, to 1e-6),
    every hand's gauge is at most 1 - 2 t*, far below the edge (the old objective, the torque margin alone, put
    the left hand at 0.90 of the set and both at > 0.87), and t* is below the torque margin alone could reach
    (the joints give some up for the grasps). The carriable scale is the grasp-as-hard-bound one, unchanged."""
    built, q = _cell((0.45, -0.25, 0.22), (0.0, 0.0, 0.0), (0.0, 0.0))
    robot = capacity_core.load_robot('panda')
    data = robot.create_data()
    desc = capacity_core.load_object_description(REPO / 'config' / 'object.yaml')
    gs = capacity_core.grasp_wrench_set(dataclasses.replace(desc.grasp, type='parallel_gripper', grip_force=140.0))
    names = list(built.arms)
    J, rmin, rmax, rot, extra = _published_pair(robot, data, q, names)
    world = []
    for n, J6, R, (bias, tcp) in zip(names, J, rot, extra):
        Rb = built.arms[n].base_rotation
        world.append((np.vstack([Rb @ J6[:3], Rb @ J6[3:]]), bias, built.arms[n].base_position + Rb @ tcp, Rb @ R))
    weight = 0.5 * 9.81
    kw = dict(hand_force_bound=40.0, hand_moment_bound=10.0)
    split = optimal_split(J, rmin, rmax, np.array(rot), np.tile([0.0, 0.0, 1.0], (2, 1)),
                          [desc.grasps[n] for n in names], weight, grasp_set=gs, grasp_margin=0.1, **kw)
    assert split.feasible
    # each hand's wrench in its TCP frame, against the set (full) and the set less its margin (gauge)
    ratio = np.array([float(gs.ratio(np.concatenate([R.T @ f, R.T @ m])))
                      for R, f, m in zip(rot, split.forces, split.moments)])
    gauge = ratio / 0.9
    t = min(split.margins.min(), ((1.0 - gauge) / 2.0).min())
    # the independent LP: world frame, the set rotated by world_R_tcp, the object frame = world axes here
    sets = [(gs.in_frame(R)[0], 0.9 * gs.b) for *_, R in world]
    args = ([w[0] for w in world], [robot.tau_min] * 2, [robot.tau_max] * 2, [w[1] for w in world],
            [w[2] for w in world], [0.45, -0.25, 0.22], [0.0, 0.0, weight, 0.0, 0.0, 0.0])
    t_star, _ = max_min_margin(*args, grasp_sets=sets, hand_moment=10.0, hand_force=40.0)
    t_torque, _ = max_min_margin(*args, grasp_sets=sets, hand_moment=10.0, hand_force=40.0, grasp_objective=False)
    assert t == pytest.approx(t_star, abs=1e-6)
    assert np.all(gauge <= 1.0 - 2.0 * t_star + 1e-6)
    assert ratio.max() < 0.5                           # the old LP: 0.90 / 0.87
    assert t_star < t_torque - 0.02                    # 0.275 vs 0.314: margin traded for the grasps
    assert split.margins.min() >= t_star - 1e-9
    # the carriable scale keeps the sets as hard bounds only: bisection of the oracle's torque-only margin >= 0
    lo, hi = 1.0, 100.0
    while hi - lo > 1e-5:
        mid = 0.5 * (lo + hi)
        t_mid, _ = max_min_margin(*args[:-1], [0.0, 0.0, mid * weight, 0.0, 0.0, 0.0], grasp_sets=sets,
                                  hand_moment=10.0, hand_force=40.0, grasp_objective=False)
        lo, hi = (mid, hi) if t_mid is not None and t_mid >= 0.0 else (lo, mid)
    assert split.max_scale == pytest.approx(lo, abs=1e-4)      # 31.8: 15.9 kg


def test_the_optimal_carriable_mass_is_the_scale_lps_whatever_the_split_sent():
    """At pose 1 with the 70 N gripper (its margin 0.3) the LP finds no distribution for 12 kg, nor a
    least-violating one (the grasp rows are hard): the tick sends the lambda split, marked infeasible. What it
    publishes as the optimal rule's carriable mass is still the scale LP's s* M (the held and least-violating
    fallbacks did so already), so it does not depend on the mass the split is made for: the same as at 5 kg,
    which the LP carries. (It was the lambda split's own, 5.8 kg at 12 kg against 10.0 at 5 kg.)"""
    from capacity_core.load_sharing import LAMBDA, OPTIMAL, PRIMARY, SplitSettings, TickInputs, split_tick

    built, q = _cell((0.45, -0.25, 0.22), (0.0, 0.0, 0.0), (0.0, 0.0))
    robot = capacity_core.load_robot('panda')
    data = robot.create_data()
    desc = capacity_core.load_object_description(REPO / 'config' / 'object.yaml')
    spec = dataclasses.replace(desc.grasp, type='parallel_gripper', grip_force=70.0, margin=0.3)
    names = list(built.arms)
    J, rmin, rmax, rot, _ = _published_pair(robot, data, q, names)
    caps = [capacity_core.arm_capacity_along(robot, data, q[n]).max_force for n in names]
    tick = TickInputs(capacities=np.array(caps), directions=np.tile([0.0, 0.0, 1.0], (2, 1)),
                      tcp_rotations=np.array(rot), jacobians=tuple(J), residual_min=tuple(rmin),
                      residual_max=tuple(rmax))
    grasps = tuple(desc.grasps[n] for n in names)
    out = {}
    for mass in (12.0, 5.0):
        settings = SplitSettings(strategy=OPTIMAL, mass=mass, demand=mass * 9.81, grasps=grasps, object_grasps=grasps,
                                 grasp_set=capacity_core.grasp_wrench_set(spec), grasp_margin=spec.margin,
                                 bounds={'hand_force_bound': 40.0, 'hand_moment_bound': 10.0}, torque_reserve=1.5)
        out[mass] = split_tick(tick, settings)
    assert out[12.0].source == LAMBDA and not out[12.0].feasible
    assert out[5.0].source == PRIMARY and out[5.0].feasible
    assert 5.0 < out[5.0].carriable_mass < 12.0
    assert out[12.0].carriable_mass == pytest.approx(out[5.0].carriable_mass, rel=1e-6)

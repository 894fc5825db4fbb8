"""capacity_maps.map_cell: the compiled capacity-map kernel against its oracles.

- the slow reference (MuJoCo IK of dual_arm_sim, pinocchio capacities of capacity_core) on seeded
  random grid lines, reachable and not: reachability, q, capacities, masses;
- an LP (scipy linprog) of the honest carriable mass built from the physics (force shares, moment
  balance about the centre of mass, equal hand moments), not from balancing_moments;
- the simulated arms (dual_arm_sim.simulation, the controller's torque law) settling at 20 random
  reachable grid points from another posture: where they settle, their capacity; and at grid
  points the map calls unreachable because a joint ends on its limit, the position-limit reflex.
"""
import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from capacity_testing import REPO
from scipy.optimize import linprog

import capacity_core
from capacity_maps.map_cell import (REACH_TOL, CellModel, cell_from_config, map_line,
                                       map_line_reference)
from dual_arm_sim.config import load_config
from dual_arm_sim.hardware import HardwareSpec
from dual_arm_sim.scenario import scenario_from_dict
from dual_arm_sim.simulation import DualArmSimulation

GRID_X = np.arange(0.15, 0.90, 0.05)


@pytest.fixture(scope='module')
def config():
    return load_config()


@pytest.fixture(scope='module')
def cell(config):
    return cell_from_config(config)


def _grid_lines(rng, n):
    """n lines along x of a grid: random (y, z, yaw) (m, m, rad), x over GRID_X."""
    lines = []
    for _ in range(n):
        y, z, yaw = rng.uniform(-0.4, 0.4), rng.uniform(0.0, 0.6), rng.uniform(-1.4, 1.4)
        pos = np.c_[GRID_X, np.full(GRID_X.size, y), np.full(GRID_X.size, z)]
        lines.append((pos, np.full(GRID_X.size, yaw)))
    return lines


@pytest.fixture(scope='module')
def compared(cell):
    """(kernel, reference) results on 7 seeded random grid lines (105 poses)."""
    out = []
    for pos, yaw in _grid_lines(np.random.default_rng(7), 7):
        out.append((map_line(cell, pos, yaw), map_line_reference(cell, pos, yaw)))
    return out


def _stack(results, attr):
    return np.concatenate([getattr(r, attr) for r in results])


def test_reachability_matches_the_reference(compared):
    kernel = _stack([k for k, _ in compared], 'reachable')
    ref = _stack([r for _, r in compared], 'reachable')
    assert 0.25 * ref.size <= ref.sum() <= 0.75 * ref.size      # both kinds are sampled
    np.testing.assert_array_equal(kernel, ref)


def test_configurations_capacities_and_masses_match_the_reference(compared):
    for kernel, ref in compared:
        ok = ref.reachable & kernel.reachable
        np.testing.assert_allclose(kernel.q[ok], ref.q[ok], atol=1e-6, rtol=0)
        np.testing.assert_allclose(kernel.f_max[ok], ref.f_max[ok], atol=1e-6, rtol=0)
        np.testing.assert_allclose(kernel.share_adaptive[ok], ref.share_adaptive[ok], atol=1e-8)
        assert set(kernel.mass) == set(ref.mass) == {'constant', 'adaptive'}
        for s in ('constant', 'adaptive'):
            np.testing.assert_allclose(kernel.mass[s][ok], ref.mass[s][ok], atol=1e-6, rtol=0)
            np.testing.assert_allclose(kernel.mass_vertical[s][ok], ref.mass_vertical[s][ok],
                                       atol=1e-6, rtol=0)
        assert np.all(kernel.ik_error[ok] <= REACH_TOL)


def test_unreachable_poses_carry_nan(compared):
    for kernel, _ in compared:
        off = ~kernel.reachable
        for arr in (kernel.q[off], kernel.f_max[off], kernel.share_adaptive[off],
                    kernel.mass['adaptive'][off], kernel.mass_vertical['constant'][off]):
            assert np.all(np.isnan(arr))
        assert np.all(np.isfinite(kernel.q[~off]))


def test_vertical_mass_is_what_load_share_reports(compared, cell):
    """mass_vertical = capacity_core.carriable_mass of the shares' setpoints against the gravity capacities; the
    adaptive shares are the load-sharing node's (split_tick on the capacity nodes' polytopes at the pose)."""
    import pinocchio as pin

    from capacity_core.load_sharing import SplitSettings, TickInputs, carriable_mass, split_load, split_tick

    robot = capacity_core.load_robot('panda')
    data = robot.model.createData()
    checked = 0
    for kernel, _ in compared:
        for p in np.flatnonzero(kernel.reachable):
            for s in ('constant', 'adaptive'):
                shares = (split_load(kernel.f_max[p], cell.mass * cell.gravity, s).shares if s == 'constant'
                          else kernel.share_adaptive[p])
                assert kernel.mass_vertical[s][p] == pytest.approx(
                    carriable_mass(kernel.f_max[p], shares * cell.mass * cell.gravity, cell.mass), rel=1e-12)
            if checked < 12:          # the node's law at this pose gives the kernel's adaptive shares
                J, lo, hi, rot = [], [], [], []
                for i in range(cell.n_arms):
                    q = kernel.q[p, i]
                    J.append(pin.computeFrameJacobian(robot.model, data, q, robot.tip_frame_id,
                                                      pin.LOCAL_WORLD_ALIGNED))
                    gi = pin.computeGeneralizedGravity(robot.model, data, q)
                    lo.append(cell.tau_min - gi)
                    hi.append(cell.tau_max - gi)
                    pin.framesForwardKinematics(robot.model, data, q)
                    rot.append(data.oMf[robot.tip_frame_id].rotation.copy())
                tick = TickInputs(capacities=kernel.f_max[p], directions=np.tile([0.0, 0.0, 1.0], (cell.n_arms, 1)),
                                  tcp_rotations=np.array(rot), jacobians=tuple(J), residual_min=tuple(lo),
                                  residual_max=tuple(hi))
                split = split_tick(tick, SplitSettings(strategy='adaptive', mass=cell.mass,
                                                       demand=cell.mass * cell.gravity, grasps=tuple(cell.grasps),
                                                       torque_reserve=cell.torque_reserve))
                np.testing.assert_allclose(kernel.share_adaptive[p], split.shares, atol=1e-9)
                checked += 1
    assert checked == 12


def _lp_mass(cell, q, obj_pos, shares, grasp_set=None):
    """LP oracle: max M s.t. F_i = shares_i M g z, sum_i m_i + (p_i - c) x F_i = 0, m_1 = ... = m_A,
    tau_min <= g(q_i) + J_i^T (F_i, m_i) <= tau_max, and (with ``grasp_set``) every hand's wrench in its
    TCP frame within the set; variables (F_i, m_i) of every arm (world axes) and M."""
    robot = capacity_core.load_robot('panda')
    data = robot.model.createData()
    a = cell.n_arms
    nv = 6 * a + 1
    A_eq, b_eq, A_ub, b_ub = [], [], [], []
    rot = cell.base_rot
    moment_rows = np.zeros((3, nv))
    for i in range(a):
        J = pin.computeFrameJacobian(robot.model, data, q[i], robot.tip_frame_id,
                                     pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        pin.framesForwardKinematics(robot.model, data, q[i])
        tcp = cell.base_pos[i] + rot[i] @ data.oMf[robot.tip_frame_id].translation
        Jw = np.vstack((rot[i] @ J[:3], rot[i] @ J[3:]))     # world axes
        g = pin.computeGeneralizedGravity(robot.model, data, q[i])
        for k in range(3):                                   # F_i = shares_i M g z
            row = np.zeros(nv)
            row[6 * i + k] = 1.0
            row[-1] = -shares[i] * cell.gravity if k == 2 else 0.0
            A_eq.append(row)
            b_eq.append(0.0)
        r = tcp - obj_pos                                    # moment balance about the COM
        cross = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
        moment_rows[:, 6 * i:6 * i + 3] += cross
        moment_rows[:, 6 * i + 3:6 * i + 6] += np.eye(3)
        if i > 0:                                            # the equal split of the couple
            for k in range(3):
                row = np.zeros(nv)
                row[3 + k], row[6 * i + 3 + k] = 1.0, -1.0
                A_eq.append(row)
                b_eq.append(0.0)
        rows = np.zeros((7, nv))
        rows[:, 6 * i:6 * i + 6] = Jw.T
        A_ub.extend([rows, -rows])
        r = cell.torque_reserve                              # the law's reserve on every joint
        b_ub.extend([cell.tau_max - r - g, g - cell.tau_min - r])
        if grasp_set is not None:
            world_R_tcp = rot[i] @ data.oMf[robot.tip_frame_id].rotation
            hand = np.zeros((grasp_set.b.size, nv))
            hand[:, 6 * i:6 * i + 3] = grasp_set.A[:, :3] @ world_R_tcp.T
            hand[:, 6 * i + 3:6 * i + 6] = grasp_set.A[:, 3:] @ world_R_tcp.T
            A_ub.append(hand)
            b_ub.append(grasp_set.b)
    A_eq = np.vstack((np.array(A_eq), moment_rows))
    b_eq = np.concatenate((b_eq, np.zeros(3)))
    cost = np.zeros(nv)
    cost[-1] = -1.0
    res = linprog(cost, A_ub=np.vstack(A_ub), b_ub=np.concatenate(b_ub), A_eq=A_eq, b_eq=b_eq,
                  bounds=[(None, None)] * (nv - 1) + [(0.0, None)], method='highs')
    assert res.status == 0, res.message
    return res.x[-1]


def test_honest_mass_is_the_lp_optimum(compared, cell):
    lines = _grid_lines(np.random.default_rng(7), 7)
    cand = [(li, p) for li, (kernel, _) in enumerate(compared)
            for p in np.flatnonzero(kernel.reachable)]
    rng = np.random.default_rng(3)
    for c in rng.choice(len(cand), size=6, replace=False):
        li, p = cand[c]
        kernel = compared[li][0]
        shares = {'constant': cell.constant_shares, 'adaptive': kernel.share_adaptive[p]}
        for s, sh in shares.items():
            lp = _lp_mass(cell, kernel.q[p], lines[li][0][p], sh)
            assert kernel.mass[s][p] == pytest.approx(lp, rel=1e-7), (li, p, s)


def test_masses_respect_a_weak_grip(cell):
    """A parallel gripper at 25 N (mu 0.5): the kernel's, the reference's and the LP oracle's masses agree,
    all bounded by the grip (25 N of pull-out per hand: at most 2 x 25 / 9.81 = 5.1 kg), far below the fixture's."""
    import dataclasses

    desc = capacity_core.load_object_description(REPO / 'config' / 'object.yaml')
    weak = capacity_core.grasp_wrench_set(dataclasses.replace(desc.grasp, type='parallel_gripper', grip_force=25.0))
    gripped = dataclasses.replace(cell, grasp_A=weak.A, grasp_b=weak.b, grasp_type=weak.kind)
    pos = np.array([[0.45, -0.25, 0.22], [0.45, 0.0, 0.35], [0.42, 0.27, 0.28]])
    yaw = np.array([0.0, 0.3, -0.2])
    kernel, ref, fixed = map_line(gripped, pos, yaw), map_line_reference(gripped, pos, yaw), map_line(cell, pos, yaw)
    assert kernel.reachable.all()
    for s in ('constant', 'adaptive'):
        np.testing.assert_allclose(kernel.mass[s], ref.mass[s], rtol=1e-7)
        assert np.all(kernel.mass[s] <= 2 * 25.0 / cell.gravity + 1e-9) and np.all(kernel.mass[s] < fixed.mass[s])
        for p in range(3):
            shares = cell.constant_shares if s == 'constant' else kernel.share_adaptive[p]
            assert kernel.mass[s][p] == pytest.approx(_lp_mass(gripped, kernel.q[p], pos[p], shares, weak), rel=1e-7)


def test_optimal_strategy_matches_the_reference(cell):
    pos = np.array([[0.45, -0.25, 0.22], [0.45, 0.0, 0.35], [0.42, 0.27, 0.28], [1.6, 0.0, 0.3]])
    yaw = np.array([0.0, 0.3, -0.2, 0.0])
    kernel = map_line(cell, pos, yaw, optimal=True)
    ref = map_line_reference(cell, pos, yaw, optimal=True)
    np.testing.assert_array_equal(kernel.reachable, [True, True, True, False])
    np.testing.assert_allclose(kernel.mass['optimal'], ref.mass['optimal'], atol=1e-6,
                               equal_nan=True)
    assert np.all(kernel.mass['optimal'][:3] > 0.0)
    assert 'optimal' not in map_line(cell, pos, yaw).mass


def test_out_of_reach_and_restart_from_the_posture(cell):
    """A pose 1.6 m ahead is unreachable; the next pose starts again from the posture."""
    pos = np.array([[0.45, 0.0, 0.30], [1.60, 0.0, 0.30], [0.40, 0.1, 0.25]])
    line = map_line(cell, pos, np.zeros(3))
    np.testing.assert_array_equal(line.reachable, [True, False, True])
    alone = map_line(cell, pos[2:], np.zeros(1))
    np.testing.assert_array_equal(line.q[2], alone.q[0])
    warm = map_line(cell, pos[2:], np.zeros(1), q_start=line.q[0], max_iter=3)
    cold = map_line(cell, pos[2:], np.zeros(1), max_iter=3)
    assert not np.array_equal(warm.ik_error, cold.ik_error)     # q_start is used


def test_ik_ending_on_a_joint_limit_is_unreachable(config, cell):
    """Yawed -1.3 rad in front of the pair, the right arm's IK (solve_arm_ik from the posture, as
    the map restarts) ends with joint 7 on its limit: the map calls the pose unreachable."""
    import mujoco

    from dual_arm_sim.kinematics import grasp_target, quat_to_mat, solve_arm_ik
    from dual_arm_sim.model import build_model, yaw_quat
    pos, yaw = np.array([0.45, 0.0, 0.30]), -1.3
    built = build_model(config.model)
    data = mujoco.MjData(built.model)
    arm = built.arms['right_arm']
    target = grasp_target(pos, quat_to_mat(yaw_quat(yaw)), arm)
    q, err = solve_arm_ik(built.model, data, arm, *target, config.q_posture['right_arm'],
                          config.q_posture['right_arm'], config.controller.kn)
    assert min(q[6] - arm.q_min[6], arm.q_max[6] - q[6]) < 1e-12 and err > REACH_TOL
    line = np.array([[0.45, 0.0, 0.30], pos])
    for result in (map_line(cell, line, [-1.0, yaw]), map_line_reference(cell, line, [-1.0, yaw])):
        np.testing.assert_array_equal(result.reachable, [True, False])


def test_joint_limit_margin_criterion(cell):
    """A pose is reachable only with every joint more than limit_tol inside its limits (the
    kernel and the reference apply the same criterion)."""
    pos, yaw = np.array([[0.40, 0.20, 0.20]]), np.array([0.5])
    base = map_line(cell, pos, yaw)
    assert base.reachable[0]
    margin = np.min(np.minimum(base.q[0] - cell.q_min, cell.q_max - base.q[0]))
    for tol, expected in ((0.999 * margin, True), (1.001 * margin, False)):
        assert map_line(cell, pos, yaw, limit_tol=tol).reachable[0] == expected
        assert map_line_reference(cell, pos, yaw, limit_tol=tol).reachable[0] == expected


def test_rotating_and_moving_the_whole_cell_changes_nothing(cell):
    """Gravity is along z: a cell turned about z and shifted (bases and poses alike) has the same
    map; the kernel and the reference agree on the turned cell too (yawed bases)."""
    phi, shift = 0.7, np.array([0.3, -0.2, 0.1])
    rz = np.array([[np.cos(phi), -np.sin(phi), 0], [np.sin(phi), np.cos(phi), 0], [0, 0, 1]])
    moved = cell.with_bases(cell.base_pos @ rz.T + shift, cell.base_yaw + phi)
    pos = np.c_[np.linspace(0.3, 0.8, 6), np.linspace(-0.2, 0.2, 6), np.full(6, 0.25)]
    yaw = np.linspace(-0.4, 0.4, 6)
    base = map_line(cell, pos, yaw)
    turned = map_line(moved, pos @ rz.T + shift, yaw + phi)
    ref = map_line_reference(moved, pos @ rz.T + shift, yaw + phi)
    assert base.reachable.sum() >= 4
    np.testing.assert_array_equal(base.reachable, turned.reachable)
    np.testing.assert_array_equal(ref.reachable, turned.reachable)
    np.testing.assert_allclose(turned.q, base.q, atol=1e-8, equal_nan=True)
    np.testing.assert_allclose(turned.f_max, base.f_max, atol=1e-6, equal_nan=True)
    np.testing.assert_allclose(turned.q, ref.q, atol=1e-6, equal_nan=True)
    np.testing.assert_allclose(turned.mass['adaptive'], ref.mass['adaptive'], atol=1e-6,
                               equal_nan=True)


@pytest.mark.parametrize('call, match', [
    (lambda c: map_line(c, np.zeros((3, 2)), np.zeros(3)), 'positions'),
    (lambda c: map_line(c, np.zeros((3, 3)), np.zeros(2)), 'yaws'),
    (lambda c: map_line(c, np.full((1, 3), np.nan), np.zeros(1)), 'finite'),
    (lambda c: map_line(c, np.zeros((1, 3)), np.zeros(1), q_start=np.zeros((2, 6))), 'q_start'),
    (lambda c: c.with_bases(np.zeros((3, 3)), np.zeros(3)), 'base_pos'),
    (lambda c: c.with_bases(np.zeros((2, 3)), [0.0, np.inf]), 'base_yaw'),
])
def test_bad_input_names_the_argument(cell, call, match):
    with pytest.raises(ValueError, match=match):
        call(cell)


def test_unknown_setting_is_an_error(cell):
    with pytest.raises(TypeError, match='tolerance'):
        map_line(cell, np.zeros((1, 3)), np.zeros(1), tolerance=1.0)


def test_cell_is_plain_and_picklable(cell):
    import pickle
    back = pickle.loads(pickle.dumps(cell))
    assert isinstance(back, CellModel) and back.arms == ('left_arm', 'right_arm')
    np.testing.assert_array_equal(back.base_pos, cell.base_pos)
    # load_sharing.yaml
    assert (cell.hand_force_bound, cell.hand_moment_bound, cell.torque_reserve) == (40.0, 10.0, 1.5)
    full = capacity_core.grasp_wrench_set(capacity_core.load_object_description(REPO / 'config' / 'object.yaml').grasp)
    np.testing.assert_allclose(back.grasp_b, 0.9 * full.b)         # less the law's grasp_margin 0.1
    assert back.grasp_type == "fixture" and back.grasp_set.ratio(np.zeros(6)) == 0.0


# --------------------------------------------------------------------------- the simulated arms

SIM_GRID = (np.arange(0.25, 0.76, 0.05), np.arange(-0.35, 0.36, 0.05), np.arange(0.05, 0.56, 0.05),
            np.array([-0.8, -0.4, 0.0, 0.4, 0.8]))
START_OFFSET = np.array([0.3, 0.0, -0.3, 0.0, 0.3, 0.0, -0.3])   # rad, the sim's start posture


@pytest.fixture(scope='module')
def sim_grid(cell):
    """The map on SIM_GRID (lines along x) and, at every point, whether an arm pair started from
    the posture q_posture + START_OFFSET reaches it (the simulation's initial IK, which the test
    then replaces): (points, yaw, map, start)."""
    xs, ys, zs, yaws = SIM_GRID
    start_cell = dataclasses.replace(cell, q_posture=cell.q_posture + START_OFFSET)
    pts, yw, results, starts = [], [], [], []
    for y in ys:
        for z in zs:
            for yaw in yaws:
                pos = np.c_[xs, np.full(xs.size, y), np.full(xs.size, z)]
                results.append(map_line(cell, pos, np.full(xs.size, yaw)))
                start = [map_line(start_cell, pos[k:k + 1], [yaw]) for k in range(xs.size)]
                starts.append(np.array([s.reachable[0] for s in start]))
                pts.append(pos)
                yw.append(np.full(xs.size, yaw))
    return pts, yw, results, starts


HELD = 1e-3     # m: the pair holds the object at its target (the welds sag < 0.4 mm at 12 kg)


def _speed(sim, cell):
    state = sim.state()
    return float(np.abs(np.array([state.arms[n].velocity for n in cell.arms])).max())


def _hold_scenario(waypoints):
    poses = {f'p{k}': {'position': [float(v) for v in pos], 'rpy': [0.0, 0.0, float(yaw)]}
             for k, (_, pos, yaw) in enumerate(waypoints)}
    return scenario_from_dict({'name': 'map_point', 'duration': float(waypoints[-1][0]),
                               'poses': poses,
                               'waypoints': [{'t': float(t), 'pose': f'p{k}'}
                                             for k, (t, _, _) in enumerate(waypoints)]})


def _sim(config, cell, scenario, mass, start_posture, yaw, shares):
    """The pair on ideal hardware (no friction: with stiction the arms stop anywhere in a band
    around the fixed point) with its position-limit reflex on, started at the IK of
    ``start_posture``, its controllers given the cell's posture and the commanded wrenches of the
    adaptive split of ``mass`` (vertical shares, balancing moments at the target)."""
    hardware = dataclasses.replace(HardwareSpec.ideal(), position_limit_reflex=True)
    cfg = dataclasses.replace(config.ideal().with_mass(mass), hardware=hardware,
                              q_posture={n: start_posture[i] for i, n in enumerate(cell.arms)})
    sim = DualArmSimulation(cfg, scenario)
    rz = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0, 0, 1]])
    forces = np.zeros((cell.n_arms, 3))
    forces[:, 2] = np.asarray(shares) * mass * cell.gravity
    tcp_rot = np.array([cell.base_rot[i].T @ rz @ cell.grasp_rot[i] for i in range(cell.n_arms)])
    moments = capacity_core.balancing_moments(forces, tcp_rot, cell.grasps)
    for i, name in enumerate(cell.arms):
        sim.set_posture_target(name, cell.q_posture[i])
        sim.set_force_setpoint(name, np.concatenate((forces[i], moments[i])))
    return sim


@pytest.mark.slow
def test_simulated_arms_settle_where_the_map_says(config, cell, sim_grid):
    """20 random reachable grid points: the simulated pair, started on the map's self-motion
    branch where a posture 0.3 rad off on four joints would hold it (the TCPs on their grasps),
    settles under its controllers' null-space posture torque where the map's IK says, with the
    map's capacities (<= 1 N), holding the object, no reflex.

    The settled configuration depends on the path: started from the posture instead, the arms
    may fall onto another branch of their self-motion (a different stable equilibrium, 2 of 20
    points, capacities 7 N and 45 N off); the map follows the branch along its grid lines.
    Where the posture potential is flat along the self-motion the arm swings slowly about the
    map's configuration (measured: +-0.07 rad decaying to +-0.013 rad in 60 s, its capacity within
    0.9 N of the map's): such points (at most 2) are left out of the 20 compared."""
    import mujoco

    pts, yw, results, starts = sim_grid
    robot = capacity_core.load_robot('panda')
    data = robot.model.createData()
    start_cell = dataclasses.replace(cell, q_posture=cell.q_posture + START_OFFSET)
    cand = [(li, k) for li, (r, s) in enumerate(zip(results, starts))
            for k in np.flatnonzero(r.reachable & s)]
    rng = np.random.default_rng(11)
    worst_cap, worst_q, done, unsettled = 0.0, 0.0, 0, []
    for c in rng.permutation(len(cand)):
        if done == 20:
            break
        li, k = cand[c]
        r, pos, yaw = results[li], pts[li][k], yw[li][k]
        start = map_line(start_cell, pos[None], [yaw], q_start=r.q[k])
        if not start.reachable[0]:
            continue
        mass = min(cell.mass, 0.6 * r.mass['adaptive'][k])
        sim = _sim(config, cell, _hold_scenario([(0.0, pos, yaw), (2.0, pos, yaw)]), mass,
                   cell.q_posture + START_OFFSET, yaw, r.share_adaptive[k])
        for i, name in enumerate(cell.arms):
            sim.data.qpos[sim.built.arms[name].qpos_adr] = start.q[0, i]
        mujoco.mj_forward(sim.model, sim.data)
        assert np.abs(start.q[0] - r.q[k]).max() > 0.05        # it has to move to settle
        sim.step(1500)
        while sim.time < 8.0 and _speed(sim, cell) > 1e-3:     # settled: every joint < 1 mrad/s
            sim.step(250)
        state = sim.state()
        assert not sim.events, (pos, yaw, sim.events)
        assert np.linalg.norm(state.object_position - pos) < HELD
        if _speed(sim, cell) > 1e-3:
            unsettled.append((pos, yaw))
            continue
        done += 1
        q = np.array([state.arms[n].position for n in cell.arms])
        caps = [capacity_core.arm_capacity_along(robot, data, q[i]).max_force
                for i in range(cell.n_arms)]
        worst_cap = max(worst_cap, np.abs(np.array(caps) - r.f_max[k]).max())
        worst_q = max(worst_q, np.abs(q - r.q[k]).max())
    print(f'settled vs map: capacity within {worst_cap:.3f} N, q within {worst_q:.4f} rad; '
          f'still moving after 8 s: {unsettled}')
    assert done == 20 and len(unsettled) <= 2
    assert worst_cap <= 1.0
    # the same branch: the welds' compliance under the load and the slow end of the null-space
    # motion leave up to ~10 mrad (measured); another equilibrium branch lies > 0.5 rad away
    assert worst_q <= 0.05


@pytest.mark.slow
def test_simulated_arms_cannot_reach_where_the_map_says_unreachable(config, cell, sim_grid):
    """4 random grid points the map calls unreachable next to a reachable one (5 cm before it
    along x): the operator carries the object from there to it (1 kg); the pair stops on a
    reflex or the object stays more than HELD off the target (or 0.01 rad)."""
    pts, yw, results, _ = sim_grid
    cand = [(li, k) for li, r in enumerate(results)
            for k in range(1, r.reachable.size) if r.reachable[k - 1] and not r.reachable[k]]
    rng = np.random.default_rng(5)
    picks = [cand[c] for c in rng.choice(len(cand), size=4, replace=False)]
    for li, k in picks:
        r, yaw = results[li], yw[li][k]
        a, b = pts[li][k - 1], pts[li][k]
        sim = _sim(config, cell, _hold_scenario([(0.0, a, yaw), (0.3, a, yaw), (1.8, b, yaw),
                                                 (3.0, b, yaw)]), 1.0, cell.q_posture, yaw,
                   r.share_adaptive[k - 1])
        sim.step(3000)
        state = sim.state()
        off = np.linalg.norm(state.object_position - b)
        tilt_yaw = 2.0 * np.arccos(min(1.0, abs(float(state.object_quat @ state.target_quat))))
        assert sim.events or off > HELD or tilt_yaw > 0.01, (b, yaw, off, tilt_yaw)

"""pair_controller, the pair's torque law as robot-side user code: its own arm model against pinocchio and MuJoCo,
its compiled cycle against the numpy + pinocchio reference, no allocation per cycle, no MuJoCo or ROS import, its
gains file, and the simulation calling it as a control callback."""
import dataclasses
import os
import subprocess
import sys

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import capacity_core
import pair_controller as pc
from dual_arm_sim.config import ConfigError, load_config
from dual_arm_sim.controller import arm_setups, ground_truth_estimate, make_controller
from dual_arm_sim.kinematics import gravity_torque, tcp_jacobian
from dual_arm_sim.model import build_model
from dual_arm_sim.simulation import DualArmSimulation
from pair_controller.reference import ReferenceController

from capacity_testing import REPO
from simutil import SetpointLaw

TOL = 1e-9


def _yawed(config):
    """The configured cell with yawed, offset bases (exercises the base transform)."""
    arms = tuple(dataclasses.replace(a, base_yaw=a.base_yaw + (0.7 if i == 0 else -1.1),
                                     base_position=tuple(np.add(a.base_position, (0.1, -0.2, 0.05))))
                 for i, a in enumerate(config.model.arms))
    return dataclasses.replace(config, model=dataclasses.replace(config.model, arms=arms))


@pytest.mark.parametrize('variant', ['configured', 'yawed'])
def test_the_controllers_model_equals_pinocchio_and_mujoco(config, robot, variant):
    """TCP pose, 6x7 TCP Jacobian (world axes, at the TCP) and gravity torque of the controller's flattened chain
    at random configurations: pinocchio's (forwardKinematics, computeFrameJacobian, computeGeneralizedGravity, in
    each arm's base frame) and the plant's (MuJoCo xpos/xmat, mj_jacBody, mj_jacSubtreeCom) to 1e-9."""
    cfg = config if variant == 'configured' else _yawed(config)
    ctrl = make_controller(cfg)
    built = build_model(cfg.model)
    m, d = built.model, mujoco.MjData(built.model)
    pdata = robot.model.createData()
    rng = np.random.default_rng(1234)
    jacp, jacr, jacs = (np.zeros((3, m.nv)) for _ in range(3))
    for _ in range(25):
        q = np.array([capacity_core.random_configuration(robot, rng) for _ in ctrl.arm_names])
        d.qpos[:] = m.qpos0
        for k, name in enumerate(ctrl.arm_names):
            d.qpos[built.arms[name].qpos_adr] = q[k]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        ctrl.kinematics(q)
        for k, name in enumerate(ctrl.arm_names):
            arm = built.arms[name]
            R, b = arm.base_rotation, arm.base_position
            pin.forwardKinematics(robot.model, pdata, q[k])
            pin.updateFramePlacements(robot.model, pdata)
            tip = pdata.oMf[robot.tip_frame_id]
            J6 = pin.computeFrameJacobian(robot.model, pdata, q[k], robot.tip_frame_id, pin.LOCAL_WORLD_ALIGNED)
            g = pin.computeGeneralizedGravity(robot.model, pdata, q[k])       # upright bases: gravity -z in both
            J = ctrl.jacobian(name)
            np.testing.assert_allclose(R.T @ (ctrl.tcp_position[k] - b), tip.translation, atol=TOL, rtol=0)
            np.testing.assert_allclose(R.T @ ctrl.tcp_rotation(name), tip.rotation, atol=TOL, rtol=0)
            np.testing.assert_allclose(R.T @ J[:3], J6[:3], atol=TOL, rtol=0)
            np.testing.assert_allclose(R.T @ J[3:], J6[3:], atol=TOL, rtol=0)
            np.testing.assert_allclose(ctrl.gravity[k], g, atol=TOL, rtol=0)
            # the plant
            np.testing.assert_allclose(ctrl.tcp_position[k], d.xpos[arm.tcp_body], atol=TOL, rtol=0)
            np.testing.assert_allclose(ctrl.tcp_rotation(name), d.xmat[arm.tcp_body].reshape(3, 3), atol=TOL, rtol=0)
            np.testing.assert_allclose(J, tcp_jacobian(m, d, arm, jacp, jacr), atol=TOL, rtol=0)
            np.testing.assert_allclose(ctrl.gravity[k], gravity_torque(m, d, arm, jacs), atol=TOL, rtol=0)


def _random_states(config, rng, n=20):
    """(q, dq) of both arms around the initial grasp, and a perturbed object state (an estimate that is not any
    arm's forward kinematics)."""
    sim = DualArmSimulation(config, None)
    q0 = np.array([sim.initial_q[n] for n in sim.arm_names])
    truth = ground_truth_estimate(sim.data, sim.built.object_body, sim.built.object_dof_adr)
    for _ in range(n):
        q = q0 + rng.normal(0, 0.05, q0.shape)
        dq = rng.normal(0, 0.3, q0.shape)
        est = truth.copy()
        est[:3] += rng.normal(0, 0.01, 3)
        est[12:] += rng.normal(0, 0.1, 6)
        yield q, dq, est


@pytest.mark.parametrize('follow, sensed', [(False, False), (True, False), (True, True)])
@pytest.mark.parametrize('truth', [False, True])
def test_the_compiled_cycle_equals_the_numpy_reference(config, follow, sensed, truth):
    """PairController (flattened chain, numba) against ReferenceController (pinocchio's algorithms, numpy) over 20
    consecutive cycles at random states, yawed bases: torques, errors, flags, torque ratio, the estimate and the
    co-manipulation's push (its state carried from cycle to cycle), from the impedance or (``sensed``) from
    random joint torques tau_J: the hand wrenches, the box's m a from the estimate's filtered acceleration."""
    cfg = _yawed(config.with_follow(follow))
    # a tare of 5 cycles: both its phases in the 20 cycles
    cfg = dataclasses.replace(cfg, controller=dataclasses.replace(
        cfg.controller, follow=dataclasses.replace(cfg.controller.follow, tare_time=0.005)))
    ctrl = make_controller(cfg)
    ref = ReferenceController(arm_setups(cfg), ctrl.gains, position_limits=True,    # auto resolved for the grasp
                              velocity_limit=cfg.hardware.velocity_limit)
    rng = np.random.default_rng(7 + 2 * follow + truth)
    for q, dq, est in _random_states(cfg, rng):
        for k in range(ctrl.n_arms):
            w = rng.normal(0, 40, 6)                     # force and moment, base frame
            ctrl.set_wrench_setpoint(k, w)
            ref.set_wrench_setpoint(k, w)
        tau_J = rng.normal(0, 20, q.shape) if sensed else None
        tau = ctrl.control(q, dq, tau_J, object_state=est if truth else None)
        ref.control(q, dq, tau_J, object_state=est if truth else None)
        np.testing.assert_allclose(tau, ref.tau, atol=1e-9, rtol=0)
        np.testing.assert_allclose(ctrl.tracking_error, ref.tracking_error, atol=1e-12, rtol=0)
        np.testing.assert_allclose(ctrl.orientation_error, ref.orientation_error, atol=1e-9, rtol=0)
        np.testing.assert_allclose(ctrl.object_estimate, ref.object_estimate, atol=1e-12, rtol=0)
        np.testing.assert_allclose(ctrl.max_ratio, ref.max_ratio, atol=1e-12, rtol=0)
        np.testing.assert_array_equal(ctrl.flags, ref.flags)
        if follow:
            np.testing.assert_allclose(ctrl.estimated_push, ref.estimated_push, atol=1e-8, rtol=1e-12)
            assert ctrl.push_from_sensors == sensed
        if sensed:
            np.testing.assert_allclose(ctrl.hand_wrench, ref.hand, atol=1e-8, rtol=0)
        if truth:
            np.testing.assert_array_equal(ctrl.object_estimate, est)


def test_setpoint_and_posture_terms(config):
    """tau = g + J^T f exactly when the impedance terms vanish; the posture term makes no TCP wrench (it lies in
    the null space of J^T's left inverse)."""
    q, dq, _ = next(_random_states(config, np.random.default_rng(3), 1))
    only_f = dataclasses.replace(config.controller, kp=0.0, dp=0.0, kr=0.0, dr=0.0, k_level=0.0, d_level=0.0,
                                 kn=(0.0,) * 7, dn=(0.0,) * 7)
    f = np.array([3.0, -5.0, 40.0])
    ctrl = make_controller(dataclasses.replace(config, controller=only_f))
    for k in range(ctrl.n_arms):
        ctrl.set_wrench_setpoint(k, f)
    tau = ctrl.control(q, dq).copy()
    posture = dataclasses.replace(only_f, kn=config.controller.kn, dn=config.controller.dn)
    pctrl = make_controller(dataclasses.replace(config, controller=posture))
    tau_p = pctrl.control(q, dq)
    for k, name in enumerate(ctrl.arm_names):
        J, g = ctrl.jacobian(name), ctrl.gravity[k]
        R = arm_setups(config)[k].base_rotation
        np.testing.assert_allclose(tau[k], g + J[:3].T @ (R @ f), atol=1e-10, rtol=0)
        tau_null = tau_p[k] - g
        assert np.linalg.norm(tau_null) > 1e-3            # the posture term is active...
        wrench = np.linalg.solve(J @ J.T, J @ tau_null)   # ...and makes no TCP wrench
        assert np.linalg.norm(wrench) < 1e-4             # N / Nm (Tikhonov 1e-9 leaks ~1e-6)
        tau0 = (np.asarray(config.controller.kn) * (config.q_posture[name] - q[k])
                - np.asarray(config.controller.dn) * dq[k])
        tau0 *= min(1.0, config.controller.null_torque_max / np.linalg.norm(tau0))
        assert np.linalg.norm(np.linalg.solve(J @ J.T, J @ tau0)) > 0.1   # unprojected: it would


_NO_ALLOCATION = """
import sys, tracemalloc
import numba
import numpy as np
from numba.core.runtime import rtsys
from dual_arm_sim.config import load_config
from dual_arm_sim.controller import make_controller
from dual_arm_sim.simulation import DualArmSimulation
config = load_config().with_follow(True)
ctrl = make_controller(config)
sim = DualArmSimulation(config)
q = np.array([sim.initial_q[n] for n in sim.arm_names]) + 0.01
dq = np.full(q.shape, 0.1)
est = sim.controller.object_estimate.copy()
active = np.ones(ctrl.n_arms, dtype=np.bool_)
tau_J = np.full(q.shape, 2.0)          # the co-manipulation's push from the torque sensors on every third cycle
# what numba's dispatcher itself allocates for a call with the cycle's arguments (a MemInfo per array, freed on
# return): a kernel that does nothing with them
args = []
real = ctrl.control.__func__
import pair_controller._kernels as K
def record(*a):
    args.append(a)
    return K.pair_cycle_impl(*a)
K.pair_cycle_impl = K.pair_cycle
nop = numba.njit(lambda *a: None)
K.pair_cycle = record
ctrl.control(q, dq, None, active, est)
K.pair_cycle = K.pair_cycle_impl
nop(*args[0])
ctrl.control(q, dq, None, active, None)
ctrl.control(q, dq, tau_J, active, None)
assert ctrl.follows and ctrl.push_from_sensors
def count(fn):
    before = rtsys.get_allocation_stats()
    for i in range(1000):
        fn(i)
    after = rtsys.get_allocation_stats()
    return after.alloc - before.alloc, after.free - before.free
nrt_cycle = count(lambda i: ctrl.control(q, dq, None if i % 3 else tau_J, active, est if i % 2 else None))
nrt_nop = count(lambda i: nop(*args[0]))
tracemalloc.start()
snap0 = tracemalloc.take_snapshot()
for i in range(1000):
    ctrl.control(q, dq, None if i % 3 else tau_J, active, est if i % 2 else None)
snap1 = tracemalloc.take_snapshot()
tracemalloc.stop()
grown = [str(s) for s in snap1.compare_to(snap0, 'filename')
         if 'pair_controller' in str(s.traceback) and s.size_diff > 0]
print(*nrt_cycle, *nrt_nop, len(grown))
"""


def test_a_cycle_allocates_nothing():
    """1000 cycles allocate no numba (NRT) memory beyond what the dispatcher allocates for any call with the same
    arguments (a MemInfo per array argument, freed on return: measured with a kernel that does nothing), free all
    of it, and grow no Python memory in the controller's code. (A fresh interpreter: numba counts its
    allocations only with NUMBA_NRT_STATS set at start.)"""
    out = subprocess.run([sys.executable, '-c', _NO_ALLOCATION], capture_output=True, text=True, timeout=300,
                         env={**os.environ, 'NUMBA_NRT_STATS': '1'})
    assert out.returncode == 0, out.stderr
    alloc, free, alloc_nop, free_nop, grown = (int(v) for v in out.stdout.split()[-5:])
    assert alloc == free == alloc_nop == free_nop, out.stdout
    assert grown == 0, out.stdout


def test_the_controller_imports_neither_mujoco_nor_ros():
    """A host with no simulator and no ROS: importing and running the controller loads neither."""
    code = ('import sys, numpy as np, capacity_core, pair_controller as pc\n'
            'ready = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)\n'
            'arms = [pc.ArmSetup(n, (0.0, y, 0.0), np.eye(3), (0.0, y / 3, 0.0), np.diag([1.0, -1.0, -1.0]), ready)'
            ' for n, y in (("a", 0.5), ("b", -0.5))]\n'
            'grasp = capacity_core.load_object_description(sys.argv[2]).grasp\n'
            'c = pc.PairController(arms, pc.load_gains(sys.argv[1]).for_grasp(grasp))\n'
            'tau = c.control(np.array([ready, ready]), np.zeros((2, 7)))\n'
            'assert np.all(np.isfinite(tau))\n'
            'bad = sorted(m for m in sys.modules if m.split(".")[0] in ("mujoco", "rclpy", "dual_arm_sim"))\n'
            'print(bad)\n')
    out = subprocess.run([sys.executable, '-c', code, str(REPO / 'config' / 'controller.yaml'),
                          str(REPO / 'config' / 'object.yaml')],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == '[]', out.stdout


def test_the_gains_file_keeps_the_values_sim_yaml_had():
    """config/controller.yaml holds the values of the controller: section that config/sim.yaml had."""
    gains = pc.load_gains(str(REPO / 'config' / 'controller.yaml'))
    assert gains == pc.ControllerGains(kp=1000.0, dp=30.0, kr=30.0, dr=1.0, kn=(20.0,) * 4 + (5.0,) * 3,
                                       dn=(4.0,) * 4 + (1.0,) * 3, null_torque_max=8.0, feedback_torque_max=1.5)
    assert load_config().controller == gains
    assert pc.ControllerGains() == pc.gains_from_dict({})


def _edited_controller_yaml(tmp_path, edit):
    """A sim.yaml copy naming a copy of config/controller.yaml changed by ``edit(mapping of controller:)``."""
    import yaml

    raw = yaml.safe_load((REPO / 'config' / 'controller.yaml').read_text())
    edit(raw['controller'])
    (tmp_path / 'controller.yaml').write_text(yaml.safe_dump(raw))
    sim_yaml = yaml.safe_load((REPO / 'config' / 'sim.yaml').read_text())
    sim_yaml['object'] = str(REPO / 'config' / 'object.yaml')
    sim_yaml['scenario'] = str(REPO / 'config' / 'scenarios' / 'fig3_four_poses.yaml')
    assert sim_yaml['controller'] == 'config/controller.yaml'
    sim_yaml['controller'] = str(tmp_path / 'controller.yaml')
    (tmp_path / 'sim.yaml').write_text(yaml.safe_dump(sim_yaml))
    return str(tmp_path / 'sim.yaml')


@pytest.mark.parametrize('budget', [1.5, (2.0,) * 4 + (0.7,) * 3])
def test_the_feedback_stays_within_its_budget_on_every_joint(config, budget):
    """What the load-sharing law's torque_reserve relies on: whatever the states and setpoints, the commanded
    torque minus the feed-forward g(q) + J^T w_set (the controller's own model and Jacobian, world axes) is within
    feedback_torque_max on every joint; the same states without a budget exceed it (so the clip is what holds).
    Without co-manipulation: its follow wrench joins the feed-forward (commanded motion, outside the budget)."""
    cfg = _yawed(config.with_follow(False))
    clipped = make_controller(dataclasses.replace(cfg, controller=dataclasses.replace(
        cfg.controller, feedback_torque_max=budget)))
    free = make_controller(dataclasses.replace(cfg, controller=dataclasses.replace(
        cfg.controller, feedback_torque_max=float('inf'))))
    cap = np.broadcast_to(np.asarray(budget, dtype=float), (7,))
    rng = np.random.default_rng(3)
    beyond = 0
    for q, dq, est in _random_states(cfg, rng):
        w = {k: rng.normal(0, 40, 6) for k in range(clipped.n_arms)}
        for ctrl in (clipped, free):
            for k in range(ctrl.n_arms):
                ctrl.set_wrench_setpoint(k, w[k])
            ctrl.control(q, dq, object_state=est)
        for k, arm in enumerate(cfg.model.arms):
            J = clipped.jacobian(k)
            c, sn = np.cos(arm.base_yaw), np.sin(arm.base_yaw)
            base_R = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])      # world_R_base (upright)
            w_world = np.concatenate([base_R @ w[k][:3], base_R @ w[k][3:]])
            ff = clipped.gravity[k] + J.T @ w_world
            assert np.all(np.abs(clipped.tau[k] - ff) <= cap + 1e-9), (k, clipped.tau[k] - ff)
            beyond += int(np.any(np.abs(free.tau[k] - ff) > cap))
    assert beyond >= 10


def test_the_feedback_wrench_at_the_hand_stays_within_its_bound(config):
    """feedback_wrench_max bounds what the impedance and levelling add to the setpoint at the hand, per TCP axis:
    the compiled cycle equals the numpy reference with the bound active, and the static hand wrench of the feedback
    torque, (J J^T)^-1 J (tau - g - J^T w_set) (the posture torque is in the null space), is within it; unbounded,
    the same states exceed it."""
    bound = np.array([3.0, 3.0, 3.0, 0.3, 0.3, 0.3])
    cfg = _yawed(config.with_follow(False))
    gains = dataclasses.replace(cfg.controller, feedback_torque_max=float('inf'), feedback_wrench_max=tuple(bound))
    bounded = make_controller(dataclasses.replace(cfg, controller=gains))
    ref = ReferenceController(arm_setups(cfg), gains, position_limits=True, velocity_limit=cfg.hardware.velocity_limit)
    free = make_controller(dataclasses.replace(cfg, controller=dataclasses.replace(
        gains, feedback_wrench_max=(float('inf'),) * 6)))
    rng = np.random.default_rng(5)
    beyond = 0
    for q, dq, est in _random_states(cfg, rng):
        w = {k: rng.normal(0, 40, 6) for k in range(bounded.n_arms)}
        for ctrl in (bounded, ref, free):
            for k in range(bounded.n_arms):
                ctrl.set_wrench_setpoint(k, w[k])
            ctrl.control(q, dq, object_state=est)
        np.testing.assert_allclose(bounded.tau, ref.tau, atol=1e-9, rtol=0)
        for k, arm in enumerate(cfg.model.arms):
            J = bounded.jacobian(k)
            c, sn = np.cos(arm.base_yaw), np.sin(arm.base_yaw)
            base_R = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
            w_world = np.concatenate([base_R @ w[k][:3], base_R @ w[k][3:]])
            R = bounded.tcp_rotation(k)
            for ctrl, inside in ((bounded, True), (free, False)):
                fb = np.linalg.solve(J @ J.T, J @ (ctrl.tau[k] - ctrl.gravity[k] - J.T @ w_world))
                fb_tcp = np.concatenate([R.T @ fb[:3], R.T @ fb[3:]])
                if inside:
                    # 1e-5: the posture torque leaks ~2e-6 into it through damping_pinv
                    assert np.all(np.abs(fb_tcp) <= bound + 1e-5), fb_tcp
                else:
                    beyond += int(np.any(np.abs(fb_tcp) > bound))
    assert beyond >= 10


def test_an_auto_feedback_wrench_bound_is_the_grasps_margin(config):
    """controller.feedback_wrench_max: auto (config/controller.yaml) is, for the grasp held, the box filling the
    grasp's margin of its wrench set; the sim's controller runs it; a controller given it unresolved refuses."""
    config = dataclasses.replace(config, controller=dataclasses.replace(config.controller,
                                                                        feedback_wrench_max=pc.AUTO))
    assert config.controller.wrench_bound_is_auto
    for cfg in (config, config.with_grasp(type='parallel_gripper', grip_force=140.0, margin=0.3)):
        gains = cfg.controller.for_grasp(cfg.model.grasp)
        box = capacity_core.grasp_wrench_set(cfg.model.grasp).feedback_box(cfg.model.grasp.margin)
        np.testing.assert_array_equal(gains.feedback_wrench_max, box)
        assert gains.for_grasp(cfg.model.grasp) is gains          # resolved once
        ctrl = make_controller(cfg)
        np.testing.assert_array_equal(ctrl.gains.feedback_wrench_max, box)
    with pytest.raises(ValueError, match="'auto': resolve it"):
        pc.PairController(arm_setups(config), config.controller)
    with pytest.raises(ValueError, match='grasp margin > 0'):
        config.controller.for_grasp(config.with_grasp(margin=0.0).model.grasp)


@pytest.mark.parametrize('edit, words', [
    (lambda c: c.update(feedback_wrench_max=[1.0] * 5), 'controller.feedback_wrench_max'),
    (lambda c: c.update(feedback_wrench_max='automatic'), 'controller.feedback_wrench_max'),
    (lambda c: c.update(feedback_wrench_max=[1.0] * 5 + [-1.0]), 'controller.feedback_wrench_max'),
    (lambda c: c.update(feedback_torque_max=0.0), 'controller.feedback_torque_max'),
    (lambda c: c.update(feedback_torque_max=[1.0, 2.0]), 'controller.feedback_torque_max'),
    (lambda c: c.update(kp=-1.0), 'controller.kp'),
    (lambda c: c.update(kn=[1.0, 2.0]), 'controller.kn'),
    (lambda c: c.update(gain=1.0), 'gain'),
    (lambda c: c.update(dr='stiff'), 'controller.dr'),
    (lambda c: c['follow'].update(enabled='yes'), 'controller.follow.enabled'),
    (lambda c: c['follow'].update(mass=[1.0, 0.0, 1.0]), 'mass'),
    (lambda c: c['follow'].update(admittance_damping=[1.0, 2.0]), 'controller.follow.admittance_damping'),
    (lambda c: c['follow'].update(handle=[0.1, float('nan'), 0.0]), 'controller.follow.handle'),
    (lambda c: c['follow'].update(push_estimate='wishes'), 'controller.follow.push_estimate'),
    (lambda c: c['follow'].update(arm_inertia='yes'), 'controller.follow.arm_inertia'),
    (lambda c: c['follow'].update(tare_time=-0.1), 'controller.follow.tare_time'),
])
def test_bad_gains_name_the_key(tmp_path, edit, words):
    path = _edited_controller_yaml(tmp_path, edit)
    with pytest.raises(ConfigError, match=words):
        load_config(path)
    with pytest.raises(ValueError, match=words):
        pc.load_gains(str(tmp_path / 'controller.yaml'))


def test_sim_yaml_names_a_missing_controller_file(tmp_path):
    import yaml

    sim_yaml = yaml.safe_load((REPO / 'config' / 'sim.yaml').read_text())
    sim_yaml.update(controller='no_such_controller.yaml', object=str(REPO / 'config' / 'object.yaml'))
    (tmp_path / 'sim.yaml').write_text(yaml.safe_dump(sim_yaml))
    with pytest.raises(ConfigError, match='no_such_controller.yaml'):
        load_config(str(tmp_path / 'sim.yaml'))


class _Recorder:
    """A TorqueController that forwards to a PairController and records what the simulation gave it."""

    def __init__(self, inner):
        self.inner = inner
        self.calls = []

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def control(self, q, dq, tau_J=None, active=None, object_state=None, advance=True):
        tau = self.inner.control(q, dq, tau_J, active, object_state, advance)
        self.calls.append((q.copy(), dq.copy(), None if active is None else active.copy(), object_state is not None,
                           advance, tau.copy()))
        return tau


@pytest.mark.parametrize('ideal', [False, True])
def test_the_simulation_calls_the_controller_as_a_control_callback(config, default_scenario, robot, ideal):
    """Per step one call with the robots' measured joint states (the truth only with the ideal hardware's
    state_estimate ground_truth), the commanded torques the controller returned; an injected controller runs
    the same trajectory as the default one, bit for bit."""
    cfg = config.ideal() if ideal else config
    law = SetpointLaw(robot, 'adaptive')
    sims = []
    for inject in (False, True):
        sim = DualArmSimulation(cfg, default_scenario, controller=_Recorder(make_controller(cfg)) if inject else None)
        for name, f in law(sim).items():
            sim.set_force_setpoint(name, f)
        sims.append((sim, sim.run(0.3, record_rate=1000.0, setpoint_fn=law)))
    (_, a), (rec, b) = sims
    for name in a.q:
        np.testing.assert_array_equal(a.q[name], b.q[name])
        np.testing.assert_array_equal(a.commanded[name], b.commanded[name])
    calls = rec.controller.calls
    steps = [c for c in calls if c[4]]
    assert len(steps) == rec.steps                       # one cycle per step (plus previews at t = 0)
    assert all(c[3] == ideal for c in calls)
    q, dq, active, _, _, tau = steps[-1]
    for k, name in enumerate(rec.arm_names):
        assert active[k]
        np.testing.assert_array_equal(tau[k], rec.state().arms[name].commanded)
    assert q.shape == dq.shape == (2, 7)
    assert 0.1 < rec.controller.max_ratio.max() < 1.0


def test_with_plant_mismatch_the_controller_keeps_the_urdfs_model(config, robot):
    """plant_mismatch changes the simulated links only: the controller's gravity stays pinocchio's (the URDF's)
    and differs from the mismatched plant's by up to about 5 % of the links' load."""
    sim = DualArmSimulation(config.with_plant_mismatch(True))
    m, d = sim.model, sim.data
    q = np.array([sim.initial_q[n] for n in sim.arm_names])
    sim.controller.kinematics(q)
    jacs = np.zeros((3, m.nv))
    pdata = robot.model.createData()
    for k, name in enumerate(sim.arm_names):
        arm = sim.built.arms[name]
        g_urdf = pin.computeGeneralizedGravity(robot.model, pdata, q[k])
        np.testing.assert_allclose(sim.controller.gravity[k], g_urdf, atol=TOL, rtol=0)
        g_plant = gravity_torque(m, d, arm, jacs)
        diff = np.abs(g_plant - g_urdf).max()
        assert 1e-3 < diff < 0.1 * np.abs(g_urdf).max(), (name, diff)

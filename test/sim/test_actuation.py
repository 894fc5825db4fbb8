"""The compiled actuation (delay, torque-rate limit, motor limit, friction compensation) against the
numpy code it replaced (dual_arm_sim.actuation.actuate_reference): per call and over a simulated run."""
import functools
import math

import numpy as np
import pytest

from dual_arm_sim.actuation import actuate, actuate_reference
from dual_arm_sim.simulation import DualArmSimulation

from simutil import SetpointLaw

TAU_MAX = np.array([87.0] * 4 + [12.0] * 3)


def libm_tanh(x):
    """The C library's tanh (what the kernel calls), element by element."""
    return np.array([math.tanh(v) for v in x])


def _case(rng, delay, primed):
    nv = 20
    dof = np.array([3, 4, 5, 6, 7, 8, 9], dtype=np.int32)
    act = np.array([7, 8, 9, 10, 11, 12, 13], dtype=np.int64)
    tau = rng.normal(size=7) * np.array([60.0] * 4 + [10.0] * 3)
    tau[rng.integers(7)] *= 3.0                      # one beyond its limit: the motor clips it
    pending = rng.normal(size=(delay + 1, 7)) * 20.0
    tau_app = rng.normal(size=7) * 20.0
    qvel = rng.normal(size=nv) * 0.05                # around the 0.02 rad/s tanh scale
    return (tau, pending, tau_app, primed, 1.0, TAU_MAX, qvel, dof, rng.uniform(0.2, 1.2, 7) * 0.8,
            np.full(7, 0.08), 0.02, True, np.zeros(14), act)


@pytest.mark.parametrize('delay', [0, 1, 3])
@pytest.mark.parametrize('primed', [False, True])
@pytest.mark.parametrize('fc_on', [False, True])
def test_kernel_equals_the_numpy_reference_per_call(delay, primed, fc_on):
    rng = np.random.default_rng(100 * delay + 10 * primed + fc_on)
    for _ in range(50):
        args = list(_case(rng, delay, primed))
        args[11] = fc_on
        ref = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
        actuate(*args)
        actuate_reference(*ref, tanh=libm_tanh)
        for k in (1, 2, 12):                          # pending, tau_app, ctrl: bit for bit
            np.testing.assert_array_equal(args[k], ref[k])
        assert np.all(np.abs(args[2]) <= TAU_MAX) and np.all(np.abs(args[12][7:]) <= TAU_MAX)


def test_rate_limit_delay_and_clip_by_hand():
    """One joint, delay 1: the motor moves 1 Nm per cycle toward the command of the previous cycle."""
    pending = np.zeros((2, 7))
    tau_app = np.zeros(7)
    ctrl = np.zeros(7)
    ids = np.arange(7, dtype=np.int64)
    cmd = np.zeros(7)
    cmd[0] = 2.5
    seen = []
    for _ in range(5):
        actuate(cmd, pending, tau_app, True, 1.0, TAU_MAX, np.zeros(7), ids.astype(np.int32), np.zeros(7),
                np.zeros(7), 0.02, False, ctrl, ids)
        seen.append(ctrl[0])
    assert seen == [0.0, 1.0, 2.0, 2.5, 2.5]          # the first cycle still applies the old command (0)
    cmd[5] = 50.0                                      # beyond joint 6's 12 Nm: clipped by the motor
    actuate(cmd, pending, tau_app, False, 1.0, TAU_MAX, np.zeros(7), ids.astype(np.int32), np.zeros(7),
            np.zeros(7), 0.02, False, ctrl, ids)       # not primed: everything starts at the command
    assert ctrl[0] == 2.5 and ctrl[5] == 12.0 and np.all(pending == cmd)


def _run(config, scenario, robot, actuation, duration):
    law = SetpointLaw(robot, 'adaptive')
    sim = DualArmSimulation(config, scenario, actuation=actuation)
    for name, f in law(sim).items():
        sim.set_force_setpoint(name, f)
    return sim.run(duration, record_rate=1000.0, setpoint_fn=law)


def test_trajectory_equals_the_python_code_it_replaced(config, default_scenario, robot):
    """4 s of the default path (3 s hold, the start of the move; the largest differences are at ~2 s)."""
    fast = _run(config, default_scenario, robot, None, 4.0)
    exact = _run(config, default_scenario, robot, functools.partial(actuate_reference, tanh=libm_tanh), 4.0)
    old = _run(config, default_scenario, robot, actuate_reference, 4.0)        # numpy's tanh, as before
    assert np.linalg.norm(fast.object_position[-1] - fast.object_position[0]) > 0.05   # it moved (8.7 cm)
    for name in fast.q:
        # the C library's tanh in the reference: bit-identical
        np.testing.assert_array_equal(fast.q[name], exact.q[name])
        np.testing.assert_array_equal(fast.effort[name], exact.effort[name])
        # the old code (numpy's tanh, 1 ulp apart from the C library's where they differ at all: that depends on
        # the machine's SIMD path and even on the arrays' alignment, so it is not reproducible run to run): the
        # friction compensation's slope at rest, 0.8 * 1.28 Nm / 0.02 rad/s = 51 Nm s/rad, amplifies those ulps;
        # measured over 4 s on two machines: up to 8.5e-12 rad and 1e-10 Nm. Bounds 100x the first machine's.
        np.testing.assert_allclose(fast.q[name], old.q[name], rtol=0, atol=1e-10)
        np.testing.assert_allclose(fast.effort[name], old.effort[name], rtol=0, atol=2e-8)
    np.testing.assert_array_equal(fast.object_position, exact.object_position)
    np.testing.assert_allclose(fast.object_position, old.object_position, rtol=0, atol=1e-10)


def _pair_case(rng):
    """Two arms' controller outputs and actuation state, as DualArmSimulation.step passes them."""
    tau = rng.normal(size=(2, 7)) * 20.0
    err = rng.normal(size=(2, 3))
    flags = np.full((2, 2), -1, dtype=np.int64)
    ratio = np.full(2, 0.5)
    active = np.ones(2, dtype=np.bool_)
    state = dict(tau_cmd=rng.normal(size=(2, 7)), err_out=rng.normal(size=(2, 3)),
                 pending=rng.normal(size=(2, 2, 7)), tau_app=rng.normal(size=(2, 7)) * 5.0, ctrl=rng.normal(size=14))
    dof = np.array([np.arange(7), np.arange(7, 14)], dtype=np.int32)
    act = np.array([np.arange(7), np.arange(7, 14)], dtype=np.int64)
    return tau, err, flags, ratio, active, state, dof, act


def _unless_flagged(running, tau, err, flags, ratio, active, st, dof, act, qvel):
    from dual_arm_sim._kernels import actuate_unless_flagged
    return actuate_unless_flagged(running, tau, err, flags, ratio, -1, active, st['tau_cmd'], st['err_out'],
                                  st['pending'], st['tau_app'], True, 1.0, np.array([TAU_MAX, TAU_MAX]), qvel, dof,
                                  np.full(7, 0.5), np.full(7, 0.08), 0.02, True, st['ctrl'], act)


@pytest.mark.parametrize('arm', [0, 1])
@pytest.mark.parametrize('flag', ['position', 'velocity', 'ratio', 'nan'])
def test_one_call_actuation_leaves_a_flagged_cycle_to_the_reflex(arm, flag):
    """A cycle with a joint flagged or a torque ratio not <= 1 on an active arm: the index of that arm, nothing
    written (the simulation then checks the reflexes arm by arm); the same flag on a stopped arm is ignored."""
    rng = np.random.default_rng(7)
    tau, err, flags, ratio, active, st, dof, act = _pair_case(rng)
    if flag == 'position':
        flags[arm, 0] = 3
    elif flag == 'velocity':
        flags[arm, 1] = 5
    else:
        ratio[arm] = 1.2 if flag == 'ratio' else np.nan
    before = {k: v.copy() for k, v in st.items()}
    assert _unless_flagged(True, tau, err, flags, ratio, active, st, dof, act, np.zeros(14)) == arm
    for k, v in st.items():
        np.testing.assert_array_equal(v, before[k])
    active[arm] = False          # stopped (brakes on): its flags do not matter, the other arm is actuated
    assert _unless_flagged(True, tau, err, flags, ratio, active, st, dof, act, np.zeros(14)) == -1
    assert np.all(st['tau_cmd'][arm] == 0.0) and np.all(st['tau_app'][arm] == 0.0)
    assert np.all(st['ctrl'][act[arm]] == 0.0)
    np.testing.assert_array_equal(st['tau_cmd'][1 - arm], tau[1 - arm])


@pytest.mark.parametrize('running', [False, True])
def test_one_call_actuation_equals_the_per_arm_path(running):
    """No flag: what the per-arm path does: running arms get their command, error and actuate()'s motor torque;
    before the brake release (not running) every arm is stopped: zero command, motor torque and ctrl."""
    rng = np.random.default_rng(11)
    for _ in range(20):
        tau, err, flags, ratio, active, st, dof, act = _pair_case(rng)
        qvel = rng.normal(size=14) * 0.05
        ref = {k: v.copy() for k, v in st.items()}
        assert _unless_flagged(running, tau, err, flags, ratio, active, st, dof, act, qvel) == -1
        for k in range(2):
            if running:
                actuate(tau[k].copy(), ref['pending'][k], ref['tau_app'][k], True, 1.0, TAU_MAX, qvel, dof[k],
                        np.full(7, 0.5), np.full(7, 0.08), 0.02, True, ref['ctrl'], act[k])
                ref['tau_cmd'][k], ref['err_out'][k] = tau[k], err[k]
            else:
                ref['tau_cmd'][k] = ref['tau_app'][k] = 0.0
                ref['ctrl'][act[k]] = 0.0
        for k, v in st.items():
            np.testing.assert_array_equal(v, ref[k], err_msg=k)
        assert active.tolist() == [running, running]

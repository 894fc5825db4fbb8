"""capacity_core.capacity: the m = 1 closed form."""

import math
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from _core_oracles import h_rep, random_problem
from scipy.optimize import linprog

import capacity_core as cc


def _lp_interval(J, u, tmin, tmax, bias):
    """min and max s with f = s u feasible (linprog)."""
    A, b = h_rep(J, tmin, tmax, bias)
    a = A @ u
    out = []
    for sign in (1.0, -1.0):
        res = linprog([-sign], A_ub=a[:, None], b_ub=b, bounds=[(None, None)], method="highs")
        assert res.status == 0
        out.append(res.x[0])
    return out[0], out[1]


def test_closed_form_equals_vertex_search_and_lp():
    rng = np.random.default_rng(31)
    for _ in range(200):
        n = int(rng.integers(1, 9))
        m = int(rng.integers(1, min(n, 6) + 1))
        J, tmin, tmax, bias = random_problem(rng, n, m)
        u = rng.standard_normal(m)
        u /= np.linalg.norm(u)
        cap = cc.max_force_along(J, u, tmin, tmax, bias)
        assert cap.feasible and cap.min_force <= 0.0 <= cap.max_force
        # m = 1 vertex search on the projected Jacobian (u^T J): its two vertices
        V = cc.force_polytope_vertices((u @ J)[None, :], tmin, tmax, bias)
        np.testing.assert_allclose(np.sort(V[:, 0]), [cap.min_force, cap.max_force], rtol=1e-9, atol=1e-9)
        smax, smin = _lp_interval(J, u, tmin, tmax, bias)
        np.testing.assert_allclose([cap.max_force, cap.min_force], [smax, smin], rtol=1e-7, atol=1e-7)
        # the reported joints are at a limit at the extreme forces
        for s, j in ((cap.max_force, cap.limiting_joint_max), (cap.min_force, cap.limiting_joint_min)):
            tau = J.T @ (s * u) + bias
            assert min(abs(tau[j] - tmin[j]), abs(tau[j] - tmax[j])) <= 1e-9 * (1 + abs(tau[j]))


def test_m1_jacobian_direction_sign():
    J = np.array([[2.0, -1.0, 0.5]])
    tmin, tmax = np.array([-4.0, -1.0, -3.0]), np.array([2.0, 3.0, 1.0])
    up = cc.max_force_along(J, [1.0], tmin, tmax)
    down = cc.max_force_along(J, [-1.0], tmin, tmax)
    # joint 0: s in [-2, 1]; joint 1: s in [-3, 1]; joint 2: s in [-6, 2]
    assert (up.max_force, up.min_force, up.limiting_joint_max, up.limiting_joint_min) == (1.0, -2.0, 0, 0)
    assert down.max_force == 2.0 and down.min_force == -1.0


def test_max_vertical_force_is_along_z():
    rng = np.random.default_rng(2)
    J, tmin, tmax, bias = random_problem(rng, 7, 3)
    assert cc.max_vertical_force(J, tmin, tmax, bias) == cc.max_force_along(J, (0, 0, 1), tmin, tmax, bias)


def test_infeasible_bias_flagged():
    J = np.array([[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    tmin, tmax = -np.ones(3), np.ones(3)
    # joint 2 torque is s * 2 + 5 along x: needs s in [-3, -2]; joint 0 needs s in [-1, 1]
    cap = cc.max_force_along(J, (1, 0, 0), tmin, tmax, np.array([0.0, 5.0, 0.0]))
    assert not cap.feasible and cap.min_force > cap.max_force
    assert math.isfinite(cap.max_force) and math.isfinite(cap.min_force)
    # a joint decoupled from the direction beyond its limit
    cap = cc.max_force_along(J, (1, 0, 0), tmin, tmax, np.array([0.0, 0.0, 3.0]))
    assert not cap.feasible and cap.limiting_joint_max == 2 and cap.limiting_joint_min == 2


def test_direction_in_null_space_is_unbounded():
    J = np.array([[1.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
    cap = cc.max_force_along(J, (0, 1, 0), -np.ones(2), np.ones(2))
    assert cap.feasible and cap.max_force == math.inf and cap.min_force == -math.inf
    assert cap.limiting_joint_max == -1 and cap.limiting_joint_min == -1


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(direction=(0, 0, 2)), cc.DirectionError, "unit vector"),
        (dict(direction=(0, 0)), cc.InputShapeError, "direction must have length 3"),
        (dict(direction=(0, np.nan, 1)), cc.NonFiniteInputError, "direction"),
        (dict(tau_min=np.full(7, 2.0)), cc.LimitsError, "tau_min > tau_max"),
        (dict(tau_bias=np.ones(6)), cc.InputShapeError, "tau_bias"),
        (dict(J=np.ones((3, 7, 1))), cc.InputShapeError, "J must be 2-D"),
    ],
)
def test_bad_input(kwargs, exc, match):
    args = dict(J=np.ones((3, 7)), direction=(0, 0, 1), tau_min=-np.ones(7), tau_max=np.ones(7), tau_bias=None)
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        cc.max_force_along(args["J"], args["direction"], args["tau_min"], args["tau_max"], args["tau_bias"])
    assert issubclass(exc, ValueError)


@pytest.mark.parametrize("which", range(5))
def test_non_numeric_argument_names_it(which):
    args = [np.ones((3, 7)), (0, 0, 1), -np.ones(7), np.ones(7), np.zeros(7)]
    names = ["J", "direction", "tau_min", "tau_max", "tau_bias"]
    args[which] = "not a number"
    with pytest.raises(cc.InputShapeError, match=names[which]):
        cc.max_force_along(*args)


def test_unit_tolerance_kwarg():
    J = np.ones((3, 7))
    cc.max_force_along(J, (0, 0, 1.001), -np.ones(7), np.ones(7), unit_tol=1e-2)
    with pytest.raises(ValueError):
        cc.max_force_along(J, (0, 0, 1.001), -np.ones(7), np.ones(7))


# ---------------------------------------------------------------------------
# arm_capacity_along and the physical bias sign
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["panda", "ur5", "planar4r"])
def test_arm_capacity_along_matches_explicit_pipeline(robots, name):
    robot = robots[name]
    data = robot.create_data()
    rng = np.random.default_rng(41)
    z = (0.0, 0.0, 1.0)
    for _ in range(20):
        q = cc.random_configuration(robot, rng)
        dq = rng.uniform(-1, 1, robot.n)
        ddq = rng.uniform(-1, 1, robot.n)
        fn = rng.uniform(-5, 5, robot.m)
        J = cc.task_jacobian(robot, data, q)
        uz = np.array([0.0, 1.0]) if robot.m == 2 else np.array(z)
        for kw in ({}, dict(dq=dq, ddq=ddq), dict(f_nominal=fn), dict(dq=dq, f_nominal=fn)):
            got = cc.arm_capacity_along(robot, data, q, z, **kw)
            bias = cc.residual_bias(robot, data, q, **kw)
            ref = cc.max_force_along(J, uz, robot.tau_min, robot.tau_max, bias)
            np.testing.assert_allclose([got.max_force, got.min_force], [ref.max_force, ref.min_force], rtol=1e-12)
            assert (got.limiting_joint_max, got.limiting_joint_min, got.feasible) == (
                ref.limiting_joint_max,
                ref.limiting_joint_min,
                ref.feasible,
            )


def test_arm_capacity_direction_handling(planar4r, panda):
    d = planar4r.create_data()
    q = np.array([0.3, -0.5, 0.4, 0.2])
    a = cc.arm_capacity_along(planar4r, d, q, (1.0, 0.0, 0.0))
    b = cc.arm_capacity_along(planar4r, d, q, (1.0, 0.0))  # task-space (x, z) coordinates
    assert a == b
    with pytest.raises(cc.DirectionError, match="task plane"):
        cc.arm_capacity_along(planar4r, d, q, (0.0, 1.0, 0.0))
    dp = panda.create_data()
    with pytest.raises(cc.InputShapeError, match="q must have shape"):
        cc.arm_capacity_along(panda, dp, np.zeros(9))
    with pytest.raises(cc.NonFiniteInputError, match="q contains"):
        cc.arm_capacity_along(panda, dp, np.r_[np.zeros(6), np.nan])
    with pytest.raises(cc.DirectionError):
        cc.arm_capacity_along(panda, dp, np.zeros(7), np.array([0.0, 0.0, 0.5]))


def _with_tip_mass(robot, mass):
    """Copy of the robot's model with a point mass at the tip frame."""
    model = pin.Model(robot.model)
    frame = model.frames[robot.tip_frame_id]
    model.appendBodyToJoint(frame.parentJoint, pin.Inertia(mass, np.zeros(3), np.zeros((3, 3))), frame.placement)
    return model


@pytest.mark.parametrize("name", ["panda", "ur5", "planar4r"])
def test_gravity_bias_sign_with_point_mass(robots, name):
    """g_loaded(q) = g(q) + J^T (0, 0, m g): lifting a load is f_z = +m g."""
    robot = robots[name]
    mass = 2.5
    g0 = 9.81
    loaded = _with_tip_mass(robot, mass)
    ldata = loaded.createData()
    data = robot.create_data()
    rng = np.random.default_rng(43)
    f_load = np.array([0.0, 0.0, mass * g0])[list(robot.task_axes)]
    assert np.isclose(-robot.model.gravity.linear[2], g0)
    for _ in range(15):
        q = cc.random_configuration(robot, rng)
        J = cc.task_jacobian(robot, data, q)
        g = cc.gravity_torque(robot, data, q)
        g_loaded = pin.computeGeneralizedGravity(loaded, ldata, q)
        np.testing.assert_allclose(g_loaded, g + J.T @ f_load, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(cc.residual_bias(robot, data, q, f_nominal=f_load), g_loaded, atol=1e-10)
        # residual capacity with the nominal load == capacity of the loaded robot
        with_nominal = cc.arm_capacity_along(robot, data, q, f_nominal=f_load)
        Jl = pin.computeFrameJacobian(loaded, ldata, q, robot.tip_frame_id, pin.LOCAL_WORLD_ALIGNED)[
            list(robot.task_axes)
        ]
        uz = np.array([0.0, 0.0, 1.0])[list(robot.task_axes)]
        loaded_cap = cc.max_force_along(Jl, uz, robot.tau_min, robot.tau_max, g_loaded)
        np.testing.assert_allclose(with_nominal.max_force, loaded_cap.max_force, rtol=1e-9, atol=1e-9)
        # and the extra lift available shrinks by exactly m g
        free = cc.arm_capacity_along(robot, data, q)
        if free.feasible and with_nominal.feasible:
            np.testing.assert_allclose(with_nominal.max_force, free.max_force - mass * g0, rtol=1e-9, atol=1e-9)
        # same for the full polytope: P_f(bias g + J^T f_load) = P_f(g) - f_load
        P0 = cc.force_polytope_vertices(J, robot.tau_min, robot.tau_max, g)
        P1 = cc.force_polytope_vertices(J, robot.tau_min, robot.tau_max, g_loaded)
        from _core_oracles import assert_same_vertex_set

        assert_same_vertex_set(P1, P0 - f_load, rtol=1e-8)


def test_import_is_light_and_has_no_numba():
    code = (
        "import sys, time; t = time.perf_counter(); import numpy, pinocchio; t1 = time.perf_counter();"
        "import capacity_core as cc; t2 = time.perf_counter();"
        "r = cc.load_robot('panda'); d = r.create_data();"
        "cc.arm_capacity_along(r, d, [0, 0, 0, -1.5, 0, 1.5, 0]);"
        "cc.max_force_along([[1.0, 2.0]], [1.0], [-1, -1], [1, 1]);"
        "assert 'numba' not in sys.modules, 'numba imported';"
        "assert 'scipy' not in sys.modules, 'scipy imported';"
        "print(t2 - t1)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert float(out.stdout.strip()) < 0.5

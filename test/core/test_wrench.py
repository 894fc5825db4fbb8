"""capacity_core.wrench: residual wrench polytopes and wrench-optimal load sharing.

Oracles (independent of the module's LP): a max-min-margin LP written in joint-torque space
(variables tau_i; w_i = pinv(J_i^T)(tau_i - bias_i) with the null-space condition), a bisection
over the object-wrench scale of a pure feasibility LP in torque space, and the paper's lambda rule.
"""

import numpy as np
import pinocchio as pin
import pytest
from numpy.testing import assert_allclose
from scipy.linalg import null_space
from scipy.optimize import linprog

import capacity_core as cc
from capacity_core import wrench as wr
from capacity_core.load_sharing import split_load

G0 = 9.81
MASS = 12.0
BASES = ((0.0, 0.5, 0.0), (0.0, -0.5, 0.0))
READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


@pytest.fixture(scope="module")
def panda_data(panda):
    return panda.create_data()


def weight(mass=MASS):
    return np.array([0.0, 0.0, mass * G0, 0.0, 0.0, 0.0])


def random_pair(panda, data, rng):
    """Two Pandas at BASES in random configurations; com = TCP midpoint plus a small offset."""
    polys = [
        cc.arm_wrench_polytope(panda, data, cc.random_configuration(panda, rng), base_position=b)
        for b in BASES
    ]
    com = 0.5 * (polys[0].tcp_position + polys[1].tcp_position) + rng.uniform(-0.05, 0.05, 3)
    return polys, com


# ----------------------------------------------------------------------------- oracles


def grasp_block(p, com):
    r = p.tcp_position - com
    S = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    return np.block([[np.eye(3), np.zeros((3, 3))], [S, np.eye(3)]])


def torque_space_rows(polys, com):
    """Per arm: (P_i, Z_i): w_i = P_i (tau_i - bias_i) with Z_i^T (tau_i - bias_i) = 0."""
    out = []
    for p in polys:
        J = p.J6
        assert np.linalg.matrix_rank(J) == 6
        out.append((grasp_block(p, com) @ np.linalg.pinv(J.T), null_space(J), np.linalg.pinv(J.T)))
    return out


def gripper_rows(P, hand_moment, hand_force):
    """(row, bound) pairs |row (tau - bias)| <= bound of the gripper limits, w = P (tau - bias)."""
    extra = []
    if hand_moment is not None:
        extra += [(P[3 + k], hand_moment) for k in range(3)]
    if hand_force is not None:  # the inscribed octagon of |F_xy| <= h (as documented)
        for a in np.arange(4) * np.pi / 4:
            extra.append((np.cos(a) * P[0] + np.sin(a) * P[1], hand_force * np.cos(np.pi / 8)))
    return extra


def oracle_margin(polys, w_obj, com, hand_moment=None, hand_force=None, grasp_sets=None, grasp_objective=True):
    """max t over tau (torque space), by linprog 'highs-ipm'; returns (t*, wrenches).

    ``grasp_sets`` (per hand (A, b), world axes): ``A w <= b`` hard and, with ``grasp_objective``, t also
    bounded by every hand's grasp margin: ``A w <= (1 - 2 t) b`` (w = P (tau - bias))."""
    rows = torque_space_rows(polys, com)
    ns = [p.n for p in polys]
    nx = sum(ns) + 1
    offs = np.cumsum([0] + ns)
    A_eq, b_eq, A_ub, b_ub = [], [], [], []
    Geq = np.zeros((6, nx))
    beq = np.array(w_obj, float)
    for i, (p, (GP, Z, P)) in enumerate(zip(polys, rows)):
        sl = slice(offs[i], offs[i + 1])
        Geq[:, sl] = GP
        beq = beq + GP @ p.tau_bias
        for z in Z.T:
            row = np.zeros(nx)
            row[sl] = z
            A_eq.append(row)
            b_eq.append(z @ p.tau_bias)
        r = p.tau_max - p.tau_min
        for sgn, lim in ((1.0, p.tau_max), (-1.0, -p.tau_min)):
            blk = np.zeros((p.n, nx))
            blk[:, sl] = sgn * np.eye(p.n)
            blk[:, -1] = r
            A_ub.append(blk)
            b_ub.append(lim)
        for prow, bound in gripper_rows(P, hand_moment, hand_force):  # |prow (tau - bias)| <= bound
            for sgn in (1.0, -1.0):
                row = np.zeros((1, nx))
                row[0, sl] = sgn * prow
                A_ub.append(row)
                b_ub.append(np.array([bound + sgn * prow @ p.tau_bias]))
        if grasp_sets is not None:  # A P (tau - bias) [+ 2 t b] <= b
            A, b = (np.asarray(v, float) for v in grasp_sets[i])
            for weight_t in ((0.0, 2.0) if grasp_objective else (0.0,)):
                blk = np.zeros((len(b), nx))
                blk[:, sl] = A @ P
                blk[:, -1] = weight_t * b
                A_ub.append(blk)
                b_ub.append(b + A @ P @ p.tau_bias)
    A_eq = np.vstack([Geq] + [np.atleast_2d(a) for a in A_eq])
    b_eq = np.concatenate([beq, b_eq])
    c = np.zeros(nx)
    c[-1] = -1.0
    res = linprog(c, A_ub=np.vstack(A_ub), b_ub=np.concatenate(b_ub), A_eq=A_eq, b_eq=b_eq,
                  bounds=[(None, None)] * nx, method="highs-ipm")
    if res.status == 2:
        return None, None
    assert res.status == 0, res.message
    taus = [res.x[offs[i]:offs[i + 1]] for i in range(len(polys))]
    ws = np.array([P @ (tau - p.tau_bias) for p, tau, (_, _, P) in zip(polys, taus, rows)])
    return res.x[-1], ws


def torque_feasible(polys, w_obj, com, s):
    """Is s * w_obj carriable?  Pure feasibility LP over tau with tau_min <= tau <= tau_max."""
    rows = torque_space_rows(polys, com)
    ns = [p.n for p in polys]
    offs = np.cumsum([0] + ns)
    A_eq = []
    b_eq = []
    Geq = np.hstack([GP for GP, _, _ in rows])
    A_eq.append(Geq)
    b_eq.append(s * np.asarray(w_obj) + sum(GP @ p.tau_bias for p, (GP, _, _) in zip(polys, rows)))
    for i, (p, (_, Z, _)) in enumerate(zip(polys, rows)):
        blk = np.zeros((Z.shape[1], offs[-1]))
        blk[:, offs[i]:offs[i + 1]] = Z.T
        A_eq.append(blk)
        b_eq.append(Z.T @ p.tau_bias)
    bounds = [(lo, hi) for p in polys for lo, hi in zip(p.tau_min, p.tau_max)]
    res = linprog(np.zeros(offs[-1]), A_eq=np.vstack(A_eq), b_eq=np.concatenate(b_eq),
                  bounds=bounds, method="highs-ds")
    return res.status == 0


def bisect_scale(polys, w_obj, com, tol=1e-9):
    if not torque_feasible(polys, w_obj, com, 0.0):
        return 0.0
    lo, hi = 0.0, 1.0
    while torque_feasible(polys, w_obj, com, hi):
        lo, hi = hi, 2.0 * hi
        assert hi < 1e4
    while hi - lo > tol * max(1.0, hi):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if torque_feasible(polys, w_obj, com, mid) else (lo, mid)
    return lo


def lambda_rule(polys, w_obj, com):
    """The paper's split: vertical forces by lambda_i ~ f_i,max, the balancing moment shared equally."""
    caps = [cc.max_vertical_force(p.J6[:3], p.tau_min, p.tau_max, p.tau_bias).max_force for p in polys]
    split = split_load(caps, w_obj[2])
    N = len(polys)
    ws = np.zeros((N, 6))
    ws[:, 2] = split.setpoints
    moment = w_obj[3:] - sum(np.cross(p.tcp_position - com, w[:3]) for p, w in zip(polys, ws))
    ws[:, 3:] = moment / N
    return ws


def check_solution(polys, res, w_obj, com, margin=0.0, tol=1e-6):
    """Equilibrium to tol, torques = J^T w + bias, all torques within limits with the margin."""
    ws = res.wrenches
    assert np.isfinite(ws).all()
    F = ws[:, :3].sum(axis=0)
    M = sum(w[3:] + np.cross(p.tcp_position - com, w[:3]) for p, w in zip(polys, ws))
    assert_allclose(F, w_obj[:3], atol=tol, rtol=0)
    assert_allclose(M, w_obj[3:], atol=tol, rtol=0)
    for p, w, tau in zip(polys, ws, res.joint_torques):
        assert_allclose(tau, p.J6.T @ w + p.tau_bias, atol=1e-9, rtol=0)
        r = p.tau_max - p.tau_min
        assert np.all(tau <= p.tau_max - margin * r + tol)
        assert np.all(tau >= p.tau_min + margin * r - tol)


# ----------------------------------------------------------------------------- polytope


def test_residual_wrench_polytope_h_rep_and_membership():
    rng = np.random.default_rng(0)
    J6 = rng.normal(size=(6, 7))
    lo, hi = -rng.uniform(5, 50, 7), rng.uniform(5, 50, 7)
    bias = rng.uniform(-3, 3, 7)
    P = cc.residual_wrench_polytope(J6, lo, hi, bias, tcp_position=[0.1, 0.2, 0.3])
    assert_allclose(P.A, np.vstack([J6.T, -J6.T]), rtol=0, atol=0)
    assert_allclose(P.b, np.concatenate([hi - bias, bias - lo]), rtol=0, atol=0)
    assert_allclose(P.residual_min, lo - bias, rtol=0, atol=0)
    assert_allclose(P.residual_max, hi - bias, rtol=0, atol=0)
    assert P.tcp_position.shape == (3,) and not P.A.flags.writeable
    for w in rng.normal(scale=5.0, size=(500, 6)):
        tau = J6.T @ w + bias
        assert P.contains(w) == bool(np.all((tau >= lo) & (tau <= hi)))
        assert_allclose(P.margins(w), np.minimum(hi - tau, tau - lo) / (hi - lo), rtol=0, atol=1e-12)


def test_arm_wrench_polytope_matches_kinematics(panda, panda_data):
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = cc.random_configuration(panda, rng)
        P = cc.arm_wrench_polytope(panda, panda_data, q)
        assert_allclose(P.J6[:3], cc.task_jacobian(panda, panda_data, q), rtol=0, atol=1e-12)
        assert_allclose(P.tau_bias, cc.gravity_torque(panda, panda_data, q), rtol=0, atol=1e-10)
        pin.framesForwardKinematics(panda.model, panda_data, q)
        tcp = panda_data.oMf[panda.tip_frame_id].translation.copy()
        assert_allclose(P.tcp_position, tcp, rtol=0, atol=1e-12)
        # angular rows: finite differences of the TCP orientation (world axes)
        dq = rng.normal(size=7) * 1e-6
        R0 = panda_data.oMf[panda.tip_frame_id].rotation.copy()
        pin.framesForwardKinematics(panda.model, panda_data, q + dq)
        omega = pin.log3(panda_data.oMf[panda.tip_frame_id].rotation @ R0.T)
        assert_allclose(P.J6[3:] @ dq, omega, rtol=0, atol=1e-9)
        # a yawed, shifted base rotates the rows and the TCP; gravity bias unchanged
        yaw = rng.uniform(-np.pi, np.pi)
        Q = cc.arm_wrench_polytope(panda, panda_data, q, base_position=(0.3, -0.2, 0.1), base_yaw=yaw)
        Rz = pin.utils.rpyToMatrix(0.0, 0.0, yaw)
        assert_allclose(Q.J6[:3], Rz @ P.J6[:3], rtol=0, atol=1e-12)
        assert_allclose(Q.J6[3:], Rz @ P.J6[3:], rtol=0, atol=1e-12)
        assert_allclose(Q.tcp_position, np.array([0.3, -0.2, 0.1]) + Rz @ tcp, rtol=0, atol=1e-12)
        assert_allclose(Q.tau_bias, P.tau_bias, rtol=0, atol=1e-10)
        wn = rng.normal(size=6)
        Wn = cc.arm_wrench_polytope(panda, panda_data, q, wrench_nominal=wn)
        assert_allclose(Wn.tau_bias, P.tau_bias + P.J6.T @ wn, rtol=0, atol=1e-10)


# ----------------------------------------------------------------------------- distribution


def test_margin_matches_torque_space_oracle(panda, panda_data):
    rng = np.random.default_rng(2)
    for k in range(15):
        polys, com = random_pair(panda, panda_data, rng)
        w_obj = weight(rng.uniform(1.0, 15.0))
        w_obj[3:] = rng.normal(scale=1.0, size=3)
        res = cc.distribute_wrench(polys, w_obj, com, min_margin=-np.inf)
        t_star, _ = oracle_margin(polys, w_obj, com)
        assert res.feasible and res.status == "optimal"
        assert_allclose(res.min_margin, t_star, atol=1e-6, rtol=0)
        check_solution(polys, res, w_obj, com, margin=res.min_margin)
        arm, joint = res.limiting_joint
        assert_allclose(res.joint_margins[arm][joint], res.min_margin, atol=0, rtol=0)
        hard = cc.distribute_wrench(polys, w_obj, com, compute_max_scale=False)
        assert hard.feasible == (t_star >= -1e-7)
        if hard.feasible:
            assert_allclose(hard.min_margin, t_star, atol=1e-6, rtol=0)
            check_solution(polys, hard, w_obj, com)


def test_gripper_bounds_match_oracle_and_hold(panda, panda_data):
    rng = np.random.default_rng(3)
    n_feasible = 0
    for k in range(12):
        polys, com = random_pair(panda, panda_data, rng)
        if k % 2:  # com on the grasp line: vertical forces alone balance it, always feasible
            a, b = polys[0].tcp_position, polys[1].tcp_position
            com = a + rng.uniform(0.2, 0.8) * (b - a)
        w_obj = weight(rng.uniform(1.0, 10.0))
        h, mu = rng.uniform(0.0, 20.0), rng.uniform(0.0, 3.0)
        free = cc.distribute_wrench(polys, w_obj, com, min_margin=-np.inf)
        res = cc.distribute_wrench(polys, w_obj, com, min_margin=-np.inf, hand_force_bounds=h,
                                   hand_moment_bounds=mu)
        t_star, _ = oracle_margin(polys, w_obj, com, hand_moment=mu, hand_force=h)
        assert res.feasible == (t_star is not None)
        assert res.feasible or k % 2 == 0
        if not res.feasible:  # the grippers cannot balance the moment: no scale reaches 1
            assert res.max_scale < 1.0
            continue
        n_feasible += 1
        assert_allclose(res.min_margin, t_star, atol=1e-6, rtol=0)
        assert res.min_margin <= free.min_margin + 1e-9  # constraints cannot help
        check_solution(polys, res, w_obj, com, margin=res.min_margin)
        assert np.all(np.abs(res.wrenches[:, 3:]) <= mu + 1e-7)
        assert np.all(np.linalg.norm(res.wrenches[:, :2], axis=1) <= h + 1e-7)
    assert n_feasible >= 6


def test_internal_force_and_moment_bounds(panda, panda_data):
    rng = np.random.default_rng(4)
    polys, com = random_pair(panda, panda_data, rng)
    w_obj = weight(5.0)
    e = polys[1].tcp_position - polys[0].tcp_position
    e /= np.linalg.norm(e)
    previous = np.inf
    for H in (np.inf, 40.0, 10.0, 1.0, 0.0):
        kw = {} if np.isinf(H) else {"max_internal_force": H, "max_internal_moment": H / 10}
        res = cc.distribute_wrench(polys, w_obj, com, min_margin=-np.inf, **kw)
        assert res.feasible
        check_solution(polys, res, w_obj, com, margin=res.min_margin)
        w1, w2 = res.wrenches
        assert abs(e @ (w1[:3] - w2[:3])) / 2 <= H + 1e-7
        assert abs(e @ (w1[3:] - w2[3:])) / 2 <= H / 10 + 1e-7
        assert res.min_margin <= previous + 1e-9
        previous = res.min_margin


def test_max_scale_matches_bisection(panda, panda_data):
    rng = np.random.default_rng(5)
    for _ in range(6):
        polys, com = random_pair(panda, panda_data, rng)
        w_obj = weight()
        w_obj[3:] = rng.normal(scale=0.5, size=3)
        s = cc.max_wrench_scale(polys, w_obj, com)
        s_ref = bisect_scale(polys, w_obj, com)
        assert_allclose(s.scale, s_ref, rtol=1e-5, atol=1e-7)
        res = cc.distribute_wrench(polys, w_obj, com)
        assert_allclose(res.max_scale, s.scale, rtol=1e-9, atol=0)
        assert res.feasible == (s_ref >= 1.0 - 1e-6) or abs(s_ref - 1.0) < 1e-5
        if s.scale > 0:  # the distribution at the limit carries s* w_obj within the limits
            check = wr.WrenchDistribution(s.wrenches, tuple(p.joint_torques(w) for p, w in zip(polys, s.wrenches)),
                                          (), 0.0, None, True, "optimal", 0.0, s.scale)
            check_solution(polys, check, s.scale * w_obj, com)


def test_margin_at_least_lambda_rule(panda, panda_data):
    rng = np.random.default_rng(6)
    for _ in range(30):
        polys, com = random_pair(panda, panda_data, rng)
        w_obj = weight()
        ws = lambda_rule(polys, w_obj, com)
        lam_margin = min(p.margins(w).min() for p, w in zip(polys, ws))
        res = cc.distribute_wrench(polys, w_obj, com, min_margin=-np.inf, compute_max_scale=False)
        assert res.min_margin >= lam_margin - 1e-9


def test_solvers_agree_on_the_regularised_optimum(panda, panda_data):
    rng = np.random.default_rng(7)
    for _ in range(5):
        polys, com = random_pair(panda, panda_data, rng)
        results = [cc.distribute_wrench(polys, weight(3.0), com, min_margin=-np.inf, method=m)
                   for m in cc.WRENCH_METHODS]
        for r in results[1:]:
            assert_allclose(r.min_margin, results[0].min_margin, atol=1e-7, rtol=0)
            assert_allclose(r.wrenches, results[0].wrenches, atol=1e-4, rtol=0)
            assert_allclose(r.max_scale, results[0].max_scale, rtol=1e-6, atol=0)


def random_grasp_sets(rng, N):
    """Per hand (A, b) in world axes: a parallel gripper's set (random grip force, friction, orientation) or a
    random polytope around the zero wrench (unit rows, 20-120 wide: it binds at the loads of these tests)."""
    import dataclasses
    from scipy.spatial.transform import Rotation

    from capacity_testing import REPO

    spec = cc.load_object_description(REPO / "config" / "object.yaml").grasp
    sets = []
    for _ in range(N):
        if rng.random() < 0.5:
            grip = dataclasses.replace(spec, type="parallel_gripper", grip_force=float(rng.uniform(40.0, 200.0)),
                                       friction=float(rng.uniform(0.3, 0.8)))
            sets.append(cc.grasp_wrench_set(grip).in_frame(Rotation.random(random_state=rng).as_matrix()))
        else:
            A = rng.normal(size=(int(rng.integers(12, 30)), 6))
            sets.append((A / np.linalg.norm(A, axis=1, keepdims=True), rng.uniform(20.0, 120.0, len(A))))
    return sets


def grasp_margins(sets, ws):
    """Per hand (1 - gauge) / 2 of its wrench in its set, the gauge max_k A_k w / b_k."""
    return np.array([(1.0 - np.max(A @ w / b)) / 2.0 for (A, b), w in zip(sets, ws)])


def test_margin_with_grasp_sets_is_the_max_min_of_torque_and_grasp_margins(panda, panda_data):
    """distribute_wrench with grasp sets maximises min(torque margins, grasp margins (1 - gauge) / 2), the grasp
    rows hard: against the torque-space oracle of that max-min (linprog 'highs-ipm'), on random pairs, loads and
    sets. t* to 1e-6 (the L1 regulariser 1e-6 and the interior-point tolerance); every grasp row within 1e-7 of
    b and of (1 - 2 t) b. A min_margin > 0 is required of the torque margin alone."""
    rng = np.random.default_rng(21)
    seen = {"grasp binds": 0, "torque binds": 0, "infeasible": 0}
    for k in range(30):
        polys, com = random_pair(panda, panda_data, rng)
        w_obj = weight(rng.uniform(0.5, 12.0))
        w_obj[3:] = rng.normal(scale=0.5, size=3)
        sets = random_grasp_sets(rng, 2)
        t_star, _ = oracle_margin(polys, w_obj, com, grasp_sets=sets)
        res = cc.distribute_wrench(polys, w_obj, com, grasp_sets=sets, min_margin=-np.inf, compute_max_scale=False)
        assert res.feasible == (t_star is not None), (k, res.status)
        if t_star is None:       # no balanced wrench inside both sets
            seen["infeasible"] += 1
            continue
        g = grasp_margins(sets, res.wrenches)
        t = min(res.min_margin, g.min())
        assert_allclose(t, t_star, atol=1e-6, rtol=0)
        check_solution(polys, res, w_obj, com, margin=res.min_margin)
        for (A, b), w in zip(sets, res.wrenches):
            assert np.all(A @ w <= b + 1e-7)                           # hard, also for t < 0
            assert np.all(A @ w <= (1.0 - 2.0 * t) * b + 1e-7)          # gauge <= 1 - 2 t
        seen["grasp binds" if g.min() < res.min_margin + 1e-6 else "torque binds"] += 1
        default = cc.distribute_wrench(polys, w_obj, com, grasp_sets=sets, compute_max_scale=False)  # t >= 0
        assert default.feasible == (t_star >= -1e-7), (k, t_star)
        if default.feasible:
            assert_allclose(min(default.min_margin, grasp_margins(sets, default.wrenches).min()), t_star, atol=1e-6)
            check_solution(polys, default, w_obj, com)
        # min_margin > 0: the torque margin alone, the grasp margin of the hard rows only (old objective's oracle)
        t_torque, _ = oracle_margin(polys, w_obj, com, grasp_sets=sets, grasp_objective=False)
        assert t_torque >= t_star - 1e-7
        if t_torque > 0.02:
            for m, ok in ((t_torque - 0.01, True), (t_torque + 0.01, False)):
                r = cc.distribute_wrench(polys, w_obj, com, grasp_sets=sets, min_margin=m, compute_max_scale=False)
                assert r.feasible == ok, (k, m, t_torque)
                if ok:
                    check_solution(polys, r, w_obj, com, margin=m)
                    assert np.all(grasp_margins(sets, r.wrenches) >= -1e-9)
    assert seen["grasp binds"] >= 5 and seen["torque binds"] >= 2 and seen["infeasible"] >= 1, seen


# ----------------------------------------------------------------------------- two Pandas, 12 kg


def ik_top_down(panda, data, base, target, q0, iters=300):
    """Damped least squares IK: TCP at target (world) with its z axis pointing down."""
    goal = pin.SE3(pin.utils.rpyToMatrix(np.pi, 0.0, 0.0), np.asarray(target) - np.asarray(base))
    q = np.array(q0, float)
    for _ in range(iters):
        pin.framesForwardKinematics(panda.model, data, q)
        err = pin.log6(data.oMf[panda.tip_frame_id].actInv(goal)).vector
        if np.linalg.norm(err) < 1e-10:
            break
        J = pin.computeFrameJacobian(panda.model, data, q, panda.tip_frame_id, pin.ReferenceFrame.LOCAL)
        q = q + J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(6), err)
    assert np.linalg.norm(err) < 1e-8
    assert np.all(q >= panda.q_min) and np.all(q <= panda.q_max)
    return q


@pytest.mark.parametrize("com", [(0.45, 0.0, 0.25), (0.55, 0.0, 0.35), (0.4, 0.0, 0.15)])
def test_two_pandas_carry_12kg_sensibly(panda, panda_data, com):
    com = np.array(com)
    polys = []
    for base, side in zip(BASES, (1.0, -1.0)):
        target = com + np.array([0.0, 0.15 * side, 0.06])
        q = ik_top_down(panda, panda_data, base, target, READY)
        polys.append(cc.arm_wrench_polytope(panda, panda_data, q, base_position=base))
        assert_allclose(polys[-1].tcp_position, target, atol=1e-8, rtol=0)
    G = MASS * G0
    res = cc.distribute_wrench(polys, weight(), com, hand_force_bounds=20.0, hand_moment_bounds=5.0,
                               max_internal_force=20.0)
    assert res.feasible, res.status
    check_solution(polys, res, weight(), com, margin=res.min_margin)
    Fz = res.wrenches[:, 2]
    assert np.all(Fz > 0.1 * G) and np.all(Fz < 0.9 * G)  # both arms lift a real share
    assert 0.0 < res.min_margin < 0.5
    # s* M is the carriable mass: more than 12 kg here, less than the sum of the arms' best lifts
    best = []
    for p in polys:  # max F_z over each arm's own wrench polytope (no equilibrium)
        r = linprog([0, 0, -1, 0, 0, 0], A_ub=p.A, b_ub=p.b, bounds=[(None, None)] * 6, method="highs")
        best.append(-r.fun)
    assert 1.0 < res.max_scale and res.max_scale * G <= sum(best) + 1e-6
    assert res.max_scale * MASS < 60.0
    # the paper's lambda rule never beats the LP (without gripper bounds: lambda uses hand moments)
    lam = lambda_rule(polys, weight(), com)
    free = cc.distribute_wrench(polys, weight(), com)
    assert free.min_margin >= res.min_margin - 1e-9 and free.max_scale >= res.max_scale - 1e-9
    assert free.min_margin >= min(p.margins(w).min() for p, w in zip(polys, lam)) - 1e-9
    # rigid grippers taking only vertical force: the moment balance forces a 50/50 split, so the
    # pair carries exactly twice the weaker arm's vertical force capacity (3-D force polytope)
    pure = cc.distribute_wrench(polys, weight(), com, hand_force_bounds=0.0, hand_moment_bounds=0.0)
    caps = [cc.max_vertical_force(p.J6[:3], p.tau_min, p.tau_max, p.tau_bias).max_force for p in polys]
    assert_allclose(pure.wrenches, [[0, 0, G / 2, 0, 0, 0]] * 2, atol=1e-6, rtol=0)
    assert_allclose(pure.max_scale * G, 2 * min(caps), rtol=1e-7, atol=0)


# ----------------------------------------------------------------------------- infeasible, bad input


def test_infeasible_load_reports_status_not_nan(panda, panda_data):
    rng = np.random.default_rng(8)
    polys, com = random_pair(panda, panda_data, rng)
    res = cc.distribute_wrench(polys, weight(500.0), com)
    assert not res.feasible and res.status == "infeasible"
    assert_allclose(res.wrenches, 0.0, atol=0, rtol=0)
    assert res.min_margin == -np.inf and res.limiting_joint is None
    for p, tau in zip(polys, res.joint_torques):
        assert_allclose(tau, p.tau_bias, atol=0, rtol=0)
    assert 0.0 <= res.max_scale < 1.0
    # a sideways object force the grippers may not take: s* = 0
    s = cc.max_wrench_scale(polys, [10.0, 0, 0, 0, 0, 0], com, hand_force_bounds=0.0)
    assert s.feasible and s.scale == 0.0
    assert not cc.distribute_wrench(polys, [10.0, 0, 0, 0, 0, 0], com, hand_force_bounds=0.0).feasible


def test_zero_object_wrench_and_unbounded_scale(panda, panda_data):
    rng = np.random.default_rng(9)
    polys, com = random_pair(panda, panda_data, rng)
    s = cc.max_wrench_scale(polys, np.zeros(6), com)
    assert s.scale == np.inf and s.status == "unbounded"


def test_solver_exception_becomes_status(panda, panda_data, monkeypatch):
    rng = np.random.default_rng(10)
    polys, com = random_pair(panda, panda_data, rng)

    def boom(*a, **k):
        raise RuntimeError("HiGHS exploded")

    monkeypatch.setattr(wr, "_solve_direct", boom)
    res = cc.distribute_wrench(polys, weight(1.0), com)
    assert not res.feasible and res.status.startswith("solver_error") and "exploded" in res.status
    assert np.isnan(res.max_scale) and np.isfinite(res.wrenches).all()


def test_bad_inputs_name_the_argument(panda, panda_data):
    rng = np.random.default_rng(11)
    polys, com = random_pair(panda, panda_data, rng)
    J6 = polys[0].J6
    lo, hi, b = panda.tau_min, panda.tau_max, polys[0].tau_bias
    cases = [
        (cc.NonFiniteInputError, "object_wrench", lambda: cc.distribute_wrench(polys, [0, 0, np.nan, 0, 0, 0], com)),
        (cc.NonFiniteInputError, "com", lambda: cc.distribute_wrench(polys, weight(), [0, np.inf, 0])),
        (cc.InputShapeError, "com", lambda: cc.distribute_wrench(polys, weight(), [0, 0])),
        (cc.InputShapeError, "object_wrench", lambda: cc.max_wrench_scale(polys, weight()[:3], com)),
        (cc.InputShapeError, "polytopes", lambda: cc.distribute_wrench([], weight(), com)),
        (cc.InputShapeError, "polytopes[1]", lambda: cc.distribute_wrench([polys[0], J6], weight(), com)),
        (cc.InputShapeError, "tcp_position",
         lambda: cc.distribute_wrench([cc.residual_wrench_polytope(J6, lo, hi, b)], weight(), com)),
        (cc.LimitsError, "hand_force_bounds", lambda: cc.distribute_wrench(polys, weight(), com, hand_force_bounds=-1)),
        (cc.NonFiniteInputError, "hand_moment_bounds",
         lambda: cc.distribute_wrench(polys, weight(), com, hand_moment_bounds=[1, np.nan, 1])),
        (cc.InputShapeError, "hand_moment_bounds",
         lambda: cc.distribute_wrench(polys, weight(), com, hand_moment_bounds=[1, 1])),
        (cc.NonFiniteInputError, "regularization",
         lambda: cc.distribute_wrench(polys, weight(), com, regularization=np.nan)),
        (cc.LimitsError, "min_margin", lambda: cc.distribute_wrench(polys, weight(), com, min_margin=0.6)),
        (cc.InputShapeError, "method", lambda: cc.distribute_wrench(polys, weight(), com, method="simplex")),
        (cc.InputShapeError, "J6", lambda: cc.residual_wrench_polytope(J6[:3], lo, hi, b)),
        (cc.NonFiniteInputError, "J6", lambda: cc.residual_wrench_polytope(np.where(J6 > 0.5, np.nan, J6), lo, hi, b)),
        (cc.NonFiniteInputError, "tau_bias", lambda: cc.residual_wrench_polytope(J6, lo, hi, b * np.nan)),
        (cc.InputShapeError, "tau_min", lambda: cc.residual_wrench_polytope(J6, lo[:6], hi, b)),
        (cc.LimitsError, "tau_min", lambda: cc.residual_wrench_polytope(J6, hi, lo, b)),
        (cc.InputShapeError, "tcp_position", lambda: cc.residual_wrench_polytope(J6, lo, hi, b, [0, 0])),
        (cc.InputShapeError, "q", lambda: cc.arm_wrench_polytope(panda, panda_data, READY[:6])),
        (cc.NonFiniteInputError, "base_position",
         lambda: cc.arm_wrench_polytope(panda, panda_data, READY, base_position=[0, np.nan, 0])),
        (cc.NonFiniteInputError, "base_yaw", lambda: cc.arm_wrench_polytope(panda, panda_data, READY, base_yaw=np.nan)),
    ]
    for exc, name, call in cases:
        with pytest.raises(exc, match=name.replace("[", r"\[").replace("]", r"\]")):
            call()
        assert issubclass(exc, ValueError)


@pytest.mark.parametrize("kwargs, exc, name", [
    (dict(hand_force_bounds=-1.0), cc.LimitsError, "hand_force_bounds"),
    (dict(hand_force_bounds=[1.0, 2.0, 3.0]), cc.InputShapeError, "hand_force_bounds"),
    (dict(hand_moment_bounds=[1.0, np.nan, 1.0]), cc.NonFiniteInputError, "hand_moment_bounds"),
    (dict(max_internal_force=-5.0), cc.LimitsError, "max_internal_force"),
    (dict(max_internal_moment=np.inf), cc.NonFiniteInputError, "max_internal_moment"),
    (dict(min_margin=0.6), cc.LimitsError, "min_margin"),
    (dict(min_margin=np.nan), cc.NonFiniteInputError, "min_margin"),
    (dict(method="simplex"), cc.InputShapeError, "method"),
])
def test_both_lps_check_their_common_arguments_alike(panda, panda_data, kwargs, exc, name):
    """distribute_wrench and max_wrench_scale share one argument check: the same error, the same message."""
    polys, com = random_pair(panda, panda_data, np.random.default_rng(12))
    messages = []
    for fn in (cc.distribute_wrench, cc.max_wrench_scale):
        with pytest.raises(exc, match=name) as info:
            fn(polys, weight(), com, **kwargs)
        messages.append(str(info.value))
    assert messages[0] == messages[1]


def test_shared_tcp_positions_have_no_grasp_axis_in_either_lp(panda, panda_data):
    polys, com = random_pair(panda, panda_data, np.random.default_rng(13))
    twin = [polys[0], cc.residual_wrench_polytope(polys[1].J6, polys[1].tau_min, polys[1].tau_max,
                                                  polys[1].tau_bias, polys[0].tcp_position)]
    for fn in (cc.distribute_wrench, cc.max_wrench_scale):
        with pytest.raises(cc.InputShapeError, match="share a TCP position"):
            fn(twin, weight(), com, max_internal_force=10.0)
        assert fn(twin, weight(), com) is not None          # no internal bound: no axis needed


def test_an_infeasible_lp_the_primal_simplex_leaves_unknown_is_called_infeasible():
    """A real tick (test/core/data/least_violating_unknown_tick.json: the 70 N gripper, margin 0.3, 12 kg, the node's
    1.5 Nm reserve and 40 N / 10 Nm bounds) whose least-violating LP has no solution: the direct solver (primal simplex,
    no presolve) stopped at HiGHS' 'Unknown' there, the node reported a solver error. The LP is infeasible (linprog's
    dual simplex and interior point agree) and optimal_split now says so."""
    import dataclasses
    import json

    from capacity_core.load_sharing import optimal_split
    from capacity_testing import REPO

    tick = json.loads((REPO / 'test' / 'core' / 'data' / 'least_violating_unknown_tick.json').read_text())
    desc = cc.load_object_description(REPO / 'config' / 'object.yaml')
    spec = dataclasses.replace(desc.grasp, type='parallel_gripper', grip_force=70.0, margin=0.3)
    grasps = [desc.grasps[a] for a in ('left_arm', 'right_arm')]
    lps = []
    solve = wr._solve

    def spy(lp, method):
        lps.append(lp)
        return solve(lp, method)

    wr._solve = spy
    try:
        split = optimal_split([np.array(j) for j in tick['jacobians']],
                              [np.array(r) + 1.5 for r in tick['residual_min']],
                              [np.array(r) - 1.5 for r in tick['residual_max']],
                              np.array(tick['tcp_rotations']), np.array(tick['directions']), grasps, 12.0 * 9.81,
                              grasp_set=cc.grasp_wrench_set(spec), grasp_margin=spec.margin,
                              hand_force_bound=40.0, hand_moment_bound=10.0, min_margin=-np.inf)
    finally:
        wr._solve = solve
    assert split.status == 'infeasible' and not split.feasible
    for method in ('highs-ds', 'highs-ipm'):
        assert wr._solve_linprog(lps[0], method)[0] == 'infeasible'

"""capacity_core.grasp_wrench: the grasp wrench set, against independent computations.

Oracles
-------
- Parallel gripper: the pads' contact model written as an LP over contact forces (scipy linprog): at each of
  the 8 pad corners a normal force n_c >= 0 and non-negative weights on the four friction edges and the two
  torsion poles summing to at most n_c, with sum_c n_c = 2 F sigma; the smallest sigma that produces the
  wrench is the set's gauge. No hull is involved.
- Closed forms of the extremes: pull-out 2 mu F, squeeze 2 F along the closing axis, the torsion and bending
  of the corner model.
- Fixture: the box limits themselves.
"""
import dataclasses

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial.transform import Rotation

import capacity_core
from capacity_core import GraspSpec, grasp_wrench_set, load_object_description

from capacity_testing import REPO

DESC = load_object_description(REPO / 'config' / 'object.yaml')


def gripper(**change):
    return dataclasses.replace(DESC.grasp, type=capacity_core.PARALLEL_GRIPPER, **change)


def oracle_gauge(spec, w):
    """min sigma: w produced by the pad contacts with total normal force 2 F sigma (linprog)."""
    d, (px, pz), mu, mut = spec.handle_width, spec.pad_size, spec.friction, spec.torsional_friction
    columns, corner_of = [], []
    n_corners = 0
    for s in (1.0, -1.0):
        for cx in (-px / 2, px / 2):
            for cz in (-pz / 2, pz / 2):
                c = np.array([cx, -s * d / 2, cz])
                normal = np.array([0.0, s, 0.0])
                # the normal force column, then friction and torsion columns (per unit weight)
                cols = [np.concatenate([normal, np.cross(c, normal)])]
                for t in ([mu, 0, 0], [0, 0, mu], [-mu, 0, 0], [0, 0, -mu]):
                    t = np.array(t, dtype=float)
                    cols.append(np.concatenate([t, np.cross(c, t)]))
                cols += [np.array([0, 0, 0, 0, mut, 0.0]), np.array([0, 0, 0, 0, -mut, 0.0])]
                columns += cols
                corner_of += [n_corners] * len(cols)
                n_corners += 1
    W = np.array(columns).T                      # (6, 8 * 7)
    n_var = W.shape[1] + 1                       # + sigma
    c = np.zeros(n_var)
    c[-1] = 1.0
    A_eq = [np.concatenate([W[k], [0.0]]) for k in range(6)]
    b_eq = list(w)
    normals = [j for j in range(W.shape[1]) if j % 7 == 0]
    row = np.zeros(n_var)
    row[normals] = 1.0
    row[-1] = -2.0 * spec.grip_force              # sum n_c = 2 F sigma
    A_eq.append(row)
    b_eq.append(0.0)
    A_ub = []
    for j in normals:                             # friction and torsion weights <= n_c
        r = np.zeros(n_var)
        r[j + 1:j + 7] = 1.0
        r[j] = -1.0
        A_ub.append(r)
    res = linprog(c, A_ub=np.array(A_ub), b_ub=np.zeros(len(A_ub)), A_eq=np.array(A_eq), b_eq=b_eq,
                  bounds=[(0, None)] * n_var, method='highs')
    assert res.status == 0, res.message
    return res.x[-1]


@pytest.mark.parametrize('grip, mu', [(70.0, 0.5), (140.0, 0.8), (20.0, 0.3)])
def test_gripper_gauge_equals_the_contact_lp(grip, mu):
    spec = gripper(grip_force=grip, friction=mu)
    S = grasp_wrench_set(spec)
    rng = np.random.default_rng(int(grip))
    scale = np.array([2 * mu * grip, 2 * grip, 2 * mu * grip, 1.0, 0.5, 1.0]) * 0.7
    for w in rng.normal(size=(40, 6)) * scale:
        assert S.ratio(w) == pytest.approx(oracle_gauge(spec, w), rel=1e-7, abs=1e-9)


def test_gripper_extremes_in_closed_form():
    spec = gripper(grip_force=70.0, friction=0.5)
    S = grasp_wrench_set(spec)
    F, mu, d = 70.0, 0.5, spec.handle_width
    px, pz = spec.pad_size
    pull = 2 * mu * F                                   # both pads' friction along the approach axis
    for w, limit in [((0, 0, -1, 0, 0, 0), pull), ((0, 0, 1, 0, 0, 0), pull), ((1, 0, 0, 0, 0, 0), pull),
                     ((0, 1, 0, 0, 0, 0), 2 * F),      # all the normal force on one pad
                     ((0, 0, 0, 0, 1, 0), 2 * F * max(mu * pz / 2, mu * px / 2, spec.torsional_friction)),
                     ((0, 0, 0, 1, 0, 0), 2 * F * (pz / 2 + mu * d / 2)),
                     ((0, 0, 0, 0, 0, 1), 2 * F * (px / 2 + mu * d / 2))]:
        w = np.asarray(w, dtype=float)
        assert S.ratio(limit * w) == pytest.approx(1.0, rel=1e-9), w


def test_the_paper_load_needs_more_than_a_stock_hand():
    """What the lambda rule asks of the stronger hand at 12 kg (80 N pull-out, the 3.35 Nm half couple of an
    0.69 / 0.31 split about TCP x): beyond 70 N of grip, and only a 140 N grip covers the pull-out alone."""
    G = 12.0 * 9.81
    ask = np.array([0.0, 0.0, -0.69 * G, 0.15 * G * (2 * 0.69 - 1) / 2, 0.0, 0.0])
    assert grasp_wrench_set(gripper(grip_force=70.0)).ratio(ask) > 1.0
    assert grasp_wrench_set(gripper(grip_force=140.0)).ratio(ask[:3].tolist() + [0, 0, 0]) < 1.0


def test_fixture_is_its_box():
    S = grasp_wrench_set(DESC.grasp)
    lim = np.concatenate([DESC.grasp.force_max, DESC.grasp.moment_max])
    rng = np.random.default_rng(4)
    for w in rng.uniform(-1.5, 1.5, (50, 6)) * lim:
        assert S.ratio(w) == pytest.approx(np.max(np.abs(w) / lim))
    assert S.contains(lim) and not S.contains(1.01 * lim)


def test_in_frame_rotates_the_rows():
    S = grasp_wrench_set(gripper())
    rng = np.random.default_rng(5)
    R = Rotation.random(random_state=rng).as_matrix()
    A, b = S.in_frame(R)
    for w_tcp in rng.normal(size=(20, 6)) * [50, 50, 50, 1, 0.5, 1]:
        w_frame = np.concatenate([R @ w_tcp[:3], R @ w_tcp[3:]])
        assert np.max(A @ w_frame / b) == pytest.approx(S.ratio(w_tcp), rel=1e-12)


def test_zero_is_inside_and_bad_wrenches_are_refused():
    for spec in (DESC.grasp, gripper()):
        S = grasp_wrench_set(spec)
        assert np.all(S.b > 0) and S.ratio(np.zeros(6)) == 0.0
        with pytest.raises(capacity_core.InputShapeError, match='6 components'):
            S.ratio(np.zeros(5))
        with pytest.raises(capacity_core.NonFiniteInputError):
            S.ratio([np.nan, 0, 0, 0, 0, 0])
    with pytest.raises(TypeError, match='GraspSpec'):
        grasp_wrench_set({'type': 'fixture'})
    assert isinstance(DESC.grasp, GraspSpec)


@pytest.mark.parametrize('grip, mu', [(70.0, 0.5), (140.0, 0.8)])
def test_force_section_is_the_contact_lp_at_zero_moment(grip, mu):
    """force_section (the markers' mesh at each hand): along random directions u its extent is 1 / the contact
    LP's gauge of (u, 0) (no hull); the fixture's is its force box."""
    spec = gripper(grip_force=grip, friction=mu)
    faces = capacity_core.polytope_faces(grasp_wrench_set(spec).force_section())
    rng = np.random.default_rng(3)
    for u in rng.normal(size=(15, 3)):
        u /= np.linalg.norm(u)
        along = faces.normals @ u
        extent = np.min(faces.offsets[along > 1e-12] / along[along > 1e-12])
        assert extent == pytest.approx(1.0 / oracle_gauge(spec, np.concatenate([u, np.zeros(3)])), rel=1e-6)
    fixture = grasp_wrench_set(dataclasses.replace(DESC.grasp, type=capacity_core.FIXTURE))
    box = np.array(np.meshgrid(*[[-1.0, 1.0]] * 3, indexing='ij')).reshape(3, -1).T * DESC.grasp.force_max
    section = fixture.force_section()
    assert sorted(map(tuple, np.unique(np.round(section, 6), axis=0))) == sorted(map(tuple, box))


@pytest.mark.parametrize('margin', [0.1, 0.3])
def test_the_feedback_box_fills_the_margin_and_no_more(margin):
    """GraspWrenchSet.feedback_box(m), the controllers' feedback_wrench_max: auto. Any wrench within (1 - m) of the
    set plus any wrench in the box is held (the contact LP's gauge <= 1, 20 random sums per grasp), and the box is
    no smaller than that: on the set's tightest row a face point of (1 - m) the set plus the box's matching corner
    has gauge 1. For the fixture it is m times the adapter's limits."""
    fixture = DESC.grasp
    assert fixture.type == capacity_core.FIXTURE
    np.testing.assert_allclose(grasp_wrench_set(fixture).feedback_box(margin),
                               margin * np.concatenate([fixture.force_max, fixture.moment_max]), rtol=1e-12)
    rng = np.random.default_rng(int(margin * 100))
    for spec in (gripper(grip_force=140.0), gripper(grip_force=70.0, friction=0.3)):
        gs = grasp_wrench_set(spec)
        box = gs.feedback_box(margin)
        assert np.all(box > 0)
        V = capacity_core.grasp_wrench.gripper_vertices(spec)     # the contact model's own extreme wrenches
        for _ in range(20):
            held = (1.0 - margin) * rng.dirichlet(np.ones(len(V))) @ V
            if rng.random() < 0.5:                              # or on the boundary of (1 - m) the set
                held = (1.0 - margin) * V[rng.integers(len(V))]
            corner = box * rng.choice([-1.0, 1.0], 6)
            assert oracle_gauge(spec, held + corner) <= 1.0 + 1e-7
        used = (np.abs(gs.A) @ box) / gs.b
        k = int(np.argmax(used))
        assert used[k] == pytest.approx(margin, rel=1e-12) and gs.box_usage(box) == pytest.approx(margin, rel=1e-12)
        face = (1.0 - margin) * V[int(np.argmax(V @ gs.A[k]))]
        assert oracle_gauge(spec, face + box * np.sign(gs.A[k])) == pytest.approx(1.0, abs=1e-6)
    with pytest.raises(ValueError, match='margin'):
        grasp_wrench_set(fixture).feedback_box(1.0)

"""capacity_core.ellipsoid: against pycapacity and inside the polytope."""

import numpy as np
import pytest
from _core_oracles import random_problem

import capacity_core as cc


def test_force_ellipsoid_matches_pycapacity(panda):
    from pycapacity.robot import force_ellipsoid as pyc_force_ellipsoid

    data = panda.create_data()
    rng = np.random.default_rng(8)
    for _ in range(10):
        J = cc.task_jacobian(panda, data, cc.random_configuration(panda, rng))
        ours = cc.force_ellipsoid(J, panda.tau_min, panda.tau_max)
        theirs = pyc_force_ellipsoid(J, panda.tau_max)
        np.testing.assert_allclose(ours.radii, theirs.radii, rtol=1e-9)
        # same axes up to sign
        np.testing.assert_allclose(np.abs(ours.axes.T @ theirs.rotation), np.eye(3), atol=1e-7)
        np.testing.assert_allclose(ours.center, 0.0, atol=1e-12)


def _surface(E, rng, k=200):
    z = rng.standard_normal((k, E.radii.size))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    return E.center + (z * E.radii) @ E.axes.T


@pytest.mark.parametrize("seed", range(3))
def test_ellipsoid_inside_polytope_with_bias(seed):
    rng = np.random.default_rng(seed)
    J, tmin, tmax, bias = random_problem(rng, 7, 3)
    E = cc.force_ellipsoid(J, tmin, tmax, bias)
    assert not E.empty
    P = _surface(E, rng)
    tau = P @ J + bias
    assert np.all(tau >= tmin - 1e-9) and np.all(tau <= tmax + 1e-9)
    # its surface is exactly the unit sphere of the normalised torque ||H^-1 (tau - c)|| = 1
    w = (tau - (tmin + tmax) / 2) / ((tmax - tmin) / 2)
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), 1.0, rtol=1e-9)
    assert E.contains(E.center[None, :])[0]


def test_ellipsoid_empty_and_rank_deficient():
    J = np.array([[1.0, 0.0], [0.0, 0.0]])
    E = cc.force_ellipsoid(J, -np.ones(2), np.ones(2))
    assert E.radii[0] == pytest.approx(1.0) and np.isinf(E.radii[1])
    # bias that leaves no feasible force (decoupled joint beyond its limit)
    E = cc.force_ellipsoid(J, -np.ones(2), np.ones(2), np.array([0.0, 3.0]))
    assert E.empty and np.all(E.radii == 0)


def test_velocity_ellipsoid(panda):
    from pycapacity.robot import velocity_ellipsoid

    J = cc.task_jacobian(panda, panda.create_data(), np.array([0.1, -0.3, 0.2, -1.8, 0.1, 1.6, 0.3]))
    ours = cc.velocity_ellipsoid(J, panda.dq_max)
    np.testing.assert_allclose(ours.radii, velocity_ellipsoid(J, panda.dq_max).radii, rtol=1e-9)

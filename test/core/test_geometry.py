"""capacity_core.geometry: hulls, faces and Minkowski sums."""

import numpy as np
import pytest
from _core_oracles import assert_same_vertex_set

import capacity_core as cc

CUBE = np.array([[x, y, z] for x in (-1.0, 1.0) for y in (-2.0, 2.0) for z in (0.0, 3.0)])


def test_cube_faces_outward_and_closed():
    F = cc.polytope_faces(np.vstack([CUBE, [[0.0, 0.0, 1.0]]]))  # + an interior point
    assert F.dimension == 3 and F.vertices.shape == (8, 3) and F.faces.shape == (12, 3)
    c = F.vertices.mean(axis=0)
    tri = F.vertices[F.faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all(np.einsum("ij,ij->i", normal, tri.mean(axis=1) - c) > 0)  # outward winding
    # total area of the box surface
    area = 0.5 * np.linalg.norm(normal, axis=1).sum()
    np.testing.assert_allclose(area, 2 * (2 * 4 + 2 * 3 + 4 * 3), rtol=1e-12)
    # H-representation contains exactly the vertices
    assert np.all(F.vertices @ F.normals.T <= F.offsets + 1e-12)


def test_polygon_and_flat_polytopes():
    square = np.array([[1.0, 1.0], [-1.0, 1.0], [1.0, -1.0], [-1.0, -1.0], [0.0, 0.0]])
    F = cc.polytope_faces(square)
    assert F.dimension == 2 and F.vertices.shape == (4, 2) and F.faces.shape == (4, 2)
    x, y = F.vertices[:, 0], F.vertices[:, 1]
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0  # counter-clockwise
    flat = np.c_[square, np.zeros(5)] @ np.linalg.qr(np.random.default_rng(0).standard_normal((3, 3)))[0]
    F3 = cc.polytope_faces(flat)
    assert F3.dimension == 2 and F3.vertices.shape == (4, 3) and F3.faces.shape == (2, 3)
    seg = cc.polytope_faces(np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.5, 0.5, 0.5]]))
    assert seg.dimension == 1 and seg.vertices.shape == (2, 3)
    assert cc.polytope_faces(np.zeros((0, 3))).vertices.shape == (0, 3)
    with pytest.raises(ValueError, match="m = 2 or 3"):
        cc.polytope_faces(np.zeros((5, 4)))


def test_minkowski_sum_of_boxes():
    sq = np.array([[x, y] for x in (0.0, 1.0) for y in (0.0, 1.0)])
    S = cc.minkowski_sum(sq, 2 * sq)
    assert_same_vertex_set(S, 3 * sq, rtol=1e-12)
    assert cc.minkowski_sum(sq, np.zeros((0, 2))).shape == (0, 2)
    with pytest.raises(ValueError, match="same dimension"):
        cc.minkowski_sum(sq, CUBE)


def test_extreme_points_drops_interior():
    pts = np.vstack([CUBE, CUBE.mean(axis=0), 0.5 * CUBE])
    assert_same_vertex_set(cc.extreme_points(pts), CUBE, rtol=1e-12)

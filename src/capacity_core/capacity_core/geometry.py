"""Convex-hull helpers for display and polytope arithmetic (scipy qhull).

Works for point sets of any affine dimension r <= m: points are expressed in
an orthonormal basis of their affine hull (SVD), the hull is computed there,
and results are mapped back to R^m.
"""

from dataclasses import dataclass

import numpy as np

from ._validation import as_finite_array
from .exceptions import InputShapeError

__all__ = ["PolytopeFaces", "extreme_points", "minkowski_sum", "polytope_faces"]


def _affine_frame(P, rank_tol):
    """Centroid c, basis B (m, r) of the affine hull of the rows of P, coords."""
    c = P.mean(axis=0)
    X = P - c
    if X.shape[0] == 1:
        return c, np.zeros((P.shape[1], 0)), np.zeros((1, 0))
    _, s, Vt = np.linalg.svd(X, full_matrices=False)
    scale = max(s[0] if s.size else 0.0, 1e-300)
    r = int(np.sum(s > rank_tol * max(scale, np.abs(P).max())))
    B = Vt[:r].T
    return c, B, X @ B


def _hull_indices(Y):
    """Indices of the extreme points of the rows of Y (r-dim, full rank)."""
    r = Y.shape[1]
    if r == 0:
        return np.array([0])
    if r == 1:
        y = Y[:, 0]
        i, j = int(np.argmin(y)), int(np.argmax(y))
        return np.array([i] if i == j else [i, j])
    from scipy.spatial import ConvexHull

    return np.sort(ConvexHull(Y).vertices)


def extreme_points(points, *, rank_tol=1e-9):
    """The extreme points (vertices of the convex hull) of a point set.

    Parameters
    ----------
    points : array_like, shape (p, m)

    Returns
    -------
    ndarray, shape (k, m)
    """
    P = as_finite_array("points", points, 2)
    if P.shape[0] == 0:
        return P.reshape(0, P.shape[1])
    _, _, Y = _affine_frame(P, rank_tol)
    return P[_hull_indices(Y)]


def minkowski_sum(V1, V2, *, rank_tol=1e-9):
    """Vertices of the Minkowski sum of two polytopes given by vertices.

    Parameters
    ----------
    V1 : array_like, shape (k1, m)
    V2 : array_like, shape (k2, m)

    Returns
    -------
    ndarray, shape (k, m)
        Empty if either input is empty.
    """
    A = as_finite_array("V1", V1, 2)
    B = as_finite_array("V2", V2, 2)
    if A.shape[1] != B.shape[1]:
        raise InputShapeError(f"V1 and V2 must have the same dimension, got {A.shape} and {B.shape}")
    if A.shape[0] == 0 or B.shape[0] == 0:
        return np.zeros((0, A.shape[1]))
    S = (A[:, None, :] + B[None, :, :]).reshape(-1, A.shape[1])
    return extreme_points(S, rank_tol=rank_tol)


@dataclass(frozen=True, eq=False)
class PolytopeFaces:
    """Boundary of a polytope for display.

    Attributes
    ----------
    vertices : ndarray, shape (k, m)
        Extreme points.
    faces : ndarray of int, shape (t, m)
        For m = 3: outward-wound triangles (indices into ``vertices``) of the
        boundary (a flat polygon is fan-triangulated, both sides not
        duplicated); for m = 2: the edges of the counter-clockwise polygon.
    normals : ndarray, shape (h, m)
    offsets : ndarray, shape (h,)
        Half-space representation ``normals @ x <= offsets`` (full-dimensional
        polytopes only; empty otherwise).
    dimension : int
        Affine dimension of the polytope.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    dimension: int


def polytope_faces(vertices, *, rank_tol=1e-9):
    """Triangulated faces (m = 3) / edges (m = 2) and H-representation.

    Parameters
    ----------
    vertices : array_like, shape (k, m), m in {2, 3}

    Returns
    -------
    PolytopeFaces
    """
    P = as_finite_array("vertices", vertices, 2)
    m = P.shape[1]
    if m not in (2, 3):
        raise InputShapeError(f"polytope_faces supports m = 2 or 3, got vertices of shape {P.shape}")
    empty_h = (np.zeros((0, m)), np.zeros(0))
    if P.shape[0] == 0:
        return PolytopeFaces(P, np.zeros((0, m), dtype=np.int64), *empty_h, -1)
    c, B, Y = _affine_frame(P, rank_tol)
    r = B.shape[1]
    idx = _hull_indices(Y)
    V, Yv = P[idx], Y[idx]
    if r < 2:
        faces = np.array([[0, 1]]) if (r == 1 and m == 2) else np.zeros((0, m), dtype=np.int64)
        return PolytopeFaces(V, faces.astype(np.int64), *empty_h, r)
    from scipy.spatial import ConvexHull

    if r == 2:
        # ConvexHull in 2-D returns the vertices counter-clockwise
        hull = ConvexHull(Yv)
        order = hull.vertices
        V, Yv = V[order], Yv[order]
        k = len(order)
        if m == 2:
            sign = np.sign(np.linalg.det(B)) if B.shape == (2, 2) else 1.0
            if sign < 0:  # keep CCW in the world frame
                V = V[::-1]
            faces = np.stack([np.arange(k), (np.arange(k) + 1) % k], axis=1)
            h = ConvexHull(V)
            return PolytopeFaces(V, faces.astype(np.int64), h.equations[:, :-1], -h.equations[:, -1], 2)
        faces = np.stack([np.zeros(k - 2, dtype=np.int64), np.arange(1, k - 1), np.arange(2, k)], axis=1)
        return PolytopeFaces(V, faces.astype(np.int64), *empty_h, 2)
    hull = ConvexHull(V)
    faces = hull.simplices.copy()
    normals = hull.equations[:, :-1]
    e1 = V[faces[:, 1]] - V[faces[:, 0]]
    e2 = V[faces[:, 2]] - V[faces[:, 0]]
    flip = np.einsum("ij,ij->i", np.cross(e1, e2), normals) < 0
    faces[flip] = faces[flip][:, [0, 2, 1]]
    return PolytopeFaces(V, faces.astype(np.int64), normals, -hull.equations[:, -1], 3)

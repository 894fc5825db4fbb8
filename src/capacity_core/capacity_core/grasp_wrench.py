"""The grasp wrench set: every wrench a hand can apply on the object through its grasp.

A hand holds the object only as well as its grasp allows. :func:`grasp_wrench_set` turns a
:class:`capacity_core.GraspSpec` into the convex set of hand wrenches ``w = (F, m)`` (what the hand
applies **on** the object, ``m`` about the TCP, TCP axes: z approach, y closing axis) the grasp
transmits, in H-representation ``A w <= b`` (rows normalised, ``b > 0``: the zero wrench is inside)
together with its vertices. Every consumer — the optimal LP, the lambda rule's feasibility flag, the
static checks, the capacity maps and the simulation's verdict — uses this one set.

Fixture
    The object bolted to the flange through an adapter: the box ``|F_k| <= force_max_k``,
    ``|m_k| <= moment_max_k`` per TCP axis.

Parallel gripper (two pads squeezing a handle)
    The fingers are coupled (the Franka Hand's rack, the URDF's mimic joint) and pushed closed by one
    force-limited actuator, so the pads' normal forces satisfy ``n_1 + n_2 = 2 F`` (``F`` = ``grip_force``)
    with ``n_i >= 0``: a force along the closing axis shifts normal force from one pad to the other.
    Pad i sits at ``y = -s_i d / 2`` (``d`` = ``handle_width``) and pushes along ``s_i y``. Per unit of
    normal force a pad contact at a point ``c`` of the pad rectangle (its centre of pressure, anywhere in
    ``pad_size``) transmits the force ``s_i y + t`` with the friction ``t`` in the pad plane, and a
    torsion ``tau`` about y (soft finger):

    .. math:: (|t| / \\mu)^2 + (\\tau / \\mu_t)^2 \\le 1

    linearised by the **inscribed** polytope of the four friction edges along ``±x``, ``±z`` (exact
    along the pull-out and sideways axes) and the two torsion poles ``±mu_t``. As the sum of the normal
    forces is fixed, the hand's set is ``2 F · conv{ unit wrenches of every pad corner }`` (for convex
    sets, ``∪_α α A + (1 - α) B = conv(A ∪ B)``). Every linearisation is inscribed, so the set is
    conservative: a wrench inside it is held by the pads' friction model.

The facets come from a convex hull of the vertices (qhull), coplanar facets merged. ``ratio(w)`` is the
set's gauge, ``max_k A_k w / b_k``: at most 1 inside, the factor by which ``w`` exceeds the set outside.
"""
from dataclasses import dataclass

import numpy as np

from .exceptions import InputShapeError, NonFiniteInputError
from .grasp import FIXTURE, PARALLEL_GRIPPER, GraspSpec

__all__ = ['GraspWrenchSet', 'grasp_wrench_set', 'wrench_rows_in_frame']

#: friction edges of the linearised cone, in the pad plane (x, z of the TCP frame)
_EDGES = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))
#: moment columns are scaled by this (m) in the hull, so that N and Nm weigh alike for qhull
_HULL_SCALE = 0.05


@dataclass(frozen=True, eq=False)
class GraspWrenchSet:
    """``{w : A w <= b}`` in the TCP frame (w = (F N, m Nm about the TCP)), with its vertices (v, 6).

    ``kind`` is the grasp type it was built from.
    """

    kind: str
    A: np.ndarray
    b: np.ndarray
    vertices: np.ndarray

    def ratio(self, wrench):
        """The set's gauge at ``wrench`` ((6,) or (k, 6)): ``max_j A_j w / b_j`` (<= 1 inside, 0 at zero)."""
        w = np.asarray(wrench, dtype=float)
        if w.shape[-1] != 6:
            raise InputShapeError(f'wrench must have 6 components (F, m), got shape {w.shape}')
        if not np.all(np.isfinite(w)):
            raise NonFiniteInputError('wrench contains NaN or inf')
        return np.max((w @ self.A.T) / self.b, axis=-1)

    def contains(self, wrench, tol=1e-9):
        """True where ``ratio(wrench) <= 1 + tol``."""
        return self.ratio(wrench) <= 1.0 + tol

    def force_section(self):
        """(k, 3) N, the vertices of the set's force section: the forces the grasp transmits with zero moment about
        the TCP, ``{F : A[:, :3] F <= b}`` (TCP frame; a halfspace intersection about the zero force, inside as
        ``b > 0``). Constant for a grasp: compute it once."""
        from scipy.spatial import HalfspaceIntersection

        Af = self.A[:, :3]
        rows = np.linalg.norm(Af, axis=1) > 1e-12      # a pure-moment row holds at zero moment (0 <= b)
        halfspaces = np.hstack([Af[rows], -self.b[rows, None]])
        return HalfspaceIntersection(halfspaces, np.zeros(3)).intersections

    def feedback_box(self, margin):
        """(6,) the per-axis bound (N, N, N, Nm, Nm, Nm, TCP axes) of a wrench added to any wrench within
        ``(1 - margin)`` of the set that keeps the sum inside it: the box ``|w_k| <= s e_k`` whose support
        ``|A| (s e)`` is ``margin b`` on its tightest row, ``e_k`` the set's smaller extent along ``±`` axis k (the
        box keeps the set's proportions: a pad's torsion is far smaller than its pull-out). The arm controllers'
        ``feedback_wrench_max: auto``; for a fixture it is ``margin`` times the adapter's limits. ``margin`` 0: zeros.
        """
        margin = float(margin)
        if not 0.0 <= margin < 1.0:
            raise ValueError(f'margin must be in [0, 1), got {margin}')
        axes = np.vstack([np.eye(6), -np.eye(6)])
        extent = (axes @ self.vertices.T).max(axis=1)          # the set's support along +e_k and -e_k
        e = np.minimum(extent[:6], extent[6:])
        return margin / self.box_usage(e) * e

    def box_usage(self, box):
        """The largest fraction of the set a wrench in the box ``|w_k| <= box_k`` (6,) can use on any row: the
        box's support over ``b``, ``max_j (|A_j| box) / b_j`` (a feedback bound fits a margin m when it is <= m)."""
        return float(np.max((np.abs(self.A) @ np.asarray(box, dtype=float)) / self.b))

    def in_frame(self, frame_R_tcp):
        """Rows ``(A', b)`` of the same set for wrenches written in another frame, ``w_frame = blockdiag(R, R) w_tcp``
        with ``R = frame_R_tcp`` (the moment still about the TCP): ``A' = A blockdiag(R, R)^T``."""
        return wrench_rows_in_frame(self.A, frame_R_tcp), self.b


def wrench_rows_in_frame(A, frame_R_tcp):
    """``A blockdiag(R, R)^T``: rows acting on wrenches in the frame ``R`` = frame_R_tcp maps TCP axes to."""
    R = np.asarray(frame_R_tcp, dtype=float)
    if R.shape != (3, 3):
        raise InputShapeError(f'frame_R_tcp must be 3x3, got {R.shape}')
    out = np.empty_like(A)
    out[:, :3] = A[:, :3] @ R.T
    out[:, 3:] = A[:, 3:] @ R.T
    return out


def _fixture(spec):
    A = np.vstack([np.eye(6), -np.eye(6)])
    lim = np.concatenate([spec.force_max, spec.moment_max])
    b = np.concatenate([lim, lim])
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * 6, indexing='ij')).reshape(6, -1).T * lim
    return GraspWrenchSet(FIXTURE, A, b, corners)


def gripper_vertices(spec):
    """(48, 6) the parallel gripper's vertices: every pad corner's unit-normal wrenches times ``2 grip_force``."""
    d, (px, pz) = spec.handle_width, spec.pad_size
    mu, mut = spec.friction, spec.torsional_friction
    out = []
    for s in (1.0, -1.0):                         # pad at -s d/2 on the closing axis, pushing along s y
        for cx in (-px / 2, px / 2):
            for cz in (-pz / 2, pz / 2):
                c = np.array([cx, -s * d / 2, cz])
                contacts = [(mu * ex, mu * ez, 0.0) for ex, ez in _EDGES] + [(0.0, 0.0, mut), (0.0, 0.0, -mut)]
                for tx, tz, tau in contacts:
                    f = np.array([tx, s, tz])
                    out.append(np.concatenate([f, np.cross(c, f) + np.array([0.0, tau, 0.0])]))
    return 2.0 * spec.grip_force * np.array(out)


def _hull_rows(vertices):
    """Facets ``A w <= b`` (rows of unit norm, coplanar ones merged) of the convex hull of ``vertices``."""
    from scipy.spatial import ConvexHull

    scale = np.array([1.0, 1.0, 1.0, 1.0 / _HULL_SCALE, 1.0 / _HULL_SCALE, 1.0 / _HULL_SCALE])
    hull = ConvexHull(vertices * scale)
    A = hull.equations[:, :6] * scale             # n . (w * scale) + e <= 0  <=>  (n * scale) . w <= -e
    b = -hull.equations[:, 6]
    norm = np.linalg.norm(A, axis=1)
    A, b = A / norm[:, None], b / norm
    _, keep = np.unique(np.round(np.hstack([A, b[:, None]]), 9), axis=0, return_index=True)
    keep.sort()
    return A[keep], b[keep]


def grasp_wrench_set(spec: GraspSpec) -> GraspWrenchSet:
    """The wrench set of ``spec`` (see the module docstring), in the TCP frame."""
    if not isinstance(spec, GraspSpec):
        raise TypeError(f'spec must be a GraspSpec, got {type(spec).__name__}')
    if spec.type == FIXTURE:
        return _fixture(spec)
    if spec.type == PARALLEL_GRIPPER:
        V = gripper_vertices(spec)
        A, b = _hull_rows(V)
        return GraspWrenchSet(PARALLEL_GRIPPER, A, b, V)
    raise ValueError(f'unknown grasp type {spec.type!r}')

"""Collisions between the arms of a capacity map at their settled configurations.

The geometry is the robot's own collision model: pinocchio's of example-robot-data's
``panda.urdf`` (:func:`dual_arm_sim.model.panda_urdf_path`, the URDF MuJoCo and
``capacity_core`` load), 17 objects per arm: the meshes of link0..link7 and the hand, four boxes
per finger (fingers locked at 0, as everywhere in the project). Every object of one arm is checked
against every object of every other arm, the bases' link0 included; nothing is checked inside one
arm (the arm's own joint limits keep it apart, and the sim excludes self-contacts too).

Not checked, on purpose:

* a floor or table: the sim has none (:func:`dual_arm_sim.model.build_model` builds the arms and
  the box only, bases standing on nothing), so a plane here would make the map disagree with the
  sim; the grid's lowest poses (object at z = 0, the bases' plane) put the box's lower half below
  that plane;
* the arms against the carried box (the sim lets them touch it outside the hands).

Two phases, so that most poses cost almost nothing:

1. broad phase (numpy, all poses of a line at once): one bounding sphere per geometry (centred by
   Badoiu-Clarkson iterations on its vertices, the radius the largest vertex distance: it encloses
   every vertex, hence the convex shape), the pair excluded when the spheres' centres are farther
   apart than the radii plus the margin;
2. exact phase (coal, only for the pairs the spheres cannot exclude, nearest-first, stopping at the
   first contact of a pose): ``coal.ComputeCollision`` between the two shapes, GJK/EPA.

The meshes are convex (each mesh's volume equals its convex hull's to 0.03 %), so the exact phase
uses their convex hulls (``buildConvexRepresentation``) as *solids*: coal's mesh-mesh test checks
triangles only and would miss a finger wholly inside another arm's hand; MuJoCo, too, collides
the hulls of these meshes. Boxes stay boxes.

Model vs data: :class:`ArmGeometry` (built once by :func:`load_arm_geometry`, picklable) holds the
geometry; the functions take it and numpy arrays (base poses, joint angles) and keep no state.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Optional, Tuple

import coal
import numpy as np
import pinocchio as pin
from dual_arm_sim.model import panda_urdf_path

__all__ = ['ArmGeometry', 'load_arm_geometry', 'enclosing_sphere', 'joint_frames',
           'geometry_placements', 'broad_phase', 'arms_collide', 'collision_free']

N_JOINTS = 7


@dataclasses.dataclass(frozen=True, eq=False)
class ArmGeometry:
    """One arm's collision geometry (every arm of the cell is this robot), in its joint frames.

    G geometries; ``parent[g]`` is the frame it moves with: 0 the base (link0), k the frame of
    joint k (after its rotation). Kinematics: the URDF's joint placements (revolute about z).
    """

    names: Tuple[str, ...]        # (G,) pinocchio geometry names
    parent: np.ndarray            # (G,) int, 0 = base, k = joint k
    rot: np.ndarray               # (G, 3, 3) geometry frame in its parent frame
    pos: np.ndarray               # (G, 3) m
    center: np.ndarray            # (G, 3) m, bounding-sphere centre in the parent frame
    radius: np.ndarray            # (G,) m
    shapes: tuple                 # (G,) coal shapes in the geometry frame (Convex, Box)
    joint_pos: np.ndarray         # (7, 3) m, joint placement in the parent joint frame
    joint_rot: np.ndarray         # (7, 3, 3)
    urdf_path: str = ''

    @property
    def n_geoms(self) -> int:
        return len(self.names)


def enclosing_sphere(points, iterations: int = 400) -> Tuple[np.ndarray, float]:
    """A sphere (centre (3,), radius m) that contains every point of ``points`` (k, 3).

    The centre: Badoiu-Clarkson iterations toward the farthest point (within a few % of the
    smallest sphere); the radius: the farthest point's distance from it, so it encloses whatever
    the centre is."""
    p = np.asarray(points, float).reshape(-1, 3)
    c = 0.5 * (p.min(axis=0) + p.max(axis=0))
    for k in range(1, iterations + 1):
        far = p[np.argmax(np.einsum('ij,ij->i', p - c, p - c))]
        c = c + (far - c) / (k + 1)
    r = float(np.sqrt(np.max(np.einsum('ij,ij->i', p - c, p - c))))
    return c, r * (1.0 + 1e-9) + 1e-12


def _vertices(shape) -> np.ndarray:
    if isinstance(shape, coal.Box):
        h = np.asarray(shape.halfSide, float)
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    if isinstance(shape, coal.ConvexBase):
        return np.array([np.asarray(shape.points(i), float) for i in range(shape.num_points)])
    raise TypeError(f'unsupported collision shape {type(shape).__name__}')


def load_arm_geometry(urdf_path: Optional[str] = None) -> ArmGeometry:
    """The Panda's collision geometry from pinocchio's collision model of ``urdf_path`` (default
    :func:`dual_arm_sim.model.panda_urdf_path`): joints other than ``panda_joint1..7`` locked at 0
    (``pinocchio.buildReducedModel``), meshes as their convex hulls."""
    if urdf_path is None:
        urdf_path = panda_urdf_path()
    # package://example-robot-data/... resolves against the folder holding example-robot-data
    pkg = os.path.normpath(os.path.join(os.path.dirname(urdf_path), *(['..'] * 4)))
    model = pin.buildModelFromUrdf(urdf_path)
    # the collision model of buildModelsFromUrdf, without its visual meshes (1 s to load)
    cmodel = pin.buildGeomFromUrdf(model, urdf_path, pin.GeometryType.COLLISION, package_dirs=[pkg])
    arm = [f'panda_joint{k}' for k in range(1, N_JOINTS + 1)]
    lock = [j for j in range(1, model.njoints) if model.names[j] not in arm]
    model, cmodel = pin.buildReducedModel(model, cmodel, lock, pin.neutral(model))
    if model.nq != N_JOINTS or list(model.names)[1:] != arm:
        raise ValueError(f'{urdf_path}: expected the joints {arm}, got {list(model.names)[1:]}')
    names, parent, rot, pos, center, radius, shapes = [], [], [], [], [], [], []
    for g in cmodel.geometryObjects:
        shape = g.geometry
        if isinstance(shape, coal.BVHModelBase):
            shape.buildConvexRepresentation(False)
            shape = shape.convex
        elif not isinstance(shape, (coal.Box, coal.ConvexBase)):
            raise ValueError(f'{urdf_path}: geometry {g.name} is a {type(shape).__name__}: '
                             'only meshes and boxes are supported')
        R, p = np.array(g.placement.rotation), np.array(g.placement.translation)
        c, r = enclosing_sphere(_vertices(shape) @ R.T + p)
        names.append(g.name)
        parent.append(int(g.parentJoint))
        rot.append(R)
        pos.append(p)
        center.append(c)
        radius.append(r)
        shapes.append(shape)
    return ArmGeometry(
        names=tuple(names), parent=np.array(parent, dtype=np.int64), rot=np.array(rot),
        pos=np.array(pos), center=np.array(center), radius=np.array(radius), shapes=tuple(shapes),
        joint_pos=np.array([model.jointPlacements[j].translation for j in range(1, 8)]),
        joint_rot=np.array([model.jointPlacements[j].rotation for j in range(1, 8)]),
        urdf_path=str(urdf_path))


def joint_frames(joint_pos, joint_rot, base_pos, base_rot, q) -> Tuple[np.ndarray, np.ndarray]:
    """World frames of one arm over N configurations: rotations (N, 8, 3, 3) and origins (N, 8, 3)
    of the base (index 0) and of joints 1..7 after their rotation (revolute about local z).

    ``joint_pos`` (7, 3), ``joint_rot`` (7, 3, 3): joint placements in the parent joint frame;
    ``base_pos`` (3,) m, ``base_rot`` (3, 3) world_R_base; ``q`` (N, 7) rad."""
    q = np.asarray(q, float).reshape(-1, N_JOINTS)
    n = q.shape[0]
    R = np.empty((n, N_JOINTS + 1, 3, 3))
    p = np.empty((n, N_JOINTS + 1, 3))
    R[:, 0] = base_rot
    p[:, 0] = base_pos
    c, s = np.cos(q), np.sin(q)
    rz = np.zeros((n, N_JOINTS, 3, 3))
    rz[..., 0, 0], rz[..., 0, 1], rz[..., 1, 0], rz[..., 1, 1] = c, -s, s, c
    rz[..., 2, 2] = 1.0
    for k in range(N_JOINTS):
        p[:, k + 1] = p[:, k] + R[:, k] @ joint_pos[k]
        R[:, k + 1] = R[:, k] @ joint_rot[k] @ rz[:, k]
    return R, p


def geometry_placements(geom: ArmGeometry, R, p) -> Tuple[np.ndarray, np.ndarray]:
    """World placements of every geometry from :func:`joint_frames`: (N, G, 3, 3), (N, G, 3)."""
    Rj, pj = R[:, geom.parent], p[:, geom.parent]
    return Rj @ geom.rot, pj + np.einsum('ngij,gj->ngi', Rj, geom.pos)


def sphere_centres(geom: ArmGeometry, R, p) -> np.ndarray:
    """World bounding-sphere centres (N, G, 3) from :func:`joint_frames`."""
    return p[:, geom.parent] + np.einsum('ngij,gj->ngi', R[:, geom.parent], geom.center)


def broad_phase(geom: ArmGeometry, centres_a, centres_b, margin: float = 0.0
                ) -> Tuple[np.ndarray, np.ndarray]:
    """Pairs the bounding spheres cannot exclude: (N, G, G) bool (geometry of arm a, of arm b)
    and the spheres' gap (N, G, G) m (centre distance minus both radii; <= margin where kept).

    Squared distances as |a|^2 + |b|^2 - 2 a.b (one matrix product per pose, no (N, G, G, 3)
    temporary); the threshold gets 1 um of slack for its rounding, so no pair is dropped by it."""
    a = np.asarray(centres_a, float)
    b = np.asarray(centres_b, float)
    d2 = (np.einsum('ngi,ngi->ng', a, a)[:, :, None] + np.einsum('ngi,ngi->ng', b, b)[:, None, :]
          - 2.0 * (a @ b.transpose(0, 2, 1)))
    reach = geom.radius[:, None] + geom.radius[None, :] + margin + 1e-6
    cand = d2 <= reach * reach
    gap = np.sqrt(np.maximum(d2, 0.0)) - (reach - margin - 1e-6)
    return cand, gap


def _check_inputs(geom: ArmGeometry, base_pos, base_rot, q, check):
    q = np.asarray(q, float)
    if q.ndim != 3 or q.shape[2] != N_JOINTS:
        raise ValueError(f'q must have shape (N, arms, {N_JOINTS}) (rad), got {q.shape}')
    n, a = q.shape[:2]
    base_pos = np.asarray(base_pos, float)
    base_rot = np.asarray(base_rot, float)
    if base_pos.shape != (a, 3) or base_rot.shape != (a, 3, 3):
        raise ValueError(f'base_pos must be ({a}, 3) m and base_rot ({a}, 3, 3), got '
                         f'{base_pos.shape} and {base_rot.shape}')
    check = np.ones(n, bool) if check is None else np.asarray(check, bool).reshape(-1)
    if check.shape != (n,):
        raise ValueError(f'check must have shape ({n},), got {check.shape}')
    if not np.all(np.isfinite(q[check])):
        raise ValueError('q must be finite at every pose checked')
    return q, base_pos, base_rot, check


def arms_collide(geom: ArmGeometry, base_pos, base_rot, q, check=None, margin: float = 0.0,
                 broad: bool = True) -> Tuple[np.ndarray, int]:
    """Whether any two arms touch, per configuration.

    Parameters
    ----------
    geom : the arm's collision geometry (every arm the same robot)
    base_pos : (A, 3) m, world;  base_rot : (A, 3, 3) world_R_base
    q : (N, A, 7) rad
    check : (N,) bool, optional: the poses to check (the others are reported free; their q may be
        NaN)
    margin : m: two shapes closer than this count as touching (coal's security margin)
    broad : False: no broad phase, every pair goes to coal (the test oracle of the broad phase)

    Returns
    -------
    collide : (N,) bool
    exact : int, the number of exact (coal) pair checks made
    """
    q, base_pos, base_rot, check = _check_inputs(geom, base_pos, base_rot, q, check)
    n, a = q.shape[:2]
    collide = np.zeros(n, bool)
    idx = np.flatnonzero(check)
    if idx.size == 0 or a < 2:
        return collide, 0
    frames = [joint_frames(geom.joint_pos, geom.joint_rot, base_pos[i], base_rot[i], q[idx, i])
              for i in range(a)]
    centres = [sphere_centres(geom, *f) for f in frames]
    places = [None] * a
    req = coal.CollisionRequest()
    req.security_margin = float(margin)
    req.num_max_contacts = 1
    res = coal.CollisionResult()
    ta, tb = coal.Transform3s(), coal.Transform3s()
    solvers = {}
    exact = 0
    for i in range(a):
        for j in range(i + 1, a):
            cand, gap = broad_phase(geom, centres[i], centres[j], margin)
            if not broad:
                cand = np.ones_like(cand)
            rows = np.flatnonzero(cand.any(axis=(1, 2)) & ~collide[idx])
            if rows.size == 0:
                continue
            for k in (i, j):
                if places[k] is None:
                    places[k] = geometry_placements(geom, *frames[k])
            (Ra, pa), (Rb, pb) = places[i], places[j]
            for r in rows:
                ga, gb = np.nonzero(cand[r])
                order = np.argsort(gap[r, ga, gb], kind='stable')      # nearest pairs first
                for g, h in zip(ga[order], gb[order]):
                    solver = solvers.get((g, h))
                    if solver is None:
                        solver = solvers[g, h] = coal.ComputeCollision(geom.shapes[g],
                                                                       geom.shapes[h])
                    ta.setRotation(Ra[r, g])
                    ta.setTranslation(pa[r, g])
                    tb.setRotation(Rb[r, h])
                    tb.setTranslation(pb[r, h])
                    res.clear()
                    solver(ta, tb, req, res)
                    exact += 1
                    if res.isCollision():
                        collide[idx[r]] = True
                        break
    return collide, exact


def collision_free(geom: ArmGeometry, cell, q, reachable, margin: float = 0.0
                   ) -> Tuple[np.ndarray, int]:
    """(N,) bool: reachable and no two arms of ``cell`` (a :class:`capacity_maps.map_cell.CellModel`:
    its base poses) touch at the settled configurations ``q`` (N, A, 7); False where unreachable
    (nothing to check). Also the number of exact pair checks. ValueError when the cell's
    kinematics are not the geometry's robot's."""
    if not (np.allclose(cell.joint_pos, geom.joint_pos, atol=1e-12)
            and np.allclose(cell.joint_rot, geom.joint_rot, atol=1e-12)):
        raise ValueError('collision_free: the cell\'s kinematics are not those of the collision '
                         f'geometry ({geom.urdf_path})')
    reachable = np.asarray(reachable, bool)
    collide, exact = arms_collide(geom, cell.base_pos, cell.base_rot, q, reachable, margin)
    return reachable & ~collide, exact

"""The paper's Fig. 1: an arm's 3-D force polytope versus its force ellipsoid, at one configuration.

The polytope ``{f : tau_min <= J^T f + tau_bias <= tau_max}`` (``tau_bias = g(q)`` unless
``--no-gravity``; capacity_core, the paper's vertex search, faces by qhull) is drawn with the force
ellipsoid inscribed in the same (biased) torque limits (capacity_core.force_ellipsoid) and the
largest pure upward force (f = s z, the paper's f_max) of each. The vertex sets of the proposed
method and both baselines (capacity_core.METHODS: vertex_search, sasaki, chiacchio) are checked to
be identical (sorted, each vertex matched to one of the other set within 1e-6 relative to the
largest force) and the check is printed; the exit code is 1 if they differ.

    ros2 run capacity_bringup plot_polytopes [--robot panda] [--q q1 ... q7] [--no-gravity] [--out fig1.png]

Bad input (wrong number of q values, unknown robot, unwritable output) prints one line and exits 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from typing import Dict, List, Optional

import matplotlib

matplotlib.use('Agg')   # headless
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

__all__ = ['DEFAULT_Q', 'PolytopeFigure', 'compute_polytopes', 'same_vertex_set', 'plot_polytopes', 'main']

#: Default configurations: the Panda 'ready' pose, a UR5 elbow-up pose.
DEFAULT_Q = {
    'panda': (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
    'ur5': (0.0, -1.571, 1.571, -1.571, -1.571, 0.0),
}
VERTEX_TOL = 1e-6


class InputError(ValueError):
    """Bad command-line input: one line, exit code 2."""


@dataclasses.dataclass(frozen=True)
class PolytopeFigure:
    """What the figure shows (N, base frame axes)."""

    robot: str
    q: np.ndarray
    gravity: bool
    vertices: Dict[str, np.ndarray]      # method -> (k, 3) vertices
    faces: np.ndarray                    # (t, 3) triangles into vertices['vertex_search']
    ellipsoid: object                    # capacity_core.Ellipsoid
    max_up_polytope: float               # N, largest pure upward force f = s z in the polytope (closed form)
    max_up_ellipsoid: float              # N, the same in the ellipsoid (<= max_up_polytope: E inside P)
    methods_agree: bool
    out: Optional[str] = None


def same_vertex_set(A, B, tol=VERTEX_TOL):
    """True if the (k, m) vertex sets A and B are equal up to order, within ``tol`` relative.

    Both are sorted lexicographically, then every vertex of each set must have one of the other
    within ``tol * max(1, max |f|)`` (a nearest-neighbour match, robust to ties in the sort).
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    if A.shape != B.shape:
        return False
    if A.size == 0:
        return True
    A = A[np.lexsort(A.T[::-1])]
    B = B[np.lexsort(B.T[::-1])]
    atol = tol * max(1.0, float(np.abs(A).max()), float(np.abs(B).max()))
    if np.all(np.abs(A - B) <= atol):
        return True
    d = np.linalg.norm(A[:, None, :] - B[None, :, :], axis=2)
    return bool(np.all(d.min(axis=1) <= atol) and np.all(d.min(axis=0) <= atol))


def _load(robot_name, q):
    import capacity_core

    if robot_name not in capacity_core.ROBOT_NAMES:
        raise InputError(f"--robot must be one of {', '.join(capacity_core.ROBOT_NAMES)}, got '{robot_name}'")
    robot = capacity_core.load_robot(robot_name)
    if robot.m != 3:
        raise InputError(f"--robot {robot_name}: a 3-D force polytope needs a spatial arm (its task space has "
                         f"{robot.m} dimensions)")
    if q is None:
        if robot_name not in DEFAULT_Q:
            raise InputError(f'--q is required for robot {robot_name} ({robot.n} values)')
        q = DEFAULT_Q[robot_name]
    q = np.asarray(q, dtype=float)
    if q.shape != (robot.n,):
        raise InputError(f'--q needs {robot.n} joint positions (rad) for {robot_name}, got {q.size}')
    if not np.all(np.isfinite(q)):
        raise InputError(f'--q values must be finite, got {q.tolist()}')
    return robot, q


def compute_polytopes(robot_name='panda', q=None, gravity=True):
    """The polytope by every method, its faces, the ellipsoid and the vertical capacities."""
    import capacity_core

    robot, q = _load(robot_name, q)
    data = robot.create_data()
    J = capacity_core.task_jacobian(robot, data, q)
    bias = capacity_core.gravity_torque(robot, data, q) if gravity else None
    vertices = {m: capacity_core.force_polytope_vertices(J, robot.tau_min, robot.tau_max, bias, m)
                for m in capacity_core.METHODS}
    ref = vertices['vertex_search']
    agree = all(same_vertex_set(ref, v) for v in vertices.values())
    faces = capacity_core.polytope_faces(ref)
    vertices['vertex_search'] = faces.vertices       # same set, in the order the faces index
    ell = capacity_core.force_ellipsoid(J, robot.tau_min, robot.tau_max, bias)
    cap = capacity_core.max_force_along(J, (0.0, 0.0, 1.0), robot.tau_min, robot.tau_max, bias)
    up_ell = _ellipsoid_along(ell, np.array([0.0, 0.0, 1.0]))
    return PolytopeFigure(robot_name, q, gravity, vertices, faces.faces, ell, float(cap.max_force), up_ell, agree)


def _ellipsoid_along(ell, u):
    """Largest s with s u in the ellipsoid (a pure force along u, like max_force_along); NaN if none."""
    if ell.empty or not np.all(np.isfinite(ell.radii)) or not np.all(ell.radii > 0):
        return float('nan')
    M = ell.axes @ np.diag(ell.radii ** -2.0) @ ell.axes.T      # (f - c)^T M (f - c) <= 1
    a, b, k = u @ M @ u, u @ M @ ell.center, ell.center @ M @ ell.center - 1.0
    disc = b * b - a * k
    return float((b + np.sqrt(disc)) / a) if disc >= 0.0 else float('nan')


def _ellipsoid_surface(ell, n=40):
    u, v = np.meshgrid(np.linspace(0.0, 2.0 * np.pi, n), np.linspace(0.0, np.pi, n // 2))
    sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)
    pts = ell.center + (sphere * ell.radii) @ ell.axes.T
    return pts[..., 0], pts[..., 1], pts[..., 2]


def plot_polytopes(robot='panda', q=None, gravity=True, out='force_polytope.png'):
    """Draw Fig. 1 into ``out`` (PNG) and return the :class:`PolytopeFigure` (raises InputError)."""
    fig_data = compute_polytopes(robot, q, gravity)
    V, F, ell = fig_data.vertices['vertex_search'], fig_data.faces, fig_data.ellipsoid

    fig = plt.figure(figsize=(8.0, 7.0))
    ax = fig.add_subplot(projection='3d')
    ax.add_collection3d(Poly3DCollection(V[F], facecolor=(0.1, 0.45, 0.9, 0.25), edgecolor=(0.1, 0.3, 0.6, 0.8),
                                         linewidth=0.6))
    ax.scatter(*V.T, color='navy', s=14, label=f'polytope vertices ({len(V)})')
    if not ell.empty and np.all(np.isfinite(ell.radii)):
        ax.plot_wireframe(*_ellipsoid_surface(ell), color='darkorange', linewidth=0.4, alpha=0.7)
        ax.plot([], [], color='darkorange', label='force ellipsoid')
    ax.plot([0.0], [0.0], [0.0], 'k+', markersize=10)
    ax.plot([0.0, 0.0], [0.0, 0.0], [0.0, fig_data.max_up_polytope], color='green', linewidth=2.5,
            label=f'max upward force: polytope {fig_data.max_up_polytope:.1f} N, '
                  f'ellipsoid {fig_data.max_up_ellipsoid:.1f} N')
    if np.isfinite(fig_data.max_up_ellipsoid):
        ax.scatter([0.0], [0.0], [fig_data.max_up_ellipsoid], color='darkorange', s=30, marker='D')
    lim = 1.05 * float(np.abs(V).max()) if V.size else 1.0
    for setter in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
        setter(-lim, lim)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel('f_x [N]')
    ax.set_ylabel('f_y [N]')
    ax.set_zlabel('f_z [N]')
    q_txt = ', '.join(f'{v:.3g}' for v in fig_data.q)
    ax.set_title(f'{robot}: {"residual (gravity) " if gravity else ""}force polytope vs ellipsoid\nq = [{q_txt}]',
                 fontsize=10)
    ax.legend(loc='upper left', fontsize=8)
    try:
        fig.savefig(out, dpi=110)
    except OSError as err:
        raise InputError(f'cannot write --out {out}: {err.strerror or err}') from err
    finally:
        plt.close(fig)
    return dataclasses.replace(fig_data, out=str(out))


class _Parser(argparse.ArgumentParser):
    def error(self, message):   # one line, exit 2 (argparse prints the usage too)
        self.exit(2, f'{self.prog}: error: {message}\n')


def main(argv: Optional[List[str]] = None) -> int:
    parser = _Parser(prog='plot_polytopes', description=__doc__.split('\n')[0])
    parser.add_argument('--robot', default='panda', help='panda (default) or ur5')
    parser.add_argument('--q', type=float, nargs='+', metavar='Q',
                        help='joint positions in rad (default: the Panda ready pose '
                             f'{list(DEFAULT_Q["panda"])})')
    parser.add_argument('--no-gravity', action='store_true', help='the polytope of the full torque limits (no bias)')
    parser.add_argument('--out', default='force_polytope.png', help='PNG to write (default: force_polytope.png)')
    args = parser.parse_args(argv)
    try:
        res = plot_polytopes(args.robot, args.q, not args.no_gravity, args.out)
    except InputError as err:
        print(f'plot_polytopes: error: {err}', file=sys.stderr)
        return 2
    counts = ', '.join(f'{m} {len(v)}' for m, v in res.vertices.items())
    print(f'vertices: {counts}; identical sets (1e-6 relative): {"yes" if res.methods_agree else "NO"}')
    print(f'max upward force (f = s z): polytope {res.max_up_polytope:.2f} N, '
          f'ellipsoid {res.max_up_ellipsoid:.2f} N; wrote {res.out}')
    return 0 if res.methods_agree else 1


if __name__ == '__main__':
    sys.exit(main())

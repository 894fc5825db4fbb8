#!/usr/bin/env python3
"""Why do our mean inversion counts differ from Table I of Skuric et al. (ICRA 2021)?

Not a test. Prints a markdown table of the proposed method's matrix inversions,
mean±sd (max) over seeded random configurations, for Panda (7,3), UR5 (6,3) and
the 4R planar arm (4,2), changing one thing at a time against this project's
benchmark setup (``bench_core.py``: uniform within joint limits, URDF effort
limits, gravity bias, tips ``panda_hand_tcp`` / ``tool0`` / ``tip``):

1. configuration sampling (uniform in [-pi, pi]^n as the authors' Octave test
   scripts ``*_test_polytope_algorithms.m`` do; normal around a home pose);
2. the gravity bias;
3. the pruning step: order of the bounding-box rows; one solve per face that
   passes the box (Algorithm 1 read literally: the solve is inside the face
   loop) instead of one factorisation per face set;
4. what is counted: only face sets (or faces) that yield a vertex;
5. the null-space basis V2 (the box test is not invariant to a rotation of V2);
6. the tip point (Panda flange ``panda_link8``, the point of the authors'
   ``J_panda.m``) and the torque limits (equal on every joint).

``pycapacity`` 2.1.9 (the authors' library; its ``vertex_enumeration_vepoli2``
is the same code as their ``polytope_solver.force_polytope_auctus``) is run on
the same configurations with ``numpy.linalg.pinv`` wrapped: one pinv per face
set that passes the box, plus one for the pseudo-inverse of J^T.

``--authors-octave DIR`` (a checkout of gitlab.inria.fr/askuric/polytope_vertex_search,
``matlab_octave/``) also evaluates their sympy-generated ``J_panda.m`` / ``J_ur5.m``
(parsed at run time, not shipped here).

Usage::

    PYTHONPATH=src/capacity_core python test/benchmarks/table1_inversions.py [--configs 1000] [--seed 0]
        [--authors-octave /path/to/polytope_vertex_search/matlab_octave]
"""

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np

_SRC = Path(__file__).resolve().parents[2] / "src" / "capacity_core"
try:
    import capacity_core as cc
except ImportError:  # plain checkout
    sys.path.insert(0, str(_SRC))
    import capacity_core as cc

PAPER = {"panda": "7.3±4.2 (20)", "ur5": "2.8±2.5 (10)", "planar4r": "4.2±1.4 (6)"}
LABEL = {"panda": "Panda (7,3)", "ur5": "UR5 (6,3)", "planar4r": "4R planar (4,2)"}
HOME = {
    "panda": np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4]),
    "ur5": np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0]),
    "planar4r": np.array([0.0, np.pi / 4, np.pi / 4, np.pi / 4]),
}
FLANGE = {"panda": "panda_link8", "ur5": "tool0", "planar4r": "tip"}


# ---------------------------------------------------------------------------
# reference vertex search (numpy) with every count of interest
# ---------------------------------------------------------------------------
def counts(J, lo, hi, V2=None, box_tol=1e-7, alpha_tol=1e-7, row_order=None):
    """Algorithm 1 in numpy. Returns a dict:

    comb   face sets whose box admits >= 1 face origin (= one T factorisation
           each: the paper's / pycapacity's / our kernel's count)
    face   faces (face set, origin) that pass the box (one solve each)
    vcomb  face sets that yield >= 1 vertex (alpha_2 in [0, 1])
    vface  faces that yield a vertex
    nv     distinct vertices
    """
    m, n = J.shape
    if V2 is None:
        V2 = np.linalg.svd(J)[2][m:].T
    k = n - m
    rows = np.arange(k) if row_order is None else np.asarray(row_order)
    d = hi - lo
    pats = np.array(list(itertools.product([0, 1], repeat=m))).T  # m x 2^m
    P = np.linalg.pinv(J.T)
    c = dict(comb=0, face=0, vcomb=0, vface=0)
    verts = []
    for fixed in itertools.combinations(range(n), m):
        free = [i for i in range(n) if i not in fixed]
        To = np.tile(lo[:, None], (1, 2**m))
        for i, p in enumerate(fixed):
            To[p, pats[i] > 0] = hi[p]
        To2 = V2.T @ To
        T = -(V2.T[:, free] * d[free])
        ub = np.maximum(T, 0).sum(1)
        lb = np.minimum(T, 0).sum(1)
        ok = np.ones(2**m, bool)
        for r in rows:  # rows in the given order, stop when no origin is left
            ok &= (To2[r] >= lb[r] - box_tol) & (To2[r] <= ub[r] + box_tol)
            if not ok.any():
                break
        if not ok.any():
            continue
        c["comb"] += 1
        c["face"] += int(ok.sum())
        X = np.linalg.pinv(T) @ To2[:, ok]
        good = np.all((X >= -alpha_tol) & (X <= 1 + alpha_tol), 0)
        good &= np.all(np.abs(T @ X - To2[:, ok]) <= 1e-7, 0)
        if good.any():
            c["vcomb"] += 1
            c["vface"] += int(good.sum())
            tau = To[:, ok][:, good].copy()
            tau[free] += d[free][:, None] * X[:, good]
            verts.append(P @ tau)
    c["nv"] = len(np.unique(np.round(np.hstack(verts).T, 6), axis=0)) if verts else 0
    return c


def random_null_basis(J, rng):
    m = J.shape[0]
    V2 = np.linalg.svd(J)[2][m:].T
    Q, _ = np.linalg.qr(rng.standard_normal((V2.shape[1], V2.shape[1])))
    return V2 @ Q


# ---------------------------------------------------------------------------
# pycapacity 2.1.9, instrumented
# ---------------------------------------------------------------------------
def pycapacity_inversions(J, lo, hi):
    """Inversions of pycapacity's vertex_enumeration_vepoli2 (pinv calls - 1)."""
    from pycapacity.algorithms import vertex_enumeration_vepoli2

    calls = [0]
    orig = np.linalg.pinv

    def pinv(a, *args, **kw):
        calls[0] += 1
        return orig(a, *args, **kw)

    np.linalg.pinv = pinv
    try:
        vertex_enumeration_vepoli2(J.T, hi, lo)  # A = J^T, max before min, no bias
    finally:
        np.linalg.pinv = orig
    return calls[0] - 1  # the first is A_inv = pinv(J^T)


# ---------------------------------------------------------------------------
# the authors' sympy Jacobians (optional, parsed from their .m files)
# ---------------------------------------------------------------------------
def load_octave_jacobian(path):
    """Parse an ``out1 = [a b ...; ...];`` sympy-generated Octave function of q."""
    src = Path(path).read_text()
    body = src[src.index("out1 = [") + 8: src.rindex("];")]
    rows = []
    for row in body.split(";"):
        row = row.strip().replace(".*", "*").replace("./", "/")
        ents, depth, cur = [], 0, ""
        for i, ch in enumerate(row):
            depth += (ch == "(") - (ch == ")")
            if ch == " " and depth == 0:
                prev = cur.rstrip()[-1:]
                nxt = row[i + 1:].lstrip()[:1]
                if prev in "+-*/" or nxt in "+*/" or row[i + 1:i + 3] == "- ":
                    cur += ch
                else:
                    ents.append(cur.strip())
                    cur = ""
            else:
                cur += ch
        ents.append(cur.strip())
        rows.append([e for e in ents if e])
    n = len(rows[0])
    code = compile("[" + ",".join("[" + ",".join(r) + "]" for r in rows) + "]", str(path), "eval")
    ns = {"sin": np.sin, "cos": np.cos, "pi": np.pi}

    def J(q):
        env = dict(ns, **{f"q{i + 1}": q[i] for i in range(n)})
        return np.array(eval(code, env), dtype=float)

    return J


# ---------------------------------------------------------------------------
def fmt(a):
    a = np.asarray(a, float)
    return f"{a.mean():.1f}±{a.std():.1f} ({int(a.max())})"


def sample(robot, kind, n, rng):
    if kind == "limits":
        return [cc.random_configuration(robot, rng) for _ in range(n)]
    if kind == "pi":
        return [rng.uniform(-np.pi, np.pi, robot.n) for _ in range(n)]
    if kind == "home":
        q0 = HOME[robot.name]
        return [np.clip(q0 + 0.5 * rng.standard_normal(robot.n), robot.q_min, robot.q_max) for _ in range(n)]
    raise ValueError(kind)


def main(argv=None):
    """Print the markdown table of matrix inversions per polytope: for each robot, the project's benchmark row,
    then one row per hypothesis on the paper's Table I, (1) sampling, (2) gravity, (3) pruning order and literal
    solves, (4) what is counted, (5) the Ker J basis, (6) tip frame and torque limits, the paper's setup, and
    pycapacity (and the authors' Jacobians with ``--authors-octave``) on the same configurations; each row's
    inversions mean±sd (max) over ``--configs`` seeded configurations."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--configs", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robots", default="panda,ur5,planar4r")
    ap.add_argument("--authors-octave", type=Path, default=None,
                    help="matlab_octave/ dir of the authors' repository (J_panda.m, J_ur5.m)")
    args = ap.parse_args(argv)
    cc.warmup()
    N = args.configs

    print(f"{N} seeded configurations per row (seed {args.seed}); proposed method, matrix inversions "
          "mean±sd (max); one change per row against the first row.\n")
    print("| robot | hypothesis | inversions | paper |")
    print("|---|---|---|---|")
    for name in args.robots.split(","):
        base = cc.load_robot(name)
        flange = cc.load_robot(name, tip_frame=FLANGE[name])
        rows = []

        def kernel(robot, qs, gravity=True, equal=False):
            data = robot.create_data()
            L = np.full(robot.n, robot.tau_max.max()) if equal else robot.tau_max
            out = []
            for q in qs:
                J = cc.task_jacobian(robot, data, q)
                g = cc.gravity_torque(robot, data, q) if gravity else np.zeros(robot.n)
                out.append(cc.force_polytope(J, -L, L, g).n_inversions)
            return out

        def problems(robot, qs, gravity=True, equal=False):
            data = robot.create_data()
            L = np.full(robot.n, robot.tau_max.max()) if equal else robot.tau_max
            for q in qs:
                J = cc.task_jacobian(robot, data, q)
                g = cc.gravity_torque(robot, data, q) if gravity else np.zeros(robot.n)
                yield J, -L - g, L - g

        rng = np.random.default_rng(args.seed)
        q_lim = sample(base, "limits", N, rng)
        q_pi = sample(base, "pi", N, rng)
        q_home = sample(base, "home", N, rng)

        rows.append(("project benchmark: uniform in limits, gravity, URDF limits, tip "
                     f"`{base.tip_frame}` (kernel)", kernel(base, q_lim)))
        # (1) sampling
        rows.append(("(1) uniform in [-π, π]^n (authors' Octave scripts)", kernel(base, q_pi)))
        rows.append(("(1) normal around a home pose, σ = 0.5 rad, clipped", kernel(base, q_home)))
        # (2) gravity
        rows.append(("(2) no gravity bias", kernel(base, q_lim, gravity=False)))
        # (3), (4) pruning and counting variants (numpy reference, same problems as row 1)
        ref = [counts(*p) for p in problems(base, q_lim)]
        k = base.n - base.m
        rev = [counts(*p, row_order=np.arange(k)[::-1])["comb"] for p in problems(base, q_lim)]
        rows.append(("numpy reference of Algorithm 1 (V2 from numpy's SVD), same problems", [c["comb"] for c in ref]))
        rows.append(("(3) box rows tested in reverse order", rev))
        rows.append(("(3) one solve per face passing the box (literal Algorithm 1)", [c["face"] for c in ref]))
        rows.append(("(4) count only face sets that yield a vertex", [c["vcomb"] for c in ref]))
        rows.append(("(4) count only faces that yield a vertex", [c["vface"] for c in ref]))
        rng_b = np.random.default_rng(args.seed + 1)
        rows.append(("(5) random orthonormal basis of Ker J for the box test",
                     [counts(J, lo, hi, V2=random_null_basis(J, rng_b))["comb"]
                      for J, lo, hi in problems(base, q_lim)]))
        # (6) tip and torque limits
        if flange.tip_frame != base.tip_frame:
            rows.append((f"(6) tip `{flange.tip_frame}` (flange)", kernel(flange, q_lim)))
        rows.append(("(6) equal torque limits on every joint", kernel(base, q_lim, equal=True)))
        rows.append(("(2)+(6) equal limits, no gravity", kernel(base, q_lim, gravity=False, equal=True)))
        rows.append(("**paper setup**: (1)+(2)+(6) [-π, π]^n, no gravity, equal limits, flange",
                     kernel(flange, q_pi, gravity=False, equal=True)))
        rows.append(("same, authors' real limits instead of equal ones", kernel(flange, q_pi, gravity=False)))
        # pycapacity, instrumented, same problems as the two rows above
        rows.append(("pycapacity 2.1.9 vepoli2 (pinv calls − 1), paper setup",
                     [pycapacity_inversions(*p) for p in problems(flange, q_pi, gravity=False, equal=True)]))
        rows.append(("pycapacity 2.1.9 vepoli2, real limits, [-π, π]^n, no gravity, flange",
                     [pycapacity_inversions(*p) for p in problems(flange, q_pi, gravity=False)]))
        # the authors' own Jacobians
        if args.authors_octave is not None and name in ("panda", "ur5"):
            AJ = load_octave_jacobian(args.authors_octave / f"J_{name}.m")
            L = base.tau_max
            Le = np.full(base.n, L.max())
            rows.append((f"authors' `J_{name}.m`, [-π, π]^n, no gravity, equal limits",
                         [cc.force_polytope(AJ(q), -Le, Le).n_inversions for q in q_pi]))
            rows.append((f"authors' `J_{name}.m`, [-π, π]^n, no gravity, real limits",
                         [cc.force_polytope(AJ(q), -L, L).n_inversions for q in q_pi]))
        for i, (hyp, vals) in enumerate(rows):
            print(f"| {LABEL[name] if i == 0 else ''} | {hyp} | {fmt(vals)} | {PAPER[name] if i == 0 else ''} |")
        nv = [c["nv"] for c in ref]
        print(f"| | (vertices per polytope, row 1) | {fmt(nv)} | |")


if __name__ == "__main__":
    main()

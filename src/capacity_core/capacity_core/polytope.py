"""Force and velocity polytopes: the paper's vertex search and its baselines.

The (residual) force polytope of an arm with task Jacobian ``J`` (m x n) is

.. math:: P_f = \\{ f \\in R^m : \\tau_{min} \\le J^T f + \\tau_{bias} \\le \\tau_{max} \\}

(package conventions: limits ordered ``(tau_min, tau_max)``,
``J^T f = tau - tau_bias``).  Its vertices are found by

- ``"vertex_search"`` -- Algorithm 1 of Skuric, Padois, Daney (ICRA 2021):
  alpha representation of torques, SVD reduction to the (n-r) x (n-r) system T,
  bounding-box condition that skips inversions, ``f = J^{T+} tau``;
- ``"sasaki"`` -- C(n, r) inversions of r x r blocks of J^T;
- ``"chiacchio"`` -- C(2n, r) inversions of 2n x 2n slack-form bases;

all compiled with numba (lazily imported on the first call; see
:func:`capacity_core.warmup`).

Rank-deficient J (singular configuration)
-----------------------------------------
With numerical rank ``r < m`` (singular values ``<= rank_tol * sigma_max``
count as zero) the true polytope is unbounded along ``null(J^T)`` -- the arm
statically resists any force there.  All methods then return the vertices of
its *section by range(J)*, ``P_f ∩ range(J)`` (an r-dimensional polytope
expressed in R^m), with ``rank = r`` and the unbounded directions in
``PolytopeResult.null_space``; ``P_f = section ⊕ span(null_space)``.  No NaN and
no exception: for r = 0 the section is the single point 0 (or empty).  An
empty polytope (bias beyond the limits) gives a (0, m) vertex array.

Zero-width joints (``tau_min == tau_max`` within ``tol``) are equality
constraints; they are eliminated before the search (:func:`_with_equalities`),
whose work counts then refer to the reduced problem.
"""

from dataclasses import dataclass, field

import numpy as np

from ._validation import as_finite_array, as_limits, as_matrix, as_vector
from .exceptions import InputShapeError, LimitsError, NonFiniteInputError

__all__ = [
    "METHODS",
    "PolytopeResult",
    "PolytopeBatch",
    "force_polytope",
    "force_polytope_vertices",
    "force_polytope_vertices_batch",
    "force_polytope_intersection",
    "force_polytope_sum",
    "velocity_polytope_vertices",
    "warmup",
]

METHODS = ("vertex_search", "sasaki", "chiacchio")

#: Default tolerances (keyword arguments of every function below).
RANK_TOL = 1e-9
TOL = 1e-9
DEDUP_TOL = 1e-7


@dataclass(frozen=True, eq=False, slots=True)
class PolytopeResult:
    """Vertices of a force polytope and the work spent finding them.

    Attributes
    ----------
    vertices : ndarray, shape (k, m)
        Vertices [N] (order unspecified, duplicates removed).
    n_inversions : int
        Matrix inversions performed (attempted, for the baselines).
    n_condition_checks : int
        Feasibility tests: bounding-box tests of face origins
        (``2^r C(n, r)`` for vertex_search), face-origin tests (Sasaki),
        slack-sign tests of regular bases (Chiacchio).
    matrix_size : int
        Side of the inverted matrices: ``n - r`` (vertex_search), ``r``
        (sasaki), ``2n`` (chiacchio).
    rank : int
        Numerical rank r of J.
    method : str
    null_space : ndarray, shape (m, m - r)
        Orthonormal directions along which the true polytope is unbounded
        (empty when J has full row rank).
    """

    vertices: np.ndarray
    n_inversions: int
    n_condition_checks: int
    matrix_size: int
    rank: int
    method: str
    null_space: np.ndarray = field(default=None, repr=False)

    @property
    def is_bounded(self):
        """True when J has full row rank (the polytope is bounded)."""
        return self.null_space is None or self.null_space.shape[1] == 0

    @property
    def is_empty(self):
        """True when no force satisfies the limits (bias infeasible)."""
        return self.vertices.shape[0] == 0


_NEW = object.__new__
_RESULT_SETTERS = tuple(
    PolytopeResult.__dict__[f].__set__
    for f in ("vertices", "n_inversions", "n_condition_checks", "matrix_size", "rank", "method", "null_space")
)


def _make_result(V, n_inv, n_chk, size, r, method, ns):
    """PolytopeResult(...) without the frozen ``__init__``'s per-field overhead (hot path)."""
    s0, s1, s2, s3, s4, s5, s6 = _RESULT_SETTERS
    res = _NEW(PolytopeResult)
    s0(res, V)
    s1(res, n_inv)
    s2(res, n_chk)
    s3(res, size)
    s4(res, r)
    s5(res, method)
    s6(res, ns)
    return res


@dataclass(frozen=True, eq=False, slots=True)
class PolytopeBatch:
    """Vertices of N polytopes packed in one array.

    Polytope ``i`` has vertices ``vertices[offsets[i]:offsets[i + 1]]``
    (also ``batch[i]``); ``len(batch) == N``.

    Attributes
    ----------
    vertices : ndarray, shape (K, m)
    offsets : ndarray of int64, shape (N + 1,)
    n_inversions, n_condition_checks, rank : ndarray of int64, shape (N,)
    """

    vertices: np.ndarray
    offsets: np.ndarray
    n_inversions: np.ndarray
    n_condition_checks: np.ndarray
    rank: np.ndarray

    def __len__(self):
        return self.offsets.shape[0] - 1

    def __getitem__(self, i):
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"polytope index {i} out of range for batch of {n}")
        i %= n
        return self.vertices[self.offsets[i]:self.offsets[i + 1]]

    def split(self):
        """List of N (k_i, m) vertex arrays."""
        return np.split(self.vertices, self.offsets[1:-1])


_KERNELS = {}


def _kernel(method):
    fn = _KERNELS.get(method)
    if fn is None:
        if method == "vertex_search":
            from ._kernels import vertex_search as fn
        elif method == "sasaki":
            from ._baselines import sasaki as fn
        elif method == "chiacchio":
            from ._baselines import chiacchio as fn
        else:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
        _KERNELS[method] = fn
    return fn


def warmup(methods=METHODS):
    """Load (or compile, first time ever) the numba kernels now.

    Call once at start-up (e.g. in a node's ``__init__``) so that no polytope
    call in a control loop pays the one-off import/compile.  With a warm numba
    cache (``NUMBA_CACHE_DIR``) this takes well under a second; a cold compile
    of all kernels takes ~10-20 s.

    Returns
    -------
    float
        Seconds spent.
    """
    import time

    t0 = time.perf_counter()
    for m in methods:
        _kernel(m)
    from ._kernels import vertex_search_batch  # noqa: F401
    from .sharing_kernels import moment_aware_shares  # noqa: F401  (the adaptive law's kernel)

    return time.perf_counter() - t0


_ZEROS = {}
_EMPTY_NULL = {}


def _f8(name, x):
    # fast path for float64 ndarrays (np.asarray costs more than the type test)
    if type(x) is np.ndarray and x.dtype is _F8:
        return x
    try:
        return np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputShapeError(f"{name} must be a numeric array, got {type(x).__name__}") from exc


_F8 = np.dtype(np.float64)


def _prepare(J, tau_min, tau_max, tau_bias):
    """Shape-checked float arrays (finiteness and order are checked in the kernel)."""
    J = _f8("J", J)
    shape = J.shape
    if len(shape) != 2 or shape[0] == 0 or shape[1] == 0:
        raise InputShapeError(f"J must be a non-empty 2-D (m, n) array, got shape {J.shape}")
    n1 = (shape[1],)
    lo = _f8("tau_min", tau_min)
    if lo.shape != n1:
        raise InputShapeError(f"tau_min must have shape ({shape[1]},), got {lo.shape}")
    hi = _f8("tau_max", tau_max)
    if hi.shape != n1:
        raise InputShapeError(f"tau_max must have shape ({shape[1]},), got {hi.shape}")
    if tau_bias is None:
        b = _ZEROS.get(shape[1])
        if b is None:
            b = _ZEROS[shape[1]] = np.zeros(shape[1])
            b.setflags(write=False)
    else:
        b = _f8("tau_bias", tau_bias)
        if b.shape != n1:
            raise InputShapeError(f"tau_bias must have shape ({shape[1]},), got {b.shape}")
    return J, lo, hi, b


def _raise_status(status, lo, hi):
    """The error of a kernel status that rejects the input (the kernels are loaded: numba is imported)."""
    from ._kernels import NONFINITE_ARGUMENT, STATUS_LIMITS_ORDER

    if status == STATUS_LIMITS_ORDER:
        as_limits(lo, hi, lo.shape[0])  # raises LimitsError naming the joint
    if status in NONFINITE_ARGUMENT:
        raise NonFiniteInputError(f"{NONFINITE_ARGUMENT[status]} contains NaN or inf")
    raise RuntimeError(f"capacity_core kernel returned the unknown status {status}")  # a bug, not bad input


def _null_space(J, r):
    m = J.shape[0]
    if r >= m:
        return np.zeros((m, 0))
    U, _, _ = np.linalg.svd(J)
    return U[:, r:].copy()


def force_polytope(
    J,
    tau_min,
    tau_max,
    tau_bias=None,
    method="vertex_search",
    *,
    rank_tol=RANK_TOL,
    tol=TOL,
    dedup_tol=DEDUP_TOL,
):
    """Vertices of the (residual) force polytope, with work counts.

    Parameters
    ----------
    J : array_like, shape (m, n)
        Task Jacobian (e.g. linear LOCAL_WORLD_ALIGNED part), m <= n usually.
    tau_min, tau_max : array_like, shape (n,)
        Joint torque limits [N m], ``tau_min <= tau_max``.
    tau_bias : array_like, shape (n,), optional
        Bias torque (gravity, dynamics, nominal force): the polytope is
        ``{f : tau_min <= J^T f + tau_bias <= tau_max}``.
    method : {"vertex_search", "sasaki", "chiacchio"}
    rank_tol : float
        Relative singular-value threshold of the numerical rank.
    tol : float
        Feasibility tolerance (alpha in [-tol, 1 + tol]; box and limit tests
        scaled by the torque magnitudes).
    dedup_tol : float
        Vertices closer than ``dedup_tol * (1 + |f|_inf)`` are merged.

    Returns
    -------
    PolytopeResult
    """
    J, lo, hi, b = _prepare(J, tau_min, tau_max, tau_bias)
    fn = _KERNELS.get(method) or _kernel(method)
    V, n_inv, n_chk, r, status = fn(J, lo, hi, b, rank_tol, tol, dedup_tol)
    if status:  # not _kernels.STATUS_OK (0), named there; not imported here to keep this module numba-free
        from ._kernels import STATUS_DEGENERATE

        if status == STATUS_DEGENERATE:
            return _with_equalities(J, lo - b, hi - b, method, rank_tol, tol, dedup_tol)
        _raise_status(status, lo, hi)
    m, n = J.shape
    if method == "vertex_search":
        size = n - r
    elif method == "sasaki":
        size = r
    else:
        size = 2 * n
    if r < m:
        ns = _null_space(J, r)
    else:
        ns = _EMPTY_NULL.get(m)
        if ns is None:
            ns = _EMPTY_NULL[m] = np.zeros((m, 0))
            ns.setflags(write=False)
    return _make_result(V, n_inv, n_chk, size, r, method, ns)


def _with_equalities(J, lo, hi, method, rank_tol, tol, dedup_tol):
    """Slow path for joints of zero width (``tau_min == tau_max``), residual limits lo, hi.

    Such a joint is an equality ``J_i^T f = c_i``: the equalities E give
    ``f = f0 + N g`` (least squares f0, N = null(J_E^T)), the other joints F a
    polytope in g, found by the same method; inconsistent equalities give an
    empty polytope.  Vertices are returned in the section by range(J) as usual.
    """
    m, n = J.shape
    eq = (hi - lo) <= tol * (1.0 + np.maximum(np.abs(lo), np.abs(hi)))
    E, F = np.flatnonzero(eq), np.flatnonzero(~eq)
    c = 0.5 * (lo[E] + hi[E])
    A = J[:, E].T
    U, s, Vt = np.linalg.svd(A)
    rE = int(np.sum(s > rank_tol * s[0])) if s.size and s[0] > 0 else 0
    f0 = Vt[:rE].T @ ((U[:, :rE].T @ c) / s[:rE])
    N = Vt[rE:].T
    UJ, sJ, _ = np.linalg.svd(J)
    rJ = int(np.sum(sJ > rank_tol * sJ[0])) if sJ.size and sJ[0] > 0 else 0
    null = UJ[:, rJ:].copy()
    empty = _make_result(np.zeros((0, m)), 0, 0, 0, rJ, method, null)
    if np.any(np.abs(A @ f0 - c) > tol * (1.0 + np.abs(c) + np.abs(A).sum(axis=1) * np.abs(f0).max())):
        return empty
    JF = J[:, F]
    tau0 = JF.T @ f0
    if N.shape[1] == 0 or F.size == 0:
        sc = tol * (1.0 + np.maximum(np.abs(lo[F]), np.abs(hi[F])))
        if np.any(tau0 < lo[F] - sc) or np.any(tau0 > hi[F] + sc):
            return empty
        V, n_inv, n_chk, size = f0[None, :], 0, 0, 0
    else:
        sub = force_polytope(N.T @ JF, lo[F] - tau0, hi[F] - tau0, None, method,
                             rank_tol=rank_tol, tol=tol, dedup_tol=dedup_tol)
        V = f0 + sub.vertices @ N.T
        n_inv, n_chk, size = sub.n_inversions, sub.n_condition_checks, sub.matrix_size
    if rJ < m:  # translate along null(J^T) into the section by range(J)
        V = V - (V @ null) @ null.T
    return _make_result(np.ascontiguousarray(V), n_inv, n_chk, size, rJ, method, null)


def force_polytope_vertices(J, tau_min, tau_max, tau_bias=None, method="vertex_search", **tols):
    """Vertices (k, m) of the force polytope; see :func:`force_polytope`."""
    return force_polytope(J, tau_min, tau_max, tau_bias, method, **tols).vertices


def force_polytope_vertices_batch(
    Js, tau_min, tau_max, tau_bias=None, *, n_threads=1, rank_tol=RANK_TOL, tol=TOL, dedup_tol=DEDUP_TOL
):
    """The paper's vertex search over a stack of configurations (one kernel call).

    Parameters
    ----------
    Js : array_like, shape (N, m, n)
        Jacobians.
    tau_min, tau_max : array_like, shape (n,) or (N, n)
        Limits [N m] (shared or per configuration).
    tau_bias : array_like, shape (N, n) or (n,), optional
        Bias torques.
    n_threads : int
        Split the stack over this many threads (the kernel releases the GIL).

    Returns
    -------
    PolytopeBatch
        Packed vertices and per-polytope work counts / ranks.
    """
    Js = as_finite_array("Js", Js, 3)
    N, m, n = Js.shape
    if m == 0 or n == 0:
        raise InputShapeError(f"Js must have non-empty (m, n), got shape {Js.shape}")

    def per_config(name, x):
        a = _f8(name, x)
        if a.shape == (n,):
            a = np.broadcast_to(a, (N, n))
        elif a.shape != (N, n):
            raise InputShapeError(f"{name} must have shape ({n},) or ({N}, {n}), got {a.shape}")
        if not np.isfinite(a).all():
            raise NonFiniteInputError(f"{name} contains NaN or inf")
        return a

    lo = per_config("tau_min", tau_min)
    hi = per_config("tau_max", tau_max)
    bad = np.argwhere(lo > hi)
    if bad.size:
        t, i = bad[0]
        raise LimitsError(f"tau_min > tau_max for configuration {t}, joint {i}")
    if tau_bias is not None:
        b = per_config("tau_bias", tau_bias)
        lo = lo - b
        hi = hi - b
    from ._kernels import STATUS_DEGENERATE, STATUS_OK, vertex_search_batch

    Js = np.ascontiguousarray(Js)
    lo = np.ascontiguousarray(lo)
    hi = np.ascontiguousarray(hi)
    tols = (float(rank_tol), float(tol), float(dedup_tol))
    n_threads = int(n_threads)
    if n_threads < 1:
        raise ValueError(f"n_threads must be >= 1, got {n_threads}")
    if n_threads == 1 or N < 2 * n_threads:
        V, off, n_inv, n_chk, rank, status = vertex_search_batch(Js, lo, hi, *tols)
    else:
        from concurrent.futures import ThreadPoolExecutor

        bounds = np.linspace(0, N, n_threads + 1).astype(int)
        sl = [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]
        with ThreadPoolExecutor(n_threads) as ex:
            parts = list(ex.map(lambda s: vertex_search_batch(Js[s], lo[s], hi[s], *tols), sl))
        V = np.concatenate([q[0] for q in parts])
        shift = np.cumsum([0] + [q[1][-1] for q in parts[:-1]])
        off = np.concatenate([[0]] + [q[1][1:] + c for q, c in zip(parts, shift)])
        n_inv, n_chk, rank, status = (np.concatenate([q[i] for q in parts]) for i in (2, 3, 4, 5))
    redo = np.flatnonzero(status == STATUS_DEGENERATE)
    if redo.size:  # zero-width joints: the slow path, spliced into the packed arrays
        pieces = np.split(V, off[1:-1])
        for t in redo:
            res = _with_equalities(Js[t], lo[t], hi[t], "vertex_search", *tols)
            pieces[t] = res.vertices
            n_inv[t], n_chk[t], rank[t] = res.n_inversions, res.n_condition_checks, res.rank
        V = np.concatenate(pieces) if pieces else V
        off = np.concatenate([[0], np.cumsum([len(q) for q in pieces])]).astype(np.int64)
        status[redo] = STATUS_OK
    if np.any(status != STATUS_OK):  # the inputs were checked above: any other status is a bug
        raise RuntimeError(f"capacity_core batch kernel returned status {status[status != STATUS_OK][0]}")
    return PolytopeBatch(V, off, n_inv, n_chk, rank)


def force_polytope_intersection(
    J1, tau_min1, tau_max1, J2, tau_min2, tau_max2, tau_bias1=None, tau_bias2=None, method="vertex_search", **tols
):
    """Intersection ``P_f1 ∩ P_f2`` via the stacked system ``[J1 J2]^T f = tau``.

    Section V of the paper: two arms applying the same force f (e.g. in
    opposition on a grasped object).  J1 (m, n1), J2 (m, n2); limits and biases
    per arm.  Returns the :class:`PolytopeResult` of the (m, n1 + n2) problem.
    """
    J1 = as_matrix("J1", J1)
    J2 = as_matrix("J2", J2)
    if J1.shape[0] != J2.shape[0]:
        raise InputShapeError(f"J1 and J2 must have the same number of rows, got {J1.shape} and {J2.shape}")
    n1, n2 = J1.shape[1], J2.shape[1]
    lo1, hi1 = as_limits(tau_min1, tau_max1, n1, ("tau_min1", "tau_max1"))
    lo2, hi2 = as_limits(tau_min2, tau_max2, n2, ("tau_min2", "tau_max2"))
    b1 = np.zeros(n1) if tau_bias1 is None else as_vector("tau_bias1", tau_bias1, n1)
    b2 = np.zeros(n2) if tau_bias2 is None else as_vector("tau_bias2", tau_bias2, n2)
    return force_polytope(
        np.hstack([J1, J2]),
        np.concatenate([lo1, lo2]),
        np.concatenate([hi1, hi2]),
        np.concatenate([b1, b2]),
        method,
        **tols,
    )


def force_polytope_sum(J1, tau_min1, tau_max1, J2, tau_min2, tau_max2, tau_bias1=None, tau_bias2=None, **tols):
    """Minkowski sum ``P_f1 ⊕ P_f2`` of two arms' force polytopes (Section V).

    The forces two arms can apply together on a shared object.

    Returns
    -------
    vertices : ndarray, shape (k, m)
    """
    from .geometry import minkowski_sum

    V1 = force_polytope_vertices(J1, tau_min1, tau_max1, tau_bias1, **tols)
    V2 = force_polytope_vertices(J2, tau_min2, tau_max2, tau_bias2, **tols)
    if V1.shape[1] != V2.shape[1]:
        raise InputShapeError(f"J1 and J2 must have the same number of rows, got {V1.shape[1]} and {V2.shape[1]}")
    return minkowski_sum(V1, V2)


def velocity_polytope_vertices(J, dq_min, dq_max, *, rank_tol=RANK_TOL):
    """Vertices of the twist polytope ``{J dq : dq_min <= dq <= dq_max}`` (Eq. polytope_v).

    The image of the joint-velocity box: extreme points among the images of
    its 2^n corners (a zonotope).  Rank-deficient J gives a lower-dimensional
    polytope in R^m (never an error).

    Parameters
    ----------
    J : array_like, shape (m, n)
    dq_min, dq_max : array_like, shape (n,)
        Joint velocity limits [rad/s].

    Returns
    -------
    vertices : ndarray, shape (k, m)
        Task velocities [m/s].
    """
    J = as_matrix("J", J)
    m, n = J.shape
    lo, hi = as_limits(dq_min, dq_max, n, ("dq_min", "dq_max"))
    if n > 20:
        raise InputShapeError(f"velocity polytope enumerates 2^n corners; n={n} is too large")
    corners = (np.arange(2**n)[:, None] >> np.arange(n)[None, :]) & 1
    dq = lo + corners * (hi - lo)
    from .geometry import extreme_points

    return extreme_points(dq @ J.T, rank_tol=rank_tol)

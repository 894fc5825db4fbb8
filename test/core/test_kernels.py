"""capacity_core._kernels (and _baselines): the Jacobi SVD, the numba set-up, and the status codes the
kernels return beside the rank."""

import os

import numpy as np
import pytest

import capacity_core as cc
from capacity_core import _baselines, _kernels


@pytest.mark.parametrize("m, n", [(1, 1), (2, 4), (3, 6), (3, 7), (6, 7), (4, 2)])
def test_thin_svd_matches_numpy(m, n):
    rng = np.random.default_rng(m * 100 + n)
    for _ in range(20):
        J = rng.standard_normal((m, n)) * rng.uniform(0.01, 100)
        U, s, V1, r = _kernels.thin_svd(J, 1e-9)
        s_np = np.linalg.svd(J, compute_uv=False)
        np.testing.assert_allclose(s[: s_np.size], s_np, rtol=1e-12, atol=1e-12 * s_np[0])
        np.testing.assert_allclose((U * s) @ V1.T, J, atol=1e-12 * s_np[0])
        np.testing.assert_allclose(U.T @ U, np.eye(m), atol=1e-12)
        assert r == min(m, n)


def test_thin_svd_rank_and_small_singular_values():
    rng = np.random.default_rng(1)
    U0 = np.linalg.qr(rng.standard_normal((3, 3)))[0]
    V0 = np.linalg.qr(rng.standard_normal((7, 3)))[0]
    J = U0 @ np.diag([2.0, 1e-5, 1e-13]) @ V0.T
    _, s, _, r = _kernels.thin_svd(J, 1e-9)
    assert r == 2
    np.testing.assert_allclose(s[:2], [2.0, 1e-5], rtol=1e-9)  # one-sided Jacobi: relative accuracy


def test_kernels_are_cached_under_numba_cache_dir():
    for fn in (_kernels.vertex_search, _kernels.vertex_search_batch):
        assert fn._cache.__class__.__name__ == "FunctionCache"  # cache=True
    cache_dir = os.environ.get("NUMBA_CACHE_DIR")
    if cache_dir:
        assert _kernels.vertex_search._cache.cache_path.startswith(os.path.abspath(cache_dir))


# ------------------------------------------------------------------ status codes, beside the rank
SINGLE = {"vertex_search": lambda: _kernels.vertex_search, "sasaki": lambda: _baselines.sasaki,
          "chiacchio": lambda: _baselines.chiacchio}
TOLS = (1e-9, 1e-9, 1e-7)


def _problem(seed=3, m=3, n=7):
    rng = np.random.default_rng(seed)
    J = rng.standard_normal((m, n))
    hi = rng.uniform(5.0, 50.0, n)
    return J, -hi, hi, rng.uniform(-1.0, 1.0, n)


def test_status_codes_are_distinct_and_ok_is_zero():
    codes = {name: getattr(_kernels, name) for name in dir(_kernels) if name.startswith("STATUS_")}
    assert len(set(codes.values())) == len(codes) == 8
    assert _kernels.STATUS_OK == 0
    assert set(_kernels.NONFINITE_ARGUMENT) == {_kernels.STATUS_J_NONFINITE, _kernels.STATUS_TAU_MIN_NONFINITE,
                                                _kernels.STATUS_TAU_MAX_NONFINITE, _kernels.STATUS_BIAS_NONFINITE}


@pytest.mark.parametrize("method", sorted(SINGLE))
@pytest.mark.parametrize("rank", [3, 2, 1, 0])
def test_valid_input_gives_status_ok_and_the_rank(method, rank):
    """The rank is the rank (also 0 for J = 0), never a status; cdd-free oracle: numpy's matrix_rank."""
    J, lo, hi, b = _problem()
    rng = np.random.default_rng(rank)
    J = rng.standard_normal((3, rank)) @ rng.standard_normal((rank, 7)) if rank else np.zeros((3, 7))
    V, n_inv, n_chk, r, status = SINGLE[method]()(J, lo, hi, b, *TOLS)
    assert status == _kernels.STATUS_OK
    assert r == rank == (np.linalg.matrix_rank(J) if rank else 0)
    assert V.shape[1] == 3 and len(V) > 0


@pytest.mark.parametrize("method", sorted(SINGLE))
@pytest.mark.parametrize("argument, status", [
    ("J", "STATUS_J_NONFINITE"), ("tau_min", "STATUS_TAU_MIN_NONFINITE"),
    ("tau_max", "STATUS_TAU_MAX_NONFINITE"), ("tau_bias", "STATUS_BIAS_NONFINITE"),
    ("order", "STATUS_LIMITS_ORDER"), ("width", "STATUS_DEGENERATE"),
])
def test_each_rejected_input_has_its_status(method, argument, status):
    J, lo, hi, b = _problem()
    if argument == "J":
        J[1, 2] = np.nan
    elif argument == "tau_min":
        lo[4] = -np.inf
    elif argument == "tau_max":
        hi[0] = np.nan
    elif argument == "tau_bias":
        b[6] = np.inf
    elif argument == "order":
        lo[3], hi[3] = hi[3], lo[3]
    else:                                   # a zero-width joint: an equality, solved by the Python layer
        lo[5] = hi[5]
    V, n_inv, n_chk, r, code = SINGLE[method]()(J, lo, hi, b, *TOLS)
    assert code == getattr(_kernels, status)
    assert V.shape == (0, 3) and n_inv == n_chk == r == 0


@pytest.mark.parametrize("argument, error", [("J", cc.NonFiniteInputError), ("tau_min", cc.NonFiniteInputError),
                                             ("tau_max", cc.NonFiniteInputError), ("tau_bias", cc.NonFiniteInputError),
                                             ("order", cc.LimitsError)])
def test_force_polytope_turns_each_status_into_an_error_naming_the_argument(argument, error):
    J, lo, hi, b = _problem()
    if argument == "order":
        lo[3], hi[3] = hi[3], lo[3]
        match = "tau_min > tau_max for index 3"
    else:
        {"J": J[0], "tau_min": lo, "tau_max": hi, "tau_bias": b}[argument][2] = np.nan
        match = argument
    for method in SINGLE:
        with pytest.raises(error, match=match):
            cc.force_polytope(J, lo, hi, b, method)


def test_degenerate_status_is_solved_as_an_equality():
    """tau_min == tau_max for joint 5: the kernels say STATUS_DEGENERATE, force_polytope eliminates the
    equality; oracle: the same polytope with that joint's width 1e-6 N m (continuity)."""
    J, lo, hi, b = _problem()
    lo[5] = hi[5] = 2.0
    near_lo, near_hi = lo.copy(), hi.copy()
    near_lo[5] -= 5e-7
    near_hi[5] += 5e-7
    for method in SINGLE:
        res = cc.force_polytope(J, lo, hi, b, method)
        near = cc.force_polytope(J, near_lo, near_hi, b, method)
        assert res.rank == 3 and len(res.vertices) > 0
        d = np.abs(res.vertices[:, None, :] - near.vertices[None, :, :]).max(axis=2)
        assert d.min(axis=1).max() < 1e-3      # every vertex is near one of the thin polytope's


def test_batch_returns_status_beside_rank():
    J, lo, hi, b = _problem()
    Js = np.stack([J, J, np.zeros_like(J)])
    los = np.stack([lo - b, lo - b, lo - b])
    his = np.stack([hi - b, hi - b, hi - b])
    his[1, 5] = los[1, 5]                   # zero width: redone by the Python layer
    V, off, n_inv, n_chk, rank, status = _kernels.vertex_search_batch(Js, los, his, *TOLS)
    assert status.tolist() == [_kernels.STATUS_OK, _kernels.STATUS_DEGENERATE, _kernels.STATUS_OK]
    assert rank.tolist() == [3, 0, 0]
    batch = cc.force_polytope_vertices_batch(Js, los, his)
    assert batch.rank.tolist() == [3, 3, 0]
    single = cc.force_polytope(J, los[1], his[1])
    np.testing.assert_allclose(np.sort(batch[1], axis=0), np.sort(single.vertices, axis=0), atol=1e-9)


@pytest.mark.parametrize("method", sorted(SINGLE))
def test_a_full_vertex_buffer_is_a_status_and_the_search_reruns(method):
    """The internal STATUS_BUFFER_FULL (a buffer of 2 rows for a polytope of more vertices) comes with the
    rank; the public kernel reruns with a larger buffer and finds every vertex (oracle: pycddlib)."""
    from _core_oracles import cdd_vertices

    J, lo, hi, b = _problem()
    impl = {"vertex_search": _kernels._vertex_search_impl, "sasaki": _baselines._sasaki_impl,
            "chiacchio": _baselines._chiacchio_impl}[method]
    V, _, _, r, status = impl(np.ascontiguousarray(J), lo - b, hi - b, *TOLS, 2)
    assert status == _kernels.STATUS_BUFFER_FULL and r == 3 and len(V) == 0
    full, _, _, r, status = SINGLE[method]()(J, lo, hi, b, *TOLS)
    assert status == _kernels.STATUS_OK and r == 3
    expected = cdd_vertices(J, lo, hi, b)
    assert len(full) == len(expected) > 2
    d = np.abs(full[:, None, :] - expected[None, :, :]).max(axis=2)
    assert d.min(axis=1).max() < 1e-6

"""capacity_core._kernels: the Jacobi SVD and the numba set-up."""

import os

import numpy as np
import pytest

from capacity_core import _kernels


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

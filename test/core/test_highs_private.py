"""Contract of capacity_core.wrench's private HiGHS use (the "direct" method): the installed scipy is the pinned
one, its private ``scipy.optimize._highspy._core`` still imports, and every entity the direct solve uses
behaves as wrench.py relies on (solutions equal to the public ``linprog``'s; the infeasible status). A scipy
upgrade fails here, as an rclpy upgrade fails in test/ros/test_rclpy_private.py."""
import re
from importlib.metadata import version

import numpy as np
import pytest

from capacity_core import wrench
from capacity_testing import REPO


def test_installed_scipy_is_the_pinned_version_and_the_requirements_pin_it():
    text = (REPO / 'launch_scripts' / 'requirements.txt').read_text()
    pin = re.search(r'^scipy==(\S+)', text, re.M)
    assert pin is not None, 'launch_scripts/requirements.txt does not pin scipy'
    assert pin.group(1) == wrench.PINNED_SCIPY
    assert version('scipy') == wrench.PINNED_SCIPY, (
        f'scipy {version("scipy")} is installed, capacity_core/wrench.py was written for {wrench.PINNED_SCIPY}: '
        're-check its private HiGHS use, then bump PINNED_SCIPY')


def test_the_private_highs_module_imports_with_every_entity_used():
    core = wrench._highs_core()
    assert core is not None, 'scipy.optimize._highspy._core no longer imports: the direct method would fall back'
    for name in ('_Highs', 'HighsLp', 'MatrixFormat', 'HighsStatus', 'HighsModelStatus'):
        assert hasattr(core, name), name
    h = core._Highs()
    for key, value in wrench.DIRECT_OPTIONS.items():       # every option still known, with its type
        assert h.setOptionValue(key, value) != core.HighsStatus.kError, key
    for name in ('passModel', 'run', 'getModelStatus', 'getSolution', 'modelStatusToString'):
        assert callable(getattr(h, name)), name
    assert hasattr(core.MatrixFormat, 'kRowwise')
    for name in ('kOptimal', 'kInfeasible', 'kUnboundedOrInfeasible'):
        assert hasattr(core.HighsModelStatus, name), name


def _random_lp(rng, n=8, m=6):
    """A bounded feasible LP (x = 0 inside its rows) with equality and inequality rows."""
    M = rng.normal(size=(m, n))
    row_lo = np.where(np.arange(m) < 2, 0.0, -rng.uniform(0.5, 2.0, m))
    row_hi = np.where(np.arange(m) < 2, 0.0, rng.uniform(0.5, 2.0, m))
    row_lo[2] = -np.inf
    return wrench._LP(c=rng.normal(size=n), M=M, row_lo=row_lo, row_hi=row_hi,
                      col_lo=np.full(n, -1.0), col_hi=np.full(n, 1.0))


@pytest.mark.parametrize('seed', range(5))
def test_direct_solve_equals_the_public_linprog(seed):
    lp = _random_lp(np.random.default_rng(seed))
    status, x = wrench._solve_direct(lp, wrench._highs_core())
    ref_status, ref = wrench._solve_linprog(lp, 'highs')
    assert status == ref_status == 'optimal'
    np.testing.assert_allclose(lp.c @ x, lp.c @ ref, rtol=1e-9, atol=1e-9)
    Mx = lp.M @ x
    assert np.all(Mx >= lp.row_lo - 1e-9) and np.all(Mx <= lp.row_hi + 1e-9)
    assert np.all(x >= lp.col_lo - 1e-9) and np.all(x <= lp.col_hi + 1e-9)


def test_direct_solve_reports_an_infeasible_lp():
    lp = wrench._LP(c=np.zeros(2), M=np.array([[1.0, 1.0]]), row_lo=np.array([3.0]), row_hi=np.array([3.0]),
                    col_lo=np.zeros(2), col_hi=np.ones(2))          # x1 + x2 = 3 with x in [0, 1]^2
    status, x = wrench._solve_direct(lp, wrench._highs_core())
    assert status == 'infeasible' and x is None

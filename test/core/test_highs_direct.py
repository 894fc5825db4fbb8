"""Contract of capacity_core.wrench's "direct" solver on HiGHS's Python binding (highspy, public API, pinned in
launch_scripts/requirements.txt): the installed highspy is the pinned one and has every entity the direct solve
uses, its solutions equal the public ``scipy.optimize.linprog``'s, an infeasible LP is reported as such, and the
solver is reached without importing scipy.optimize (the load-sharing node's start-up)."""
import re
import subprocess
import sys
from importlib.metadata import version

import numpy as np
import pytest

from capacity_core import wrench
from capacity_testing import REPO


def test_installed_highspy_is_the_pinned_one_with_every_entity_used():
    pin = re.search(r'^highspy==(\S+)', (REPO / 'launch_scripts' / 'requirements.txt').read_text(), re.M)
    assert pin is not None, 'launch_scripts/requirements.txt does not pin highspy'
    assert version('highspy') == pin.group(1)
    core = wrench._highs_core()
    assert core is not None and core.__name__ == 'highspy', 'highspy does not import: the direct method falls back'
    for name in ('Highs', 'HighsLp', 'MatrixFormat', 'HighsStatus', 'HighsModelStatus'):
        assert hasattr(core, name), name
    h = core.Highs()
    for key, value in wrench.DIRECT_OPTIONS.items():       # every option still known, with its type
        assert h.setOptionValue(key, value) != core.HighsStatus.kError, key
    for name in ('passModel', 'run', 'getModelStatus', 'getSolution', 'modelStatusToString'):
        assert callable(getattr(h, name)), name
    assert hasattr(core.MatrixFormat, 'kRowwise')
    for name in ('kOptimal', 'kInfeasible', 'kUnboundedOrInfeasible'):
        assert hasattr(core.HighsModelStatus, name), name


def test_the_direct_solver_imports_no_scipy():
    """A process that solves the wrench LP (the load-sharing node's warm-up) never pays scipy.optimize's import."""
    code = ('import sys, numpy as np\n'
            'from capacity_core.wrench import distribute_wrench, residual_wrench_polytope\n'
            'polys = [residual_wrench_polytope(np.eye(6), -100.0 * np.ones(6), 100.0 * np.ones(6), np.zeros(6), p)\n'
            '         for p in ([0.0, 0.2, 0.0], [0.0, -0.2, 0.0])]\n'
            'r = distribute_wrench(polys, [0.0, 0.0, 100.0, 0.0, 0.0, 0.0], np.zeros(3))\n'
            'assert r.feasible, r.status\n'
            'print(sorted(m for m in sys.modules if m.startswith("scipy")))\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == '[]', out.stdout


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

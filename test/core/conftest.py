"""Fixtures of the capacity_core tests."""

import os
import sys
from pathlib import Path

import pytest

_SRC = Path(__file__).resolve().parents[2] / "src" / "capacity_core"
try:  # run from a plain checkout (PYTHONPATH unset) as well as from an install
    import capacity_core  # noqa: F401
except ImportError:  # pragma: no cover
    sys.path.insert(0, str(_SRC))

sys.path.insert(0, os.path.dirname(__file__))  # _core_oracles

import capacity_core as cc  # noqa: E402


@pytest.fixture(scope="session", autouse=True)
def _kernels_loaded():
    """Load/compile the numba kernels once, outside any timed section."""
    cc.warmup()


@pytest.fixture(scope="session")
def panda():
    return cc.load_robot("panda")


@pytest.fixture(scope="session")
def ur5():
    return cc.load_robot("ur5")


@pytest.fixture(scope="session")
def planar4r():
    return cc.load_robot("planar4r")


@pytest.fixture(scope="session")
def robots(panda, ur5, planar4r):
    return {"panda": panda, "ur5": ur5, "planar4r": planar4r}

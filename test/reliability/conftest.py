"""Fixtures of the reliability tests (helpers in reliability_util.py)."""
import pytest

import reliability_util  # noqa: F401  (puts test/sim and test/ros on sys.path)


@pytest.fixture(scope='session')
def sim_config():
    from dual_arm_sim.config import load_config

    return load_config()


@pytest.fixture(scope='session')
def panda():
    import capacity_core

    return capacity_core.load_robot('panda')

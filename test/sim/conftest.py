"""Fixtures of the simulation tests (defined in simutil.py, which the tests import helpers from)."""
from simutil import adaptive, config, constant, default_scenario, robot  # noqa: F401  (fixtures)

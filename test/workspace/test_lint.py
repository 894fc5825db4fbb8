"""The repo is clean under its pinned linter (ruff, test/ruff.toml): src/, test/, launch_scripts/ and the fallback
`ros2` script. A finding fails with ruff's own lines (file:line:column code message)."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from capacity_testing import REPO

PINNED_RUFF = '0.17.5'     # launch_scripts/requirements.txt


def _ruff():
    exe = Path(sys.executable).with_name('ruff')
    return str(exe) if exe.exists() else shutil.which('ruff')


def test_the_linter_is_the_pinned_one():
    ruff = _ruff()
    assert ruff, 'ruff is not installed: launch_scripts/setup.sh installs it (requirements.txt)'
    out = subprocess.run([ruff, '--version'], capture_output=True, text=True, check=True).stdout
    assert out.split() == ['ruff', PINNED_RUFF], out
    assert f'ruff=={PINNED_RUFF}' in (REPO / 'launch_scripts' / 'requirements.txt').read_text()


def test_the_repo_is_clean_under_the_linter():
    ruff = _ruff()
    if ruff is None:
        pytest.fail('ruff is not installed: launch_scripts/setup.sh installs it (requirements.txt)')
    paths = ['src', 'test', 'launch_scripts', 'launch_scripts/ros2_fallback/ros2']
    result = subprocess.run([ruff, 'check', '--no-cache', '--config', 'test/ruff.toml', '--output-format',
                             'concise', *paths], cwd=REPO, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_linter_finds_what_it_should(tmp_path):
    """The check can fail: an unused import and an undefined name in a file of its own are reported."""
    bad = tmp_path / 'bad.py'
    bad.write_text('import os\n\n\ndef f():\n    return undefined_name\n')
    result = subprocess.run([_ruff(), 'check', '--no-cache', '--config', str(REPO / 'test' / 'ruff.toml'),
                             '--output-format', 'concise', str(bad)], capture_output=True, text=True)
    assert result.returncode == 1 and 'F401' in result.stdout and 'F821' in result.stdout, result.stdout

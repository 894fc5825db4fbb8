"""dual_arm_sim.config.repo_root: the configuration is found from an explicit root ($CAPACITY_ROOT) or from the
checkout the package is installed from, never from the working directory; otherwise a ConfigError that says how
to point at it."""
import os
import shutil

import pytest

from capacity_testing import REPO
from dual_arm_sim.config import ConfigError, find_repo_root, repo_root


def test_found_from_the_installed_package_and_from_an_explicit_root(tmp_path, monkeypatch):
    monkeypatch.delenv('CAPACITY_ROOT', raising=False)
    assert os.path.realpath(repo_root()) == str(REPO)          # the symlink install resolves into this checkout
    (tmp_path / 'config').mkdir()
    monkeypatch.setenv('CAPACITY_ROOT', str(tmp_path))
    assert repo_root() == str(tmp_path)


def test_an_explicit_root_without_config_is_an_error_naming_it(tmp_path, monkeypatch):
    monkeypatch.setenv('CAPACITY_ROOT', str(tmp_path))
    with pytest.raises(ConfigError, match=f'CAPACITY_ROOT={tmp_path}: no config/ folder there'):
        repo_root()


def test_never_the_working_directory(tmp_path, monkeypatch):
    """A package outside any checkout, run from a folder that has config/sim.yaml: an error, not that folder."""
    shutil.copytree(REPO / 'config', tmp_path / 'cwd' / 'config')
    (tmp_path / 'elsewhere' / 'pkg').mkdir(parents=True)
    monkeypatch.chdir(tmp_path / 'cwd')
    with pytest.raises(ConfigError, match='set CAPACITY_ROOT to the repository root') as err:
        find_repo_root(None, str(tmp_path / 'elsewhere' / 'pkg' / 'config.py'))
    assert 'source capacity_ws/setup.bash' in str(err.value) and '--config' in str(err.value)
    assert find_repo_root(None, str(tmp_path / 'cwd' / 'config' / 'x.py')) == str(tmp_path / 'cwd')


"""max_mass with the real chain: a short bisection of the 0.5 rule at pose 1 (its static ceiling is
10.2 kg: the left arm lifts 50.0 N there), and its bad inputs."""
import json
import subprocess

import pytest

from capacity_testing import REPO

pytestmark = pytest.mark.slow


def test_bisection_brackets_the_constant_splits_ceiling(tmp_path):
    result = subprocess.run(['ros2', 'run', 'capacity_bringup', 'max_mass', '--strategy', 'constant', '--lo', '6',
                             '--hi', '12', '--tol', '3', '--duration', '1.0', '--out', str(tmp_path)],
                            capture_output=True, text=True, timeout=400, cwd=REPO)
    assert result.returncode == 0, result.stdout + result.stderr
    data = json.loads((tmp_path / 'max_mass.json').read_text())
    assert data['max_mass']['constant'] == pytest.approx(9.0)       # 6 carried, 12 not, 9 carried
    assert [(m, ok) for _, m, ok in data['probes']] == [(6.0, True), (12.0, False), (9.0, True)]
    assert (tmp_path / 'max_mass.png').read_bytes()[:4] == b'\x89PNG'
    # each probe is a run_experiment without its markers and figures (--no-markers --no-figures), bags and summary kept
    probes = sorted((tmp_path / 'runs').iterdir())
    assert len(probes) == 3 and all((p / 'summary.json').is_file() and (p / 'constant').is_dir() for p in probes)
    assert not list((tmp_path / 'runs').rglob('*.png')), list((tmp_path / 'runs').rglob('*.png'))
    assert '| constant | 9.00' in (tmp_path / 'max_mass.md').read_text()


@pytest.mark.parametrize('args', [['--lo', '10', '--hi', '5'], ['--tol', '0'], ['--scenario', '/nonexistent.yaml']])
def test_bad_arguments_exit_2(args, tmp_path):
    result = subprocess.run(['ros2', 'run', 'capacity_bringup', 'max_mass', *args, '--out', str(tmp_path)],
                            capture_output=True, text=True, timeout=60, cwd=REPO)
    assert result.returncode == 2 and 'Traceback' not in result.stderr, result.stderr

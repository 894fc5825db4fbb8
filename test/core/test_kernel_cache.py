"""capacity_core.kernel_cache: compiled kernels never run stale code.

The rule (one, for every kernel module of src/): a kernel module takes ``njit`` from its ``KERNEL_CACHE``
(never from numba), built from its own file and every project module it imports, so the cache
directory is keyed on the contents of all of them. Checked here for every file of src/ that uses numba,
and end to end: a copied kernel module whose kernel calls a compiled function of another file sees a
changed constant in that function on the next run, while an unchanged run loads the cache.
"""
import ast
import importlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from capacity_testing import REPO

SRC = REPO / 'src'
PROJECT_PACKAGES = {p.name for p in SRC.iterdir() if (p / p.name / '__init__.py').is_file()}


def _kernel_module_files():
    files = []
    for path in sorted(SRC.glob('*/*/*.py')):
        text = path.read_text()
        if path.name != 'kernel_cache.py' and ('numba' in text and 'njit' in text):
            files.append(path)
    return files


def _module_name(path):
    return f'{path.parent.name}.{path.stem}'


def _project_imports(path):
    """The files of the project modules ``path`` imports (relative, or absolute from a project package)."""
    tree = ast.parse(path.read_text())
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = path.parent.name if node.level == 1 else None
                assert base, f'{path}: import beyond the package'
                names += [f'{base}.{node.module}'] if node.module else [f'{base}.{a.name}' for a in node.names]
            elif node.module.split('.')[0] in PROJECT_PACKAGES:
                names.append(node.module)
        elif isinstance(node, ast.Import):
            names += [a.name for a in node.names if a.name.split('.')[0] in PROJECT_PACKAGES]
    files = set()
    for name in names:
        if name == 'capacity_core.kernel_cache':
            continue
        module = importlib.import_module(name)
        files.add(Path(module.__file__).resolve())
    return files


def test_there_are_kernel_modules_and_each_follows_the_rule():
    files = _kernel_module_files()
    assert {_module_name(p) for p in files} >= {'capacity_core._kernels', 'capacity_core._baselines',
                                                'dual_arm_sim._kernels', 'dual_arm_sim.rotations',
                                                'capacity_maps._map_kernels'}
    for path in files:
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):   # njit only from the module's KERNEL_CACHE
            if isinstance(node, ast.ImportFrom) and node.module == 'numba':
                assert 'njit' not in {a.name for a in node.names}, f'{path}: njit imported from numba'
            if isinstance(node, ast.Attribute) and node.attr in ('njit', 'jit') and \
                    isinstance(node.value, ast.Name) and node.value.id == 'numba':
                raise AssertionError(f'{path}: numba.{node.attr} used directly')
        module = importlib.import_module(_module_name(path))
        cache = module.KERNEL_CACHE
        assert module.njit == cache.njit, path
        missing = _project_imports(path) - set(cache.sources)
        assert not missing, f'{path}: its cache key misses {sorted(map(str, missing))}'
        assert Path(path).resolve() in cache.sources
        assert cache.directory.parent == Path(os.environ['NUMBA_CACHE_DIR'])


PROBE = '''

@njit(cache=True)
def probe_rotvec(r):
    """(test) a kernel of this file calling the simulation's compiled mat_rotvec."""
    return mat_rotvec(r)
'''

RUN = '''
import math, numpy as np
from mapk._map_kernels import probe_rotvec
c, s = math.cos(0.4), math.sin(0.4)
v = probe_rotvec(np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]))
print(repr(v[0]), probe_rotvec.stats.cache_hits.most_common(), probe_rotvec.stats.cache_misses.most_common())
'''


def test_a_changed_constant_in_a_callee_of_another_file_is_seen(tmp_path):
    """The map kernel module (copied, with a small kernel of its own calling the simulation's mat_rotvec)
    and the simulation's kernel package (copied): first run compiles, the second loads the cache, then a
    constant changes in quat_rotvec (another file, called through mat_rotvec): the next run returns the new
    value. (numba alone revalidates only the caller's file, unchanged here, and would return the old one.)"""
    import dual_arm_sim

    sim = Path(dual_arm_sim.__file__).resolve().parent
    shutil.copytree(sim, tmp_path / 'simk', ignore=shutil.ignore_patterns('__pycache__'))
    (tmp_path / 'mapk').mkdir()
    (tmp_path / 'mapk' / '__init__.py').write_text('')
    source = (SRC / 'capacity_maps' / 'capacity_maps' / '_map_kernels.py').read_text()
    assert 'dual_arm_sim.rotations' in source
    (tmp_path / 'mapk' / '_map_kernels.py').write_text(source.replace('dual_arm_sim.rotations', 'simk.rotations')
                                                       + PROBE)
    env = {**os.environ, 'NUMBA_CACHE_DIR': str(tmp_path / 'cache'),
           'PYTHONPATH': os.pathsep.join([str(tmp_path), os.environ.get('PYTHONPATH', '')])}

    def run():
        result = subprocess.run([sys.executable, '-c', RUN], capture_output=True, text=True, env=env, timeout=300)
        assert result.returncode == 0, result.stderr
        value, hits, misses = result.stdout.split(' ', 2)
        return float(value), hits, misses

    first, hits, misses = run()
    assert first == pytest.approx(0.4, abs=1e-12) and hits == '[]', (first, hits, misses)
    again, hits, _ = run()
    assert again == first and hits != '[]', 'the unchanged kernel was not loaded from the cache'
    kernels = tmp_path / 'simk' / 'rotations.py'
    text = kernels.read_text()
    assert text.count('k = 2.0 * math.atan2(s, w) / s') == 1
    kernels.write_text(text.replace('k = 2.0 * math.atan2(s, w) / s', 'k = 3.0 * math.atan2(s, w) / s'))
    changed, _, _ = run()
    assert changed == pytest.approx(1.5 * first, rel=1e-12), (first, changed)

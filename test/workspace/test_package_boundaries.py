"""The packages of src/ keep to their boundaries, read from their import statements (every one, at module level
or inside a function):

- no module of one package imports a private module or name (a dotted part or an imported name starting with
  ``_``) of another package, project or third-party; the one third-party exception is pinned by its own
  contract test (:data:`PINNED_PRIVATE`);
- the packages import each other without a cycle (core <- nodes <- experiment tooling);
- each package declares what it imports: project and ROS packages as ``<exec_depend>`` in its package.xml,
  third-party distributions in its setup.py ``install_requires``, and declares nothing it does not use.
"""
import ast
import re
import sys
from importlib.metadata import distributions, packages_distributions

import pytest

from capacity_testing import REPO

SRC = REPO / 'src'
PYTHON_PACKAGES = sorted(p.name for p in SRC.iterdir() if (p / p.name / '__init__.py').is_file())
PROJECT = {p.name for p in SRC.iterdir() if (p / 'package.xml').is_file()}

#: (importing file, private module it imports) -> the contract test that pins it (none at present: the wrench LP's
#: HiGHS is highspy's public API since 2026-12-25; rclpy's private API is node_runtime's own module).
PINNED_PRIVATE = {}
#: What a package needs without importing it by name (per package: ROS package or distribution -> why).
_BAG_TYPES = "a message type of the experiment's bags, imported by its name (capacity_bringup.bag.message_class)"
RUNTIME_ONLY = {
    'capacity_maps': {'h5netcdf': "xarray's engine='h5netcdf' of the map files",
                      'h5py': 'the HDF5 files under h5netcdf',
                      'numba': 'the map kernel (_map_kernels) is numba code, compiled through '
                               'capacity_core.kernel_cache'},
    'pair_controller': {'numba': 'the control cycle (_kernels) is numba code, compiled through '
                                 'capacity_core.kernel_cache'},
    'dual_arm_sim': {'numba': 'the 1 kHz kernels (_kernels, rotations) are numba code, compiled through '
                              'capacity_core.kernel_cache'},
    'capacity_bringup': {'imageio-ffmpeg': 'the ffmpeg binary imageio writes the mp4 videos with',
                         'diagnostic_msgs': _BAG_TYPES, 'geometry_msgs': _BAG_TYPES, 'sensor_msgs': _BAG_TYPES,
                         'visualization_msgs': _BAG_TYPES},
}


def _modules(package):
    return sorted((SRC / package / package).rglob('*.py'))


def _imports(path):
    """(module, names or None, line) of every import of ``path``: ``import a.b`` -> ('a.b', None);
    ``from a.b import c, d`` -> ('a.b', ['c', 'd']); relative imports resolved within the package."""
    package = path.relative_to(SRC).parts[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(a.name, None, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                assert node.level == 1, f'{path}:{node.lineno}: import beyond the package'
                base = package if node.module is None else f'{package}.{node.module}'
                if node.module is None:      # from . import x: x is a module of the package
                    out += [(f'{package}.{a.name}', None, node.lineno) for a in node.names]
                    continue
                out.append((base, [a.name for a in node.names], node.lineno))
            elif node.module != '__future__':
                out.append((node.module, [a.name for a in node.names], node.lineno))
    return out


def _private_imports_of_others(package, path):
    """The imports in ``path`` (a module of ``package``) of another package's private module or name."""
    bad = []
    rel = str(path.relative_to(SRC))
    for module, names, line in _imports(path):
        top = module.split('.')[0]
        if top == package or top in sys.stdlib_module_names:
            continue
        private = [p for p in module.split('.') if p.startswith('_')]
        private_names = [n for n in names or () if n.startswith('_')]
        if not (private or private_names):
            continue
        if (rel, module) in PINNED_PRIVATE:
            continue
        bad.append(f'src/{rel}:{line}: imports {module}'
                   + (f' ({", ".join(private_names)})' if private_names else ''))
    return bad


def test_no_package_imports_a_private_module_or_name_of_another():
    bad = [b for pkg in PYTHON_PACKAGES for path in _modules(pkg) for b in _private_imports_of_others(pkg, path)]
    assert not bad, 'private module or name of another package imported:\n' + '\n'.join(bad)


def test_the_private_check_catches_each_form(tmp_path, monkeypatch):
    """The scan itself: each way of reaching into another package's private parts is caught, the public
    and same-package ones are not."""
    pkg = tmp_path / 'probe_pkg' / 'probe_pkg'
    pkg.mkdir(parents=True)
    (pkg / 'bad.py').write_text('import node_runtime._rclpy_private\n'
                                'from node_runtime._rclpy_private import take_all\n'
                                'from dual_arm_sim import _kernels\n'
                                'def f():\n    from capacity_core.wrench import _highs_core\n')
    (pkg / 'good.py').write_text('from . import _own\nfrom probe_pkg._own import x\n'
                                 'from node_runtime.spin import InputWait\n'
                                 'import os._private_looking_stdlib\n')
    monkeypatch.setitem(globals(), 'SRC', tmp_path)
    assert len(_private_imports_of_others('probe_pkg', pkg / 'bad.py')) == 4
    assert _private_imports_of_others('probe_pkg', pkg / 'good.py') == []


def _project_graph():
    return {pkg: {m.split('.')[0] for path in _modules(pkg) for m, _, _ in _imports(path)} & (PROJECT - {pkg})
            for pkg in PYTHON_PACKAGES}


def test_the_packages_import_each_other_without_a_cycle():
    graph = _project_graph()
    done, path = set(), []

    def visit(pkg):
        if pkg in path:
            raise AssertionError('import cycle between packages: ' + ' -> '.join(path[path.index(pkg):] + [pkg]))
        if pkg in done:
            return
        path.append(pkg)
        for dep in sorted(graph.get(pkg, ())):
            visit(dep)
        path.pop()
        done.add(pkg)

    for pkg in graph:
        visit(pkg)
    assert 'capacity_bringup' not in set().union(*(graph[p] for p in graph if p != 'capacity_bringup'))
    assert graph['capacity_core'] == set()


def _declared(package):
    xml = (SRC / package / 'package.xml').read_text()
    exec_deps = set(re.findall(r'<(?:exec_)?depend>\s*([^<\s]+)\s*</', xml))
    setup = (SRC / package / 'setup.py').read_text()
    match = re.search(r'install_requires=\[([^\]]*)\]', setup)
    requires = {_norm(r) for r in re.findall(r"'([^']+)'", match.group(1))} - {'setuptools'} if match else set()
    return exec_deps, requires


def _norm(name):
    return re.sub(r'[-_.]+', '-', name).lower()


def _distributions():
    """import name -> distribution names, including the cmeel wheels (pinocchio: ``pin``, coal), whose modules
    live under ``cmeel.prefix`` where ``packages_distributions`` does not look."""
    found = dict(packages_distributions())
    for dist in distributions():
        for f in dist.files or ():
            parts = f.parts
            if parts[:1] == ('cmeel.prefix',) and parts[-1] == '__init__.py' and parts[-3:-2] == ('site-packages',):
                found.setdefault(parts[-2], []).append(dist.metadata['Name'])
    return found


def _needed(package, dists):
    """(ROS and project packages, third-party distributions) that ``package``'s modules import."""
    ros, third = set(), {}
    for path in _modules(package):
        for module, _, line in _imports(path):
            top = module.split('.')[0]
            if top == package or top in sys.stdlib_module_names:
                continue
            where = f'{path.relative_to(SRC)}:{line}'
            if top in PROJECT:
                ros.add(top)
                continue
            found = dists.get(top)
            assert found, f'{where}: {top} is installed by no distribution'
            if any(d.startswith('ros-') for d in found):        # the ROS 2 wheels: ros-rclpy, ros-sensor-msgs, ...
                ros.add(top)
            else:
                same = [d for d in found if _norm(d) == _norm(top)]
                third.setdefault(_norm((same or found)[0]), where)
    return ros, third


@pytest.fixture(scope='module')
def dists():
    return _distributions()


@pytest.mark.parametrize('package', PYTHON_PACKAGES)
def test_every_package_declares_what_it_imports_and_nothing_else(package, dists):
    exec_deps, requires = _declared(package)
    ros, third = _needed(package, dists)
    runtime = RUNTIME_ONLY.get(package, {})
    assert not ros - exec_deps, f'src/{package}/package.xml lacks <exec_depend> {sorted(ros - exec_deps)}'
    extra = exec_deps - ros - set(runtime)
    assert not extra, f'src/{package}/package.xml declares {sorted(extra)}, never imported'
    missing = {d: w for d, w in third.items() if d not in requires}
    assert not missing, f'src/{package}/setup.py install_requires lacks {missing} (distribution: first import)'
    extra = requires - set(third) - set(runtime)
    assert not extra, f'src/{package}/setup.py install_requires {sorted(extra)}: never imported'
    for name, why in runtime.items():
        assert _norm(name) in requires or name in exec_deps, f'src/{package} does not declare {name} ({why})'

"""capacity_bringup.plot_polytopes (the paper's Fig. 1): the PNG, the three methods' vertex sets, bad input."""
import subprocess

import numpy as np
import pytest

import capacity_core as cc

plot_polytopes = pytest.importorskip('capacity_bringup.plot_polytopes')

READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def _matched(A, B, tol=1e-6):
    """Independent of the tool's check: sort both sets, then nearest-neighbour distances both ways."""
    A = A[np.lexsort(A.T[::-1])]
    B = B[np.lexsort(B.T[::-1])]
    if A.shape != B.shape:
        return False
    d = np.linalg.norm(A[:, None] - B[None], axis=2)
    atol = tol * np.abs(A).max()
    return d.min(axis=0).max() <= atol and d.min(axis=1).max() <= atol


@pytest.mark.parametrize('gravity', [True, False])
def test_writes_the_png_and_the_three_methods_agree(tmp_path, gravity):
    out = tmp_path / 'fig1.png'
    res = plot_polytopes.plot_polytopes('panda', None, gravity, str(out))
    assert out.read_bytes()[:8] == PNG_MAGIC and out.stat().st_size > 20_000
    assert res.out == str(out) and res.methods_agree
    assert np.array_equal(res.q, READY)                      # default: the Panda ready pose
    assert set(res.vertices) == set(cc.METHODS)
    # the vertex sets, recomputed here, equal the tool's and each other's (1e-6 relative, after sorting)
    robot = cc.load_robot('panda')
    data = robot.create_data()
    J = cc.task_jacobian(robot, data, READY)
    bias = cc.gravity_torque(robot, data, READY) if gravity else None
    ref = cc.force_polytope_vertices(J, robot.tau_min, robot.tau_max, bias, 'vertex_search')
    assert len(ref) >= 8
    for method in cc.METHODS:
        assert _matched(res.vertices[method], ref), method
    # the faces close the polytope: total area equals an independent hull's
    from scipy.spatial import ConvexHull
    V, F = res.vertices['vertex_search'], res.faces
    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1).sum()
    assert area == pytest.approx(ConvexHull(ref).area, rel=1e-9)
    # vertical capacity: the closed form; the inscribed ellipsoid reaches less far up
    cap = cc.max_force_along(J, (0.0, 0.0, 1.0), robot.tau_min, robot.tau_max, bias)
    assert res.max_up_polytope == pytest.approx(cap.max_force)
    assert 0.0 < res.max_up_ellipsoid < res.max_up_polytope
    assert res.ellipsoid.contains([[0.0, 0.0, res.max_up_ellipsoid]], tol=1e-9).all()
    assert not res.ellipsoid.contains([[0.0, 0.0, 1.001 * res.max_up_ellipsoid]], tol=0.0).any()


def test_main_prints_the_check_and_accepts_a_q(tmp_path, capsys):
    out = tmp_path / 'other.png'
    q = ['0.3', '0.4', '-0.2', '-1.6', '0.1', '2.2', '0.0']
    assert plot_polytopes.main(['--q', *q, '--no-gravity', '--out', str(out)]) == 0
    text = capsys.readouterr().out
    assert 'identical sets (1e-6 relative): yes' in text and str(out) in text
    assert out.read_bytes()[:8] == PNG_MAGIC


def test_same_vertex_set():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(12, 3)) * 100.0
    B = A[rng.permutation(12)] + 1e-9
    assert plot_polytopes.same_vertex_set(A, B)
    B[3, 1] += 1e-2
    assert not plot_polytopes.same_vertex_set(A, B)
    assert not plot_polytopes.same_vertex_set(A, A[:-1])


@pytest.mark.parametrize('args, text', [
    (['--q', '0', '1', '2'], '--q needs 7 joint positions'),
    (['--q', 'a'], "invalid float value: 'a'"),
    (['--robot', 'atlas'], '--robot must be one of'),
    (['--robot', 'planar4r'], '--robot planar4r'),
    (['--out', '/nonexistent-dir/fig.png'], 'cannot write --out /nonexistent-dir/fig.png'),
])
def test_bad_input_is_one_line_and_exit_2(args, text, capsys, tmp_path):
    try:
        code = plot_polytopes.main(args)
    except SystemExit as exc:                   # argparse's own errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2
    assert text in err and len(err.strip().splitlines()) == 1, err


def test_unwritable_output_directory(tmp_path, capsys):
    out = tmp_path / 'is_a_dir.png'
    out.mkdir()
    assert plot_polytopes.main(['--out', str(out)]) == 2
    assert 'cannot write --out' in capsys.readouterr().err


def test_entry_point(tmp_path):
    out = tmp_path / 'fig.png'
    result = subprocess.run(['ros2', 'run', 'capacity_bringup', 'plot_polytopes', '--out', str(out)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'identical sets (1e-6 relative): yes' in result.stdout
    assert out.read_bytes()[:8] == PNG_MAGIC
    bad = subprocess.run(['ros2', 'run', 'capacity_bringup', 'plot_polytopes', '--q', '1', '2'],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr

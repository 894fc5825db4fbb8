"""capacity_map: the map against the slow reference, its NetCDF file, map-drawn paths,
the placement volume against a direct count, Dask with 1 and 2 workers, bad input."""
import json
import subprocess

import numpy as np
import pytest

from capacity_testing import REPO

from capacity_maps import cli, engine, map_io
from capacity_maps import grid as map_grid
from capacity_maps.map_cell import cell_from_config, map_line_reference
from capacity_maps.map_paths import MapRegion, draw_paths, write_paths
from capacity_maps.placement import placement_study, voxel_volume
from dual_arm_sim.config import load_config
from dual_arm_sim.scenario import load_scenario

STRATEGIES = ('constant', 'adaptive', 'optimal')
# Map vs reference: the same fixed point reached from another warm start (IK tolerance 1e-10).
Q_ATOL = 1e-5          # rad
F_ATOL = 1e-3          # N
M_ATOL = 1e-3          # kg


@pytest.fixture(scope='module')
def cell():
    return cell_from_config(load_config())


@pytest.fixture(scope='module')
def grid():
    # 4 x 5 x 2 x 2 = 80 poses; includes unreachable ones (far x at the sides)
    return map_grid.MapGrid(x=[0.3, 0.4, 0.5, 0.6], y=[-0.2, -0.1, 0.0, 0.1, 0.2], z=[0.12, 0.3],
                      yaw=[-0.2, 0.2])


@pytest.fixture(scope='module')
def cmap(cell, grid):
    # small blocks: several tasks per (z, yaw) plane, each warm-started on its own
    return engine.compute_map(cell, grid, STRATEGIES, block_poses=8, progress=False)


def test_grid_walk_covers_every_pose_once_as_neighbours(grid):
    blocks = grid.blocks(8)
    idx = np.concatenate(blocks)
    flat = np.ravel_multi_index(tuple(idx.T), grid.shape)
    assert np.array_equal(np.sort(flat), np.arange(grid.size))
    steps = np.abs(np.diff(idx, axis=0)).sum(axis=1)
    assert np.all(steps == 1)          # every next pose of the walk is a grid neighbour
    assert all(len(b) == 8 for b in blocks)            # two lines of 4 per task
    assert len(grid.blocks(10_000)) == 1


def test_map_equals_reference_at_sampled_points(cell, grid, cmap):
    assert cmap['reachable'].any() and not cmap['reachable'].all()
    rng = np.random.default_rng(11)
    reach = np.argwhere(cmap['reachable'].values)
    unreach = np.argwhere(~cmap['reachable'].values)
    picks = np.concatenate((reach[rng.choice(len(reach), 7, replace=False)],
                            unreach[rng.choice(len(unreach), 2, replace=False)]))
    pos, yaw = grid.poses(picks)
    for k, (i, j, iz, w) in enumerate(picks):
        ref = map_line_reference(cell, pos[k:k + 1], yaw[k:k + 1], optimal=True)
        at = dict(x=i, y=j, z=iz, yaw=w)
        assert bool(cmap['reachable'][at]) == bool(ref.reachable[0]), at
        if not ref.reachable[0]:
            assert np.isnan(cmap['mass_adaptive'][at])
            continue
        np.testing.assert_allclose(cmap['q'][at].values, ref.q[0], atol=Q_ATOL)
        np.testing.assert_allclose(cmap['f_max'][at].values, ref.f_max[0], atol=F_ATOL)
        np.testing.assert_allclose(cmap['share_adaptive'][at].values, ref.share_adaptive[0],
                                   atol=1e-5)
        for s in STRATEGIES:
            assert float(cmap[f'mass_{s}'][at]) == pytest.approx(ref.mass[s][0], abs=M_ATOL), s
        for s in ('constant', 'adaptive'):
            assert float(cmap[f'mass_vertical_{s}'][at]) == pytest.approx(
                ref.mass_vertical[s][0], abs=M_ATOL), s


def test_netcdf_round_trip_with_units(cmap, tmp_path):
    path = map_io.write_map(cmap, str(tmp_path / 'map.nc'))
    back = map_io.load_map(path)
    assert set(back.data_vars) == set(cmap.data_vars)
    for name in cmap.data_vars:
        np.testing.assert_array_equal(back[name].values, cmap[name].values)   # NaN == NaN here
        assert back[name].attrs['units'] == cmap[name].attrs['units'], name
        assert back[name].attrs['long_name'], name
    assert back['reachable'].dtype == bool
    units = {'f_max': 'N', 'q': 'rad', 'ik_error': 'm', 'mass_optimal': 'kg',
             'mass_vertical_adaptive': 'kg', 'share_adaptive': '1'}
    assert {n: back[n].attrs['units'] for n in units} == units
    assert {c: back[c].attrs['units'] for c in map_grid.AXES} == {'x': 'm', 'y': 'm', 'z': 'm', 'yaw': 'rad'}
    for c in map_grid.AXES:
        np.testing.assert_array_equal(back[c].values, cmap[c].values)
    np.testing.assert_array_equal(back.attrs['base_position'], [0.0, 0.5, 0.0, 0.0, -0.5, 0.0])
    assert 'xarray' in back.attrs['versions']


def _listening_addresses():
    import psutil
    proc = psutil.Process()
    procs = [proc] + proc.children(recursive=True)
    out = set()
    for p in procs:
        try:
            connections = p.net_connections(kind='inet')
        except (psutil.NoSuchProcess, psutil.ZombieProcess):
            continue   # a child that ended since it was listed (e.g. the clean-copy build's) listens on nothing
        for c in connections:
            if c.status == psutil.CONN_LISTEN:
                out.add(c.laddr.ip)
    return out


def test_one_and_two_workers_give_identical_maps(cell, grid, cmap):
    maps = {}
    for workers in (1, 2):
        with engine.open_client(workers) as client:             # the command's default: threads
            assert len(client.scheduler_info()['workers']) == workers
            addrs = _listening_addresses()
            assert addrs and addrs <= {'127.0.0.1'}, addrs     # network rule: loopback only
            maps[workers] = engine.compute_map(cell, grid, STRATEGIES, client=client, block_poses=8,
                                           progress=False)
    for name in cmap.data_vars:
        np.testing.assert_array_equal(maps[1][name].values, maps[2][name].values, err_msg=name)
        np.testing.assert_array_equal(maps[2][name].values, cmap[name].values, err_msg=name)


def test_segment_check_catches_a_corner_the_waypoints_miss():
    import xarray as xr
    c = np.arange(5.0)
    mass = np.full((5, 5, 1, 1), 20.0)
    mass[2, 2] = 5.0                                   # one grid pose that cannot carry 12 kg
    ds = xr.Dataset({'mass_adaptive': (map_grid.AXES, mass),
                     'reachable': (map_grid.AXES, np.ones(mass.shape, bool))},
                    coords={'x': c, 'y': c, 'z': [0.2], 'yaw': [0.0]})
    region = MapRegion(ds, 'adaptive', 12.0, 1.0)
    a, b = np.array([0.9, 2.5, 0.2, 0.0]), np.array([1.2, 3.5, 0.2, 0.0])
    ts = np.linspace(0.0, 1.0, 100_001)
    dense = [region.contains(a + t * (b - a)) for t in ts[::10]]
    assert region.contains(a) and region.contains(b) and region.contains(0.5 * (a + b))
    assert not all(dense)                              # the segment clips the bad node's cells
    assert not region.segment_inside(a, b)
    assert region.segment_inside(np.array([0.2, 0.2, 0.2, 0.0]), np.array([3.8, 0.9, 0.2, 0.0]))
    assert not region.contains([0.5, 0.5, 0.25, 0.0])  # off the single z of the map


def _yaw_of(quat):
    return 2.0 * np.arctan2(quat[:, 3], quat[:, 0])    # level: a rotation about z only


def test_paths_stay_inside_the_region_and_load(cell, cmap, tmp_path):
    mass, margin = 12.0, 1.0
    region = MapRegion(cmap, 'adaptive', mass, margin)
    paths = draw_paths(region, 2, base_seed=3, n_poses=2, hold=0.5, move=2.0, first_hold=0.5)
    files = write_paths(paths, str(tmp_path))
    again = draw_paths(region, 2, base_seed=3, n_poses=2, hold=0.5, move=2.0, first_hold=0.5)
    assert all(np.array_equal(p.poses, q.poses) for p, q in zip(paths, again))   # seeded
    for path, f in zip(paths, files):
        sc = load_scenario(f)
        ts = np.arange(0.0, sc.duration + 1e-9, 0.05)
        tgt = sc.sample(ts)
        np.testing.assert_allclose(tgt[[0, -1], 0:3], path.poses[[0, -1], 0:3], atol=1e-9)
        ref = map_line_reference(cell, tgt[:, 0:3], _yaw_of(tgt[:, 3:7]))
        assert ref.reachable.all(), f
        assert np.min(ref.mass['adaptive']) >= mass, (f, np.min(ref.mass['adaptive']))


def test_paths_command_writes_scenarios_and_figure(cmap, capsys, tmp_path):
    mapfile = map_io.write_map(cmap, str(tmp_path / 'map.nc'))
    rc = cli.main(['--paths', '2', '--mass', '12', '--margin', '0.5', '--strategy', 'constant',
                  '--map', mapfile, '--seed', '4', '--out', str(tmp_path / 'out')])
    assert rc == 0, capsys.readouterr().err
    files = sorted((tmp_path / 'out' / 'paths').glob('*.yaml'))
    assert [f.name for f in files] == ['map_constant_12kg_004.yaml', 'map_constant_12kg_005.yaml']
    region = MapRegion(cmap, 'constant', 12.0, 0.5)
    for f in files:
        sc = load_scenario(str(f))
        poses = [np.r_[p.position, _yaw_of(p.quat[None])[0]] for p in sc.poses.values()]
        assert all(region.contains(p) for p in poses)
        assert all(region.segment_inside(a, b) for a, b in zip(poses, poses[1:]))
    assert (tmp_path / 'out' / 'paths' / 'paths.png').read_bytes()[:4] == b'\x89PNG'


def test_placement_volume_matches_a_direct_count(cell):
    from capacity_maps.map_collisions import collision_free, load_arm_geometry
    geom = load_arm_geometry()
    grid = map_grid.MapGrid(x=[0.35, 0.45, 0.55], y=[-0.1, 0.0, 0.1], z=[0.15, 0.3], yaw=[0.0])
    seps, yaws, mass = [0.8, 1.1], [0.0, 0.3], 13.0
    pl = placement_study(cell, grid, seps, yaws, ('constant', 'adaptive'), mass, progress=False)
    voxel = 0.1 * 0.1 * 0.15
    assert voxel_volume(grid) == pytest.approx(voxel)
    pos, yaw = grid.poses(np.argwhere(np.ones(grid.shape, bool)))
    nonzero = 0
    for i, d in enumerate(seps):
        for j, psi in enumerate(yaws):
            # left base at +y turned toward -y (toe in), right base at -y turned toward +y
            placed = cell.with_bases([[0.0, d / 2, 0.0], [0.0, -d / 2, 0.0]], [-psi, psi])
            counts = {s: 0 for s in ('constant', 'adaptive')}
            for k in range(len(yaw)):
                ref = map_line_reference(placed, pos[k:k + 1], yaw[k:k + 1])
                usable = collision_free(geom, placed, ref.q, ref.reachable)[0][0]
                for s in counts:
                    m = ref.mass[s][0]
                    if ref.reachable[0]:
                        assert abs(m - mass) > 1e-3     # no pose on the threshold
                    counts[s] += bool(usable and m >= mass)
            for s, n in counts.items():
                assert float(pl[f'volume_{s}'][i, j]) == pytest.approx(n * voxel, abs=1e-12)
                nonzero += n
    assert nonzero > 0
    assert float(pl['volume_adaptive'].sum()) > float(pl['volume_constant'].sum())


def test_reach_bound_is_a_bound_and_the_far_grid_check_keeps_reachable_grids(cell, cmap):
    import mujoco
    from capacity_maps.map_cell import model_spec
    from dual_arm_sim.model import build_model

    # TCP distance from the shoulder over random configurations (MuJoCo FK of the reference model)
    q = np.random.default_rng(5).uniform(cell.q_min, cell.q_max, size=(500, 7))
    built = build_model(model_spec(cell))
    data = mujoco.MjData(built.model)
    arm = built.arms[cell.arms[0]]
    far = 0.0
    for qk in q:
        data.qpos[arm.qpos_adr] = qk
        mujoco.mj_kinematics(built.model, data)
        shoulder = cell.base_pos[0] + cell.joint_pos[0]
        far = max(far, float(np.linalg.norm(data.xpos[arm.tcp_body] - shoulder)))
    assert 0.8 < far <= map_grid.reach_bound(cell)
    map_grid.check_reach(cell, map_grid.MapGrid.from_dataset(cmap))          # reachable grid: no error
    with pytest.raises(map_grid.MapError, match='reach'):
        map_grid.check_reach(cell, map_grid.MapGrid([1.3], [0.0], [0.2], [0.0]))


def _run_main(capsys, *argv):
    rc = cli.main(list(argv))
    err = capsys.readouterr().err
    return rc, err


@pytest.mark.parametrize('argv, needle', [
    (['--x', '0.8:0.3:0.05'], '--x'),                            # empty grid
    (['--x', '0.3:0.8:0'], 'step'),
    (['--x', '2.0:2.2:0.1', '--y', '0', '--z', '0', '--yaw', '0'], 'reach'),   # outside reach
    (['--x', '1.0', '--y', '0', '--z', '0.05', '--yaw', '0'], 'reach'),  # within the bound, no IK
    (['--mass', '0'], '--mass'),
    (['--mass', '-3'], '--mass'),
    (['--config', '/nonexistent/sim.yaml'], '/nonexistent/sim.yaml'),
    (['--map-config', '/nonexistent/map.yaml'], '/nonexistent/map.yaml'),
    (['--paths', '2', '--map', '/nonexistent/map.nc'], '/nonexistent/map.nc'),
    (['--strategy', 'bogus'], 'strategy'),
])
def test_bad_input_exits_2_with_one_line(capsys, tmp_path, argv, needle):
    rc, err = _run_main(capsys, '--serial', '--no-progress', '--out', str(tmp_path), *argv)
    assert rc == 2 and err.count('\n') == 1 and 'error' in err and needle in err, err
    assert not any(tmp_path.iterdir())                          # nothing written


@pytest.mark.parametrize('text, needle', [('grid: [1, 2', 'malformed YAML'),
                                          ('grid: {}\nbogus: 1\n', 'bogus'),
                                          ('mass: -1\n', 'mass')])
def test_malformed_map_config_exits_2(capsys, tmp_path, text, needle):
    bad = tmp_path / 'map.yaml'
    bad.write_text(text)
    rc, err = _run_main(capsys, '--serial', '--map-config', str(bad), '--out', str(tmp_path / 'o'))
    assert rc == 2 and err.count('\n') == 1 and str(bad) in err and needle in err, err


def test_malformed_sim_config_exits_2(capsys, tmp_path):
    bad = tmp_path / 'sim.yaml'
    bad.write_text('arms: [\n')
    rc, err = _run_main(capsys, '--serial', '--config', str(bad), '--out', str(tmp_path / 'o'))
    assert rc == 2 and err.count('\n') == 1 and str(bad) in err, err


def test_scheduler_address_runs_on_an_existing_cluster(cell, capsys, tmp_path):
    """--scheduler: the command's work goes to a cluster it did not start (here one of 2 threads)."""
    from distributed import LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, host='127.0.0.1',
                      protocol='tcp', dashboard_address=None,
                      scheduler_kwargs={'dashboard_address': '127.0.0.1:0'}) as cluster:
        rc = cli.main(['--scheduler', cluster.scheduler_address, '--x', '0.4,0.5', '--y', '0',
                      '--z', '0.2', '--yaw', '0', '--strategy', 'adaptive', '--no-plots',
                      '--no-progress', '--out', str(tmp_path)])
        assert rc == 0, capsys.readouterr().err
    ds = map_io.load_map(str(tmp_path / 'capacity_map.nc'))
    assert ds.attrs['dask_workers'] == 2 and ds.attrs['dask_scheduler'] == cluster.scheduler_address
    ref = map_line_reference(cell, [[0.4, 0.0, 0.2], [0.5, 0.0, 0.2]], [0.0, 0.0])
    np.testing.assert_allclose(ds['mass_adaptive'].values.ravel(), ref.mass['adaptive'], atol=M_ATOL)


def test_command_writes_map_and_figures(cell, tmp_path):
    """The installed command end to end, on a LocalCluster of 2 worker processes (the cell and
    the results cross process boundaries, as on a remote cluster)."""
    out = tmp_path / 'out'
    # the bad invocation (one line, exit 2) goes beside the real one: its start-up overlaps the map's
    bad = subprocess.Popen(['ros2', 'run', 'capacity_maps', 'capacity_map', '--mass', '0',
                            '--out', str(tmp_path / 'bad')], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True, cwd=REPO)
    try:
        res = subprocess.run(['ros2', 'run', 'capacity_maps', 'capacity_map', '--x', '0.35:0.55:0.1',
                              '--y', '-0.1:0.1:0.1', '--z', '0.15,0.3', '--yaw', '-0.1',
                              '--workers', '2', '--processes',
                              '--strategy', 'adaptive', '--strategy', 'constant', '--mass', '12',
                              '--out', str(out), '--no-progress'],
                             capture_output=True, text=True, timeout=180, cwd=REPO)
        bad_stderr = bad.communicate(timeout=60)[1]
    finally:
        if bad.poll() is None:
            bad.kill()
            bad.wait()
    assert res.returncode == 0, res.stdout + res.stderr
    ds = map_io.load_map(str(out / 'capacity_map.nc'))
    assert ds.attrs['dask_workers'] == 2 and ds.attrs['strategies'] == 'constant adaptive'
    here = engine.compute_map(cell, map_grid.MapGrid.from_dataset(ds), ('constant', 'adaptive'), progress=False)
    for name in here.data_vars:
        np.testing.assert_array_equal(ds[name].values, here[name].values, err_msg=name)
    pngs = sorted(p.name for p in out.glob('*.png'))
    assert pngs == ['isosurface.png', 'slice_z0.150_yaw-0.10.png', 'slice_z0.300_yaw-0.10.png']
    assert all((out / p).read_bytes()[:4] == b'\x89PNG' for p in pngs)
    assert bad.returncode == 2 and bad_stderr.count('\n') == 1 and 'Traceback' not in bad_stderr


@pytest.mark.slow
def test_a_map_drawn_path_is_carried_in_the_real_experiment(cmap, tmp_path):
    """The real chain (sim + capacity nodes + load sharing, honest physics) carries 12 kg along a
    path drawn inside the adaptive region of the map (1 kg margin)."""
    region = MapRegion(cmap, 'adaptive', 12.0, 1.0)
    (path,) = draw_paths(region, 1, base_seed=7, n_poses=2, hold=0.5, move=2.0, first_hold=0.5)
    (scenario,) = write_paths([path], str(tmp_path / 'paths'))
    res = subprocess.run(['ros2', 'run', 'capacity_bringup', 'run_experiment', '--scenario', scenario,
                          '--strategy', 'adaptive', '--no-markers', '--no-figures', '--out', str(tmp_path / 'run')],
                         capture_output=True, text=True, timeout=300, cwd=REPO)
    assert res.returncode == 0, res.stdout + res.stderr
    summary = json.loads((tmp_path / 'run' / 'summary.json').read_text())['adaptive']
    peak = max(max(j.values()) for j in summary['peak_torque_ratio'].values())
    assert summary['success'] and not summary['reflex_events'], summary
    assert peak < 1.0 and not summary['object_dropped'], summary

"""capacity_maps.map_collisions: the arm-against-arm check of the capacity map against its oracles.

- pinocchio's own collision pipeline (its forward kinematics, geometry placements, the URDF's BVH
  meshes, ``computeCollisions`` / ``computeDistances`` over every pair between the two arms) on
  seeded random configuration pairs: same verdict, and no pair the bounding spheres exclude is
  closer than their gap (the broad phase never drops a contact);
- known cases: hands put on top of each other collide, the sim's layout at its scenario's poses
  (the settled configurations) is free;
- MuJoCo's contacts (``mj_forward`` of the sim's model, dual_arm_sim.model.build_model: the arms'
  collision geoms are the same meshes, collided as convex hulls, and boxes) between the two arms;
- the map and the placement study end to end with bases so close that some poses collide.
"""
import os

import coal
import mujoco
import numpy as np
import pinocchio as pin
import pytest

from capacity_maps import cli, engine, map_io
from capacity_maps import grid as map_grid
from capacity_maps import map_collisions as mc
from capacity_maps.map_cell import cell_from_config, map_line, model_spec
from capacity_maps.map_paths import MapRegion
from capacity_maps.placement import carried_volume, placement_study, voxel_volume
from dual_arm_sim.config import load_config
from dual_arm_sim.model import build_model
from dual_arm_sim.scenario import load_scenario

# Hull vs mesh: the meshes are convex to 0.03 % of their volume; a verdict may differ only when the
# shapes are this close (m).
NEAR = 1e-3
N_PAIRS = 200


@pytest.fixture(scope='module')
def geom():
    return mc.load_arm_geometry()


@pytest.fixture(scope='module')
def cell():
    return cell_from_config(load_config())


@pytest.fixture(scope='module')
def close_cell(cell):
    """Bases 0.35 m apart facing each other: random configurations collide about a third of the time."""
    return cell.with_bases([[0.0, 0.0, 0.0], [0.35, 0.0, 0.0]], [0.0, np.pi])


@pytest.fixture(scope='module')
def random_q(cell):
    return np.random.default_rng(2).uniform(cell.q_min, cell.q_max, size=(N_PAIRS, 2, 7))


def _yaw_se3(pos, yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    return pin.SE3(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.asarray(pos, float))


@pytest.fixture(scope='module')
def pin_oracle(geom, close_cell, random_q):
    """Per configuration pair: pinocchio's verdict and every pair distance (G, G) m, from a model
    of both arms (pinocchio.appendModel of the URDF's reduced model and collision model) with one
    collision pair per (geometry of arm 0, geometry of arm 1)."""
    share = os.path.normpath(os.path.join(os.path.dirname(geom.urdf_path), *['..'] * 4))
    full = pin.buildModelFromUrdf(geom.urdf_path)
    cmodel = pin.buildGeomFromUrdf(full, geom.urdf_path, pin.GeometryType.COLLISION,
                                   package_dirs=[share])
    lock = [j for j in range(1, full.njoints) if 'finger' in full.names[j]]
    arm, arm_geom = pin.buildReducedModel(full, cmodel, lock, pin.neutral(full))
    model, gmodel = pin.Model(), pin.GeometryModel()
    for i in range(2):
        m, g = arm.copy(), arm_geom.copy()          # names made unique per arm
        for k in range(m.nframes):
            f = m.frames[k]
            f.name = f'arm{i}_{f.name}'
            m.frames[k] = f
        for k in range(m.njoints):
            m.names[k] = f'arm{i}_{m.names[k]}'
        for k in range(g.ngeoms):
            o = g.geometryObjects[k]
            o.name = f'arm{i}_{o.name}'
            g.geometryObjects[k] = o
        model, gmodel = pin.appendModel(model, m, gmodel, g, 0,
                                        _yaw_se3(close_cell.base_pos[i], close_cell.base_yaw[i]))
    assert model.nq == 14 and gmodel.ngeoms == 34
    g = arm_geom.ngeoms
    assert g == geom.n_geoms == 17
    for a in range(g):
        for b in range(g, 2 * g):
            gmodel.addCollisionPair(pin.CollisionPair(a, b))
    pairs = [(p.first, p.second - g) for p in gmodel.collisionPairs]    # in pinocchio's order
    assert sorted(pairs) == [(a, b) for a in range(g) for b in range(g)]
    data, gdata = model.createData(), gmodel.createData()
    collide, dist = [], []
    for q in random_q:
        qq = q.reshape(-1)
        pin.computeCollisions(model, data, gmodel, gdata, qq, False)
        collide.append(any(r.isCollision() for r in gdata.collisionResults))
        pin.computeDistances(model, data, gmodel, gdata, qq)
        d = np.full((g, g), np.nan)
        for (a, b), r in zip(pairs, gdata.distanceResults):
            d[a, b] = r.min_distance
        dist.append(d)
    return np.array(collide), np.array(dist)


def _hull_distance(geom, base_pos, base_rot, q):
    """Signed distance (m, negative: penetration) between the arms per configuration pair, over
    every pair of the convex shapes the check collides (coal.ComputeDistance, no broad phase)."""
    frames = [mc.joint_frames(geom.joint_pos, geom.joint_rot, base_pos[i], base_rot[i], q[:, i])
              for i in range(2)]
    (Ra, pa), (Rb, pb) = (mc.geometry_placements(geom, *f) for f in frames)
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    out = np.full(len(q), np.inf)
    for g in range(geom.n_geoms):
        for h in range(geom.n_geoms):
            solver = coal.ComputeDistance(geom.shapes[g], geom.shapes[h])
            for n in range(len(q)):
                res.clear()
                solver(coal.Transform3s(Ra[n, g], pa[n, g]), coal.Transform3s(Rb[n, h], pb[n, h]),
                       req, res)
                out[n] = min(out[n], res.min_distance)
    return out


def test_geometry_is_the_urdf_collision_model(geom, cell):
    assert len(geom.names) == 17 and geom.names[0] == 'panda_link0_0'
    assert sum('finger' in n for n in geom.names) == 8
    np.testing.assert_array_equal(geom.parent[:9], np.arange(9).clip(max=7))
    np.testing.assert_allclose(geom.joint_pos, cell.joint_pos, atol=1e-15)
    np.testing.assert_allclose(geom.joint_rot, cell.joint_rot, atol=1e-15)


def test_enclosing_sphere_encloses():
    pts = np.random.default_rng(0).normal(size=(500, 3)) * [0.1, 0.03, 0.02]
    c, r = mc.enclosing_sphere(pts)
    assert np.all(np.linalg.norm(pts - c, axis=1) <= r)
    assert r < 1.1 * np.linalg.norm(pts - pts.mean(0), axis=1).max()     # and it is not loose


def test_same_verdict_as_pinocchio_and_spheres_never_drop_a_contact(geom, close_cell, random_q,
                                                                    pin_oracle):
    truth, dist = pin_oracle
    assert 0.2 < truth.mean() < 0.8, truth.mean()          # both verdicts well represented
    mine, exact = mc.arms_collide(geom, close_cell.base_pos, close_cell.base_rot, random_q)
    differ = np.flatnonzero(mine != truth)
    if differ.size:                 # hull vs mesh: only where the shapes graze
        d = _hull_distance(geom, close_cell.base_pos, close_cell.base_rot, random_q[differ])
        assert np.all(np.abs(d) < NEAR), (differ, d)
    assert differ.size <= 0.02 * N_PAIRS, differ
    # the broad phase: the sphere gap is a lower bound of every pair's distance, so no pair it
    # excludes (gap > 0) can touch
    frames = [mc.joint_frames(geom.joint_pos, geom.joint_rot, close_cell.base_pos[i],
                              close_cell.base_rot[i], random_q[:, i]) for i in range(2)]
    cand, gap = mc.broad_phase(geom, *(mc.sphere_centres(geom, *f) for f in frames))
    apart = dist > 0.0              # (BVH meshes in contact report a distance <= 0, no depth)
    assert np.all(dist[apart] >= gap[apart] - 1e-9), float((gap - dist)[apart].max())
    assert np.all(cand[~apart]) and np.all(dist[~cand] > 0.0)
    assert cand.mean() < 0.2 and exact < cand.sum()         # it does exclude most pairs
    again, all_pairs = mc.arms_collide(geom, close_cell.base_pos, close_cell.base_rot, random_q,
                                       broad=False)
    assert np.array_equal(again, mine) and all_pairs > exact


def test_margin_counts_near_misses(geom, close_cell, random_q, pin_oracle):
    _, dist = pin_oracle
    dmin = dist.min(axis=(1, 2))
    margin = 0.05
    mine, _ = mc.arms_collide(geom, close_cell.base_pos, close_cell.base_rot, random_q,
                              margin=margin)
    clear = np.abs(dmin - margin) > NEAR
    assert np.array_equal(mine[clear], (dmin < margin)[clear])
    assert (mine & (dmin > 0.0)).any()                      # some poses only within the margin


def _tcp(geom, cell, q):
    """TCP position in the base frame."""
    R, p = mc.joint_frames(geom.joint_pos, geom.joint_rot, np.zeros(3), np.eye(3), q[None])
    return p[0, 7] + R[0, 7] @ cell.tip_pos


def test_hands_on_top_of_each_other_collide_and_apart_do_not(geom, cell):
    q = cell.q_posture[0]
    tcp = _tcp(geom, cell, q)
    rz = np.diag([-1.0, -1.0, 1.0])                          # base yaw pi: the arms face each other
    base_b = tcp - rz @ tcp                                  # arm b's TCP on arm a's
    both = np.stack((q, q))[None]
    for shift, expect in ((0.0, True), (0.02, True), (0.35, False)):
        pos = np.array([np.zeros(3), base_b + [shift, 0.0, 0.0]])
        rot = np.array([np.eye(3), rz])
        hit, _ = mc.arms_collide(geom, pos, rot, both)
        assert bool(hit[0]) is expect, (shift, base_b)
    assert np.linalg.norm(base_b) > 0.5                      # only the hands meet, not the bases


def test_the_sim_layout_is_free_at_its_scenario_poses(geom, cell):
    cfg = load_config()
    sc = load_scenario(cfg.scenario_path)
    poses = np.array([np.r_[p.position, 2.0 * np.arctan2(p.quat[3], p.quat[0])]
                      for p in sc.poses.values()])
    res = map_line(cell, poses[:, :3], poses[:, 3])
    assert res.reachable.all()
    free, _ = mc.collision_free(geom, cell, res.q, res.reachable)
    assert free.all()
    # the same arms 0.3 m closer together at the first pose (the default object pose) touch
    moved = cell.with_bases(cell.base_pos + [[0.0, -0.35, 0.0], [0.0, 0.35, 0.0]], cell.base_yaw)
    hit, _ = mc.arms_collide(geom, moved.base_pos, moved.base_rot, res.q[:1])
    assert hit[0]


def _mujoco_arm_contacts(built, cell, q):
    """Per configuration pair, whether MuJoCo finds a contact (dist < 0) between a geom of one
    arm and a geom of the other (the box moved out of the way), and the deepest one (m)."""
    model = built.model
    data = mujoco.MjData(model)
    arm_of = np.full(model.ngeom, -1)
    for i, name in enumerate(cell.arms):
        prefix = built.arms[name].prefix
        for gid in range(model.ngeom):
            if model.body(model.geom_bodyid[gid]).name.startswith(prefix):
                arm_of[gid] = i
    assert (arm_of == 0).sum() == (arm_of == 1).sum() >= 17    # every arm has collision geoms
    out, depth = [], []
    for qk in q:
        data.qpos[:] = model.qpos0
        for i, name in enumerate(cell.arms):
            data.qpos[built.arms[name].qpos_adr] = qk[i]
        data.qpos[built.object_qpos_adr:built.object_qpos_adr + 3] = [5.0, 5.0, 5.0]
        mujoco.mj_forward(model, data)
        d = [c.dist for c in data.contact[:data.ncon]
             if {arm_of[c.geom1], arm_of[c.geom2]} == {0, 1} and c.dist < 0.0]
        out.append(bool(d))
        depth.append(min(d) if d else 0.0)
    return np.array(out), np.array(depth)


def test_same_verdict_as_mujoco_contacts(geom, close_cell, random_q, pin_oracle):
    """The sim's model has collision geoms for both arms (contacts between arms enabled):
    MuJoCo's contacts between them agree with the check away from grazing poses."""
    built = build_model(model_spec(close_cell))
    q = random_q[:120]
    seen, depth = _mujoco_arm_contacts(built, close_cell, q)
    mine, _ = mc.arms_collide(geom, close_cell.base_pos, close_cell.base_rot, q)
    assert 0.2 < seen.mean() < 0.8, seen.mean()
    differ = np.flatnonzero(mine != seen)
    if differ.size:                 # MuJoCo's and coal's convex solvers: only where shapes graze
        d = _hull_distance(geom, close_cell.base_pos, close_cell.base_rot, q[differ])
        assert np.all(np.abs(d) < NEAR), (differ, d, depth[differ])
    assert differ.size <= 0.02 * len(q), differ
    # and the depth MuJoCo reports is coal's (EPA) penetration, where both see a contact
    both = np.flatnonzero(mine & seen)[:20]
    d = _hull_distance(geom, close_cell.base_pos, close_cell.base_rot, q[both])
    np.testing.assert_allclose(depth[both], d, atol=2e-3)


def test_map_and_placement_exclude_colliding_poses(geom, cell):
    grid = map_grid.MapGrid(x=[0.2, 0.3, 0.4, 0.5], y=[-0.2, 0.0, 0.2], z=[0.15, 0.3],
                      yaw=[-0.4, 0.0, 0.4])
    sep = 0.25                      # bases 0.25 m apart: the arms touch at part of the grid
    close = cell.with_bases([[0.0, sep / 2, 0.0], [0.0, -sep / 2, 0.0]], [0.0, 0.0])
    ds = engine.compute_map(close, grid, ('constant', 'adaptive'), progress=False, collisions=geom)
    bare = engine.compute_map(close, grid, ('constant', 'adaptive'), progress=False, collisions=False)
    assert 'collision_free' not in bare
    assert ds['collision_free'].dtype == bool and ds['collision_free'].attrs['units'] == '1'
    reach, free = ds['reachable'].values, ds['collision_free'].values
    assert np.array_equal(reach, bare['reachable'].values)
    for name in bare.data_vars:                              # the physics is untouched
        np.testing.assert_array_equal(ds[name].values, bare[name].values, err_msg=name)
    hit = reach & ~free
    assert hit.any() and free.any() and not (free & ~reach).any()
    # the check of every reachable pose by itself, against pinocchio's pipeline
    idx = np.argwhere(reach)
    q = ds['q'].values[reach]
    truth, _ = mc.arms_collide(geom, close.base_pos, close.base_rot, q, broad=False)
    np.testing.assert_array_equal(free[reach], ~truth)
    for s in ('constant', 'adaptive'):
        region = map_grid.carriable_region(ds, s, 12.0)
        loose = map_grid.carriable_region(bare, s, 12.0)
        assert not (region & hit).any()
        assert np.array_equal(region, loose & free)
        assert (loose & hit).any() or s == 'constant'      # some colliding pose would carry 12 kg
        nodes = MapRegion(ds, s, 12.0).nodes
        assert not nodes[tuple(idx[~free[reach]].T)].any()
    # the placement study at that one placement: the volume counts collision-free poses only
    pl = placement_study(cell, map_grid.MapGrid(grid.x, grid.y, grid.z, [0.0]), [sep], [0.0],
                         ('adaptive',), 12.0, progress=False, collisions=geom)
    ds0 = ds.sel(yaw=[0.0])
    m = np.nan_to_num(ds0['mass_adaptive'].values, nan=-1.0) >= 12.0
    voxel = voxel_volume(map_grid.MapGrid(grid.x, grid.y, grid.z, [0.0]))
    want = float((m & ds0['collision_free'].values).sum()) * voxel
    loose = float((m & ds0['reachable'].values).sum()) * voxel
    assert float(pl['volume_adaptive'][0, 0]) == pytest.approx(want, abs=1e-12)
    assert float(pl['volume_adaptive_ignoring_collisions'][0, 0]) == pytest.approx(loose, abs=1e-12)
    assert want < loose
    assert carried_volume(ds0, 'adaptive', 12.0, map_grid.MapGrid.from_dataset(ds0)) == \
        pytest.approx(want, abs=1e-12)


def test_no_collisions_flag_and_config(capsys, tmp_path):
    argv = ['--serial', '--no-progress', '--no-plots', '--x', '0.4,0.5', '--y', '0', '--z', '0.2',
            '--yaw', '0', '--strategy', 'adaptive']
    assert cli.main(argv + ['--out', str(tmp_path / 'a')]) == 0
    out = capsys.readouterr().out
    assert '2 of them collision-free' in out and 'reachable collision-free poses' in out
    assert cli.main(argv + ['--no-collisions', '--out', str(tmp_path / 'b')]) == 0
    assert 'collisions not checked' in capsys.readouterr().out
    assert 'collision_free' in map_io.load_map(str(tmp_path / 'a' / 'capacity_map.nc'))
    assert 'collision_free' not in map_io.load_map(str(tmp_path / 'b' / 'capacity_map.nc'))
    bad = tmp_path / 'map.yaml'
    with open(map_grid.load_map_config()['_path'], encoding='utf-8') as f:
        bad.write_text(f.read().replace('margin: 0.0 ', 'margin: -1 '))
    rc = cli.main(argv + ['--map-config', str(bad), '--out', str(tmp_path / 'c')])
    err = capsys.readouterr().err
    assert rc == 2 and 'collisions.margin' in err and err.count('\n') == 1, err

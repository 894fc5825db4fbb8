"""render_run: offscreen MuJoCo video of a recorded run (capacity_bringup.render).

The frames are checked against independent oracles: pinocchio's forward kinematics (the TCP of
each arm) projected into the image with a pinhole camera built from the free camera's documented
parameters (lookat, distance, azimuth, elevation, the model's fovy); the videos are read back with
imageio. Bags are written by the test (rosbag2 MCAP via capacity_bringup.bag.BagWriter).

Needs headless OpenGL (MUJOCO_GL=egl: Mesa's EGL + llvmpipe, Debian libegl1 libegl-mesa0
libgl1-mesa-dri, which .ci/run installs). Without it the rendering tests skip, except in CI
(CI=true), where they fail.
"""
import os
import subprocess
import time

import numpy as np
import pinocchio as pin
import pytest

from capacity_bringup import render
from dual_arm_sim.model import JOINT_NAMES, build_model

ARMS = ('left_arm', 'right_arm')
Q_KNOWN = {'left_arm': np.array([0.3, -0.4, 0.0, -2.0, 0.0, 1.8, 0.8]),
           'right_arm': np.array([-0.5, 0.3, 0.2, -1.6, 0.3, 2.1, 0.4])}
OBJECT_AWAY = (np.array([0.95, 0.0, 0.06]), np.array([1.0, 0.0, 0.0, 0.0]))   # off the arms


@pytest.fixture(scope='module')
def gl():
    ok, why = render.backend_available()
    if not ok:
        if os.environ.get('CI', '').lower() == 'true':
            pytest.fail(f'headless OpenGL unavailable in CI: {why}')
        pytest.skip(f'headless OpenGL unavailable: {why}')
    return why


# --- oracles ----------------------------------------------------------------------------------

def _tcp_world(robot, arm_spec, q):
    """World TCP position by pinocchio (base frame) and the arm's upright base pose."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    pin.updateFramePlacements(robot.model, data)
    p = data.oMf[robot.tip_frame_id].translation
    c, s = np.cos(arm_spec.base_yaw), np.sin(arm_spec.base_yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return rot @ p + np.asarray(arm_spec.base_position)


def _project(point, cam, fovy_deg, width, height):
    """Pixel (column, row from the top) of a world point for a MuJoCo free camera.

    Extrinsics: forward = (cos e cos a, cos e sin a, sin e), position = lookat - distance forward,
    up = (-sin e cos a, -sin e sin a, cos e), right = forward x up. Intrinsics: pinhole, vertical
    field of view fovy, square pixels, principal point at the centre.
    """
    a, e = np.radians(cam.azimuth), np.radians(cam.elevation)
    fwd = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    up = np.array([-np.sin(e) * np.cos(a), -np.sin(e) * np.sin(a), np.cos(e)])
    right = np.cross(fwd, up)
    pos = np.asarray(cam.lookat) - cam.distance * fwd
    d = np.asarray(point) - pos
    xc, yc, zc = d @ right, d @ up, d @ fwd
    assert zc > 0, 'point behind the camera'
    f = 0.5 * height / np.tan(np.radians(fovy_deg) / 2)
    return 0.5 * width + f * xc / zc, 0.5 * height - f * yc / zc


def _is_background(rgb, col, row, radius=0):
    patch = rgb[max(0, row - radius):row + radius + 1, max(0, col - radius):col + radius + 1]
    return bool(np.all(patch == np.array(render.BACKGROUND, dtype=np.uint8)))


# --- frames -----------------------------------------------------------------------------------

def test_frame_puts_the_arms_where_forward_kinematics_does(gl, config, robot):
    import mujoco

    built = build_model(config.model)
    width, height = 640, 480
    specs = {a.name: a for a in config.model.arms}
    configs = [Q_KNOWN, {'left_arm': np.array([0.2, 0.5, 0.0, -1.0, 0.0, 1.6, 0.8]),
                         'right_arm': np.array([0.6, -0.2, 0.0, -1.8, 0.0, 1.7, 0.8])}]
    hand = ('panda_hand', 'panda_leftfinger', 'panda_rightfinger')   # what is around the TCP
    with render.SceneRenderer(built, width, height) as r:
        fovy = r.model.vis.global_.fovy
        seen = []
        for q in configs:
            r.set_state(q, OBJECT_AWAY, None)
            rgb = r.render().copy()
            assert rgb.shape == (height, width, 3)
            tcps = r.tcp_positions()
            for arm in ARMS:
                world = _tcp_world(robot, specs[arm], q[arm])
                np.testing.assert_allclose(tcps[arm], world, atol=1e-9)   # the render model's FK
                col, row = _project(world, r.camera_spec, fovy, width, height)
                assert 10 < col < width - 10 and 10 < row < height - 10, (arm, col, row)
                c, rr = int(round(col)), int(round(row))
                assert not _is_background(rgb, c, rr, radius=1), (arm, c, rr)
                # what is drawn there is this arm's hand (MuJoCo's own ray pick at that pixel)
                selpnt, geom, flex, skin = np.zeros(3), np.zeros(1, np.int32), \
                    np.zeros(1, np.int32), np.zeros(1, np.int32)
                body = mujoco.mjv_select(r.model, r.data, r.opt, width / height, (col + 0.5) / width,
                                         1.0 - (row + 0.5) / height, r.scene, selpnt, geom, flex,
                                         skin)
                assert body >= 0 and r.model.body(body).name in \
                    [specs[arm].prefix + b for b in hand], (arm, body)
                assert np.linalg.norm(selpnt - world) < 0.05, (arm, selpnt, world)
                seen.append((c, rr))
            # far from any body (1.05 m above the floor, above both arms): only background,
            # and MuJoCo's ray pick through that pixel hits nothing
            far = (0.3, 0.0, 1.05)
            assert min(np.linalg.norm(r.data.xpos[1:] - far, axis=1)) > 0.25
            col, row = _project(far, r.camera_spec, fovy, width, height)
            assert 10 <= col < width - 10 and 10 <= row < height - 10, (col, row)
            assert _is_background(rgb, int(round(col)), int(round(row)), radius=3)
            body = mujoco.mjv_select(r.model, r.data, r.opt, width / height, (col + 0.5) / width,
                                     1.0 - (row + 0.5) / height, r.scene, np.zeros(3),
                                     np.zeros(1, np.int32), np.zeros(1, np.int32),
                                     np.zeros(1, np.int32))
            assert body == -1
        assert len({p for p in seen}) == 4   # the TCPs moved with the configuration


# --- bags and videos --------------------------------------------------------------------------

def _write_bag(path, duration=1.0, arms=ARMS, joint_states=True, reflex_at=0.5,
               capacities=(50.0, 200.0), rate=40.0):
    """A run: joint states (Q_KNOWN + slow motion), object and target poses, capacities,
    setpoints, load shares, /clock at ``rate`` Hz over [0, duration]; one reflex."""
    from builtin_interfaces.msg import Time
    from capacity_msgs.msg import ArmCapacity, LoadShare, ReflexEvent
    from geometry_msgs.msg import PoseStamped, WrenchStamped
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from capacity_bringup.bag import BagWriter, experiment_topics

    writer = BagWriter(path, experiment_topics(arms))
    n = int(round(duration * rate))
    for k in range(n + 1):
        t_ns = int(round(k * 1e9 / rate))
        stamp = Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)

        def put(topic, msg):
            writer.write(topic, t_ns, serialize_message(msg))

        put('/clock', Clock(clock=stamp))
        share = LoadShare(strategy='adaptive', arms=list(arms), demand=117.72)
        share.header.stamp = stamp
        share.capacities = list(capacities)
        share.shares = [c / sum(capacities) for c in capacities]
        share.setpoints = [s * 117.72 for s in share.shares]
        put('/load_share', share)
        for topic, x in (('/object/pose', OBJECT_AWAY[0][0]), ('/object/target_pose', 0.9)):
            pose = PoseStamped()
            pose.header.stamp = stamp
            pose.header.frame_id = 'world'
            pose.pose.position.x, pose.pose.position.z = float(x), 0.06
            pose.pose.orientation.w = 1.0
            put(topic, pose)
        for arm, cap, sp in zip(arms, capacities, share.setpoints):
            if joint_states:
                js = JointState(name=list(JOINT_NAMES),
                                position=list(Q_KNOWN[arm] + 0.05 * np.sin(k / rate)))
                js.header.stamp = stamp
                put(f'/{arm}/joint_states', js)
            msg = ArmCapacity(arm=arm, max_force=float(cap), limiting_joint='panda_joint2')
            msg.header.stamp = stamp
            put(f'/{arm}/capacity', msg)
            w = WrenchStamped()
            w.header.stamp = stamp
            w.wrench.force.z = float(sp)
            put(f'/{arm}/force_setpoint', w)
        if reflex_at is not None and abs(k / rate - reflex_at) < 0.5 / rate:
            ev = ReflexEvent(arm=arms[0], joint='panda_joint2', demanded=-93.5, limit=-87.0,
                             reason='torque_limit')
            ev.header.stamp = stamp
            put(f'/{arms[0]}/reflex', ev)
    writer.close()
    return path


def _read_video(path):
    import imageio.v2 as imageio

    reader = imageio.get_reader(str(path))
    try:
        meta = reader.get_meta_data()
        frames = [np.asarray(f) for f in reader]
    finally:
        reader.close()
    return meta, frames


def test_video_has_the_frames_duration_and_marks(gl, tmp_path, config):
    bag = _write_bag(tmp_path / 'run', duration=1.0, reflex_at=0.5)
    out = tmp_path / 'run.mp4'
    t0 = time.perf_counter()
    result = render.render_run(bag, out, fps=25, size=(320, 240))
    wall = time.perf_counter() - t0
    # frames at k / 25 s for k / 25 <= 1.0: 26 frames, 1.04 s of video
    assert result['frames'] == 26 and result['duration'] == pytest.approx(26 / 25)
    assert result['render_fps'] > 0 and result['size'] == [320, 240]
    meta, frames = _read_video(out)
    assert len(frames) == 26
    assert meta['fps'] == pytest.approx(25.0)
    assert meta['duration'] == pytest.approx(1.04, abs=0.01)
    assert frames[0].shape == (240, 320, 3)
    # the reflex at 0.5 s is marked on the first frame at or after it (k = 13: 0.52 s)
    assert result['reflex_frames'] == [13]
    red = np.array([255, 0, 0])
    assert np.abs(frames[13][1, 160].astype(int) - red).max() < 60
    assert np.abs(frames[12][1, 160].astype(int) - red).max() > 100
    # the scene shows the bag's state: frame 0 is the raw render of the first sample
    with render.SceneRenderer(build_model(config.model), 320, 240) as r:
        track = render.load_track(bag)
        r.set_state(*track.state(0.0))
        raw = r.render().astype(int)
    middle = slice(60, 150)                 # between the text (top) and the bars (bottom)
    assert np.mean(np.abs(frames[0][middle].astype(int) - raw[middle])) < 6.0
    print(f'render_run 320x240: {result["frames"]} frames in {wall:.2f} s '
          f'({result["render_fps"]:.1f} frames/s, GL {result["gl_fps"]:.1f} images/s)')


def test_comparison_is_side_by_side_on_one_time_base(gl, tmp_path):
    short = _write_bag(tmp_path / 'short', duration=0.4, reflex_at=None)
    long_ = _write_bag(tmp_path / 'long', duration=0.8, reflex_at=0.2, capacities=(120.0, 80.0))
    out = tmp_path / 'both.mp4'
    result = render.render_comparison({'short': short, 'long': long_}, out, fps=10,
                                      size=(160, 120))
    assert result['frames'] == 9 and result['size'] == [320, 120]   # 0.0 .. 0.8 s at 10 fps
    assert result['reflex_frames'] == {'short': [], 'long': [2]}
    meta, frames = _read_video(out)
    assert len(frames) == 9 and frames[0].shape == (120, 320, 3)
    assert meta['duration'] == pytest.approx(0.9, abs=0.01)
    # the short run holds its last state: its panel stops changing after 0.4 s
    left = [f[:, :160].astype(int) for f in frames]
    assert np.mean(np.abs(left[8] - left[5])) < 2.0


# --- bad input --------------------------------------------------------------------------------

def test_bad_input_exits_2_with_one_line(tmp_path):
    no_js = _write_bag(tmp_path / 'no_js', duration=0.2, joint_states=False)
    good = _write_bag(tmp_path / 'good', duration=0.2)
    not_a_bag = tmp_path / 'plain'
    not_a_bag.mkdir()
    cases = {
        'missing bag': ([str(tmp_path / 'missing'), str(tmp_path / 'a.mp4')], 'no such file'),
        'no joint states': ([str(no_js), str(tmp_path / 'b.mp4')], 'joint_states'),
        'not a bag': ([str(not_a_bag), str(tmp_path / 'c.mp4')], 'not a rosbag2 bag'),
        'no output dir': ([str(good), str(tmp_path / 'nope' / 'd.mp4')], 'does not exist'),
        'unwritable output': ([str(good), '/sys/render_test.mp4'], 'not writable'),
        'output is a dir': ([str(good), str(tmp_path / 'plain.mp4')], 'is a directory'),
        'bad fps': ([str(good), str(tmp_path / 'e.mp4'), '--fps', '0'], 'fps'),
    }
    (tmp_path / 'plain.mp4').mkdir()
    procs = {name: subprocess.Popen(['ros2', 'run', 'capacity_bringup', 'render_run', *args],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for name, (args, _) in cases.items()}
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=120)
        lines = err.strip().splitlines()
        assert proc.returncode == 2, (name, proc.returncode, err)
        assert len(lines) == 1 and 'Traceback' not in err, (name, err)
        assert cases[name][1] in lines[0] and lines[0].startswith('render_run: error:'), \
            (name, lines)
    assert not list(tmp_path.glob('*.mp4')) or [p.name for p in tmp_path.glob('*.mp4')] == \
        ['plain.mp4']

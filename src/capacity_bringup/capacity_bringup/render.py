"""render_run: a video of a recorded run, rendered offscreen (headless) with MuJoCo.

    ros2 run capacity_bringup render_run <bag> out.mp4 [--fps 25] [--width 640 --height 480]
                                     [--sim-config FILE] [--compare NAME=BAG ...]

The model is rebuilt from the simulation config (``config/sim.yaml`` by default, the one the run
used), and every frame's state comes from the bag alone: ``/<arm>/joint_states`` positions of every
arm and ``/object/pose``, linearly interpolated to the frame time (held before the first and after
the last sample; quaternions normalised), then ``mj_forward``. On top of the arms and the object it
draws the operator's target (``/object/target_pose``) as a translucent green box (an ``mjvScene``
user geom) and, with Pillow, an overlay: sim time, the strategy, lambda (``/load_share``
shares[0]) and, per arm, a bar of its capacity (``/<arm>/capacity`` max_force, green) against its
setpoint (``/<arm>/force_setpoint`` force.z, white mark; the bar turns red when the setpoint
exceeds the capacity); these are held (the last value at or before the frame time). From a reflex
(``/<arm>/reflex``) on, red text names it ('REFLEX left_arm panda_joint2'); the frame at which it
happened has a red border.

Time base: sim time from the message header stamps; frames at t0 + k / fps for every k with
t0 + k / fps <= t_end (t0, t_end: first and last joint state), so a run of T s has
floor(T fps) + 1 frames and the video lasts that many frames / fps. ``render_comparison`` puts
several runs side by side on one time base (the union of their spans; a shorter run holds its
last state).

Headless OpenGL: ``MUJOCO_GL=egl`` (default here) with Mesa's EGL and its software rasteriser
llvmpipe when there is no GPU (Debian: libegl1, libegl-mesa0, libgl1-mesa-dri; a GPU's EGL driver
is used when present); ``MUJOCO_GL=osmesa`` (Debian libosmesa6) works too. Encoding: imageio with
imageio-ffmpeg's bundled ffmpeg (libx264, yuv420p; .mp4, .mkv or .mov).

Bad input (missing bag, a bag without joint states, an unwritable output, a bad option) prints one
line on stderr and exits 2; no usable OpenGL prints one line and exits 1.
"""
from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from pathlib import Path
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

if 'mujoco' not in sys.modules:
    # This module makes its own headless context (mujoco.egl / mujoco.osmesa, see _gl_context), so
    # mujoco's import need not pick one: with MUJOCO_GL naming a backend whose system library is
    # missing, that import itself fails (AttributeError deep in PyOpenGL), not just rendering.
    _MUJOCO_GL = os.environ.get('MUJOCO_GL')
    os.environ['MUJOCO_GL'] = 'disable'
    try:
        import mujoco  # noqa: F401
    finally:
        if _MUJOCO_GL is None:
            del os.environ['MUJOCO_GL']
        else:
            os.environ['MUJOCO_GL'] = _MUJOCO_GL

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from dual_arm_sim.model import JOINT_NAMES, BuiltModel, build_model  # noqa: E402

__all__ = ['RenderError', 'BackendUnavailable', 'CameraSpec', 'RunTrack', 'SceneRenderer',
           'gl_backend', 'backend_available', 'load_track', 'frame_times', 'render_run',
           'render_comparison', 'main']

BACKENDS = ('egl', 'osmesa')
VIDEO_SUFFIXES = ('.mp4', '.mkv', '.mov')
BACKGROUND = (0, 0, 0)                       # mjr_render's clear colour (no skybox in the model)
TARGET_RGBA = (0.2, 0.95, 0.4, 0.25)         # operator's target: translucent green box
FLOOR_RGBA = (0.33, 0.35, 0.38, 1.0)
ARM_RGBA = {0: (0.78, 0.80, 0.86, 1.0), 1: (0.88, 0.84, 0.76, 1.0)}   # left bluish, right warm
OBJECT_TOPIC, TARGET_TOPIC, SHARE_TOPIC = '/object/pose', '/object/target_pose', '/load_share'


class RenderError(Exception):
    """Bad input: the message is the one line the command prints (exit 2)."""


class BackendUnavailable(RuntimeError):
    """No headless OpenGL context could be made (exit 1)."""


# --------------------------------------------------------------------------------------------
# OpenGL
# --------------------------------------------------------------------------------------------

def gl_backend() -> str:
    """The headless backend to use: ``$MUJOCO_GL`` when it is egl or osmesa, else egl."""
    value = os.environ.get('MUJOCO_GL', '').strip().lower()
    return value if value in BACKENDS else 'egl'


def _gl_context(width: int, height: int, backend: Optional[str] = None):
    backend = backend or gl_backend()
    try:
        if backend == 'osmesa':
            from mujoco.osmesa import GLContext
        else:
            from mujoco.egl import GLContext
        ctx = GLContext(width, height)
        ctx.make_current()
        return ctx
    except Exception as err:   # ImportError, OSError (no libEGL), EGL errors: all mean "not here"
        hint = ('libosmesa6' if backend == 'osmesa' else 'libegl1 libegl-mesa0 libgl1-mesa-dri')
        text = ' '.join(str(err).split()) or type(err).__name__
        raise BackendUnavailable(f'no headless OpenGL (MUJOCO_GL={backend}): {text} '
                                 f'(Debian packages: {hint})') from None


_BACKEND_STATUS: Dict[str, Tuple[bool, str]] = {}


def backend_available(backend: Optional[str] = None) -> Tuple[bool, str]:
    """(True, renderer string) when an offscreen context and a MuJoCo render work here, else
    (False, why). Cached per process."""
    backend = backend or gl_backend()
    if backend not in _BACKEND_STATUS:
        try:
            ctx = _gl_context(16, 16, backend)
            try:
                from OpenGL import GL
                name = GL.glGetString(GL.GL_RENDERER)
                _BACKEND_STATUS[backend] = (True, name.decode() if name else backend)
            finally:
                ctx.free()
        except BackendUnavailable as err:
            _BACKEND_STATUS[backend] = (False, str(err))
        except Exception as err:  # noqa: BLE001 - a broken driver is "unavailable" too
            _BACKEND_STATUS[backend] = (False, f'{type(err).__name__}: {err}')
    return _BACKEND_STATUS[backend]


# --------------------------------------------------------------------------------------------
# Scene
# --------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class CameraSpec:
    """A free MuJoCo camera (``mjvCamera``): it looks at ``lookat`` from ``distance`` m, along
    forward = (cos e cos a, cos e sin a, sin e) for azimuth a, elevation e (degrees); vertical
    field of view: the model's ``vis.global_.fovy``."""

    lookat: Tuple[float, float, float] = (0.30, 0.0, 0.28)
    distance: float = 2.3
    azimuth: float = -25.0          # from behind the bases, left arm on the left
    elevation: float = -33.0


class SceneRenderer:
    """Offscreen renderer of the dual-arm model: set a state, get an RGB image (top row first).

    Parameters
    ----------
    built : BuiltModel
        The compiled model (its ``vis`` is adjusted: offscreen buffer size, headlight, colours).
    width, height : int
        Image size in pixels.
    camera : CameraSpec, optional
    floor : bool
        Draw a floor slab under the bases (a user geom; z <= 0).
    """

    def __init__(self, built: BuiltModel, width: int = 640, height: int = 480,
                 camera: Optional[CameraSpec] = None, floor: bool = True, backend=None):
        self.built, self.width, self.height = built, int(width), int(height)
        m = self.model = built.model
        m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), self.width)
        m.vis.global_.offheight = max(int(m.vis.global_.offheight), self.height)
        m.vis.headlight.ambient[:] = (0.35, 0.35, 0.35)
        m.vis.headlight.diffuse[:] = (0.65, 0.65, 0.65)
        m.vis.headlight.specular[:] = (0.15, 0.15, 0.15)
        for k, arm in enumerate(built.arms.values()):     # tell the arms apart
            bodies = _subtree(m, m.body(arm.prefix + 'panda_link0').id)
            for g in np.flatnonzero(np.isin(m.geom_bodyid, bodies)):
                m.geom_rgba[g] = ARM_RGBA[k % 2]
        self._object_geoms = np.flatnonzero(m.geom_bodyid == built.object_body)
        self._object_rgba = m.geom_rgba[self._object_geoms].copy()
        self.data = mujoco.MjData(m)
        self.camera_spec = camera or CameraSpec()
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.cam.lookat[:] = self.camera_spec.lookat
        self.cam.distance = self.camera_spec.distance
        self.cam.azimuth = self.camera_spec.azimuth
        self.cam.elevation = self.camera_spec.elevation
        self.opt = mujoco.MjvOption()
        self.floor = floor
        self.scene = mujoco.MjvScene(m, maxgeom=m.ngeom + 16)
        self._gl = _gl_context(self.width, self.height, backend)
        try:
            self.context = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_100)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.context)
        except Exception:
            self._gl.free()
            raise
        self.viewport = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.zeros((self.height, self.width, 3), dtype=np.uint8)
        self._target = None

    # -- state -----------------------------------------------------------------------------
    def set_state(self, q: Mapping[str, Sequence[float]], object_pose=None, target_pose=None):
        """Joint positions ``q`` (arm name -> 7 values, panda_joint1..7), object pose
        ``(position(3), quaternion wxyz(4))`` or None (object hidden), target pose or None."""
        m, d = self.model, self.data
        d.qpos[:] = m.qpos0
        for name, arm in self.built.arms.items():
            if name in q:
                d.qpos[arm.qpos_adr] = np.asarray(q[name], dtype=float)
        adr = self.built.object_qpos_adr
        if object_pose is None:
            m.geom_rgba[self._object_geoms, 3] = 0.0
            d.qpos[adr:adr + 3] = (0.0, 0.0, -10.0)
        else:
            m.geom_rgba[self._object_geoms] = self._object_rgba
            d.qpos[adr:adr + 3] = object_pose[0]
            d.qpos[adr + 3:adr + 7] = _unit(object_pose[1])
        mujoco.mj_forward(m, d)
        self._target = target_pose

    def tcp_positions(self) -> Dict[str, np.ndarray]:
        """World TCP position of every arm in the current state."""
        return {n: self.data.xpos[a.tcp_body].copy() for n, a in self.built.arms.items()}

    # -- drawing ---------------------------------------------------------------------------
    def update_scene(self):
        m, d, scn = self.model, self.data, self.scene
        mujoco.mjv_updateScene(m, d, self.opt, None, self.cam, mujoco.mjtCatBit.mjCAT_ALL, scn)
        if self.floor:
            self._add_geom(mujoco.mjtGeom.mjGEOM_BOX, (1.0, 1.3, 0.005), (0.30, 0.0, -0.0051),
                           np.eye(3), FLOOR_RGBA)
        if self._target is not None:
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, _unit(self._target[1]))
            # 3 % larger than the object, so the object on target shows through, no z-fighting
            self._add_geom(mujoco.mjtGeom.mjGEOM_BOX,
                           1.03 * np.asarray(self.built.spec.obj.size) / 2,
                           self._target[0], rot.reshape(3, 3), TARGET_RGBA)

    def _add_geom(self, kind, size, pos, mat, rgba):
        scn = self.scene
        if scn.ngeom >= scn.maxgeom:
            return
        mujoco.mjv_initGeom(scn.geoms[scn.ngeom], int(kind), np.asarray(size, dtype=float),
                            np.asarray(pos, dtype=float), np.asarray(mat, dtype=float).ravel(),
                            np.asarray(rgba, dtype=np.float32))
        scn.ngeom += 1

    def render(self) -> np.ndarray:
        """RGB image (height, width, 3) uint8 of the current state, top row first (a view)."""
        self._gl.make_current()
        self.update_scene()
        mujoco.mjr_render(self.viewport, self.scene, self.context)
        mujoco.mjr_readPixels(self._rgb, None, self.viewport, self.context)
        return self._rgb[::-1]

    def close(self):
        if getattr(self, '_gl', None) is not None:
            self._gl.make_current()
            self.context.free()
            self._gl.free()
            self._gl = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _subtree(m, root):
    ids = [root]
    for b in range(root + 1, m.nbody):
        if m.body_parentid[b] in ids:
            ids.append(b)
    return np.array(ids)


def _unit(q):
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q)
    return q / n if n > 0 else np.array([1.0, 0.0, 0.0, 0.0])


# --------------------------------------------------------------------------------------------
# The bag as signals of sim time
# --------------------------------------------------------------------------------------------

@dataclasses.dataclass
class Signal:
    """Samples ``values`` (k, d) at sorted times ``t`` (k,) in s."""

    t: np.ndarray
    values: np.ndarray

    def __len__(self):
        return len(self.t)

    def interp(self, t: float) -> np.ndarray:
        """Linear interpolation, held before the first and after the last sample."""
        i = int(np.searchsorted(self.t, t, side='right'))
        if i == 0:
            return self.values[0].copy()
        if i >= len(self.t):
            return self.values[-1].copy()
        t0, t1 = self.t[i - 1], self.t[i]
        w = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
        return (1.0 - w) * self.values[i - 1] + w * self.values[i]

    def hold(self, t: float):
        """The last sample at or before ``t`` (None before the first)."""
        i = int(np.searchsorted(self.t, t, side='right')) - 1
        return None if i < 0 else self.values[i]


def _signal(times, rows, width):
    t = np.asarray(times, dtype=float)
    v = np.asarray(rows, dtype=float).reshape(len(t), width)
    order = np.argsort(t, kind='stable')
    return Signal(t[order], v[order])


def _stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _pose_signal(msgs):
    rows = []
    for m in msgs:
        p, o = m.pose.position, m.pose.orientation
        rows.append([p.x, p.y, p.z, o.w, o.x, o.y, o.z])
    sig = _signal([_stamp(m) for m in msgs], rows, 7)
    quats = sig.values[:, 3:]
    for i in range(1, len(quats)):          # one hemisphere, so interpolating never flips
        if np.dot(quats[i], quats[i - 1]) < 0:
            quats[i] *= -1.0
    return sig


@dataclasses.dataclass
class RunTrack:
    """What the video of one run shows, as signals of sim time (s)."""

    bag: str
    arms: List[str]
    strategy: str
    joints: Dict[str, Signal]              # arm -> (k, 7) positions, panda_joint1..7
    object_pose: Optional[Signal]          # (k, 7) position, quaternion wxyz
    target_pose: Optional[Signal]
    capacity: Dict[str, Signal]            # arm -> (k, 1) max_force, N
    setpoint: Dict[str, Signal]            # arm -> (k, 1) force.z, N
    share: Optional[Signal]                # (k, 1) lambda of arms[0]
    reflexes: List[dict]                   # time, arm, joint, reason
    t_start: float
    t_end: float
    force_scale: float                     # N, full scale of the capacity bars

    def state(self, t: float):
        """(q per arm, object pose or None, target pose or None) at sim time ``t``."""
        q = {a: s.interp(t) for a, s in self.joints.items()}
        obj = tgt = None
        if self.object_pose is not None and len(self.object_pose):
            v = self.object_pose.interp(t)
            obj = (v[:3], _unit(v[3:]))
        if self.target_pose is not None and len(self.target_pose):
            v = self.target_pose.interp(t)
            tgt = (v[:3], _unit(v[3:]))
        return q, obj, tgt


def load_track(bag_path, arms: Optional[Sequence[str]] = None) -> RunTrack:
    """Read the topics a video needs from a bag (raises :class:`RenderError` naming the problem)."""
    path = Path(bag_path)
    if not path.exists():
        raise RenderError(f'bag {path}: no such file or directory')
    if not path.is_dir() or not (path / 'metadata.yaml').is_file():
        raise RenderError(f'bag {path}: not a rosbag2 bag directory (no metadata.yaml)')
    try:
        from rosbags.rosbag2 import Reader
        with Reader(path) as reader:
            topics = {c.topic for c in reader.connections}
    except Exception as err:  # noqa: BLE001 - any reader failure is a bad bag
        raise RenderError(f'bag {path}: unreadable ({" ".join(str(err).split())})') from None
    if arms is None:
        arms = sorted(t.split('/')[1] for t in topics
                      if t.count('/') == 2 and t.endswith('/joint_states'))
    if not arms:
        raise RenderError(f'bag {path}: no /<arm>/joint_states topic')
    wanted = [OBJECT_TOPIC, TARGET_TOPIC, SHARE_TOPIC]
    for arm in arms:
        wanted += [f'/{arm}/{n}' for n in ('joint_states', 'capacity', 'force_setpoint', 'reflex')]
    from .bag import read_bag
    try:
        data = read_bag(path, topics=set(wanted) & topics)
    except Exception as err:  # noqa: BLE001
        raise RenderError(f'bag {path}: unreadable ({" ".join(str(err).split())})') from None
    shares = [m for _, m in data.get(SHARE_TOPIC, [])]
    if shares and set(shares[0].arms) == set(arms):
        arms = list(shares[0].arms)          # lambda is shares[0]: the load-sharing node's order
    joints, capacity, setpoint, reflexes = {}, {}, {}, []
    for arm in arms:
        msgs = [m for _, m in data.get(f'/{arm}/joint_states', []) if len(m.position)]
        if not msgs:
            raise RenderError(f'bag {path}: no /{arm}/joint_states messages')
        rows = []
        for m in msgs:
            index = {n: i for i, n in enumerate(m.name)}
            missing = [n for n in JOINT_NAMES if n not in index]
            if missing:
                raise RenderError(f'bag {path}: /{arm}/joint_states lacks joint {missing[0]}')
            rows.append([m.position[index[n]] for n in JOINT_NAMES])
        joints[arm] = _signal([_stamp(m) for m in msgs], rows, 7)
        caps = [m for _, m in data.get(f'/{arm}/capacity', [])]
        capacity[arm] = _signal([_stamp(m) for m in caps], [m.max_force for m in caps], 1)
        sps = [m for _, m in data.get(f'/{arm}/force_setpoint', [])]
        setpoint[arm] = _signal([_stamp(m) for m in sps], [m.wrench.force.z for m in sps], 1)
        for _, m in data.get(f'/{arm}/reflex', []):
            reflexes.append({'time': _stamp(m), 'arm': m.arm or arm, 'joint': m.joint,
                             'reason': m.reason or 'torque_limit'})
    reflexes.sort(key=lambda r: (r['time'], r['reason'] == 'supervisor'))
    poses = [m for _, m in data.get(OBJECT_TOPIC, [])]
    targets = [m for _, m in data.get(TARGET_TOPIC, [])]
    share = _signal([_stamp(m) for m in shares],
                    [m.shares[0] if len(m.shares) else math.nan for m in shares], 1) \
        if shares else None
    t_start = min(float(s.t[0]) for s in joints.values())
    t_end = max(float(s.t[-1]) for s in joints.values())
    peak = max([float(np.nanmax(np.abs(s.values))) for s in list(capacity.values()) +
                list(setpoint.values()) if len(s) and np.isfinite(s.values).any()] + [1.0])
    return RunTrack(bag=str(path), arms=list(arms),
                    strategy=shares[0].strategy if shares else '',
                    joints=joints, object_pose=_pose_signal(poses) if poses else None,
                    target_pose=_pose_signal(targets) if targets else None,
                    capacity=capacity, setpoint=setpoint, share=share, reflexes=reflexes,
                    t_start=t_start, t_end=t_end,
                    force_scale=50.0 * math.ceil(peak * 1.1 / 50.0))


def frame_times(t_start: float, t_end: float, fps: float) -> np.ndarray:
    """t_start + k / fps for every k with that time <= t_end (at least one frame)."""
    n = int(math.floor((t_end - t_start) * fps + 1e-6)) + 1
    return t_start + np.arange(max(n, 1)) / fps


# --------------------------------------------------------------------------------------------
# Overlay (Pillow)
# --------------------------------------------------------------------------------------------

class Overlay:
    """Draws the text and bars of one run onto a frame (Pillow, DejaVu Sans from matplotlib)."""

    def __init__(self, width: int, height: int):
        from PIL import ImageFont
        self.width, self.height = width, height
        self.size = max(10, int(round(height / 30)))
        self.font = self.bold = None
        self.lam = 'λ'
        try:
            import matplotlib
            fonts = os.path.join(matplotlib.get_data_path(), 'fonts', 'ttf')
            self.font = ImageFont.truetype(os.path.join(fonts, 'DejaVuSans.ttf'), self.size)
            self.bold = ImageFont.truetype(os.path.join(fonts, 'DejaVuSans-Bold.ttf'), self.size)
        except Exception:  # noqa: BLE001 - any font will do
            self.font = self.bold = ImageFont.load_default()
            self.lam = 'lambda'

    def draw(self, frame: np.ndarray, track: RunTrack, t: float, title: str = '',
             reflex_frame: bool = False) -> np.ndarray:
        from PIL import Image, ImageDraw
        img = Image.fromarray(frame)
        d = ImageDraw.Draw(img, 'RGBA')
        s, pad = self.size, max(4, self.size // 3)
        lines = [f't = {t:6.2f} s' + (f'   {title}' if title else '')]
        lam = track.share.hold(t) if track.share is not None else None
        strategy = track.strategy or '?'
        lines.append(f'{strategy}   {self.lam} = {lam[0]:.2f}' if lam is not None
                     else f'{strategy}   {self.lam} = –')
        y = pad
        for text in lines:
            d.rectangle((pad - 2, y - 1, pad + d.textlength(text, font=self.font) + 2, y + s + 2),
                        fill=(0, 0, 0, 140))
            d.text((pad, y), text, font=self.font, fill=(255, 255, 255))
            y += s + 4
        for ev in track.reflexes:
            if ev['time'] <= t + 1e-9:
                what = ev['joint'] if ev['reason'] == 'torque_limit' else \
                    ' '.join(x for x in (ev['joint'], ev['reason']) if x)
                text = f'REFLEX {ev["arm"]} {what}'.strip()
                d.rectangle((pad - 2, y - 1, pad + d.textlength(text, font=self.bold) + 2,
                             y + s + 2), fill=(0, 0, 0, 160))
                d.text((pad, y), text, font=self.bold, fill=(255, 40, 40))
                y += s + 4
        # capacity bars, bottom left: one row per arm
        bar_w = int(self.width * 0.42)
        x0 = pad + int(d.textlength('right_arm ', font=self.font)) + 4
        scale = track.force_scale
        for k, arm in enumerate(reversed(track.arms)):
            yb = self.height - pad - (k + 1) * (s + 8)
            cap = track.capacity[arm].hold(t) if arm in track.capacity else None
            sp = track.setpoint[arm].hold(t) if arm in track.setpoint else None
            cap = None if cap is None else float(cap[0])
            sp = None if sp is None else float(sp[0])
            d.rectangle((pad - 2, yb - 2, x0 + bar_w + 4 + d.textlength(' 000 / 000 N', font=self.font),
                         yb + s + 4), fill=(0, 0, 0, 140))
            d.text((pad, yb), arm, font=self.font, fill=(255, 255, 255))
            d.rectangle((x0, yb + 1, x0 + bar_w, yb + s + 1), outline=(200, 200, 200), width=1)
            over = cap is not None and sp is not None and sp > cap
            if cap is not None and math.isfinite(cap):
                w = int(np.clip(cap / scale, 0.0, 1.0) * (bar_w - 2))
                d.rectangle((x0 + 1, yb + 2, x0 + 1 + w, yb + s),
                            fill=(220, 50, 50) if over else (60, 190, 90))
            if sp is not None and math.isfinite(sp):
                xs = x0 + 1 + int(np.clip(sp / scale, 0.0, 1.0) * (bar_w - 2))
                d.rectangle((xs - 1, yb - 1, xs + 1, yb + s + 3), fill=(255, 255, 255))
            label = f' {_num(sp)} / {_num(cap)} N'
            d.text((x0 + bar_w + 4, yb), label, font=self.font,
                   fill=(255, 90, 90) if over else (255, 255, 255))
        legend = f'setpoint / capacity (bar: 0–{scale:.0f} N)'
        d.text((x0, self.height - pad - (len(track.arms) + 1) * (s + 8) + 4), legend,
               font=self.font, fill=(220, 220, 220))
        if reflex_frame:
            b = max(3, self.height // 80)
            d.rectangle((0, 0, self.width - 1, self.height - 1), outline=(255, 0, 0), width=b)
        return np.asarray(img)


def _num(x):
    return '–' if x is None or not math.isfinite(x) else f'{x:.0f}'


# --------------------------------------------------------------------------------------------
# Videos
# --------------------------------------------------------------------------------------------

def _check_output(out_path) -> Path:
    out = Path(out_path)
    if out.suffix.lower() not in VIDEO_SUFFIXES:
        raise RenderError(f'output {out}: unsupported extension {out.suffix or "(none)"!r} '
                          f'(use {", ".join(VIDEO_SUFFIXES)})')
    if out.is_dir():
        raise RenderError(f'output {out}: is a directory')
    parent = out.parent if str(out.parent) else Path('.')
    if not parent.is_dir():
        raise RenderError(f'output {out}: directory {parent} does not exist')
    existed = out.exists()
    try:                                   # a real probe (os.access says yes to root everywhere)
        with open(out, 'ab'):
            pass
        if not existed:
            out.unlink()
    except OSError as err:
        raise RenderError(f'output {out}: not writable ({err.strerror or err})') from None
    return out


def _check_size(fps, size):
    try:
        fps = float(fps)
        width, height = (int(v) for v in size)
    except (TypeError, ValueError):
        raise RenderError(f'bad fps {fps!r} or size {size!r}') from None
    if not (0 < fps <= 240) or not math.isfinite(fps):
        raise RenderError(f'fps must be in (0, 240], got {fps}')
    if not (16 <= width <= 4096 and 16 <= height <= 4096) or width % 2 or height % 2:
        raise RenderError(f'size must be even numbers of pixels in [16, 4096], got {width}x{height}')
    return fps, width, height


def _built_model(sim_config) -> BuiltModel:
    from dual_arm_sim.config import load_config
    try:
        cfg = load_config(str(sim_config) if sim_config else None)
    except (OSError, ValueError) as err:
        raise RenderError(f'sim config {sim_config or "(default)"}: '
                          f'{" ".join(str(err).split())}') from None
    return build_model(cfg.model)


def _open_writer(out: Path, fps: float):
    import imageio.v2 as imageio
    try:
        return imageio.get_writer(str(out), format='FFMPEG', mode='I', fps=fps, codec='libx264',
                                  pixelformat='yuv420p', quality=8, macro_block_size=2,
                                  ffmpeg_log_level='error')
    except Exception as err:  # noqa: BLE001
        raise RenderError(f'output {out}: cannot write ({" ".join(str(err).split())})') from None


def _render_video(tracks: Mapping[str, RunTrack], out_path, fps, size, sim_config, camera,
                  titles: bool) -> dict:
    fps, width, height = _check_size(fps, size)
    out = _check_output(out_path)
    built = _built_model(sim_config)
    for name, track in tracks.items():
        unknown = [a for a in track.arms if a not in built.arms]
        if unknown:
            raise RenderError(f'bag {track.bag}: arm {unknown[0]} is not in the sim config '
                              f'(arms: {", ".join(built.arms)})')
    scale = max(tr.force_scale for tr in tracks.values())   # one bar scale for all panels
    for tr in tracks.values():
        tr.force_scale = scale
    t_start = min(tr.t_start for tr in tracks.values())
    t_end = max(tr.t_end for tr in tracks.values())
    times = frame_times(t_start, t_end, fps)
    overlay = Overlay(width, height)
    t_wall = time.perf_counter()
    # a reflex is marked on the first frame at or after it (at the first frame if it came before)
    reflex_frames = {name: sorted({min(int(np.searchsorted(times, ev['time'] - 1e-9)),
                                       len(times) - 1) for ev in tr.reflexes})
                     for name, tr in tracks.items()}
    render_s = 0.0
    writer = _open_writer(out, fps)
    done = False
    try:
        renderer = SceneRenderer(built, width, height, camera)
        try:
            for k, t in enumerate(times):
                panels = []
                for name, track in tracks.items():
                    t0 = time.perf_counter()
                    renderer.set_state(*track.state(t))
                    rgb = renderer.render()
                    render_s += time.perf_counter() - t0
                    title = name if titles and name != track.strategy else ''
                    panels.append(overlay.draw(rgb, track, t, title=title,
                                               reflex_frame=k in reflex_frames[name]))
                frame = panels[0] if len(panels) == 1 else np.concatenate(panels, 1)
                try:
                    writer.append_data(frame)
                except Exception as err:  # noqa: BLE001 - disk full, ffmpeg died
                    raise RenderError(f'output {out}: cannot write '
                                      f'({" ".join(str(err).split())})') from None
        finally:
            renderer.close()
        try:
            writer.close()
        except Exception as err:  # noqa: BLE001
            raise RenderError(f'output {out}: cannot write ({" ".join(str(err).split())})') \
                from None
        done = True
    finally:
        if not done:                       # no half-written video left behind
            try:
                writer.close()
            except Exception:  # noqa: BLE001
                pass
            try:
                out.unlink()
            except OSError:
                pass
    wall = time.perf_counter() - t_wall
    n = len(times)
    panels = len(tracks)
    return {
        'path': str(out),
        'frames': n,
        'fps': fps,
        'duration': n / fps,                       # s of video
        'sim_start': float(t_start),
        'sim_end': float(t_end),
        'size': [width * panels, height],
        'wall_time': wall,
        'render_fps': n / wall if wall > 0 else float('inf'),        # frames written per s, all in
        'gl_fps': n * panels / render_s if render_s > 0 else float('inf'),   # images rendered per s
        'backend': gl_backend(),
        'reflex_frames': reflex_frames if panels > 1 else next(iter(reflex_frames.values())),
    }


def render_run(bag_path, out_path, fps: float = 25, size=(640, 480), sim_config=None,
               camera: Optional[CameraSpec] = None) -> dict:
    """Render one recorded run into a video.

    Parameters
    ----------
    bag_path : path of the rosbag2 bag (directory)
    out_path : the video (.mp4, .mkv or .mov); its directory must exist
    fps : frames per second of sim time (the video plays in real time)
    size : (width, height) in pixels, even numbers
    sim_config : the sim.yaml the run used (default ``config/sim.yaml``)
    camera : CameraSpec, optional

    Returns
    -------
    dict
        path, frames, fps, duration (s of video = frames / fps), sim_start / sim_end (s), size,
        wall_time (s), render_fps (frames written per wall s, reading the bag excluded), gl_fps
        (MuJoCo images per s), backend, reflex_frames (indices of the frames marking a reflex).

    Raises
    ------
    RenderError
        Bad input (bag, output, size, sim config); the message names it.
    BackendUnavailable
        No headless OpenGL here.
    """
    _check_size(fps, size)
    _check_output(out_path)
    return _render_video({'': load_track(bag_path)}, out_path, fps, size, sim_config, camera,
                         titles=False)


def render_comparison(bags: Mapping[str, object], out_path, fps: float = 25, size=(640, 480),
                      sim_config=None, camera: Optional[CameraSpec] = None) -> dict:
    """Side-by-side video of several runs (``{name: bag path}``, left to right), one time base.

    Each panel is ``size``; the video is ``len(bags) * width`` x ``height``. Same return value as
    :func:`render_run` (``reflex_frames`` per name).
    """
    if not bags:
        raise RenderError('render_comparison: no bags given')
    _check_size(fps, size)
    _check_output(out_path)
    tracks = {str(name): load_track(path) for name, path in bags.items()}
    return _render_video(tracks, out_path, fps, size, sim_config, camera, titles=True)


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------

def _parser():
    import argparse

    class Parser(argparse.ArgumentParser):
        def error(self, message):          # one line, exit 2
            raise RenderError(message)

    p = Parser(prog='render_run', description='Render a recorded dual-arm run (rosbag2 bag) into '
               'a video, offscreen with MuJoCo (MUJOCO_GL=egl or osmesa).')
    p.add_argument('bag', help='the bag of the run (directory)')
    p.add_argument('out', help='the video to write (.mp4, .mkv, .mov)')
    p.add_argument('--fps', type=float, default=25.0, help='frames per s of sim time (default 25)')
    p.add_argument('--width', type=int, default=640, help='pixels (default 640; per panel)')
    p.add_argument('--height', type=int, default=480, help='pixels (default 480)')
    p.add_argument('--sim-config', default=None, help='the sim.yaml of the run (default '
                   'config/sim.yaml)')
    p.add_argument('--compare', nargs='+', metavar='NAME=BAG', default=None,
                   help='more runs shown side by side after the first (named by its folder)')
    return p


def _strip_ros_args(argv):
    out, skip = [], False
    for a in argv:
        if a == '--ros-args':
            skip = True
        elif skip and a == '--':
            skip = False
        elif not skip:
            out.append(a)
    return out


def main(argv=None) -> int:
    argv = _strip_ros_args(sys.argv[1:] if argv is None else list(argv))
    try:
        args = _parser().parse_args(argv)
        size = (args.width, args.height)
        if args.compare:
            bags = {Path(args.bag).name or args.bag: args.bag}
            for item in args.compare:
                name, sep, path = item.partition('=')
                if not sep or not name or not path:
                    raise RenderError(f'--compare {item!r}: expected NAME=BAG')
                bags[name] = path
            result = render_comparison(bags, args.out, fps=args.fps, size=size,
                                       sim_config=args.sim_config)
        else:
            result = render_run(args.bag, args.out, fps=args.fps, size=size,
                                sim_config=args.sim_config)
    except RenderError as err:
        print(f'render_run: error: {err}', file=sys.stderr)
        return 2
    except BackendUnavailable as err:
        print(f'render_run: error: {err}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    print(f'{result["path"]}: {result["frames"]} frames, {result["duration"]:.2f} s at '
          f'{result["fps"]:g} fps, {result["size"][0]}x{result["size"][1]}; rendered at '
          f'{result["render_fps"]:.1f} frames/s ({result["backend"]})')
    return 0


if __name__ == '__main__':
    sys.exit(main())

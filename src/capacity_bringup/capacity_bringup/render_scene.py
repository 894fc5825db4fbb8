"""The dual-arm model rendered offscreen: set a state, get an RGB image (:class:`SceneRenderer`).

The model is the compiled one of the simulation (:func:`dual_arm_sim.model.build_model`), its arms
tinted apart; on top of the arms and the object the scene draws a floor slab and the operator's
target as a translucent green box (``mjvScene`` user geoms). The camera is a free MuJoCo camera
(:class:`CameraSpec`); the OpenGL context is :mod:`capacity_bringup.render_gl`'s.
"""
from __future__ import annotations

import dataclasses
from typing import Dict, Mapping, Optional, Sequence, Tuple

from .render_gl import _gl_context  # first: mujoco imported without a GL backend

import mujoco
import numpy as np

from dual_arm_sim.model import BuiltModel

from .render_track import _unit

__all__ = ['BACKGROUND', 'TARGET_RGBA', 'FLOOR_RGBA', 'ARM_RGBA', 'CameraSpec', 'SceneRenderer']

BACKGROUND = (0, 0, 0)                       # mjr_render's clear colour (no skybox in the model)
TARGET_RGBA = (0.2, 0.95, 0.4, 0.25)         # operator's target: translucent green box
FLOOR_RGBA = (0.33, 0.35, 0.38, 1.0)
ARM_RGBA = {0: (0.78, 0.80, 0.86, 1.0), 1: (0.88, 0.84, 0.76, 1.0)}   # left bluish, right warm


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

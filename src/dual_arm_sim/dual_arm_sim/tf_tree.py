"""The simulated cell as a TF tree: every body's pose relative to its parent body, named as the URDF's links.

MuJoCo's bodies are the URDF's links with the arm's prefix (``left_panda_link0`` ... ``left_panda_hand_tcp``,
the fingers) and ``object`` (the carried box, at its centre of mass, the object description's frame), all below
``world``. :class:`TfTree` splits them once into the static edges (bodies welded to their parent: each arm's
base, ``world -> <prefix>panda_link0``; the TCP on the hand) and the moving ones, and gives their relative
transforms ``parent_T_child`` of a state (position m, quaternion w, x, y, z), what ``/tf_static`` and ``/tf``
carry. The transforms are those of the state's positions (``qpos``): a forward kinematics of its own, in a scratch
``MjData`` (after ``mj_step`` the state's ``xpos`` / ``xmat`` are those of the step's start, 1 ms behind).
"""

from __future__ import annotations

from typing import List, Tuple

import mujoco
import numpy as np

__all__ = ['TfTree']

Edge = Tuple[str, str, np.ndarray, np.ndarray]   # parent, child, position (3,), quaternion (w, x, y, z)


class TfTree:
    """Edges of the body tree of ``model``; its world body is named ``root``."""

    def __init__(self, model: mujoco.MjModel, root: str = 'world'):
        self.model = model
        self.names = [root if b == 0 else model.body(b).name for b in range(model.nbody)]
        moving = np.zeros(model.nbody, dtype=bool)
        for b in range(1, model.nbody):
            moving[b] = model.body_jntnum[b] > 0        # a joint between the body and its parent
        self.static_bodies = [b for b in range(1, model.nbody) if not moving[b]]
        self.moving_bodies = [b for b in range(1, model.nbody) if moving[b]]
        self._moving_index = np.array(self.moving_bodies, dtype=int)
        self._moving_parent = model.body_parentid[self._moving_index].astype(int)
        self._scratch = mujoco.MjData(model)

    def _kinematics(self, data: mujoco.MjData) -> mujoco.MjData:
        self._scratch.qpos[:] = data.qpos
        mujoco.mj_kinematics(self.model, self._scratch)
        return self._scratch

    def _edge(self, data: mujoco.MjData, b: int) -> Edge:
        parent = int(self.model.body_parentid[b])
        R_p = data.xmat[parent].reshape(3, 3)
        position = R_p.T @ (data.xpos[b] - data.xpos[parent])
        rel = R_p.T @ data.xmat[b].reshape(3, 3)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, rel.reshape(-1))
        return self.names[parent], self.names[b], position, quat

    def static_edges(self, data: mujoco.MjData) -> List[Edge]:
        """The edges that never move (at the positions of ``data``)."""
        kin = self._kinematics(data)
        return [self._edge(kin, b) for b in self.static_bodies]

    def moving_edges(self, data: mujoco.MjData) -> List[Edge]:
        """The edges across a joint (the arms' joints and fingers, the object's free joint) in ``data``."""
        kin = self._kinematics(data)
        return [self._edge(kin, b) for b in self.moving_bodies]

    def moving_transforms(self, data: mujoco.MjData, positions: np.ndarray, quats: np.ndarray) -> None:
        """The moving edges' transforms into ``positions`` (k, 3) and ``quats`` (k, 4, w x y z), in the order
        of :attr:`moving_bodies` (what :meth:`moving_edges` gives, without a tuple per edge: the sim publishes
        them at every boundary)."""
        kin = self._kinematics(data)
        b = self._moving_index
        p = self._moving_parent
        R_p = kin.xmat[p].reshape(-1, 3, 3)
        np.einsum('kji,kj->ki', R_p, kin.xpos[b] - kin.xpos[p], out=positions)
        rel = np.einsum('kji,kjl->kil', R_p, kin.xmat[b].reshape(-1, 3, 3))
        for k in range(len(b)):
            mujoco.mju_mat2Quat(quats[k], rel[k].reshape(-1))

    @property
    def moving_frames(self) -> List[Tuple[str, str]]:
        """(parent, child) of each moving edge, in :attr:`moving_bodies` order."""
        return [(self.names[int(self.model.body_parentid[b])], self.names[b]) for b in self.moving_bodies]

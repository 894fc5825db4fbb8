"""Plant ≠ model: the simulated arms differ from the URDF that the controllers and the nodes use.

A real Panda's links are not exactly the URDF's (its published inertial parameters are identified, not
measured, and a cable or a flange adds mass), and its joint torque sensors carry offsets of a few tenths of
a Nm. With ``plant_mismatch.enabled`` (``sim.yaml``; ``dual_panda_sim`` ``plant_mismatch:=enabled``;
``run_experiment --plant-mismatch``) the simulation draws, from ``seed``, per arm and per moving link:

- its mass scaled by ``1 + U(-link_mass, link_mass)`` (inertia scaled alike),
- its centre of mass, in the link frame, scaled per coordinate by ``1 + U(-link_com, link_com)``,

and per joint a constant torque sensor offset ``U(-torque_sensor_offset, torque_sensor_offset)`` Nm added to
what ``/<arm>/joint_states`` effort reports. Only the plant changes: whatever reads the URDF (the capacity and
load-sharing nodes; the pair controller, ``pair_controller``, whose own model of the arms is the URDF's) now models it
with the errors a real pair's model has. Defaults (±5 %, ±0.5 Nm) are assumptions: the order of a
URDF's link-mass errors and of a torque sensor's offset.
"""

from __future__ import annotations

import dataclasses
from typing import Dict

import mujoco
import numpy as np

__all__ = ['PlantMismatch', 'MismatchDraw', 'draw_mismatch', 'apply_mismatch']


@dataclasses.dataclass(frozen=True)
class PlantMismatch:
    """``sim.yaml`` ``plant_mismatch:`` (fractions, Nm)."""

    enabled: bool = False
    seed: int = 0
    link_mass: float = 0.05             # fraction: each link's mass within +-5 %
    link_com: float = 0.05              # fraction: each coordinate of each link's centre of mass within +-5 %
    torque_sensor_offset: float = 0.5   # Nm: each joint torque sensor's constant offset within +-0.5 Nm

    def validate(self) -> None:
        """``ValueError`` naming the first bad field."""
        if not isinstance(self.enabled, bool):
            raise ValueError(f'plant_mismatch.enabled must be true or false, got {self.enabled!r}')
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f'plant_mismatch.seed must be an integer >= 0, got {self.seed!r}')
        for name, hi in (('link_mass', 0.5), ('link_com', 0.5), ('torque_sensor_offset', 10.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v <= hi:
                raise ValueError(f'plant_mismatch.{name} must be within [0, {hi:g}], got {v!r}')


@dataclasses.dataclass(frozen=True)
class MismatchDraw:
    """What was drawn, per arm: link body ids, their mass scales and centre-of-mass scales, sensor offsets."""

    bodies: Dict[str, np.ndarray]         # (k,) MuJoCo body ids of the arm's links with mass
    mass_scale: Dict[str, np.ndarray]     # (k,)
    com_scale: Dict[str, np.ndarray]      # (k, 3)
    sensor_offset: Dict[str, np.ndarray]  # (7,) Nm


def _arm_bodies(model: mujoco.MjModel, root: int) -> np.ndarray:
    """Bodies of the subtree rooted at ``root`` (the arm's first moving link) that have mass."""
    ids = [b for b in range(model.nbody) if model.body_mass[b] > 0.0 and _descends(model, b, root)]
    return np.array(ids, dtype=int)


def _descends(model, body, root):
    while body > 0:
        if body == root:
            return True
        body = model.body_parentid[body]
    return False


def draw_mismatch(mismatch: PlantMismatch, model: mujoco.MjModel, arms) -> MismatchDraw:
    """The seeded draw for ``arms`` (name -> :class:`dual_arm_sim.model.ArmIndex`, in a fixed order)."""
    rng = np.random.default_rng(mismatch.seed)
    bodies, mass, com, offset = {}, {}, {}, {}
    for name in sorted(arms):
        ids = _arm_bodies(model, arms[name].root_body)
        bodies[name] = ids
        mass[name] = 1.0 + rng.uniform(-mismatch.link_mass, mismatch.link_mass, len(ids))
        com[name] = 1.0 + rng.uniform(-mismatch.link_com, mismatch.link_com, (len(ids), 3))
        offset[name] = rng.uniform(-mismatch.torque_sensor_offset, mismatch.torque_sensor_offset,
                                   len(arms[name].dof_adr))
    return MismatchDraw(bodies, mass, com, offset)


def apply_mismatch(model: mujoco.MjModel, data: mujoco.MjData, draw: MismatchDraw) -> None:
    """Change the compiled plant in place (masses, inertias, centres of mass; then MuJoCo's derived constants)."""
    for name, ids in draw.bodies.items():
        model.body_mass[ids] *= draw.mass_scale[name]
        model.body_inertia[ids] *= draw.mass_scale[name][:, None]
        model.body_ipos[ids] *= draw.com_scale[name]
    mujoco.mj_setConst(model, data)

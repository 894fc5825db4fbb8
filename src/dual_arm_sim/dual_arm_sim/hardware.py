"""What the simulated robots have that an ideal model lacks: friction, delay, rate limit, brakes.

``HardwareSpec`` is the ``hardware:`` section of ``config/sim.yaml``. Its defaults are a realistic
Franka Panda pair; :meth:`HardwareSpec.ideal` switches every item off (the comparison run:
frictionless joints, torques applied in the same step, brakes of unlimited torque, the controller
reading the object's true state, no position/velocity reflex, no supervisor).

Sources
- Torque-rate limit 1000 Nm/s, joint velocity limits 2.175 (joints 1-4) / 2.61 (5-7) rad/s:
  libfranka ``include/franka/rate_limiting.h`` (kMaxTorqueRate, kMaxJointVelocity).
- Coulomb friction per joint: the φ1 terms of the Panda friction model identified by Gaz, Cognetti,
  Oliva, Robuffo Giordano, De Luca, "Dynamic Identification of the Franka Emika Panda Robot With
  Retrieval of Feasible Parameters Using Penalty-Based Optimization", IEEE RA-L 2019 (rounded).
  The viscous term is an assumption of the same order as their sigmoid's slope at speed.
- Friction compensation: libfranka's torque commands are "without gravity and friction" — the
  Panda's joint torque loop compensates its friction itself. We model that loop with the same
  friction model scaled by ``friction_compensation`` (0.8: an internal model 20 % low, an
  assumption), smoothed at zero speed (``friction_compensation_speed``), so 20 % of the friction
  and all of the stiction stay uncompensated.
- Brakes: Franka publishes no holding torque. A cobot's brakes must hold the arm with its rated
  payload in any pose; we assume they hold at most the joint's rated torque (87 / 12 Nm) and slip
  beyond it — a generous assumption, and a finite one.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Tuple

from .model import N_JOINTS

__all__ = ['HardwareSpec', 'STATE_ESTIMATES', 'RATED_TORQUE', 'VELOCITY_LIMIT', 'TORQUE_RATE_LIMIT',
           'FRICTION_COULOMB']

STATE_ESTIMATES = ('forward_kinematics', 'ground_truth')

# The Panda's limits, joint order panda_joint1..7 (sources in the module doc). The torque limits the
# controllers and reflexes use are read from the URDF (model.ArmIndex.tau_max); RATED_TORQUE is the
# same figure for the brakes' default holding torque (a test checks that they agree).
RATED_TORQUE: Tuple[float, ...] = (87.0,) * 4 + (12.0,) * 3          # Nm
VELOCITY_LIMIT: Tuple[float, ...] = (2.175,) * 4 + (2.61,) * 3       # rad/s, libfranka kMaxJointVelocity
TORQUE_RATE_LIMIT: float = 1000.0                                      # Nm/s, libfranka kMaxTorqueRate
FRICTION_COULOMB: Tuple[float, ...] = (0.55, 0.87, 0.64, 1.28, 0.84, 0.30, 0.56)   # Nm, Gaz et al. 2019


@dataclasses.dataclass(frozen=True)
class HardwareSpec:
    """Per-arm hardware limits and imperfections (SI units, joint order panda_joint1..7)."""

    friction_coulomb: Tuple[float, ...] = FRICTION_COULOMB              # Nm
    friction_viscous: Tuple[float, ...] = (0.1,) * N_JOINTS              # Nm s/rad
    friction_compensation: float = 0.8    # fraction of that friction the robot's own torque loop
    friction_compensation_speed: float = 0.02   # rad/s: tanh smoothing of its Coulomb term
    actuation_delay: float = 0.001                       # s from command to motor torque
    torque_rate_limit: float = TORQUE_RATE_LIMIT         # Nm/s per joint (inf: none)
    brake_torque: Tuple[float, ...] = RATED_TORQUE       # Nm (inf: ideal)
    velocity_limit: Tuple[float, ...] = VELOCITY_LIMIT   # rad/s, reflex above (inf: none)
    position_limit_reflex: bool = True    # reaching a joint's position limit is a reflex
    supervisor: bool = True               # a reflex on one arm stops every arm of the pair
    state_estimate: str = 'forward_kinematics'   # or 'ground_truth' (the simulator's object state)

    @classmethod
    def ideal(cls) -> 'HardwareSpec':
        """Everything off: the idealised robot (no friction, delay, rate limit; ideal brakes; the true state)."""
        inf = math.inf
        none = (0.0,) * N_JOINTS
        return cls(friction_coulomb=none, friction_viscous=none, friction_compensation=0.0,
                   actuation_delay=0.0, torque_rate_limit=inf, brake_torque=(inf,) * N_JOINTS,
                   velocity_limit=(inf,) * N_JOINTS,
                   position_limit_reflex=False, supervisor=False, state_estimate='ground_truth')

    @property
    def ideal_brakes(self) -> bool:
        return all(math.isinf(v) for v in self.brake_torque)

    def validate(self, timestep: float) -> None:
        """Raise ``ValueError`` naming the field: negative friction, a delay that is not a multiple
        of ``timestep``, non-positive limits, an unknown state estimate."""
        for name in ('friction_coulomb', 'friction_viscous', 'brake_torque', 'velocity_limit'):
            values = getattr(self, name)
            if len(values) != N_JOINTS or any(not (v >= 0.0) for v in values):   # NaN fails too
                raise ValueError(f'hardware.{name} must be {N_JOINTS} values >= 0, got {list(values)}')
        for name in ('brake_torque', 'velocity_limit'):
            if any(v == 0.0 for v in getattr(self, name)):
                raise ValueError(f'hardware.{name} must be > 0 (inf: no limit)')
        steps = self.actuation_delay / timestep
        if not (self.actuation_delay >= 0.0 and abs(steps - round(steps)) < 1e-9):
            raise ValueError(f'hardware.actuation_delay must be a multiple of the {timestep} s time '
                             f'step, got {self.actuation_delay}')
        if not 0.0 <= self.friction_compensation <= 1.0:
            raise ValueError(f'hardware.friction_compensation must be in [0, 1], got {self.friction_compensation}')
        if not self.friction_compensation_speed > 0.0:
            raise ValueError('hardware.friction_compensation_speed must be > 0 rad/s, got '
                             f'{self.friction_compensation_speed}')
        if not self.torque_rate_limit > 0.0:
            raise ValueError(f'hardware.torque_rate_limit must be > 0 Nm/s, got {self.torque_rate_limit}')
        if self.state_estimate not in STATE_ESTIMATES:
            raise ValueError(f'hardware.state_estimate must be one of {STATE_ESTIMATES}, '
                             f'got {self.state_estimate!r}')

    def delay_steps(self, timestep: float) -> int:
        return int(round(self.actuation_delay / timestep))

"""The torque controller of a pair of torque-controlled arms carrying one object: robot-side user code.

Per 1 ms cycle it takes what the robots give (joint angles and velocities of every arm), the latest wrench
setpoints and posture targets, and returns the joint torques to command; its model of each arm comes from the
URDF (pinocchio, flattened once), its arithmetic runs in one compiled call. It imports neither ROS nor a
simulator: the simulation (``dual_arm_sim``) calls it as a libfranka control callback would. Contract:
``README.md`` of this package.
"""

from ._layout import F_POSITION, F_VELOCITY, N_FLAGS, N_JOINTS, NO_JOINT, OBJ_EST_SIZE
from .arm_model import ArmModel, flatten_chain, panda_model
from .gains import AUTO, ControllerGains, FollowGains, gains_from_dict, load_gains

#: imported on first use (PEP 562): the controller module loads the numba kernels (~0.5 s of CPU), which a
#: process that only reads gains (an orchestrator parsing the sim config) does not need
_CONTROLLER_NAMES = ('ArmSetup', 'PairController', 'follow_parameters')


def __getattr__(name):
    if name in _CONTROLLER_NAMES:
        from . import controller
        return getattr(controller, name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')

__all__ = ['AUTO', 'PairController', 'ArmSetup', 'ArmModel', 'ControllerGains', 'FollowGains', 'gains_from_dict',
           'load_gains', 'flatten_chain', 'panda_model', 'follow_parameters', 'warmup', 'F_POSITION', 'F_VELOCITY',
           'N_FLAGS', 'N_JOINTS', 'NO_JOINT', 'OBJ_EST_SIZE']


def warmup() -> float:
    """Compile (or load from the cache) every kernel signature a control loop uses; returns the seconds spent."""
    from .warmup import warmup as _warmup
    return _warmup()

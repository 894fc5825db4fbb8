"""Force polytopes and residual force capacity of serial arms (Skuric, Padois, Daney, ICRA 2021): pure Python, no ROS.

Conventions (used by every function of the package)
---------------------------------------------------
- **Limit order**: always ``(tau_min, tau_max)`` (also ``(dq_min, dq_max)``).
  Note that pycapacity's ``force_polytope`` takes max before min.
- **Bias**: ``J(q)^T f = tau - tau_bias``, i.e. the (residual) force polytope is

  .. math:: P_f = \\{ f : \\tau_{min} \\le J^T f + \\tau_{bias} \\le \\tau_{max} \\}

  with ``tau_bias = g(q) [+ M(q) qdd + C(q, qd) qd] [+ J^T f_nominal]``
  (:func:`residual_bias`).  ``f`` is the force the hand applies **on** the
  environment / load: lifting a load of mass m needs ``f_z = +m g`` and
  ``tau = g(q) + J^T f``.
- **Units**: SI (N, N m, m, rad, s).  **Jacobians**: the linear (3 x n) part of
  the tip frame Jacobian in ``pinocchio.LOCAL_WORLD_ALIGNED`` (rows
  ``robot.task_axes``: x, z only for the planar 4R arm).
- **Singular J**: vertices of the section ``P_f ∩ range(J)`` plus a ``rank``
  and the unbounded ``null_space`` (see :mod:`capacity_core.polytope`).
- **Errors**: bad input raises :class:`ValueError` subclasses
  (:mod:`capacity_core.exceptions`) naming the argument.

Speed: the vertex searches are numba kernels (``cache=True``; cache location
overridable with ``NUMBA_CACHE_DIR``) imported lazily on first use or by
:func:`warmup`; ``import capacity_core`` and the m = 1 closed form
(:func:`max_force_along`, :func:`arm_capacity_along`) never import numba.
"""

from .capacity import ForceCapacity, arm_capacity_along, max_force_along, max_vertical_force
from .ellipsoid import Ellipsoid, force_ellipsoid, velocity_ellipsoid
from .exceptions import (
    CapacityError,
    DirectionError,
    InputShapeError,
    LimitsError,
    NonFiniteInputError,
    RobotModelError,
)
from .grasp_wrench import GraspWrenchSet, grasp_wrench_set
from .grasp import (
    FIXTURE,
    GRASP_TYPES,
    PARALLEL_GRIPPER,
    GraspSpec,
    grasp_spec_from_dict,
    MOMENT_ALLOCATIONS,
    Grasp,
    ObjectDescription,
    ObjectDescriptionError,
    balancing_moments,
    load_object_description,
    moment_balance_residual,
    object_description_from_dict,
    rpy_matrix,
)
from .load_estimate import CarriedLoadCheck, LoadEstimate, LoadSample, LoadWeighing, estimate_load, measured_hand_wrench
from .geometry import PolytopeFaces, extreme_points, minkowski_sum, polytope_faces
from .kinematics import (
    coriolis_matrix,
    gravity_torque,
    joint_positions_from_names,
    mass_matrix,
    residual_bias,
    task_jacobian,
)
from .polytope import (
    METHODS,
    PolytopeBatch,
    PolytopeResult,
    force_polytope,
    force_polytope_intersection,
    force_polytope_sum,
    force_polytope_vertices,
    force_polytope_vertices_batch,
    velocity_polytope_vertices,
    warmup,
)
from .robots import (
    ROBOT_NAMES,
    RobotModel,
    example_robot_data_dir,
    load_robot,
    load_robot_from_urdf,
    load_arm,
    arm_chain_joints,
    random_configuration,
)

from .wrench import (
    WRENCH_METHODS,
    WrenchDistribution,
    WrenchPolytope,
    WrenchScale,
    arm_wrench_polytope,
    distribute_wrench,
    max_wrench_scale,
    normalized_margins,
    residual_wrench_polytope,
)

__version__ = "0.1.0"

__all__ = [
    # polytopes
    "METHODS",
    "PolytopeResult",
    "PolytopeBatch",
    "force_polytope",
    "force_polytope_vertices",
    "force_polytope_vertices_batch",
    "force_polytope_intersection",
    "force_polytope_sum",
    "velocity_polytope_vertices",
    "warmup",
    # m = 1 capacity
    "ForceCapacity",
    "max_force_along",
    "max_vertical_force",
    "arm_capacity_along",
    # ellipsoids
    "Ellipsoid",
    "force_ellipsoid",
    "velocity_ellipsoid",
    # geometry
    "PolytopeFaces",
    "polytope_faces",
    "minkowski_sum",
    "extreme_points",
    # robots and kinematics
    "ROBOT_NAMES",
    "RobotModel",
    "load_robot",
    "load_robot_from_urdf",
    "load_arm",
    "arm_chain_joints",
    "example_robot_data_dir",
    "random_configuration",
    "task_jacobian",
    "gravity_torque",
    "mass_matrix",
    "coriolis_matrix",
    "residual_bias",
    "joint_positions_from_names",
    # grasped object, hand moments
    "Grasp",
    "ObjectDescription",
    "ObjectDescriptionError",
    "load_object_description",
    "object_description_from_dict",
    "rpy_matrix",
    "balancing_moments",
    "FIXTURE",
    "GRASP_TYPES",
    "PARALLEL_GRIPPER",
    "GraspSpec",
    "GraspWrenchSet",
    "grasp_spec_from_dict",
    "grasp_wrench_set",
    "moment_balance_residual",
    "MOMENT_ALLOCATIONS",
    # the load weighed by the arms' torque sensors
    "measured_hand_wrench",
    "LoadSample",
    "LoadEstimate",
    "estimate_load",
    "LoadWeighing",
    "CarriedLoadCheck",
    # errors
    "CapacityError",
    "InputShapeError",
    "NonFiniteInputError",
    "LimitsError",
    "DirectionError",
    "RobotModelError",
    # wrench polytopes and wrench-optimal load sharing
    "WRENCH_METHODS",
    "WrenchPolytope",
    "WrenchDistribution",
    "WrenchScale",
    "residual_wrench_polytope",
    "arm_wrench_polytope",
    "distribute_wrench",
    "max_wrench_scale",
    "normalized_margins",
]

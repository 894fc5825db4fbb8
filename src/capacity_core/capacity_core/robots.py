"""Robot models: Panda, UR5 (example-robot-data URDFs) and a 4R planar arm.

A :class:`RobotModel` bundles a pinocchio model (kinematics and inertias, no
geometry: capacity needs no meshes) with the tip frame and the joint limits
read from the URDF.  Data (``pinocchio.Data``) is scratch space and is kept
apart: one per arm and per thread, made with :meth:`RobotModel.create_data`.

Limits are in the package's order ``(tau_min, tau_max)``, with
``tau_min = -tau_max`` from the URDF ``effort`` attribute (N m or N).

Finding example-robot-data
--------------------------
example-robot-data 6 ships no Python module, only the files.  The ``robots``
directory is searched, in order, in

1. the ``EXAMPLE_ROBOT_DATA_DIR`` environment variable (the ``robots`` dir, or
   a prefix containing ``share/example-robot-data/robots``),
2. every prefix of ``AMENT_PREFIX_PATH`` and ``CMAKE_PREFIX_PATH``,
3. ``<entry>/cmeel.prefix`` for every ``sys.path`` entry and ``sys.prefix``
   (the pip/cmeel layout), and ``sys.prefix`` itself,
4. ``/opt/openrobots``.
"""

import contextlib
import math
import os
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from .exceptions import RobotModelError

__all__ = [
    "RobotModel",
    "ROBOT_NAMES",
    "load_robot",
    "load_robot_from_urdf",
    "load_arm",
    "arm_chain_joints",
    "build_planar_4r",
    "example_robot_data_dir",
    "random_configuration",
]

ROBOT_NAMES = ("panda", "ur5", "planar4r")

#: Robots users ask for that example-robot-data does not ship: name -> what to do instead.
MISSING_ROBOTS = {
    "fr3": "example-robot-data has no Franka Research 3 model: give its URDF instead "
           "(-p robot_description:=\"$(xacro fr3.urdf.xacro)\" as robot_state_publisher takes it, "
           "the /robot_description topic, or urdf_path)",
}

_ERD_REL = Path("share") / "example-robot-data" / "robots"

#: 4R planar arm (vertical x-z plane, joints about +y, gravity -z):
#: link lengths [m], link masses [kg] (uniform rods), torque limits [N m],
#: velocity limits [rad/s].
PLANAR_4R_LENGTHS = (1.0, 0.8, 0.6, 0.4)
PLANAR_4R_MASSES = (2.0, 1.5, 1.0, 0.5)
PLANAR_4R_TAU_MAX = (60.0, 40.0, 25.0, 10.0)
PLANAR_4R_DQ_MAX = (2.0, 2.0, 2.5, 3.0)


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A serial arm for capacity computations (immutable).

    Attributes
    ----------
    name : str
        Robot name (``"panda"``, ``"ur5"``, ``"planar4r"`` or user given).
    model : pinocchio.Model
        Kinematic/inertial model; locked joints already removed.
    tip_frame : str
        Name of the frame whose linear velocity defines the task space.
    tip_frame_id : int
        Its pinocchio frame index.
    joint_names : tuple of str
        Names of the n actuated joints, in q order.
    tau_min, tau_max : ndarray, shape (n,)
        Joint effort limits [N m] (read-only arrays), ``tau_min = -tau_max``.
    urdf_path : str or None
        URDF the model was built from (None for models built in code).
    dq_min, dq_max : ndarray, shape (n,)
        Joint velocity limits [rad/s] (URDF ``velocity``, symmetric).
    q_min, q_max : ndarray, shape (n,)
        Joint position limits [rad].
    locked_joints : tuple of str
        URDF joints locked (fixed at their reference position, mass kept).
    task_axes : tuple of int
        Rows of the linear (x, y, z) frame Jacobian forming the task space:
        ``(0, 1, 2)`` for spatial arms, ``(0, 2)`` (x, z) for the planar arm.
    tau_min_list, tau_max_list : tuple of float
        The limits as Python floats (derived; used by the fast m = 1 path).
    """

    name: str
    model: pin.Model = field(repr=False)
    tip_frame: str
    tip_frame_id: int
    joint_names: tuple
    tau_min: np.ndarray = field(repr=False)
    tau_max: np.ndarray = field(repr=False)
    urdf_path: str = None
    dq_min: np.ndarray = field(default=None, repr=False)
    dq_max: np.ndarray = field(default=None, repr=False)
    q_min: np.ndarray = field(default=None, repr=False)
    q_max: np.ndarray = field(default=None, repr=False)
    locked_joints: tuple = ()
    task_axes: tuple = (0, 1, 2)
    tau_min_list: tuple = field(init=False, repr=False)
    tau_max_list: tuple = field(init=False, repr=False)

    def __post_init__(self):
        # plain-float copies for the closed-form fast path (capacity.arm_capacity_along)
        object.__setattr__(self, "tau_min_list", tuple(self.tau_min.tolist()))
        object.__setattr__(self, "tau_max_list", tuple(self.tau_max.tolist()))

    @property
    def n(self):
        """Number of actuated joints."""
        return len(self.joint_names)

    @property
    def m(self):
        """Task-space dimension (3, or 2 for the planar arm)."""
        return len(self.task_axes)

    def create_data(self):
        """A fresh ``pinocchio.Data`` for this model (one per thread/arm)."""
        return self.model.createData()


def _readonly(a):
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


def _candidate_roots():
    env = os.environ.get("EXAMPLE_ROBOT_DATA_DIR")
    if env:
        yield Path(env)
        yield Path(env) / _ERD_REL
    for var in ("AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH"):
        for prefix in os.environ.get(var, "").split(os.pathsep):
            if prefix:
                yield Path(prefix) / _ERD_REL
    for entry in list(sys.path) + [sys.prefix]:
        if entry:
            yield Path(entry) / "cmeel.prefix" / _ERD_REL
    yield Path(sys.prefix) / _ERD_REL
    yield Path("/opt/openrobots") / _ERD_REL


def example_robot_data_dir():
    """The ``robots`` directory of example-robot-data (see module docstring).

    Raises
    ------
    RobotModelError
        If no candidate directory contains ``panda_description``.
    """
    tried = []
    for root in _candidate_roots():
        tried.append(str(root))
        if (root / "panda_description").is_dir():
            return root
    raise RobotModelError(
        "example-robot-data 'robots' directory not found; set EXAMPLE_ROBOT_DATA_DIR. Tried: "
        + ", ".join(dict.fromkeys(tried))
    )


@contextlib.contextmanager
def _native_stderr_captured():
    """Collect what native code (urdfdom's console_bridge) writes on fd 2 meanwhile: yields a list that
    receives it, so a parse error is one line of ours rather than urdfdom's multi-line dump."""
    captured = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):   # no usable fd 2: nothing to capture
        yield captured
        return
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield captured
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            captured.append(tmp.read().decode(errors="replace"))


def _parse_urdf(urdf_path=None, urdf_xml=None):
    """(full pinocchio model, label) of a URDF file or XML string; RobotModelError if unusable."""
    if urdf_xml is not None:
        if not str(urdf_xml).strip():
            raise RobotModelError("the URDF (robot_description) is empty")
        build, source, label, what = pin.buildModelFromXML, str(urdf_xml), "robot_description", \
            "the URDF (robot_description)"
    else:
        path = Path(urdf_path)
        if not path.is_file():
            raise RobotModelError(f"URDF file not found: {path}")
        build, source, label, what = pin.buildModelFromUrdf, str(path), path.name, f"URDF {path}"
    with _native_stderr_captured() as native:
        try:
            model = build(source)
            error = None
        except Exception as exc:  # pinocchio raises RuntimeError/ValueError
            error = exc
    if error is not None:
        detail = " ".join(" ".join(native).split()[:12])
        raise RobotModelError(f"cannot parse {what}: {' '.join(str(error).split())}"
                              + (f" [{detail}]" if detail else "")) from error
    return model, label


def _lock(full, locked_joints, locked_positions, label, default_position=0.0):
    """The model with ``locked_joints`` fixed (mass kept) at ``locked_positions`` (default ``default_position``)."""
    locked_positions = dict(locked_positions or {})
    unknown = [j for j in locked_joints if not full.existJointName(j)]
    unknown += [j for j in locked_positions if j not in locked_joints]
    if unknown:
        raise RobotModelError(f"locked joint(s) not in {label}: {', '.join(unknown)}")
    if not locked_joints:
        return full
    q_ref = pin.neutral(full)
    ids = []
    for j in locked_joints:
        jid = full.getJointId(j)
        ids.append(jid)
        q_ref[full.joints[jid].idx_q] = float(locked_positions.get(j, default_position))
    return pin.buildReducedModel(full, ids, q_ref)


def load_robot_from_urdf(
    urdf_path,
    tip_frame,
    locked_joints=(),
    locked_positions=None,
    name=None,
    task_axes=(0, 1, 2),
):
    """Build a :class:`RobotModel` from a URDF (kinematics and inertias only).

    Parameters
    ----------
    urdf_path : str or path-like
        URDF file.  Meshes are not loaded.
    tip_frame : str
        Frame (link or fixed joint) defining the task point.
    locked_joints : sequence of str
        Joints to lock (e.g. gripper fingers); their bodies' mass is kept
        (``pinocchio.buildReducedModel``).
    locked_positions : mapping str -> float, optional
        Position at which each locked joint is fixed (default 0).
    name : str, optional
        Robot name (default: the URDF file stem).
    task_axes : tuple of int
        Rows of the linear Jacobian forming the task space.

    Raises
    ------
    RobotModelError
        Missing file, unknown tip frame or locked joint, or a joint that is not
        single-DoF (continuous joints have nq = 2 and are not supported).
    """
    full, label = _parse_urdf(urdf_path=urdf_path)
    model = _lock(full, tuple(locked_joints), locked_positions, label)
    return _make_robot(model, tip_frame, name or Path(urdf_path).stem, str(urdf_path), tuple(locked_joints),
                       task_axes)


def arm_chain_joints(model, tip_frame, joint_prefix=""):
    """The movable joints from the model's root to ``tip_frame`` whose names start with ``joint_prefix``.

    Parameters
    ----------
    model : pinocchio.Model
        The full model (nothing locked).
    tip_frame : str
    joint_prefix : str
        e.g. ``"left_fr3_"`` (franka_ros2's arm prefix) to pick one arm of a two-arm description.

    Returns
    -------
    tuple of str
        In the model's (root to tip) order.

    Raises
    ------
    RobotModelError
        Unknown tip frame (the message lists the candidates with the prefix), or no joint of
        the chain starts with the prefix.
    """
    if not model.existFrame(tip_frame):
        near = [f.name for f in model.frames if f.name.startswith(joint_prefix) and f.name.endswith("tcp")]
        hint = f" (frames ending in 'tcp': {', '.join(near)})" if near else ""
        raise RobotModelError(f"tip frame {tip_frame!r} not found in the URDF{hint}")
    parent = model.frames[model.getFrameId(tip_frame)].parentJoint
    chain = [model.names[j] for j in model.supports[parent] if j > 0]
    joints = tuple(j for j in chain if j.startswith(joint_prefix))
    if not joints:
        movable = [n for n in model.names[1:]]
        raise RobotModelError(
            f"joint prefix {joint_prefix!r} matches no joint between the root and {tip_frame!r} "
            f"(the URDF's joints: {', '.join(movable[:8])}{' ...' if len(movable) > 8 else ''})")
    return joints


def load_arm(urdf_xml=None, urdf_path=None, tip_frame="", joint_prefix="", locked_joints=(),
             locked_position=0.0, name=None, task_axes=(0, 1, 2)):
    """One arm of any URDF (a ``robot_description`` string or a file): the arm's joints are the chain
    from the root to the tip frame, every other movable joint is locked.

    What the arm's joint states must carry are exactly :attr:`RobotModel.joint_names`: the movable
    joints on the kinematic chain from the URDF's root link to ``tip_frame`` whose names start with
    ``joint_prefix``, minus ``locked_joints``. Every other movable joint of the URDF — the gripper's
    fingers (franka_ros2 publishes them on the gripper's own joint states), the other arm of a
    two-arm description, a chain joint listed in ``locked_joints`` — is fixed at ``locked_position``
    (m or rad; default 0: the Panda/FR3 fingers closed) with its mass kept; names of locked joints
    in a joint state are ignored.

    Parameters
    ----------
    urdf_xml : str, optional
        The URDF itself (what robot_state_publisher's ``robot_description`` holds); it wins over
        ``urdf_path``.
    urdf_path : str or path-like, optional
    tip_frame : str
        The task point; empty: ``<joint_prefix>hand_tcp`` if the URDF has it (the Franka convention).
    joint_prefix : str
        Prefix of the arm's joint names (``"fr3_"``, ``"left_fr3_"``); empty: every joint of the chain.
    locked_joints : sequence of str
        Chain joints to lock as well (a joint the states do not carry).
    locked_position : float
        Where every locked joint is fixed.
    name : str, optional
        Default: the URDF's robot name.

    Raises
    ------
    RobotModelError
        Unparsable URDF, unknown tip frame, a prefix that matches no joint, an unknown locked joint.
    """
    if urdf_xml is None and urdf_path is None:
        raise RobotModelError("no URDF given (urdf_xml or urdf_path)")
    full, label = _parse_urdf(urdf_path=None if urdf_xml is not None else urdf_path, urdf_xml=urdf_xml)
    if not tip_frame:
        tip_frame = f"{joint_prefix}hand_tcp"
        if not full.existFrame(tip_frame):
            raise RobotModelError(f"no tip frame given and the URDF has no {tip_frame!r}: name one")
    if not math.isfinite(float(locked_position)):
        raise RobotModelError(f"locked position must be finite, got {locked_position}")
    unknown = [j for j in locked_joints if not full.existJointName(j)]
    if unknown:
        raise RobotModelError(f"locked joint(s) not in the URDF ({label}): {', '.join(unknown)}")
    arm = [j for j in arm_chain_joints(full, tip_frame, joint_prefix) if j not in set(locked_joints)]
    if not arm:
        raise RobotModelError(f"every joint of the chain to {tip_frame!r} is locked")
    locked = tuple(n for n in full.names[1:] if n not in arm)
    model = _lock(full, locked, None, label, default_position=float(locked_position))
    robot_name = name or full.name or (Path(urdf_path).stem if urdf_path else "robot")
    return _make_robot(model, tip_frame, robot_name, None if urdf_xml is not None else str(urdf_path), locked,
                       task_axes)


def _make_robot(model, tip_frame, name, urdf_path, locked_joints, task_axes):
    if not model.existFrame(tip_frame):
        raise RobotModelError(f"tip frame {tip_frame!r} not found in robot {name!r}")
    for jid in range(1, model.njoints):
        if model.joints[jid].nq != 1 or model.joints[jid].nv != 1:
            raise RobotModelError(
                f"joint {model.names[jid]!r} of {name!r} has nq={model.joints[jid].nq}, "
                f"nv={model.joints[jid].nv}; only 1-DoF joints are supported"
            )
    tau_max = _readonly(model.effortLimit)
    dq_max = _readonly(model.velocityLimit)
    return RobotModel(
        name=name,
        model=model,
        tip_frame=tip_frame,
        tip_frame_id=int(model.getFrameId(tip_frame)),
        joint_names=tuple(model.names[1:]),
        tau_min=_readonly(-tau_max),
        tau_max=tau_max,
        urdf_path=urdf_path,
        dq_min=_readonly(-dq_max),
        dq_max=dq_max,
        q_min=_readonly(model.lowerPositionLimit),
        q_max=_readonly(model.upperPositionLimit),
        locked_joints=locked_joints,
        task_axes=tuple(int(a) for a in task_axes),
    )


def build_planar_4r():
    """The 4R planar arm of Table I, built in code.

    Joints ``joint1..joint4`` rotate about +y, so the arm moves in the vertical
    x-z plane (gravity -z acts on it); links are uniform rods along x with
    lengths :data:`PLANAR_4R_LENGTHS` [m] and masses :data:`PLANAR_4R_MASSES`
    [kg]; torque limits :data:`PLANAR_4R_TAU_MAX` [N m]; position limits
    [-pi, pi].  Task space: (x, z), tip frame ``"tip"``.
    """
    model = pin.Model()
    model.name = "planar4r"
    parent = 0
    offset = 0.0
    for i, (length, mass, tmax, vmax) in enumerate(
        zip(PLANAR_4R_LENGTHS, PLANAR_4R_MASSES, PLANAR_4R_TAU_MAX, PLANAR_4R_DQ_MAX), start=1
    ):
        placement = pin.SE3(np.eye(3), np.array([offset, 0.0, 0.0]))
        parent = model.addJoint(
            parent,
            pin.JointModelRY(),
            placement,
            f"joint{i}",
            np.array([tmax]),
            np.array([vmax]),
            np.array([-math.pi]),
            np.array([math.pi]),
        )
        rod = np.diag([1e-6, mass * length**2 / 12.0, mass * length**2 / 12.0])
        model.appendBodyToJoint(parent, pin.Inertia(mass, np.array([length / 2, 0.0, 0.0]), rod), pin.SE3.Identity())
        offset = length
    model.addFrame(
        pin.Frame("tip", parent, pin.SE3(np.eye(3), np.array([offset, 0.0, 0.0])), pin.FrameType.OP_FRAME)
    )
    return _make_robot(model, "tip", "planar4r", None, (), (0, 2))


def load_robot(name, tip_frame=None):
    """Load one of the built-in robots.

    Parameters
    ----------
    name : {"panda", "ur5", "planar4r"}
        ``"panda"``: Franka Emika Panda, joints ``panda_joint1..7``, fingers
        locked at 0 (mass kept), default tip ``panda_hand_tcp``, limits
        87, 87, 87, 87, 12, 12, 12 N m.  ``"ur5"``: ``ur5_robot.urdf``, default
        tip ``tool0``, limits 150, 150, 150, 28, 28, 28 N m.  ``"planar4r"``:
        see :func:`build_planar_4r`.
    tip_frame : str, optional
        Override the tip frame.

    Raises
    ------
    RobotModelError
        Unknown robot name or missing tip frame (message names it).
    """
    key = str(name).lower()
    if key == "planar4r":
        robot = build_planar_4r()
        if tip_frame is not None and tip_frame != robot.tip_frame:
            return _make_robot(robot.model, tip_frame, "planar4r", None, (), (0, 2))
        return robot
    if key == "panda":
        path = example_robot_data_dir() / "panda_description" / "urdf" / "panda.urdf"
        return load_robot_from_urdf(
            path,
            tip_frame or "panda_hand_tcp",
            locked_joints=("panda_finger_joint1", "panda_finger_joint2"),
            name="panda",
        )
    if key == "ur5":
        path = example_robot_data_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
        return load_robot_from_urdf(path, tip_frame or "tool0", name="ur5")
    if key in MISSING_ROBOTS:
        raise RobotModelError(f"robot {name!r}: {MISSING_ROBOTS[key]}")
    raise RobotModelError(f"unknown robot {name!r}; expected one of {', '.join(ROBOT_NAMES)} (any other arm: "
                          "its URDF as robot_description or urdf_path)")


def random_configuration(robot, rng):
    """Uniform random q within the position limits (``rng``: numpy Generator)."""
    return rng.uniform(robot.q_min, robot.q_max)

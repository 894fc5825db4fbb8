"""Build the two-Panda + object MuJoCo model from the example-robot-data URDF with ``MjSpec``.

The same URDF feeds pinocchio (``capacity_core.load_robot("panda")``), so MuJoCo and the capacity
computation see one robot: gravity torques, tool-centre-point pose and Jacobian agree to ~1e-12.

Layout of the compiled model (all names prefixed per arm, e.g. ``left_panda_joint1``):

- one ``MjSpec`` of the Panda per arm, fingers locked at 0 (their mass kept), ``fusestatic`` off so
  ``panda_hand_tcp`` stays a body, joint armature added, one motor actuator per joint with
  ``ctrlrange`` = the URDF effort limit, attached to a world frame at the arm's base pose;
- the object: a free box of the configured mass and size;
- the grasp, by the object description's grasp type (``ModelSpec.grasp``):

  - ``fixture`` (or no grasp given): one weld per arm between ``<prefix>panda_hand_tcp`` and the
    object at the configured grasp pose (the box bolted to the flange), stiff ``solref``; fingers
    locked at 0;
  - ``parallel_gripper`` (the Franka Hand): both finger joints kept (slides, as the URDF) and coupled
    by the URDF's mimic (a joint equality), pushed closed by ONE force-limited motor on a fixed
    tendon over both joints (``ctrl = -grip_force``: each pad presses the handle with grip_force);
    a pad box on each fingertip and a handle box on the object at each grasp; pads and handles touch
    only through explicit contact pairs (condim 4: sliding and torsional friction, elliptic cones).
    Nothing else holds the object: it can slip, turn in the fingers and fall. Its 16 pad contacts (a
    pad's four corners on its handle: the centre of pressure anywhere in the pad, as the grasp wrench
    set assumes) are solved with a sparse constraint Jacobian, no island search (all of it is one
    island) and Newton's tolerance ``gripper.solver_tolerance`` (1e-12): the same contacts and a
    solution at least as accurate as MuJoCo's defaults give, at about 0.7 of their cost per step (fewer
    Newton iterations and line-search steps, as each step starts nearer the answer);
- seven joint equalities per arm, created inactive: the start-up hold (arms held before their
  controllers run) and the brakes of unlimited torque of the ideal hardware; real brakes are
  finite (a friction torque that slips beyond the holding torque, see :mod:`dual_arm_sim.reflex`);
- contacts between the object and each hand's own geoms (link7 and beyond, finger meshes included)
  excluded, as are contacts inside one arm; the two arms still collide with each other and with the
  object's other parts. The gripper's pads and handles are not filtered: their pairs are explicit.
"""

from __future__ import annotations

import dataclasses
import os
import xml.etree.ElementTree as ET
from typing import Any, Dict, Sequence, Tuple

import mujoco
import numpy as np

__all__ = [
    'ArmSpec',
    'ObjectSpec',
    'GripperContact',
    'FIXTURE',
    'PARALLEL_GRIPPER',
    'ModelSpec',
    'ArmIndex',
    'BuiltModel',
    'JOINT_NAMES',
    'N_JOINTS',
    'panda_urdf_path',
    'urdf_effort_limits',
    'build_model',
    'rpy_to_quat',
    'yaw_quat',
]

JOINT_NAMES: Tuple[str, ...] = tuple(f'panda_joint{i}' for i in range(1, 8))
"""The seven arm joints, as the URDF (and every topic) names them: the joint order of every per-arm
vector in this package."""
N_JOINTS: int = len(JOINT_NAMES)

_FINGER_JOINTS = ('panda_finger_joint1', 'panda_finger_joint2')
_HAND_BODIES = ('panda_link7', 'panda_link8', 'panda_hand', 'panda_hand_tcp',
                'panda_leftfinger', 'panda_rightfinger')
_TCP_BODY = 'panda_hand_tcp'
_FINGER_BODIES = ('panda_leftfinger', 'panda_rightfinger')
# The TCP sits 0.1034 m below the hand, the finger joints' origin 0.0584 m: the pads' centre in the
# finger frames (the URDF's rubber tips are centred there too, inner faces at finger y = 0).
_PAD_Z_IN_FINGER = 0.1034 - 0.0584

FIXTURE = 'fixture'
PARALLEL_GRIPPER = 'parallel_gripper'


def panda_urdf_path() -> str:
    """Path of example-robot-data's ``panda.urdf`` (the file pinocchio loads too).

    Uses ``capacity_core``'s locator when that package is importable, otherwise looks in the
    ``cmeel.prefix`` of the running interpreter's site-packages.
    """
    try:  # the shared locator, so both packages read the very same file
        import capacity_core  # noqa: F401
        robot = capacity_core.load_robot('panda')
        if os.path.isfile(robot.urdf_path):
            return robot.urdf_path
    except Exception:  # capacity_core absent or not ready: fall back to the known layout
        pass
    import sysconfig
    candidates = [sysconfig.get_paths()['purelib'], sysconfig.get_paths()['platlib']]
    for base in candidates:
        path = os.path.join(base, 'cmeel.prefix', 'share', 'example-robot-data', 'robots',
                            'panda_description', 'urdf', 'panda.urdf')
        if os.path.isfile(path):
            return path
    raise FileNotFoundError('example-robot-data panda.urdf not found (is example-robot-data '
                            'installed in this interpreter?)')


def urdf_effort_limits(urdf_path: str, joint_names: Sequence[str] = JOINT_NAMES) -> np.ndarray:
    """Effort limits (Nm) of ``joint_names`` read from the URDF's ``<limit effort=…>``."""
    root = ET.parse(urdf_path).getroot()
    efforts = {j.get('name'): float(j.find('limit').get('effort'))
               for j in root.iter('joint') if j.find('limit') is not None}
    try:
        return np.array([efforts[n] for n in joint_names])
    except KeyError as exc:
        raise ValueError(f'joint {exc} has no <limit effort> in {urdf_path}') from None


def yaw_quat(yaw: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of a rotation by ``yaw`` rad about world z."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def rpy_to_quat(rpy: Sequence[float]) -> np.ndarray:
    """Quaternion (w, x, y, z) of fixed-axis roll-pitch-yaw ``R = Rz(y) Ry(p) Rx(r)``."""
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, np.asarray(rpy, dtype=float), 'XYZ')
    return quat


@dataclasses.dataclass(frozen=True)
class ArmSpec:
    """One arm: its name (ROS namespace), name prefix in the model, upright base pose."""

    name: str
    prefix: str
    base_position: Tuple[float, float, float]
    base_yaw: float                       # rad about world z (bases are upright)
    grasp_position: Tuple[float, float, float]   # TCP position in the object frame (m)
    grasp_rpy: Tuple[float, float, float]        # TCP orientation in the object frame (rad)


@dataclasses.dataclass(frozen=True)
class ObjectSpec:
    """The carried box."""

    mass: float = 12.0
    size: Tuple[float, float, float] = (0.40, 0.20, 0.12)   # full edge lengths (m)


@dataclasses.dataclass(frozen=True)
class GripperContact:
    """MuJoCo settings of the parallel gripper's pad/handle contacts and finger joints
    (``sim.yaml`` ``gripper:``); the physical grasp (grip force, friction, sizes) comes from the
    object description."""

    solref: Tuple[float, float] = (0.004, 1.0)        # pad contact (timeconst s, dampratio)
    solimp: Tuple[float, ...] = (0.99, 0.999, 0.001, 0.5, 2.0)   # stiff: little creep and tilt in the pads
    impratio: float = 100.0        # elliptic cones: frictional / normal impedance ratio (less creep)
    solver_tolerance: float = 1e-12  # Newton's stop: tight is cheaper here (a better warm start for the next step)
    pad_thickness: float = 0.006   # m, along the grip axis (the URDF's rubber tip: 15 mm)
    finger_armature: float = 0.05  # kg, reflected inertia of the finger drive (spindle)
    finger_damping: float = 2.0    # N s/m per finger joint
    mimic_solref: Tuple[float, float] = (0.004, 1.0)  # the finger coupling's stiffness
    settle_time: float = 0.2       # s the closed grasp settles under the object's weight, arms held,
                                   # before t = 0 (a real pair starts with the object already held)


@dataclasses.dataclass(frozen=True)
class ModelSpec:
    """Everything :func:`build_model` needs. ``grasp``: the object description's
    :class:`capacity_core.GraspSpec` (None: a fixture weld)."""

    arms: Tuple[ArmSpec, ...]
    obj: ObjectSpec = ObjectSpec()
    timestep: float = 0.001
    armature: float = 0.1                 # kg m^2 reflected rotor inertia per joint
    weld_solref: Tuple[float, float] = (0.005, 1.0)
    brake_solref: Tuple[float, float] = (0.005, 1.0)
    urdf_path: str = ''                   # '' = example-robot-data's panda.urdf
    friction_coulomb: Tuple[float, ...] = (0.0,) * N_JOINTS   # Nm per joint (MuJoCo frictionloss)
    friction_viscous: Tuple[float, ...] = (0.0,) * N_JOINTS   # Nm s/rad per joint (MuJoCo damping)
    grasp: Any = None
    gripper: GripperContact = GripperContact()

    @property
    def grasp_type(self) -> str:
        return FIXTURE if self.grasp is None else str(self.grasp.type)


@dataclasses.dataclass(frozen=True)
class ArmIndex:
    """Indices of one arm's elements in the compiled model (resolved once by name)."""

    name: str
    prefix: str
    joint_ids: np.ndarray                 # (7,) joint ids
    qpos_adr: np.ndarray                  # (7,) indices into qpos
    dof_adr: np.ndarray                   # (7,) indices into qvel / qfrc
    actuator_ids: np.ndarray              # (7,) indices into ctrl
    tcp_body: int
    root_body: int                        # <prefix>panda_link1, root of the moving subtree
    weld_eq: int                          # the fixture's weld (-1 with the gripper)
    brake_eqs: np.ndarray                 # (7,) inactive joint equalities (start hold, ideal brakes)
    tau_max: np.ndarray                   # (7,) URDF effort limits (Nm)
    q_min: np.ndarray                     # (7,) URDF position limits (rad)
    q_max: np.ndarray
    base_position: np.ndarray
    base_rotation: np.ndarray             # (3, 3) world_R_base
    grasp_position: np.ndarray            # TCP position in the object frame
    grasp_quat: np.ndarray                # TCP orientation in the object frame (w, x, y, z)
    # the parallel gripper (empty / -1 with the fixture)
    finger_qpos_adr: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=int))
    finger_dof_adr: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=int))
    grip_actuator: int = -1
    pad_geoms: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=int))
    handle_geom: int = -1
    mimic_eq: int = -1


@dataclasses.dataclass
class BuiltModel:
    """The compiled model with its named index tables."""

    model: mujoco.MjModel
    arms: Dict[str, ArmIndex]
    object_body: int
    object_qpos_adr: int                  # 7 entries: position, quaternion
    object_dof_adr: int                   # 6 entries: linear, angular velocity
    spec: ModelSpec


def _panda_spec(urdf_path: str, armature: float, coulomb: Sequence[float] = (0.0,) * N_JOINTS,
                viscous: Sequence[float] = (0.0,) * N_JOINTS, keep_fingers: bool = False,
                gripper: GripperContact = GripperContact()) -> mujoco.MjSpec:
    """One Panda as an ``MjSpec``: meshes resolved, fingers locked (or, ``keep_fingers``, free on
    their slides with the mimic coupling), armature and joint friction (Coulomb: ``frictionloss``,
    viscous: ``damping``) set, motors added."""
    spec = mujoco.MjSpec.from_file(urdf_path)
    spec.compiler.fusestatic = False      # keep panda_link0 and panda_hand_tcp as bodies
    mesh_dir = os.path.normpath(os.path.join(os.path.dirname(urdf_path), '..', 'meshes',
                                             'collision'))
    spec.meshdir = mesh_dir
    for mesh in spec.meshes:
        mesh.file = os.path.basename(mesh.file)
    # The mimic joint became a joint equality; drop it before its joints (fingers locked at 0,
    # their mass kept: pinocchio's model is built the same way).
    for eq in list(spec.equalities):
        if eq.type == mujoco.mjtEq.mjEQ_JOINT and {eq.name1, eq.name2} <= set(_FINGER_JOINTS):
            if keep_fingers:
                eq.name = 'finger_mimic'
                eq.solref = np.asarray(gripper.mimic_solref, dtype=float)
            else:
                spec.delete(eq)
    for name in _FINGER_JOINTS:
        if keep_fingers:
            joint = spec.joint(name)
            joint.armature = gripper.finger_armature
            joint.damping = np.array([gripper.finger_damping, 0.0, 0.0])
        else:
            spec.delete(spec.joint(name))
    efforts = urdf_effort_limits(urdf_path)
    for name, effort, fc, fv in zip(JOINT_NAMES, efforts, coulomb, viscous):
        joint = spec.joint(name)
        joint.armature = armature
        joint.frictionloss = float(fc)
        joint.damping = np.array([float(fv), 0.0, 0.0])   # MuJoCo 4: linear term first
        act = spec.add_actuator()
        act.name = name
        act.target = name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_motor()
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = np.array([-effort, effort])
    for geom in spec.geoms:               # no visual-only meshes are imported; all geoms collide
        geom.contype = 1
        geom.conaffinity = 1
    return spec


def build_model(spec: ModelSpec) -> BuiltModel:
    """Compile the two arms and the object into one ``MjModel``.

    Parameters
    ----------
    spec : ModelSpec
        Arms (base poses, grasp poses), object, timestep, armature, weld and brake stiffness.

    Returns
    -------
    BuiltModel
        The model and the index tables of each arm and of the object.
    """
    urdf_path = spec.urdf_path or panda_urdf_path()
    if spec.obj.mass <= 0:
        raise ValueError(f'object mass must be > 0, got {spec.obj.mass}')
    if len({a.name for a in spec.arms}) != len(spec.arms) or \
            len({a.prefix for a in spec.arms}) != len(spec.arms):
        raise ValueError('arm names and prefixes must be unique')
    world = mujoco.MjSpec()
    world.modelname = 'dual_panda'
    world.option.timestep = spec.timestep
    world.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    world.compiler.degree = False
    # Contacts: each arm gets its own contype bit, its conaffinity is every *other* bit, so arms
    # collide with each other and with the object but not with themselves.
    n_arms = len(spec.arms)
    if n_arms > 30:
        raise ValueError('at most 30 arms')
    all_bits = (1 << (n_arms + 1)) - 1
    object_bit = 1 << n_arms
    gripper = spec.grasp_type == PARALLEL_GRIPPER
    if spec.grasp_type not in (FIXTURE, PARALLEL_GRIPPER):
        raise ValueError(f'grasp type must be {FIXTURE} or {PARALLEL_GRIPPER}, got {spec.grasp_type!r}')
    if gripper:   # the numerics only: the same contacts, solved to a tighter tolerance, in sparse storage
        world.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        world.option.impratio = float(spec.gripper.impratio)
        world.option.tolerance = float(spec.gripper.solver_tolerance)
        world.option.jacobian = mujoco.mjtJacobian.mjJAC_SPARSE
        # one constraint island (the arms, fingers and object are all coupled through the grasps): skip the search
        world.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_ISLAND
    _attach_arms(world, spec, urdf_path, all_bits, gripper)
    obj = _add_object(world, spec, object_bit, all_bits)
    _add_grasps(world, obj, spec, gripper)

    model = world.compile()
    return BuiltModel(model=model, arms=_index_arms(model, spec, urdf_path),
                      object_body=model.body('object').id,
                      object_qpos_adr=int(model.jnt_qposadr[model.joint('object_free').id]),
                      object_dof_adr=int(model.jnt_dofadr[model.joint('object_free').id]),
                      spec=spec)


def _attach_arms(world: mujoco.MjSpec, spec: ModelSpec, urdf_path: str, all_bits: int,
                 gripper: bool) -> None:
    """One Panda per arm, attached at its base pose, in its own contact bit (with a gripper: pads on
    its fingers)."""
    for k, arm in enumerate(spec.arms):
        panda = _panda_spec(urdf_path, spec.armature, spec.friction_coulomb, spec.friction_viscous,
                            keep_fingers=gripper, gripper=spec.gripper)
        bit = 1 << k
        for geom in panda.geoms:
            geom.contype = bit
            geom.conaffinity = all_bits & ~bit
        frame = world.worldbody.add_frame()
        frame.pos = np.asarray(arm.base_position, dtype=float)
        frame.quat = yaw_quat(arm.base_yaw)
        if gripper:
            _add_pads(panda, spec.grasp, spec.gripper)
        frame.attach_body(panda.body('panda_link0'), arm.prefix, '')


def _add_object(world: mujoco.MjSpec, spec: ModelSpec, object_bit: int, all_bits: int):
    """The object: a free box of the configured mass and size, uniform density; returns its body."""
    size = np.asarray(spec.obj.size, dtype=float)
    obj = world.worldbody.add_body()
    obj.name = 'object'
    obj.add_freejoint().name = 'object_free'
    geom = obj.add_geom()
    geom.name = 'object_box'
    geom.type = mujoco.mjtGeom.mjGEOM_BOX
    geom.size = size / 2
    geom.rgba = np.array([0.8, 0.5, 0.2, 1.0])
    geom.contype = object_bit
    geom.conaffinity = all_bits & ~object_bit
    obj.mass = spec.obj.mass
    obj.ipos = np.zeros(3)
    obj.inertia = spec.obj.mass / 12.0 * np.array([size[1] ** 2 + size[2] ** 2,
                                                   size[0] ** 2 + size[2] ** 2,
                                                   size[0] ** 2 + size[1] ** 2])
    obj.explicitinertial = True
    return obj


def _add_grasps(world: mujoco.MjSpec, obj, spec: ModelSpec, gripper: bool) -> None:
    """Per arm: no hand/object contact, the grasp (handle and contact pairs, or the weld) and the brakes."""
    for arm in spec.arms:
        for body in _HAND_BODIES:        # the hand sits on the object: no hand/object contact
            exclude = world.add_exclude()
            exclude.bodyname1 = arm.prefix + body
            exclude.bodyname2 = 'object'
        if gripper:
            _add_handle_and_pairs(world, obj, arm, spec.grasp, spec.gripper)
        else:
            _add_weld(world, arm, spec.weld_solref)
        _add_brakes(world, arm, spec.brake_solref)


def _add_weld(world: mujoco.MjSpec, arm: ArmSpec, solref) -> None:
    """The fixture: the TCP welded to the object at the grasp pose."""
    weld = world.add_equality()
    weld.name = arm.prefix + 'grasp'
    weld.type = mujoco.mjtEq.mjEQ_WELD
    weld.objtype = mujoco.mjtObj.mjOBJ_BODY
    weld.name1 = arm.prefix + _TCP_BODY
    weld.name2 = 'object'
    weld.solref = np.asarray(solref, dtype=float)
    # MuJoCo 4 weld data: anchor(3), relpos(3), relquat(4), torquescale, flag.
    # relpose = pose of body1 (the TCP) in the frame of body2 (the object).
    data = np.zeros(12)
    data[3:6] = arm.grasp_position
    data[6:10] = rpy_to_quat(arm.grasp_rpy)
    data[10] = 1.0
    weld.data = data


def _add_brakes(world: mujoco.MjSpec, arm: ArmSpec, solref) -> None:
    """Seven inactive joint equalities: the start-up hold and the ideal brakes."""
    for jname in JOINT_NAMES:
        brake = world.add_equality()
        brake.name = f'{arm.prefix}brake_{jname}'
        brake.type = mujoco.mjtEq.mjEQ_JOINT
        brake.name1 = arm.prefix + jname
        brake.active = False
        brake.solref = np.asarray(solref, dtype=float)
        brake.data = np.zeros(12)  # polycoef[0] = the held angle, set when engaged


def _add_pads(panda: mujoco.MjSpec, grasp, contact: GripperContact) -> None:
    """A pad box on each fingertip (inner face at finger y = 0, centred at the TCP's height) and the
    single force-limited grip motor on a tendon over both finger joints."""
    px, pz = (float(v) for v in grasp.pad_size)
    t = float(contact.pad_thickness)
    for body, side in zip(_FINGER_BODIES, (1.0, -1.0)):
        pad = panda.body(body).add_geom()
        pad.name = 'pad_' + body.rsplit('_', 1)[-1]
        pad.type = mujoco.mjtGeom.mjGEOM_BOX
        pad.size = np.array([px / 2, t / 2, pz / 2])
        pad.pos = np.array([0.0, side * t / 2, _PAD_Z_IN_FINGER])
        pad.contype = 0            # touches the handles only, through explicit pairs
        pad.conaffinity = 0
        pad.mass = 0.0
        pad.rgba = np.array([0.2, 0.2, 0.2, 1.0])
    tendon = panda.add_tendon()
    tendon.name = 'grip'
    for name in _FINGER_JOINTS:
        tendon.wrap_joint(name, 1.0)
    act = panda.add_actuator()
    act.name = 'grip'
    act.target = 'grip'
    act.trntype = mujoco.mjtTrn.mjTRN_TENDON
    act.set_to_motor()
    act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    grip_max = float(grasp.grip_force_max)
    act.ctrlrange = np.array([-grip_max, 0.0])   # N per finger: closing only, at most the hand's max
    for name in _FINGER_JOINTS:   # the URDF's 100 N finger effort would clip the hand's 140 N maximum
        panda.joint(name).actfrcrange = np.array([-grip_max, grip_max])


def _add_handle_and_pairs(world: mujoco.MjSpec, obj, arm: ArmSpec, grasp,
                          contact: GripperContact) -> None:
    """The handle the fingers close on (a box centred at the grasp point, TCP axes) and its two
    contact pairs with the pads (condim 4: sliding friction and torsion)."""
    handle = obj.add_geom()
    handle.name = arm.prefix + 'handle'
    handle.type = mujoco.mjtGeom.mjGEOM_BOX
    handle.size = np.array([grasp.handle_length, grasp.handle_width, grasp.handle_height]) / 2
    handle.pos = np.asarray(arm.grasp_position, dtype=float)
    handle.quat = rpy_to_quat(arm.grasp_rpy)
    handle.contype = 0
    handle.conaffinity = 0
    handle.mass = 0.0
    handle.rgba = np.array([0.6, 0.6, 0.65, 1.0])
    for finger in _FINGER_BODIES:
        pair = world.add_pair()
        pair.name = f'{arm.prefix}grip_{finger.rsplit("_", 1)[-1]}'
        pair.geomname1 = f'{arm.prefix}pad_{finger.rsplit("_", 1)[-1]}'
        pair.geomname2 = handle.name
        pair.condim = 4
        mu, mu_t = float(grasp.friction), float(grasp.torsional_friction)
        pair.friction = np.array([mu, mu, mu_t, 0.0, 0.0])
        pair.solref = np.asarray(contact.solref, dtype=float)
        pair.solimp = np.asarray(contact.solimp, dtype=float)


def _index_arms(model: mujoco.MjModel, spec: ModelSpec, urdf_path: str) -> Dict[str, ArmIndex]:
    arms = {}
    tau_max = urdf_effort_limits(urdf_path)
    for arm in spec.arms:
        jids = np.array([model.joint(arm.prefix + n).id for n in JOINT_NAMES])
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, yaw_quat(arm.base_yaw))
        arms[arm.name] = ArmIndex(
            name=arm.name, prefix=arm.prefix, joint_ids=jids,
            qpos_adr=model.jnt_qposadr[jids].copy(), dof_adr=model.jnt_dofadr[jids].copy(),
            actuator_ids=np.array([model.actuator(arm.prefix + n).id for n in JOINT_NAMES]),
            tcp_body=model.body(arm.prefix + _TCP_BODY).id,
            root_body=model.body(arm.prefix + 'panda_link1').id,
            weld_eq=_id(model, mujoco.mjtObj.mjOBJ_EQUALITY, arm.prefix + 'grasp'),
            brake_eqs=np.array([model.equality(f'{arm.prefix}brake_{n}').id
                                for n in JOINT_NAMES]),
            tau_max=tau_max.copy(),
            q_min=model.jnt_range[jids, 0].copy(), q_max=model.jnt_range[jids, 1].copy(),
            base_position=np.asarray(arm.base_position, dtype=float),
            base_rotation=rot.reshape(3, 3),
            grasp_position=np.asarray(arm.grasp_position, dtype=float),
            grasp_quat=rpy_to_quat(arm.grasp_rpy),
            **_gripper_index(model, arm.prefix))
    return arms


def _id(model: mujoco.MjModel, kind, name: str) -> int:
    return int(mujoco.mj_name2id(model, kind, name))


def _gripper_index(model: mujoco.MjModel, prefix: str) -> dict:
    """The gripper's elements of one arm (none with the fixture)."""
    act = _id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, prefix + 'grip')
    if act < 0:
        return {}
    fj = np.array([model.joint(prefix + n).id for n in _FINGER_JOINTS])
    return dict(finger_qpos_adr=model.jnt_qposadr[fj].copy(), finger_dof_adr=model.jnt_dofadr[fj].copy(),
                grip_actuator=act,
                pad_geoms=np.array([model.geom(f'{prefix}pad_{b.rsplit("_", 1)[-1]}').id
                                    for b in _FINGER_BODIES]),
                handle_geom=model.geom(prefix + 'handle').id,
                mimic_eq=_id(model, mujoco.mjtObj.mjOBJ_EQUALITY, prefix + 'finger_mimic'))

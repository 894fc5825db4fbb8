"""``config/sim.yaml``: the simulation's model, gains and default scenario.

The file's top-level keys: ``timestep``, ``armature``, ``weld_solref``, ``brake_solref``,
``object`` (path of the object description — mass, size, the grasp type and every arm's grasp,
shared with the load-sharing node: ``config/object.yaml``), ``gripper`` (:class:`GripperContact`
fields: MuJoCo settings of the parallel gripper), ``grasp_monitor`` (:class:`GraspMonitorSpec`
fields: when a grasp has failed), ``arms`` (per arm: prefix, base_position, base_yaw,
q_posture), ``controller`` (the path of the pair controller's gains, ``config/controller.yaml``, whose
``controller:`` section holds :class:`pair_controller.ControllerGains` fields; an inline mapping of those fields
is read as well), ``operator``
(:class:`OperatorGains` fields), ``hardware`` (:class:`HardwareSpec` fields), ``plant_mismatch``
(:class:`PlantMismatch` fields: the plant differs from the URDF), ``scenario`` (path).
Paths are relative to the repository root or to the file. Missing keys take the dataclass
defaults; unknown keys are an error naming the key.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Dict, Optional

import numpy as np
import yaml

import capacity_core

from pair_controller import ControllerGains, gains_from_dict, load_gains

from .grasp_monitor_spec import GraspMonitorSpec
from .hardware import HardwareSpec
from .model import N_JOINTS, ArmSpec, GripperContact, ModelSpec, ObjectSpec
from .operator_gains import OperatorGains, PersonGains
from .plant_mismatch import PlantMismatch

__all__ = ['ConfigError', 'SimConfig', 'load_config', 'config_from_dict', 'repo_root', 'find_repo_root',
           'default_config_path']

READY = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)


class ConfigError(ValueError):
    """``sim.yaml`` is malformed (the message names the key)."""


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Everything :class:`dual_arm_sim.simulation.DualArmSimulation` is built from."""

    model: ModelSpec
    controller: ControllerGains
    operator: OperatorGains
    q_posture: Dict[str, np.ndarray]
    scenario_path: str
    hardware: HardwareSpec = HardwareSpec()
    object_path: str = ''
    grasp_monitor: GraspMonitorSpec = GraspMonitorSpec()
    plant_mismatch: PlantMismatch = PlantMismatch()

    def with_mass(self, mass: float) -> 'SimConfig':
        """Same configuration with another (true) object mass (kg)."""
        if not mass > 0:
            raise ConfigError(f'object mass must be > 0, got {mass}')
        obj = dataclasses.replace(self.model.obj, mass=float(mass))
        return dataclasses.replace(self, model=dataclasses.replace(self.model, obj=obj))

    def with_grasp(self, **changes) -> 'SimConfig':
        """Same configuration with the grasp's fields changed (``capacity_core.GraspSpec`` names:
        ``type``, ``grip_force``, ``friction``, ``force_max``, ``margin`` ...), checked as the object description's
        (the grasp's margin is kept across a change of type unless given)."""
        margin = float(changes.pop('margin', self.model.grasp.margin))   # the grasp's, whichever its type
        raw = {'type': changes.pop('type', self.model.grasp.type),
               'fixture': {k: _plain(getattr(self.model.grasp, k)) for k in ('force_max', 'moment_max')},
               'parallel_gripper': {k: _plain(getattr(self.model.grasp, k)) for k in (
                   'grip_force', 'grip_force_max', 'friction', 'torsional_friction', 'pad_size',
                   'handle_width', 'handle_length', 'handle_height')}}
        for section in ('fixture', 'parallel_gripper'):
            raw[section]['margin'] = margin
        for key, value in changes.items():
            section = 'fixture' if key in raw['fixture'] else 'parallel_gripper'
            if key not in raw[section]:
                raise ConfigError(f'grasp: unknown field {key!r}')
            raw[section][key] = _plain(value)
        try:
            grasp = capacity_core.grasp_spec_from_dict(raw)
        except capacity_core.ObjectDescriptionError as err:
            raise ConfigError(str(err)) from None
        return dataclasses.replace(self, model=dataclasses.replace(self.model, grasp=grasp))

    def with_operator(self, model: Optional[str] = None, delay: Optional[float] = None) -> 'SimConfig':
        """This configuration with another operator model and / or person's delay (None: unchanged);
        ``ConfigError`` for an unknown model or a delay that is not a multiple of the time step."""
        op = self.operator
        if model is not None:
            op = dataclasses.replace(op, model=model)
        if delay is not None:
            op = dataclasses.replace(op, person=dataclasses.replace(op.person, delay=float(delay)))
        try:
            op.validate(self.model.timestep)
        except ValueError as err:
            raise ConfigError(str(err)) from None
        return dataclasses.replace(self, operator=op)

    def with_follow(self, enabled: bool) -> 'SimConfig':
        """This configuration with the pair's co-manipulation (controller.follow) on or off."""
        follow = dataclasses.replace(self.controller.follow, enabled=bool(enabled))
        return dataclasses.replace(self, controller=dataclasses.replace(self.controller, follow=follow))

    def with_plant_mismatch(self, enabled: bool, seed: Optional[int] = None) -> 'SimConfig':
        """This configuration with the plant mismatch on or off (and another seed)."""
        changes = {'enabled': bool(enabled)} if seed is None else {'enabled': bool(enabled), 'seed': int(seed)}
        mismatch = dataclasses.replace(self.plant_mismatch, **changes)
        try:
            mismatch.validate()
        except ValueError as err:
            raise ConfigError(str(err)) from None
        return dataclasses.replace(self, plant_mismatch=mismatch)

    def ideal(self) -> 'SimConfig':
        """The idealised comparison: ideal hardware and an operator strong enough to hold the
        object's couple (150 N / 25 Nm)."""
        return dataclasses.replace(self, hardware=HardwareSpec.ideal(),
                                   operator=dataclasses.replace(self.operator, model='ideal', force_max=150.0,
                                                                torque_max=25.0))


def _plain(value):
    arr = np.asarray(value, dtype=float)
    return arr.tolist() if arr.ndim else float(arr)


def repo_root() -> str:
    """The repository root, whose ``config/`` holds ``sim.yaml`` and the other configuration files.

    ``$CAPACITY_ROOT`` when set (``capacity_ws/setup.bash`` sets it), else the checkout this package is
    installed from (the workspace's symlink install resolves to the repository's ``src/``); never the working
    directory. A :class:`ConfigError` naming how to point at the configuration otherwise.
    """
    return find_repo_root(os.environ.get('CAPACITY_ROOT'), os.path.realpath(__file__))


def find_repo_root(explicit: Optional[str], start: str) -> str:
    """:func:`repo_root` of an explicit root ``explicit`` (None: none) or, without one, of the checkout holding
    the file ``start``."""
    if explicit:
        if not os.path.isdir(os.path.join(explicit, 'config')):
            raise ConfigError(f'CAPACITY_ROOT={explicit}: no config/ folder there; set CAPACITY_ROOT to the '
                              'repository root (the folder holding config/sim.yaml) or unset it')
        return explicit
    here = os.path.dirname(start)
    for _ in range(6):
        if os.path.isfile(os.path.join(here, 'config', 'sim.yaml')):
            return here
        here = os.path.dirname(here)
    raise ConfigError(f'cannot find the configuration: {start} is not inside a checkout holding config/sim.yaml; '
                      'set CAPACITY_ROOT to the repository root (source capacity_ws/setup.bash does) or give '
                      'the files explicitly (--config)')


def default_config_path() -> str:
    """``<repo>/config/sim.yaml``."""
    return os.path.join(repo_root(), 'config', 'sim.yaml')


def _fields(cls, raw: Optional[dict], where: str) -> dict:
    raw = raw or {}
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(raw) - names
    if unknown:
        raise ConfigError(f'{where}: unknown key(s) {sorted(unknown)}; known: {sorted(names)}')
    out = {}
    for k, v in raw.items():
        out[k] = tuple(float(x) for x in v) if isinstance(v, (list, tuple)) else float(v)
    return out


_TOP_KEYS = {'timestep', 'armature', 'weld_solref', 'brake_solref', 'object', 'arms',
             'controller', 'operator', 'hardware', 'scenario', 'gripper', 'grasp_monitor', 'plant_mismatch'}
_ARM_KEYS = {'prefix', 'base_position', 'base_yaw', 'q_posture'}


def _resolve(path: str, base_dir: str) -> str:
    if os.path.isabs(path):
        return path
    near = os.path.join(base_dir, path)           # relative to the file, else to the repository root
    if os.path.isfile(near):
        return near
    far = os.path.join(repo_root(), path)
    return far if os.path.isfile(far) else near


def _controller(raw, base_dir: str) -> ControllerGains:
    """The pair controller's gains: ``controller:`` names their file (``config/controller.yaml``, relative to
    sim.yaml or to the repository root) or, inline, is their mapping; missing: the defaults of that file."""
    if raw is None:
        raw = 'config/controller.yaml'
    try:
        if isinstance(raw, str):
            path = _resolve(raw, base_dir)
            if not os.path.isfile(path):
                raise ConfigError(f'controller: the controller file {raw!r} does not exist (looked for {path})')
            return load_gains(path)
        return gains_from_dict(raw)
    except (TypeError, ValueError) as err:
        raise ConfigError(str(err)) from None


def _operator(raw: Optional[dict], dt: float) -> OperatorGains:
    if raw is not None and not isinstance(raw, dict):
        raise ConfigError(f'operator: expected a mapping, got {raw!r}')
    raw = dict(raw or {})
    model = raw.pop('model', 'ideal')
    person = raw.pop('person', None)
    if person is not None and not isinstance(person, dict):
        raise ConfigError(f'operator.person: expected a mapping, got {person!r}')
    try:
        gains = OperatorGains(model=str(model), person=PersonGains(**_fields(PersonGains, person, 'operator.person')),
                              **_fields(OperatorGains, raw, 'operator'))
        gains.validate(dt)
    except (TypeError, ValueError) as err:
        raise ConfigError(str(err)) from None
    return gains


def _hardware(raw: Optional[dict]) -> HardwareSpec:
    raw = dict(raw or {})
    names = {f.name for f in dataclasses.fields(HardwareSpec)}
    unknown = set(raw) - names
    if unknown:
        raise ConfigError(f'hardware: unknown key(s) {sorted(unknown)}; known: {sorted(names)}')
    for k, v in raw.items():
        if k in ('position_limit_reflex', 'supervisor'):
            if not isinstance(v, bool):
                raise ConfigError(f'hardware.{k} must be true or false, got {v!r}')
        elif k == 'state_estimate':
            raw[k] = str(v)
        else:
            try:
                raw[k] = tuple(float(x) for x in v) if isinstance(v, (list, tuple)) else float(v)
            except (TypeError, ValueError):
                raise ConfigError(f'hardware.{k} must be numbers, got {v!r}') from None
    return HardwareSpec(**raw)


def _plant_mismatch(raw: Optional[dict]) -> PlantMismatch:
    raw = dict(raw or {})
    names = {f.name for f in dataclasses.fields(PlantMismatch)}
    unknown = set(raw) - names
    if unknown:
        raise ConfigError(f'plant_mismatch: unknown key(s) {sorted(unknown)}; known: {sorted(names)}')
    for k in ('link_mass', 'link_com', 'torque_sensor_offset'):
        if isinstance(raw.get(k), int) and not isinstance(raw.get(k), bool):
            raw[k] = float(raw[k])
    mismatch = PlantMismatch(**raw)
    try:
        mismatch.validate()
    except ValueError as err:
        raise ConfigError(str(err)) from None
    return mismatch


def config_from_dict(raw: dict, base_dir: str = '.', object_path: Optional[str] = None) -> SimConfig:
    """Build a :class:`SimConfig` from the YAML mapping (``base_dir`` resolves the scenario);
    ``object_path``: another object description than the one the mapping names."""
    if not isinstance(raw, dict):
        raise ConfigError('sim config: top level must be a mapping')
    unknown = set(raw) - _TOP_KEYS
    if unknown:
        raise ConfigError(f'sim config: unknown key(s) {sorted(unknown)}')
    arms_raw = raw.get('arms')
    if not isinstance(arms_raw, dict) or not arms_raw:
        raise ConfigError('sim config: arms must map arm names to their settings')
    obj_path = raw.get('object', 'config/object.yaml') if object_path is None else object_path
    if not isinstance(obj_path, str):
        raise ConfigError('object: must be the path of an object description (config/object.yaml)')
    obj_path = _resolve(obj_path, base_dir) if object_path is None else os.path.abspath(obj_path)
    try:
        desc = capacity_core.load_object_description(obj_path)
    except capacity_core.ObjectDescriptionError as err:
        raise ConfigError(f'object: {err}') from None
    arms, posture = [], {}
    for name, a in arms_raw.items():
        if not isinstance(a, dict) or set(a) - _ARM_KEYS:
            raise ConfigError(f'arms.{name}: expected keys {sorted(_ARM_KEYS)} (grasps live in '
                              f'the object description {obj_path})')
        grasp = desc.grasps.get(str(name))
        if grasp is None:
            raise ConfigError(f'arms.{name}: no grasp for this arm in {obj_path}')
        try:
            arms.append(ArmSpec(
                name=str(name), prefix=str(a['prefix']),
                base_position=tuple(float(v) for v in a['base_position']),
                base_yaw=float(a.get('base_yaw', 0.0)),
                grasp_position=tuple(float(v) for v in grasp.position),
                grasp_rpy=_rpy_of(grasp.rotation)))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f'arms.{name}: {exc!r} (needs prefix, base_position; optional '
                              'base_yaw, q_posture)') from None
        posture[str(name)] = np.asarray(a.get('q_posture', READY), dtype=float)
        if posture[str(name)].shape != (N_JOINTS,):
            raise ConfigError(f'arms.{name}.q_posture must have {N_JOINTS} entries')
    obj = ObjectSpec(mass=desc.mass, size=tuple(float(v) for v in desc.size))
    gripper = GripperContact(**_fields(GripperContact, raw.get('gripper'), 'gripper'))
    monitor = GraspMonitorSpec(**_fields(GraspMonitorSpec, raw.get('grasp_monitor'), 'grasp_monitor'))
    try:
        monitor.validate()
    except ValueError as err:
        raise ConfigError(str(err)) from None
    model = ModelSpec(arms=tuple(arms), obj=obj, grasp=desc.grasp, gripper=gripper,
                      timestep=float(raw.get('timestep', 0.001)),
                      armature=float(raw.get('armature', 0.1)),
                      weld_solref=tuple(float(v) for v in raw.get('weld_solref', (0.005, 1.0))),
                      brake_solref=tuple(float(v) for v in raw.get('brake_solref', (0.005, 1.0))))
    if abs(model.timestep - 0.001) > 1e-12:
        raise ConfigError(f'timestep must be 0.001 (the 1 kHz torque loop), got {model.timestep}')
    scenario = _resolve(str(raw.get('scenario', 'config/scenarios/fig3_four_poses.yaml')), base_dir)
    hardware = _hardware(raw.get('hardware'))
    try:
        hardware.validate(model.timestep)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    return SimConfig(model=model, plant_mismatch=_plant_mismatch(raw.get('plant_mismatch')),
                     controller=_controller(raw.get('controller'), base_dir),
                     operator=_operator(raw.get('operator'), model.timestep),
                     q_posture=posture, scenario_path=scenario, hardware=hardware,
                     object_path=obj_path, grasp_monitor=monitor)


def _rpy_of(rot: np.ndarray) -> tuple:
    """Fixed-axis roll, pitch, yaw of a rotation matrix (inverse of capacity_core.rpy_matrix)."""
    pitch = float(np.arcsin(np.clip(-rot[2, 0], -1.0, 1.0)))
    roll = float(np.arctan2(rot[2, 1], rot[2, 2]))
    yaw = float(np.arctan2(rot[1, 0], rot[0, 0]))
    return (roll, pitch, yaw)


def load_config(path: Optional[str] = None, object_path: Optional[str] = None) -> SimConfig:
    """Load ``sim.yaml`` (default ``<repo>/config/sim.yaml``); ``object_path``: another object
    description (mass, size, grasp type and grasps) than the one it names."""
    path = path or default_config_path()
    with open(path, 'r', encoding='utf-8') as f:
        raw = yaml.safe_load(f)
    return config_from_dict(raw, base_dir=os.path.dirname(os.path.abspath(path)), object_path=object_path)

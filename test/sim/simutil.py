"""Helpers and fixtures of the simulation tests: the configuration, capacity_core's Panda, setpoint laws.

The setpoint law stands in for the 40 Hz capacity and load-sharing nodes: it feeds the node's own law
(capacity_core.split_tick) with what the capacity nodes publish.
"""
import numpy as np
import pytest

import capacity_core
from dual_arm_sim.config import load_config
from dual_arm_sim.scenario import load_scenario, scenario_from_dict

from capacity_testing import REPO, hold_mapping

SYMMETRIC_POSE = (0.45, 0.0, 0.30)
OBJECT_DESCRIPTION = REPO / 'config' / 'object.yaml'


@pytest.fixture(scope='session')
def config():
    return load_config()


@pytest.fixture(scope='session')
def default_scenario(config):
    return load_scenario(config.scenario_path)


@pytest.fixture(scope='session')
def robot():
    return capacity_core.load_robot('panda')


def hold_scenario(position=SYMMETRIC_POSE, duration=20.0, rpy=(0.0, 0.0, 0.0)):
    """One pose held for ``duration`` s."""
    return scenario_from_dict(hold_mapping(position, duration, rpy), 'hold')


class SetpointLaw:
    """``fn(sim) -> {arm: wrench}``: the load-sharing node's law itself (``capacity_core.split_tick``) fed, as the
    node is, with what the capacity nodes publish (the residual capacity along +z and the residual wrench polytope
    at each arm's joint angles, its TCP orientation in its base frame) and the object description's grasps and
    grasp wrench set. ``strategy``: adaptive, constant or optimal; ``moments`` False: pure forces (no grasps,
    nor grasp set). ``nominal_mass`` (kg): the mass the law assumes (default the simulated one). ``log`` holds
    (time, {arm: capacity node's capacity}) and ``splits`` the TickSplits."""

    def __init__(self, robot, strategy='adaptive', moments=True, nominal_mass=None):
        from capacity_core.load_sharing import SplitSettings

        self.robot = robot
        self.data = robot.model.createData()
        self.strategy = strategy
        self.nominal_mass = nominal_mass
        desc = capacity_core.load_object_description(OBJECT_DESCRIPTION)
        self.grasps = desc.grasps
        self.grasp_set = capacity_core.grasp_wrench_set(desc.grasp)
        self.moments = moments
        self._settings = SplitSettings
        # the node's law settings from its parameters file (the experiment's)
        import yaml
        from node_runtime.params import params_file_section
        params = params_file_section(yaml.safe_load((REPO / 'config' / 'load_sharing.yaml').read_text()),
                                     '/load_sharing_node')
        self.torque_reserve = float(params.get('torque_reserve', 0.0))
        self.grasp_margin = desc.grasp.margin       # the node's: the object description's
        self.bounds = {'hand_force_bound': params.get('hand_side_force_max'),
                       'hand_moment_bound': params.get('hand_moment_max')}
        self.previous = None
        self.log = []      # (time, {arm: capacity})
        self.splits = []

    def capacities(self, sim):
        state = sim.state()
        return {n: float(capacity_core.arm_capacity_along(
            self.robot, self.data, state.arms[n].position, (0.0, 0.0, 1.0)).max_force)
            for n in sim.arm_names}

    def tick(self, sim):
        """capacity_core.TickInputs of the sim's current state, as the capacity nodes publish it."""
        import pinocchio as pin
        from capacity_core.load_sharing import TickInputs

        state = sim.state()
        names = list(sim.arm_names)
        J, rmin, rmax, rot = [], [], [], []
        for n in names:
            q = state.arms[n].position
            J.append(pin.computeFrameJacobian(self.robot.model, self.data, q, self.robot.tip_frame_id,
                                              pin.LOCAL_WORLD_ALIGNED))
            bias = capacity_core.gravity_torque(self.robot, self.data, q)
            rmin.append(self.robot.tau_min - bias)
            rmax.append(self.robot.tau_max - bias)
            rot.append(sim.built.arms[n].base_rotation.T @ state.arms[n].tcp_rotation)
        caps = self.capacities(sim)
        self.log.append((sim.time, caps))
        dt = 0.0 if not self.splits else sim.time - self._last_time
        self._last_time = sim.time
        return names, TickInputs(capacities=np.array([caps[n] for n in names]),
                                 directions=np.tile([0.0, 0.0, 1.0], (len(names), 1)), tcp_rotations=np.array(rot),
                                 dt=dt, jacobians=tuple(J), residual_min=tuple(rmin), residual_max=tuple(rmax))

    def __call__(self, sim):
        from capacity_core.load_sharing import HELD, split_tick

        names, tick = self.tick(sim)
        mass = sim.mass if self.nominal_mass is None else self.nominal_mass
        grasps = tuple(self.grasps[n] for n in names)
        settings = self._settings(strategy=self.strategy, mass=mass, demand=mass * 9.81,
                                  grasps=grasps if self.moments else None, object_grasps=grasps,
                                  grasp_set=self.grasp_set if self.moments else None, bounds=self.bounds,
                                  grasp_margin=self.grasp_margin, torque_reserve=self.torque_reserve)
        split = split_tick(tick, settings, self.previous)
        if split.source != HELD:
            self.previous = split
        self.splits.append(split)
        return {n: np.concatenate((split.forces[i], split.moments[i])) for i, n in enumerate(names)}


@pytest.fixture
def adaptive(robot):
    return SetpointLaw(robot, 'adaptive')


@pytest.fixture
def constant(robot):
    return SetpointLaw(robot, 'constant')

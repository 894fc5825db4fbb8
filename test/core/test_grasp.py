"""capacity_core.grasp: the object description and the balancing hand moments.

Oracle for the moments: the equilibrium equations solved independently by least squares — the
hand moments m_i (object frame) with sum_i m_i = -sum_i p_i x F_i of least Euclidean norm
(numpy.linalg.lstsq on the stacked 3 x 3N system), rotated back into each arm's base frame.
"""
import numpy as np
import yaml
import pytest
from scipy.spatial.transform import Rotation

import capacity_core
from capacity_core import (Grasp, ObjectDescriptionError, balancing_moments, load_object_description,
                           moment_balance_residual, object_description_from_dict, rpy_matrix)

from capacity_testing import REPO


def _random_grasps(rng, n):
    return [Grasp(position=rng.uniform(-0.2, 0.2, 3), rotation=Rotation.random(random_state=rng).as_matrix())
            for _ in range(n)]


@pytest.mark.parametrize('n_arms', [1, 2, 3])
def test_balancing_moments_match_the_least_squares_equilibrium(n_arms):
    rng = np.random.default_rng(11 + n_arms)
    for _ in range(50):
        grasps = _random_grasps(rng, n_arms)
        tcp_rot = np.array([Rotation.random(random_state=rng).as_matrix() for _ in range(n_arms)])
        forces = rng.normal(0.0, 60.0, (n_arms, 3))
        moments = balancing_moments(forces, tcp_rot, grasps)
        # independent: object rotation seen by each arm, couple, min-norm solution of sum m = C
        base_R_obj = [tcp_rot[i] @ g.rotation.T for i, g in enumerate(grasps)]
        couple = -sum(np.cross(g.position, base_R_obj[i].T @ forces[i]) for i, g in enumerate(grasps))
        A = np.hstack([np.eye(3)] * n_arms)
        m_obj = np.linalg.lstsq(A, couple, rcond=None)[0].reshape(n_arms, 3)
        expected = np.array([base_R_obj[i] @ m_obj[i] for i in range(n_arms)])
        np.testing.assert_allclose(moments, expected, atol=1e-9, rtol=0)
        np.testing.assert_allclose(moment_balance_residual(forces, moments, tcp_rot, grasps), 0.0, atol=1e-9)


def test_the_default_object_50_50_needs_no_moment_and_an_uneven_split_its_couple():
    desc = load_object_description(REPO / 'config' / 'object.yaml')
    grasps = [desc.grasps['left_arm'], desc.grasps['right_arm']]
    level = np.array([g.rotation for g in grasps])          # object level in both bases: base_R_tcp = obj_R_tcp
    G = desc.mass * 9.81
    half = np.array([[0.0, 0.0, G / 2], [0.0, 0.0, G / 2]])
    np.testing.assert_allclose(balancing_moments(half, level, grasps), 0.0, atol=1e-12)
    lam = 0.31
    uneven = np.array([[0.0, 0.0, lam * G], [0.0, 0.0, (1 - lam) * G]])
    m = balancing_moments(uneven, level, grasps)
    # grasps 0.15 m either side along y: the couple is 0.15 G (1 - 2 lambda) about +x, half per hand
    np.testing.assert_allclose(m.sum(axis=0), [0.15 * G * (1 - 2 * lam), 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(m[0], m[1], atol=1e-12)
    # without the moments the object is not in balance: that couple is what someone else held
    residual = moment_balance_residual(uneven, np.zeros((2, 3)), level, grasps)
    assert np.linalg.norm(residual) == pytest.approx(0.15 * G * (1 - 2 * lam), rel=1e-12)


def test_default_description_is_the_one_the_simulation_uses():
    from dual_arm_sim.config import load_config

    desc = load_object_description(REPO / 'config' / 'object.yaml')
    config = load_config()
    assert config.model.obj.mass == desc.mass
    for arm in config.model.arms:
        np.testing.assert_allclose(arm.grasp_position, desc.grasps[arm.name].position, atol=0)
        np.testing.assert_allclose(rpy_matrix(arm.grasp_rpy), desc.grasps[arm.name].rotation, atol=1e-12)


def test_rpy_matrix_is_fixed_axis_rz_ry_rx():
    rng = np.random.default_rng(3)
    for rpy in rng.uniform(-3, 3, (20, 3)):
        np.testing.assert_allclose(rpy_matrix(rpy), Rotation.from_euler('xyz', rpy).as_matrix(), atol=1e-12)


GRASP = yaml.safe_load((REPO / 'config' / 'object.yaml').read_text())['grasp']
GOOD = {'mass': 12.0, 'size': [0.2, 0.4, 0.12], 'grasp': GRASP,
        'grasps': {'left_arm': {'position': [0.0, 0.15, 0.075], 'rpy': [3.14159, 0, 0]}}}


def _gripper(**change):
    return {**GRASP, 'parallel_gripper': {**GRASP['parallel_gripper'], **change}}


@pytest.mark.parametrize('change, words', [
    ({'mass': 0.0}, 'mass'),
    ({'mass': float('nan')}, 'mass'),
    ({'size': [0.2, 0.4]}, 'size'),
    ({'grasps': {}}, 'grasps'),
    ({'grasps': {'left_arm': {'position': [0.0, 0.35, 0.075]}}}, 'does not stand on the object'),
    ({'grasps': {'left_arm': {'position': [0.0, 0.15, 0.11]}}}, 'does not stand on the object'),
    ({'grasps': {'left_arm': {'position': [0.0, 0.15, 0.0]}}}, 'does not stand on the object'),
    ({'grasp': {**GRASP, 'type': 'suction'}}, r'grasp\.type'),
    ({'grasp': _gripper(friction=0.0)}, r'parallel_gripper\.friction'),
    ({'grasp': _gripper(friction=-0.3)}, r'parallel_gripper\.friction'),
    ({'grasp': _gripper(grip_force=0.0)}, r'parallel_gripper\.grip_force'),
    ({'grasp': _gripper(grip_force=150.0)}, r'grip_force 150.0 N is above'),
    ({'grasp': _gripper(grip_force=500.0, grip_force_max=1000.0)},
     r"grip_force_max 1000.0 N is above the Franka Hand's datasheet maximum 140 N"),
    ({'grasp': _gripper(pad_size=[0.05, 0.02])}, r'pad_size'),
    ({'grasp': _gripper(colour='red')}, r'parallel_gripper: unknown key'),
    ({'grasp': _gripper(margin=1.0)}, r'parallel_gripper\.margin must be a number in \[0, 1\)'),
    ({'grasp': _gripper(margin=-0.1)}, r'parallel_gripper\.margin'),
    ({'grasp': {**GRASP, 'fixture': {**GRASP['fixture'], 'margin': 'wide'}}}, r'fixture\.margin'),
    ({'grasp': {**GRASP, 'fixture': {**GRASP['fixture'], 'margin': False}}}, r'fixture\.margin'),
    ({'grasp': {**GRASP, 'fixture': {'force_max': [1, 1, 1]}}}, r'fixture: missing key'),
    ({'grasp': {**GRASP, 'fixture': {'force_max': [1, 1, 1], 'moment_max': [1, 0, 1]}}}, r'fixture\.moment_max'),
    ({'grasps': {'left_arm': {'position': [0.0, 'a', 0.0]}}}, 'grasps.left_arm.position'),
    ({'grasps': {'left_arm': {'rpy': [0, 0, 0]}}}, 'grasps.left_arm'),
    ({'colour': 'red'}, 'unknown key'),
])
def test_bad_descriptions_name_the_key(change, words):
    with pytest.raises(ObjectDescriptionError, match=words):
        object_description_from_dict({**GOOD, **change})


def test_bad_files(tmp_path):
    with pytest.raises(ObjectDescriptionError, match='No such file'):
        load_object_description(tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('mass: [1, 2\n')
    with pytest.raises(ObjectDescriptionError, match='not valid YAML'):
        load_object_description(bad)


def test_bad_arguments_raise_the_package_errors():
    grasps = [Grasp(np.zeros(3), np.eye(3))] * 2
    with pytest.raises(capacity_core.InputShapeError, match='forces'):
        balancing_moments(np.zeros((3, 3)), np.array([np.eye(3)] * 2), grasps)
    with pytest.raises(capacity_core.InputShapeError, match='tcp_rotations'):
        balancing_moments(np.zeros((2, 3)), np.eye(3), grasps)
    with pytest.raises(capacity_core.NonFiniteInputError, match='forces'):
        balancing_moments(np.full((2, 3), np.nan), np.array([np.eye(3)] * 2), grasps)
    with pytest.raises(ValueError, match='allocation'):
        balancing_moments(np.zeros((2, 3)), np.array([np.eye(3)] * 2), grasps, allocation='lambda')


def test_the_grasp_margin_is_the_active_types():
    """grasp.<type>.margin: each type its own (config/object.yaml: fixture 0.1, parallel_gripper 0.3), the active
    type's in the spec; a section without one has DEFAULT_GRASP_MARGIN."""
    raw = yaml.safe_load((REPO / 'config' / 'object.yaml').read_text())
    assert raw['grasp']['fixture']['margin'] == 0.1 and raw['grasp']['parallel_gripper']['margin'] == 0.3
    assert object_description_from_dict(raw).grasp.margin == 0.1
    raw['grasp']['type'] = 'parallel_gripper'
    assert object_description_from_dict(raw).grasp.margin == 0.3
    del raw['grasp']['parallel_gripper']['margin']
    assert object_description_from_dict(raw).grasp.margin == capacity_core.grasp.DEFAULT_GRASP_MARGIN

"""Plant != model (dual_arm_sim.plant_mismatch): the simulated links and torque sensors differ from the URDF.

Oracles: the compiled model without the mismatch (the URDF's masses), the seed (the same draw twice), the torque
sensors without offsets (the same state read through link_torque), and the pinocchio URDF model the nodes use,
whose weighing of the braked box must now be off by about what was drawn, not exactly right.
"""
import dataclasses

import numpy as np
import pinocchio as pin
import pytest

import capacity_core
from dual_arm_sim.config import ConfigError, config_from_dict, load_config
from dual_arm_sim.plant_mismatch import PlantMismatch
from dual_arm_sim.simulation import DualArmSimulation
from dual_arm_sim.torque_sensor import link_torque

pytestmark = pytest.mark.slow


@pytest.fixture(scope='module')
def sims():
    cfg = load_config()
    return (DualArmSimulation(cfg, start_braked=True),
            DualArmSimulation(cfg.with_plant_mismatch(True), start_braked=True))


def test_the_links_are_drawn_within_bounds_from_the_seed(sims):
    nominal, mismatched = sims
    m = mismatched.config.plant_mismatch
    for arm, ids in mismatched.mismatch.bodies.items():
        assert len(ids) >= 8                     # seven links and the hand (and its fingers)
        ratio = mismatched.model.body_mass[ids] / nominal.model.body_mass[ids]
        assert np.all(np.abs(ratio - 1.0) <= m.link_mass) and np.abs(ratio - 1.0).max() > 0.2 * m.link_mass
        com = mismatched.model.body_ipos[ids] / np.where(nominal.model.body_ipos[ids] == 0.0, 1.0,
                                                         nominal.model.body_ipos[ids])
        assert np.all(np.abs(com[nominal.model.body_ipos[ids] != 0.0] - 1.0) <= m.link_com + 1e-12)
        offsets = mismatched.mismatch.sensor_offset[arm]
        assert np.all(np.abs(offsets) <= m.torque_sensor_offset) and np.abs(offsets).max() > 0.1
    # the object is not the arms': untouched; the derived subtree masses follow
    ob = nominal.built.object_body
    assert mismatched.model.body_mass[ob] == nominal.model.body_mass[ob]
    root = mismatched.built.arms['left_arm'].root_body
    ids = mismatched.mismatch.bodies['left_arm']
    assert mismatched.model.body_subtreemass[root] == pytest.approx(mismatched.model.body_mass[ids].sum())
    again = DualArmSimulation(mismatched.config, start_braked=True)
    assert np.array_equal(again.model.body_mass, mismatched.model.body_mass)
    other = DualArmSimulation(mismatched.config.with_plant_mismatch(True, seed=8), start_braked=True)
    assert not np.array_equal(other.model.body_mass, mismatched.model.body_mass)


def test_the_sensors_read_their_offsets_and_the_urdf_weighs_the_box_wrong(sims):
    _, sim = sims
    sim.step(300)
    robot = capacity_core.load_robot('panda')
    data = robot.create_data()
    st = sim.state()
    total = np.zeros(3)
    for name, arm in st.arms.items():
        index = sim.built.arms[name]
        true = link_torque(sim.model, sim.data, index.dof_adr, index.brake_eqs)
        np.testing.assert_allclose(arm.measured_torque - true, sim.mismatch.sensor_offset[name], atol=1e-12)
        J = pin.computeFrameJacobian(robot.model, data, arm.position, robot.tip_frame_id, pin.LOCAL_WORLD_ALIGNED)
        w, _ = capacity_core.measured_hand_wrench(J, arm.measured_torque, capacity_core.gravity_torque(
            robot, data, arm.position), 0.5)
        total += index.base_rotation @ w[:3]
    carried = sim.model.body_mass[sim.built.object_body] - st.operator_force[2] / 9.81
    error = np.linalg.norm(total) / 9.81 - carried
    assert 0.02 < abs(error) < 0.6, error       # the model's errors show, within what they can explain


@pytest.mark.parametrize('key, value, message', [
    ('link_mass', 0.9, 'plant_mismatch.link_mass'),
    ('torque_sensor_offset', -1.0, 'plant_mismatch.torque_sensor_offset'),
    ('seed', 1.5, 'plant_mismatch.seed'), ('enabled', 'yes', 'plant_mismatch.enabled'), ('mass', 1.0, 'unknown key')])
def test_bad_values_name_the_key(key, value, message):
    import yaml

    from capacity_testing import CONFIG

    raw = yaml.safe_load((CONFIG / 'sim.yaml').read_text())
    raw['plant_mismatch'][key] = value
    with pytest.raises(ConfigError, match=message):
        config_from_dict(raw, base_dir=str(CONFIG))
    assert dataclasses.asdict(PlantMismatch())['link_mass'] == 0.05

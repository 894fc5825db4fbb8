"""Two FR3s through the real-robot entry point: launch_scripts/run_capacity_nodes.sh with one URDF, joint
prefix, tip and base frame per arm (``ARGS_left_arm`` / ``ARGS_right_arm``, the README's franka_ros2 recipe).
The URDFs are FR3-named copies of the Panda's made here (franka_ros2's ``left_fr3_*`` / ``right_fr3_*``), the
drivers faked with FR3-named joint states. Each arm's capacity must equal the LP oracle on the Panda model at
its pose, in its FR3 base frame: the ``-p base_frame`` after the params file wins over the file's per-arm
section, and the load-sharing node splits the two."""
import re

import numpy as np
import pytest

from capacity_testing import REPO
from rosutil import READY, joint_state, panda_capacity_oracle

pytestmark = pytest.mark.slow
Q = {'left_arm': READY, 'right_arm': np.array([0.3, 0.4, -0.2, -1.6, 0.1, 2.2, 0.0])}


def _fr3_urdf(tmp_path, side):
    import capacity_core

    xml = open(capacity_core.load_robot('panda').urdf_path).read()
    renamed = re.sub(r'(name|link|joint)="panda_', rf'\1="{side}_fr3_', xml)
    assert 'panda_' not in re.findall(r'(?:name|link|joint)="([a-z]+_)', renamed)
    path = tmp_path / f'{side}_fr3.urdf'
    path.write_text(renamed)
    return path


def test_an_fr3_pair_through_run_capacity_nodes(ros, processes, tmp_path):
    from capacity_msgs.msg import ArmCapacity, LoadShare
    from sensor_msgs.msg import JointState

    env = {}
    for arm in Q:
        side = arm.split('_')[0]
        env[f'ARGS_{arm}'] = (f'-p urdf_path:={_fr3_urdf(tmp_path, side)} -p joint_prefix:={side}_fr3_ '
                              f'-p tip_frame:={side}_fr3_hand_tcp -p base_frame:={side}_fr3_link0')
    processes.start(REPO / 'launch_scripts' / 'run_capacity_nodes.sh', name='run_capacity_nodes', env=env)
    capacities = {arm: ros.collect(ArmCapacity, f'/{arm}/capacity') for arm in Q}
    shares = ros.collect(LoadShare, '/load_share')
    pubs = {arm: ros.node.create_publisher(JointState, f'/{arm}/joint_states', 10) for arm in Q}
    for pub in pubs.values():
        ros.wait_for_subscribers(pub, timeout=60.0)
    names = {arm: [f'{arm.split("_")[0]}_fr3_joint{i}' for i in range(1, 8)] for arm in Q}

    def publish():
        for arm, pub in pubs.items():
            pub.publish(joint_state(ros.node, names[arm], Q[arm]))

    ros.node.create_timer(0.01, publish)
    assert ros.spin_until(lambda: sum(not s.stale for s in shares) >= 5, 60.0), processes.dump()
    oracle = {arm: panda_capacity_oracle(q)[0][0] for arm, q in Q.items()}
    for arm, received in capacities.items():
        last = received[-1]
        assert last.header.frame_id == f'{arm.split("_")[0]}_fr3_link0', last.header.frame_id
        assert last.max_force == pytest.approx(oracle[arm], abs=1e-6)
        assert last.limiting_joint in names[arm] and last.arm == arm
    # the split of the two: with the object description's grasps (the script passes config/object.yaml) each
    # arm's capacity at the hand moments it is commanded, at most its pure vertical capacity; lambda = f / sum f
    split = [s for s in shares if not s.stale][-1]
    f = np.array(split.capacities)
    assert np.all(f > 0.0) and np.all(f <= np.array([oracle[arm] for arm in Q]) + 1e-6), (f, oracle)
    np.testing.assert_allclose(split.shares, f / f.sum(), atol=1e-9)
    assert sum(split.setpoints) == pytest.approx(12.0 * 9.81, abs=1e-6)
    assert abs(oracle['left_arm'] - oracle['right_arm']) > 5.0      # the arms told apart by their numbers

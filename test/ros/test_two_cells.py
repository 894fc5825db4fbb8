"""Two cells side by side in one ROS domain: per cell, both arms' capacity_node and the load_sharing_node,
started with the shipped params files under ``-r __ns:=/cell_a`` / ``/cell_b`` (the files' ``/**`` keys must
still apply), driven by faked joint states at different configurations per cell. Each cell's LoadShare and
setpoints must be computed from its own arms only: the capacities equal the oracle at that cell's
configurations (which differ by 10-40 N between the cells), and nothing appears on the root namespace's
topics."""
import numpy as np
import pytest

from capacity_testing import CONFIG
from rosutil import PANDA_JOINTS, READY, joint_state, panda_capacity_oracle

pytestmark = pytest.mark.slow

ARMS = ('left_arm', 'right_arm')
G = 12.0 * 9.81
CONFIGS = {   # cell -> arm -> q
    'cell_a': {'left_arm': READY, 'right_arm': np.array([0.2, 0.6, 0.0, -1.2, 0.0, 1.9, 0.8])},
    'cell_b': {'left_arm': np.array([0.3, 0.4, -0.2, -1.6, 0.1, 2.2, 0.0]),
               'right_arm': np.array([-0.3, 0.1, 0.2, -2.2, 0.0, 2.4, 0.5])},
}


def test_two_cells_in_one_domain_do_not_cross_talk(ros, processes):
    from capacity_msgs.msg import LoadShare
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState

    oracle = {cell: {arm: panda_capacity_oracle(q)[0][0] for arm, q in arms.items()} for cell, arms in CONFIGS.items()}
    # the cells must be told apart by their numbers
    assert min(abs(oracle['cell_a'][a] - oracle['cell_b'][a]) for a in ARMS) > 5.0, oracle
    for cell in CONFIGS:
        for arm in ARMS:
            processes.ros2_run('capacity_ros', 'capacity_node', '-r', f'__ns:=/{cell}/{arm}',
                               '--params-file', str(CONFIG / 'capacity.yaml'), name=f'capacity_{cell}_{arm}')
        processes.ros2_run('capacity_ros', 'load_sharing_node', '-r', f'__ns:=/{cell}',
                           '--params-file', str(CONFIG / 'load_sharing.yaml'), '-p', 'object_mass:=12.0',
                           name=f'load_sharing_{cell}')
    shares = {cell: ros.collect(LoadShare, f'/{cell}/load_share') for cell in CONFIGS}
    setpoints = {(cell, arm): ros.collect(WrenchStamped, f'/{cell}/{arm}/force_setpoint')
                 for cell in CONFIGS for arm in ARMS}
    root_shares = ros.collect(LoadShare, '/load_share')
    pubs = {(cell, arm): ros.node.create_publisher(JointState, f'/{cell}/{arm}/joint_states', 10)
            for cell in CONFIGS for arm in ARMS}
    for pub in pubs.values():
        ros.wait_for_subscribers(pub, timeout=30.0)

    def publish():
        for (cell, arm), pub in pubs.items():
            pub.publish(joint_state(ros.node, PANDA_JOINTS, CONFIGS[cell][arm]))

    ros.node.create_timer(0.01, publish)
    assert ros.spin_until(lambda: all(len(s) > 20 for s in shares.values()), 40.0), processes.dump()
    for cell, received in shares.items():
        f = np.array([oracle[cell][arm] for arm in ARMS])
        fresh = [s for s in received[-10:] if not s.stale]
        assert fresh, (cell, received[-1])
        last = fresh[-1]
        np.testing.assert_allclose(last.capacities, f, atol=1e-6, err_msg=cell)
        np.testing.assert_allclose(last.shares, f / f.sum(), atol=1e-9, err_msg=cell)
        assert sum(last.setpoints) == pytest.approx(G, abs=1e-9)
        for arm, share in zip(ARMS, last.shares):
            got = setpoints[(cell, arm)]
            assert got, (cell, arm)
            # the setpoint of one of the last splits: lambda_i G, vertical
            assert any(abs(w.wrench.force.z - share * G) < 1e-6 for w in got[-10:]), (cell, arm, got[-1].wrench.force)
            assert got[-1].header.frame_id == f'{arm.split("_")[0]}_panda_link0'   # the /** + per-arm sections
    assert root_shares == [], 'a cell published on the root namespace'

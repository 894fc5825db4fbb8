"""Helpers for the node integration tests: messages, oracles, process start-up."""
import numpy as np
from scipy.optimize import linprog

from capacity_testing import CONFIG

PANDA_JOINTS = [f'panda_joint{i}' for i in range(1, 8)]
READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


def joint_state(node, names, positions, stamp=None, velocities=()):
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.header.stamp = (stamp or node.get_clock().now()).to_msg()
    msg.name = list(names)
    msg.position = [float(v) for v in positions]
    msg.velocity = [float(v) for v in velocities]
    return msg


def lp_vertical_force(J, g, tau_min, tau_max, direction=(0.0, 0.0, 1.0)):
    """Oracle: max and min s such that tau_min <= g + J^T (s d) <= tau_max, by linear programming."""
    a = J.T @ np.asarray(direction)
    A = np.concatenate([a, -a])[:, None]
    b = np.concatenate([tau_max - g, g - tau_min])
    hi = linprog([-1.0], A_ub=A, b_ub=b, bounds=[(None, None)], method='highs')
    lo = linprog([1.0], A_ub=A, b_ub=b, bounds=[(None, None)], method='highs')
    assert hi.status == 0 and lo.status == 0
    return -hi.fun, lo.fun


def panda_capacity_oracle(q):
    """(max, min) vertical force of the Panda at q: pinocchio J and g, then the LP oracle."""
    import capacity_core

    robot = capacity_core.load_robot('panda')
    data = robot.model.createData()
    J = capacity_core.task_jacobian(robot, data, q)
    g = capacity_core.gravity_torque(robot, data, q)
    return lp_vertical_force(J, g, robot.tau_min, robot.tau_max), robot


def start_capacity_node(processes, arm, *ros_args):
    return processes.ros2_run('capacity_ros', 'capacity_node', '-r', f'__ns:=/{arm}',
                              '--params-file', str(CONFIG / 'capacity.yaml'), *ros_args,
                              name=f'capacity_node_{arm}')


def start_load_sharing_node(processes, *ros_args):
    return processes.ros2_run('capacity_ros', 'load_sharing_node',
                              '--params-file', str(CONFIG / 'load_sharing.yaml'), *ros_args)


def diagnostics_matching(arrays, text):
    return [s for a in arrays for s in a.status if text in s.message]

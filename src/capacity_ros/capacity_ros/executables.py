"""The executables of capacity_ros (setup.py's console_scripts): each makes Ctrl-C a quiet stop before
it imports its node's module (numpy, pinocchio, rclpy: about a second), see node_runtime.signals."""
from node_runtime.signals import run_main


def capacity_node():
    return run_main('capacity_ros.capacity_node')


def load_sharing_node():
    return run_main('capacity_ros.load_sharing_node')


def polytope_markers():
    return run_main('capacity_ros.polytope_markers')


def pair_polytope_markers():
    return run_main('capacity_ros.pair_polytope_markers')


def posture_node():
    return run_main('capacity_ros.posture_node')

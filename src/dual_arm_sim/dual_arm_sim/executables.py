"""The executable of dual_arm_sim (setup.py's console_scripts): Ctrl-C is a quiet stop before it imports
the simulation (MuJoCo, numpy, rclpy: a second or more), see node_runtime.signals."""
from node_runtime.signals import run_main


def dual_panda_sim():
    return run_main('dual_arm_sim.dual_panda_sim')

"""The executables of capacity_bringup (setup.py's console_scripts): each makes Ctrl-C a quiet stop
before it imports its module (numpy, matplotlib, rclpy: about a second), see node_runtime.signals."""
from node_runtime.signals import run_main, run_tool


def run_experiment():
    return run_main('capacity_bringup.experiment')


def capacity_check():
    return run_main('capacity_bringup.capacity_check')


def bag_recorder():
    return run_main('capacity_bringup.bag_recorder')


def replay():
    return run_main('capacity_bringup.replay')


def plot_run():
    return run_tool('capacity_bringup.plot')


def plot_polytopes():
    return run_tool('capacity_bringup.plot_polytopes')


def render_run():
    return run_tool('capacity_bringup.render')


def max_mass():
    return run_tool('capacity_bringup.max_mass')



def compose():
    """Several nodes in one process (node_runtime.compose; run_experiment's chain and observers)."""
    return run_main('node_runtime.compose')

"""The executables of capacity_maps (setup.py's console_scripts): each makes Ctrl-C a quiet stop before it
imports its module (numpy, xarray, matplotlib: about a second), see node_runtime.signals."""
from node_runtime.signals import run_tool


def capacity_map():
    return run_tool('capacity_maps.cli')

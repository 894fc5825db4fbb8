"""The dual-arm experiment and its tooling: orchestration, bags, analysis, plots, video, capacity checks.

Top of the dependency chain: it imports ``capacity_core``, ``capacity_ros``'s messages and the simulated
robot ``dual_arm_sim``; none of them import it.
"""

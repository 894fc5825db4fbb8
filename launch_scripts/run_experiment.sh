#!/usr/bin/env bash
# The product's main job: the simulated dual-arm experiment of Skuric et al. (ICRA 2021).
# Sets up the workspace on first use, then runs the MuJoCo simulation of two torque-controlled Pandas
# carrying 12 kg with both capacity nodes and the load-sharing node, for the adaptive strategy and the
# constant 50/50 baseline; records a bag per strategy, plots Fig. 3, writes summary.md/json.
# Usage: launch_scripts/run_experiment.sh [--scenario FILE] [--strategy adaptive|constant|both]
#                                         [--mass KG] [--out DIR] [--duration S]   (--help for all)
set -euo pipefail
# The set-up and the workspace environment; Ctrl-C during them: a clean stop (exit 0). Then the
# orchestrator stops its processes itself.
SETUP_OUTPUT=/dev/stdout
# shellcheck source=node_group.sh
source "$(dirname "${BASH_SOURCE[0]}")/node_group.sh"
exec ros2 run capacity_bringup run_experiment "$@"

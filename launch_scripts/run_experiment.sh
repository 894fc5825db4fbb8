#!/usr/bin/env bash
# The product's main job: the simulated dual-arm experiment of Skuric et al. (ICRA 2021).
# Sets up the workspace on first use, then runs the MuJoCo simulation of two torque-controlled Pandas
# carrying 12 kg with both capacity nodes and the load-sharing node, for the adaptive strategy and the
# constant 50/50 baseline; records a bag per strategy, plots Fig. 3, writes summary.md/json.
# Usage: launch_scripts/run_experiment.sh [--scenario FILE] [--strategy adaptive|constant|both]
#                                         [--mass KG] [--out DIR] [--duration S]   (--help for all)
set -euo pipefail
trap 'exit 0' INT TERM HUP   # first, before any command: a Ctrl-C before node_group.sh's own trap is a clean
                             # stop too (untrapped, bash drops a SIGINT whose foreground child exits normally)
# The set-up and the workspace environment, then the orchestrator as the one member of a node group:
# a Ctrl-C at any moment reaches this script, which passes it on (the orchestrator then stops its own
# processes) and exits 0; otherwise the script exits with the orchestrator's code.
SETUP_OUTPUT=/dev/stdout
# shellcheck source=node_group.sh
source "$(dirname "${BASH_SOURCE[0]}")/node_group.sh"
start_node ros2 run capacity_bringup run_experiment "$@"
wait_group

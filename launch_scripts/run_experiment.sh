#!/usr/bin/env bash
# The product's main job: the simulated dual-arm experiment of Skuric et al. (ICRA 2021).
# Sets up the workspace on first use, then runs the MuJoCo simulation of two torque-controlled Pandas
# carrying 12 kg with both capacity nodes and the load-sharing node, for the adaptive strategy and the
# constant 50/50 baseline; records a bag per strategy, plots Fig. 3, writes summary.md/json.
# Usage: launch_scripts/run_experiment.sh [--scenario FILE] [--strategy adaptive|constant|both]
#                                         [--mass KG] [--out DIR] [--duration S]   (--help for all)
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST   # network rule: DDS never leaves loopback
"$ROOT/launch_scripts/setup.sh"
set +u
# shellcheck disable=SC1091
source "$ROOT/capacity_ws/setup.bash"
set -u
exec ros2 run capacity_bringup run_experiment "$@"

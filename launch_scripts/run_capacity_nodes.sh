#!/usr/bin/env bash
# Starts the capacity node of each arm and the load-sharing node with the YAML in config/, so a user
# with real robot drivers only adds their /<arm>/joint_states. Ctrl-C stops all of them cleanly.
# Usage: launch_scripts/run_capacity_nodes.sh [--ros-args ...]     (passed to every node)
#   e.g. launch_scripts/run_capacity_nodes.sh --ros-args -p use_sim_time:=true
# Environment: ARMS (default "left_arm right_arm", must match config/load_sharing.yaml's arms),
#   OBJECT (default config/object.yaml: the carried object and how the hands hold it),
#   CELL (default none: the root namespace): the cell's namespace, e.g. CELL=cell_b starts
#   /cell_b/left_arm/capacity_node ... and /cell_b/load_sharing_node on /cell_b/<arm>/joint_states: two
#   cells share one ROS domain (the README's "Two cells"),
#   ARGS_<arm> (e.g. ARGS_left_arm, default none): --ros-args rules for that arm's capacity node only, split on
#   spaces (no quoting), e.g. a franka_ros2 FR3 pair (the README's "Your own robot"):
#     ARGS_left_arm="-p urdf_path:=/path/left_fr3.urdf -p joint_prefix:=left_fr3_ -p tip_frame:=left_fr3_hand_tcp
#                    -p base_frame:=left_fr3_link0" ARGS_right_arm="..." launch_scripts/run_capacity_nodes.sh
# Each capacity node gets config/capacity.yaml, then its ARGS_<arm>, then the command line's rules: a later -p
# wins, over the file's per-arm sections too (the file lists them before its /** section).
set -euo pipefail
trap 'exit 0' INT TERM HUP   # first, before any command: a Ctrl-C before node_group.sh's own trap is a clean
                             # stop too (untrapped, bash drops a SIGINT whose foreground child exits normally)
# shellcheck source=node_group.sh
source "$(dirname "${BASH_SOURCE[0]}")/node_group.sh"
cell=${CELL:+/${CELL#/}}
cell_ns=()
[ -z "$cell" ] || cell_ns=(-r "__ns:=$cell")

for arm in ${ARMS:-left_arm right_arm}; do
    arm_var="ARGS_$arm"
    read -r -a arm_args <<< "${!arm_var:-}"
    start_node ros2 run capacity_ros capacity_node --ros-args -r __ns:="$cell/$arm" \
        --params-file "$ROOT/config/capacity.yaml" "${arm_args[@]}" "$@"
done
# The object description (the grasps: balancing hand moments, the grasp wrench set) the simulation was verified
# with; OBJECT=path/to/yours.yaml for your own object and grasps (a later -p object_description:=... also wins).
start_node ros2 run capacity_ros load_sharing_node --ros-args "${cell_ns[@]}" \
    --params-file "$ROOT/config/load_sharing.yaml" -p "object_description:=${OBJECT:-$ROOT/config/object.yaml}" "$@"
wait_group   # one node ended (or failed at start-up): stop the others

#!/usr/bin/env bash
# The simulated robots plus the capacity chain, by hand, in sim time: dual_panda_sim (MuJoCo, two
# torque-controlled Pandas; free run at real time by default), both capacity nodes and the
# load-sharing node, all with use_sim_time:=true. Ctrl-C (or SIGTERM) stops every one of them, exit 0.
# Usage: launch_scripts/run_sim.sh [--ros-args ...]          (sim parameters, passed to dual_panda_sim)
#   e.g. launch_scripts/run_sim.sh --ros-args -p duration:=5.0            (exits after 5 s of sim time)
#        launch_scripts/run_sim.sh --ros-args -p real_time_factor:=0.5 -p scenario:=config/scenarios/far_reach.yaml
# Environment: CHAIN_ARGS (extra --ros-args for the capacity/load-sharing nodes, e.g.
#   CHAIN_ARGS="-p strategy:=constant"), NO_CHAIN=1 (the sim alone: bring your own nodes), CELL (the cell's
#   namespace, e.g. CELL=cell_b: /cell_b/left_arm/joint_states ...; /clock stays global, so one simulated
#   cell per ROS domain).
# The sim runs until its duration (default: the scenario's; -p duration:=0: until Ctrl-C) and then
# stops the others. Topics: see the README's Interface table.
set -euo pipefail
trap 'exit 0' INT TERM HUP   # first, before any command: a Ctrl-C before node_group.sh's own trap is a clean
                             # stop too (untrapped, bash drops a SIGINT whose foreground child exits normally)
# shellcheck source=node_group.sh
source "$(dirname "${BASH_SOURCE[0]}")/node_group.sh"
cd "$ROOT"
sim_args=()
if [ $# -gt 0 ]; then
    [ "$1" = "--ros-args" ] || { echo "usage: launch_scripts/run_sim.sh [--ros-args -p name:=value ...]" >&2; exit 2; }
    shift
    sim_args=("$@")
fi
read -r -a chain_args <<< "${CHAIN_ARGS:-}"
cell=${CELL:+/${CELL#/}}
cell_ns=()
[ -z "$cell" ] || cell_ns=(-r "__ns:=$cell")
# The capacity nodes tick on the joint states' stamps (stamp_grid: one per 25 ms of sim time, from the
# sample of that time; the sim's 200 Hz samples fall on it), not on a timer of the /clock, whose messages
# a loaded machine delivers in bunches (20, 30, 35 ms apart).

STOP_FIRST_ALONE=1   # the sim first (it stops publishing), then the chain
start_node ros2 run dual_arm_sim dual_panda_sim --ros-args "${cell_ns[@]}" "${sim_args[@]}"
if [ "${NO_CHAIN:-0}" != 1 ]; then
    for arm in ${ARMS:-left_arm right_arm}; do
        start_node ros2 run capacity_ros capacity_node --ros-args -r __ns:="$cell/$arm" \
            --params-file "$ROOT/config/capacity.yaml" -p use_sim_time:=true -p trigger:=stamp_grid "${chain_args[@]}"
    done
    # the object description the sim uses (config/sim.yaml's object): grasps for the hand moments
    start_node ros2 run capacity_ros load_sharing_node --ros-args "${cell_ns[@]}" --params-file "$ROOT/config/load_sharing.yaml" \
        -p use_sim_time:=true -p object_description:="$ROOT/config/object.yaml" "${chain_args[@]}"
fi
wait_group   # the sim finished (or a node failed at start-up): stop the others

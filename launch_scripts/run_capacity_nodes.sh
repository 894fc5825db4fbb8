#!/usr/bin/env bash
# Starts the capacity node of each arm and the load-sharing node with the YAML in config/, so a user
# with real robot drivers only adds their /<arm>/joint_states. Ctrl-C stops all of them cleanly.
# Usage: launch_scripts/run_capacity_nodes.sh [--ros-args ...]     (passed to every node)
#   e.g. launch_scripts/run_capacity_nodes.sh --ros-args -p use_sim_time:=true
# Environment: ARMS (default "left_arm right_arm", must match config/load_sharing.yaml's arms).
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST   # network rule: DDS never leaves loopback
"$ROOT/launch_scripts/setup.sh" >/dev/null
set +u
# shellcheck disable=SC1091
source "$ROOT/capacity_ws/setup.bash"
set -u

pids=()
stop() {
    trap - INT TERM
    kill -INT "${pids[@]}" 2>/dev/null || true
    wait "${pids[@]}" 2>/dev/null || true
}
trap 'stop; exit 0' INT TERM   # Ctrl-C: a clean stop of every node
for arm in ${ARMS:-left_arm right_arm}; do
    ros2 run capacity_ros capacity_node --ros-args -r __ns:=/"$arm" \
        --params-file "$ROOT/config/capacity.yaml" "$@" &
    pids+=($!)
done
ros2 run capacity_ros load_sharing_node --ros-args --params-file "$ROOT/config/load_sharing.yaml" "$@" &
pids+=($!)
rc=0
wait -n "${pids[@]}" || rc=$?   # one node ended (or failed at start-up): stop the others
stop
exit "$rc"

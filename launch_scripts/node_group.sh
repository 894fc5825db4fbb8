# Sourced (not run) by the scripts that start a group of nodes (run_sim.sh, run_capacity_nodes.sh), after
# their `set -euo pipefail`: the workspace environment, loopback-only discovery, and the group's life cycle.
#   start_node CMD ...   run CMD in the background as one member of the group
#   wait_group           wait until one member ends (the sim's duration, or a node failing at start-up),
#                        stop the others, exit with the code of the one that ended
# Ctrl-C or SIGTERM stops every member (SIGINT, each one's clean shutdown) and exits 0. With
# STOP_FIRST_ALONE=1 the first member is stopped, and waited for, before the others (the sim stops
# publishing before the chain that consumes it goes).
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST   # network rule: DDS never leaves loopback
"$ROOT/launch_scripts/setup.sh" >/dev/null
set +u
# shellcheck disable=SC1091
source "$ROOT/capacity_ws/setup.bash"
set -u

group_pids=()

start_node() {
    "$@" &
    group_pids+=($!)
}

stop_group() {
    trap - INT TERM
    [ ${#group_pids[@]} -gt 0 ] || return 0
    if [ "${STOP_FIRST_ALONE:-0}" = 1 ]; then
        kill -INT "${group_pids[0]}" 2>/dev/null || true
        wait "${group_pids[0]}" 2>/dev/null || true
    fi
    kill -INT "${group_pids[@]}" 2>/dev/null || true
    wait "${group_pids[@]}" 2>/dev/null || true
}

wait_group() {
    local rc=0
    wait -n "${group_pids[@]}" || rc=$?
    stop_group
    exit "$rc"
}

trap 'stop_group; exit 0' INT TERM   # Ctrl-C / SIGTERM: a clean stop of every node

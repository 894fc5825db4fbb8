# Sourced (not run) by the scripts that start a group of nodes (run_sim.sh, run_capacity_nodes.sh) or one
# (run_experiment.sh), after their `set -euo pipefail`: the workspace environment (set up by setup.sh),
# loopback-only discovery, and the group's life cycle.
#   start_node CMD ...   run CMD in the background as one member of the group
#   wait_group           wait until one member ends (the sim's duration, or a node failing at start-up),
#                        stop the others, exit with the code of the one that ended
# Ctrl-C or SIGTERM, at any moment, stops every member (SIGINT, each one's clean shutdown) and exits 0.
# Each member runs in a process group of its own (job control), with SIGINT at its default (a
# background job of a script without job control would ignore it): a terminal's Ctrl-C reaches this
# script alone, which stops the members, in order. With STOP_FIRST_ALONE=1 the first member is
# stopped, and waited for, before the others (the sim stops publishing before the chain that
# consumes it goes).
# If this script itself is killed (SIGKILL), its members are not left running in their own process groups: each
# gets SIGTERM when the script dies (the kernel's parent-death signal, set by setpriv before it execs the member;
# kept across the member's own execs). SIGABRT (a supervisor that gave up waiting for the stop) is passed on to
# the members, whose faulthandlers write their stacks into the output: where a stop hung.
group_pids=()

start_node() {
    set -m
    "${member_prefix[@]}" "$@" &
    group_pids+=($!)
    set +m
}

stop_group() {
    trap '' INT TERM HUP   # a second Ctrl-C does not cut the stop short
    if [ -n "${setup_pid:-}" ]; then
        kill -TERM -- "-$setup_pid" 2>/dev/null || true
        wait "$setup_pid" 2>/dev/null || true
    fi
    [ ${#group_pids[@]} -gt 0 ] || return 0
    if [ "${STOP_FIRST_ALONE:-0}" = 1 ]; then
        kill -INT "${group_pids[0]}" 2>/dev/null || true
        wait "${group_pids[0]}" 2>/dev/null || true
    fi
    kill -INT "${group_pids[@]}" 2>/dev/null || true
    wait "${group_pids[@]}" 2>/dev/null || true
}

abort_group() {
    # SIGABRT: a supervisor gave up waiting for this script to stop (stop_process_groups, after its timeout). Pass it
    # on, so that each member's faulthandler writes where the member hangs into the shared output before it dies,
    # then end as aborted (the members' own SIGABRT would not reach them: each runs in a process group of its own).
    # One member at a time, 0.2 s apart: the stacks of several at once interleave in the output, unreadable.
    trap '' INT TERM HUP ABRT
    local pid
    for pid in "${group_pids[@]}"; do
        kill -ABRT "$pid" 2>/dev/null && sleep 0.2
    done
    exit 134
}

wait_group() {
    local rc=0
    wait -n "${group_pids[@]}" || rc=$?
    stop_group
    exit "$rc"
}

trap 'stop_group; exit 0' INT TERM HUP   # before the set-up: a Ctrl-C during it is a clean stop too
trap abort_group ABRT
case "$(setpriv --help 2>/dev/null || true)" in   # no pipe: under pipefail grep -q could SIGPIPE setpriv
    *--pdeathsig*) member_prefix=(setpriv --pdeathsig TERM) ;;
    *) member_prefix=() ;;
esac
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST   # network rule: DDS never leaves loopback
# The set-up in a process group of its own too: a Ctrl-C stops it with SIGTERM (its Pythons end without
# a KeyboardInterrupt traceback). One at a time (two scripts started together would both rewrite
# capacity_ws/setup.bash). Its output: SETUP_OUTPUT (default /dev/null).
set -m
flock "$ROOT/capacity_ws/.setup.lock" "$ROOT/launch_scripts/setup.sh" >"${SETUP_OUTPUT:-/dev/null}" &
setup_pid=$!
set +m
wait "$setup_pid"
setup_pid=
set +u
export COLCON_PYTHON_EXECUTABLE="$ROOT/launch_scripts/python_signals_held"
# shellcheck disable=SC1091
source "$ROOT/capacity_ws/setup.bash"
unset COLCON_PYTHON_EXECUTABLE
set -u

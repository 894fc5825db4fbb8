#!/usr/bin/env bash
# Sets up the workspace on first use (launch_scripts/setup.sh), then runs every test of the suite.
# Usage: launch_scripts/run_tests.sh [pytest args ...]     e.g. launch_scripts/run_tests.sh -k core -x
#
# The whole suite (no arguments, or only --durations=N) runs as CAPACITY_TEST_SHARDS (default 3) pytest
# processes in parallel, each with its own ROS domain, each claiming whole test files, the longest first, from
# a queue they share as it becomes free (test/conftest.py --shard-queue): many tests wait on processes, DDS and
# timeouts part of the time, so three fill two cores (measured on a fresh clone, 2 cores, idle: 493 s wall with 2
# shards, 324 s with 3). Every test runs in exactly one shard; each shard's report is printed when all are done.
# With other arguments (a selection) it is one pytest process, unless CAPACITY_TEST_SHARDS is set.
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST   # network rule: DDS never leaves loopback
"$ROOT/launch_scripts/setup.sh"
set +u
# shellcheck disable=SC1091
source "$ROOT/capacity_ws/setup.bash"
set -u
cd "$ROOT/test"
shards=${CAPACITY_TEST_SHARDS:-3}
if [ -z "${CAPACITY_TEST_SHARDS:-}" ]; then
    for arg in "$@"; do
        case $arg in
            --durations=*) ;;
            *) shards=1 ;;
        esac
    done
fi
if [ "$shards" -le 1 ]; then
    exec python -m pytest "$@"
fi
logs=$(mktemp -d)
trap 'rm -rf "$logs"' EXIT
base=$(( (RANDOM % 60) + 30 ))     # ROS domains base .. base+shards-1, as capacity_testing's 30..99
start=$SECONDS
pids=()
# A shard that hangs (a test waiting forever) is stopped after CAPACITY_SHARD_TIMEOUT s (default 45 min) with
# SIGINT, so pytest prints where it was, then SIGKILL 60 s later: the run fails in bounded time, not at CI's limit.
shard_timeout=${CAPACITY_SHARD_TIMEOUT:-2700}
# --shard-queue=DIR in one word: as two, pytest takes an existing DIR for a test path and its rootdir
for ((i = 0; i < shards; i++)); do
    ROS_DOMAIN_ID=$((base + i)) timeout --signal=INT --kill-after=60 "$shard_timeout" \
        python -m pytest --shard-queue="$logs/queue" "$@" > "$logs/$i.log" 2>&1 &
    pids+=($!)
done
status=0
for ((i = 0; i < shards; i++)); do
    code=0
    wait "${pids[$i]}" || code=$?
    # 5: no test collected in this shard (a small selection split in shards); an empty run fails below
    [ "$code" = 0 ] || [ "$code" = 5 ] || status=1
    if [ "$code" = 124 ]; then
        echo "run_tests.sh: shard $i/$shards stopped after $shard_timeout s: a test hung (where: the end of its log below)"
    fi
    echo "================================ shard $i/$shards (exit $code) ================================"
    cat "$logs/$i.log"
done
# Tests that kill nodes (SIGKILL, the faults tests) leave their Fast DDS shared-memory segments in /dev/shm (~0.5 MB
# each; ~290 after a day of runs here): remove those of dead processes (Fast DDS's own tool; segments in use stay), so
# repeated runs do not fill a small /dev/shm (64 MB in a default Docker container), where SHM would fail over to UDP.
if command -v fastdds >/dev/null; then
    timeout 30 fastdds shm clean 2>&1 | sed -n 's/^\([0-9]* zombie segments cleaned\)$/run_tests.sh: \1 (\/dev\/shm)/p' || true
fi
passed=$( (grep -h -o -E "[0-9]+ passed" "$logs"/*.log || true) | awk '{s += $1} END {print s + 0}')
failed=$( (grep -h -o -E "[0-9]+ (failed|error)" "$logs"/*.log || true) | awk '{s += $1} END {print s + 0}')
[ "$passed" -gt 0 ] || status=1
echo "run_tests.sh: $shards shards, $passed passed, $failed failed or errors in total, $((SECONDS - start)) s wall; exit $status"
exit $status

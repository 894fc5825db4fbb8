#!/usr/bin/env bash
# Sets up the workspace on first use (launch_scripts/setup.sh), then runs every test of the suite.
# Usage: launch_scripts/run_tests.sh [pytest args ...]     e.g. launch_scripts/run_tests.sh -k core -x
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST   # network rule: DDS never leaves loopback
"$ROOT/launch_scripts/setup.sh"
set +u
# shellcheck disable=SC1091
source "$ROOT/capacity_ws/setup.bash"
set -u
cd "$ROOT/test"
exec python -m pytest "$@"

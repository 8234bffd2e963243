#!/usr/bin/env bash
# The test command: sets up the environment, then runs every test.
#
# Without arguments the tests that start no ROS nodes run first, on every core
# (pytest-xdist); then the tests over DDS (marker `dds`: real-time flights that
# must not share the cores with other tests) run one at a time.  Both print their
# 15 slowest tests.  With arguments, one pytest run over `test` with them.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
cd "$repo"
source scripts/env.sh
set -euo pipefail
pytest=(python -m pytest -q -rs -p no:cacheprovider --durations=15)
if [ $# -gt 0 ]; then
  exec "${pytest[@]}" test "$@"
fi
status=0
"${pytest[@]}" -n "${MRAC_TEST_WORKERS:-auto}" -m "not dds" test || status=$?
"${pytest[@]}" -m dds test || status=$?
exit "$status"

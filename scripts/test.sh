#!/usr/bin/env bash
# The test command: sets up the environment, then runs every test.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
cd "$repo"
source scripts/env.sh
set -euo pipefail
python -m pytest -q -p no:cacheprovider --durations=15 test "$@"

#!/usr/bin/env bash
# The main job: flies the thesis experiment over ROS 2 (adaptation off, then on),
# records both flights and writes demo_output/ with the report and figures.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
cd "$repo"
source scripts/env.sh
set -euo pipefail
python -m mrac_altitude demo --out "${1:-demo_output}"

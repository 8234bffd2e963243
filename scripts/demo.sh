#!/usr/bin/env bash
# The main job: the thesis scenario with and without the adaptive term.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
cd "$repo"
source scripts/env.sh
set -euo pipefail
out="${1:-demo_output}"
mkdir -p "$out"
python -m mrac_altitude.simulate config/scenarios/thesis.yaml --adaptation off \
  --csv "$out/sim_adaptation_off.csv" --plot "$out/sim_adaptation_off.png"
python -m mrac_altitude.simulate config/scenarios/thesis.yaml --adaptation on \
  --csv "$out/sim_adaptation_on.csv" --plot "$out/sim_adaptation_on.png"

#!/usr/bin/env bash
# The main job: set up (idempotent), fly the paper's drive closed loop in simulation through the
# supervisor (lift off, hover, 1.1 m/s, cruise, brake, hover, land), record a bag, and turn it
# into the paper-style figures and a summary table.  The run folder is named at the end.
#   ./scripts/demo.sh [scenario] [real-time factor]     defaults: paper_closed_loop 0
# (0: as fast as the graph answers; in lockstep every factor flies the same flight)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SCENARIO="${1:-paper_closed_loop}"
RTF="${2:-0}"
bash "$ROOT/scripts/setup.sh"
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"          # DDS stays on localhost unless you chose otherwise
cd "$ROOT"
RUN="runs/${SCENARIO}_$(date +%Y%m%d_%H%M%S)"
scenario "$SCENARIO" --real-time-factor "$RTF" --run-dir "$RUN"
report "$RUN/bag" --out "$RUN/report"
echo
cat "$RUN/report/summary.md"
echo
echo "run folder: $RUN  (bag: $RUN/bag, figures and summary: $RUN/report/)"

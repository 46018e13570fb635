#!/usr/bin/env bash
# Set up (idempotent) and run the whole test suite.  Extra arguments go to pytest.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
cd "$ROOT"
# PMEDS_TEST_WORKERS=2 runs two pytest-xdist workers, whole files each (the fault tests share
# a module-scoped graph): about 13 min instead of 19 on an idle 2-core machine.  Not the
# default: with two busy loops beside them, the fault graphs' nodes stalled past the
# lockstep timeout (8 of 609 failed); in one process the suite passes under that load.
workers="${PMEDS_TEST_WORKERS:-0}"
exec python -m pytest test -q -p no:cacheprovider -n "$workers" --dist loadfile "$@"

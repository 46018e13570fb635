#!/usr/bin/env bash
# Set up (idempotent) and run the whole test suite.  Extra arguments go to pytest.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
cd "$ROOT"
# Two workers (PMEDS_TEST_WORKERS; 0 runs in this process), whole files each (the fault
# tests share a module-scoped graph): a lockstep flight is a chain of nodes that answer one
# another in turn, about one core busy at a time, and any load changes nothing in it.
workers="${PMEDS_TEST_WORKERS:-2}"
exec python -m pytest test -q -p no:cacheprovider -n "$workers" --dist loadfile "$@"

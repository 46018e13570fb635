#!/usr/bin/env bash
# Set up (idempotent) and run the whole test suite.  Extra arguments go to pytest.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
cd "$ROOT"
# Two pytest-xdist workers, whole files each (the fault tests share a module-scoped graph): a
# lockstep flight gives the same answer whatever else runs, so the two share the machine's two
# cores.  PMEDS_TEST_WORKERS=0 runs everything in this one process.
workers="${PMEDS_TEST_WORKERS:-2}"
exec python -m pytest test -q -p no:cacheprovider -n "$workers" --dist loadfile "$@"

#!/usr/bin/env bash
# The main job. Until the service exists (issue 3) this is a local run of the Chapter 4 efficiency
# experiment (examples/ch4-efficiency.json) with a reduced instance count, into ./dolsim.db.
#   INSTANCES (default 3), THREADS (default: all cores), DB (default ./dolsim.db)
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
"$here/scripts/build.sh"
build=${BUILD_DIR:-$here/build}
exec "$build/clients/cli/dolsim" sim "$here/examples/ch4-efficiency.json" \
  --db "${DB:-dolsim.db}" --instances "${INSTANCES:-3}" --threads "${THREADS:-$(nproc)}"

#!/usr/bin/env bash
# Prints the performance figures of the README: the engine's real-time factor on one thread, and
# the wall time and peak memory of the Chapter 4 efficiency sweep (2000 runs) with 2 threads.
#   bench/run.sh [BUILD_DIR]           (default: build; SKIP_SWEEP=1 skips the sweep)
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-$here/build}
"$build/bench/foraging_bench" --benchmark_counters_tabular=true
if [ "${SKIP_SWEEP:-0}" != 1 ]; then
  db=$(mktemp -d)/ch4.db
  echo "== examples/ch4-efficiency.json, 2 threads =="
  /usr/bin/time -f "wall %e s, peak RSS %M KiB" \
    "$build/clients/cli/dolsim" sim "$here/examples/ch4-efficiency.json" --db "$db" --threads 2 \
    | head -1
  ls -l "$db" | awk '{print "database size", $5, "bytes"}'
  rm -rf "$(dirname "$db")"
fi

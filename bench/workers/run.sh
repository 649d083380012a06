#!/usr/bin/env bash
# The coordinator benchmark (issue 12, item 5): dolsimd --workers 0 driven through WorkerService
# by simulated workers (bench/workers/worker_bench.cc). Prints leases and completions per second
# and the p50 / p99 latency of Lease, Heartbeat and Complete as the workers see them.
#
#   bench/workers/run.sh [BUILD_DIR]   (default: build)
#   WORKERS=N (default 1000), RUNS=N (default 20000), TRACE_ROWS=N (default 20)
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
build=${1:-$here/build}
dolsimd="$build/server/dolsimd/dolsimd"
bench="$build/bench/workers/worker_bench"
for f in "$dolsimd" "$bench"; do
  [ -x "$f" ] || { echo "missing $f (cmake --build $build --target dolsimd worker_bench)" >&2; exit 1; }
done
tmp=$(mktemp -d)
pid=
cleanup() {
  [ -n "$pid" ] && kill -TERM "$pid" 2>/dev/null && wait "$pid" 2>/dev/null || true
  rm -rf "$tmp"
}
trap cleanup EXIT
"$dolsimd" --db "$tmp/bench.db" --grpc-listen 127.0.0.1:0 --http-listen '' --workers 0 \
  --lease-seconds 300 --log-level warn --max-queued-runs-per-client 0 \
  >"$tmp/out" 2>"$tmp/err" &
pid=$!
for _ in $(seq 1 300); do
  addr=$(sed -n 's/^dolsimd listening grpc=\([^ ]*\) .*/\1/p' "$tmp/out")
  [ -n "$addr" ] && break
  kill -0 "$pid" 2>/dev/null || { cat "$tmp/err" >&2; exit 1; }
  sleep 0.05
done
echo "== coordinator benchmark ($(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)) =="
"$bench" "$addr" --workers "${WORKERS:-1000}" --runs "${RUNS:-20000}" \
  --trace-rows "${TRACE_ROWS:-20}"
awk '/^VmHWM/ {printf "dolsimd peak RSS: %.1f MiB\n", $2/1024}' "/proc/$pid/status"

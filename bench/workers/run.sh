#!/usr/bin/env bash
# The coordinator benchmark (issue 12, item 5): dolsimd --workers 0 driven through WorkerService
# by simulated workers (bench/workers/worker_bench.cc). Prints leases and completions per second,
# the p50 / p99 latency of Lease, Heartbeat and Complete as the workers see them, and dolsimd's
# CPU time per completion (all its threads, and its one writer thread), which does not depend on
# what else runs on the machine the way the rates do.
#
#   bench/workers/run.sh [BUILD_DIR]   (default: build)
#   WORKERS=N (default 1000), RUNS=N (default 20000), TRACE_ROWS=N (default 20),
#   SLOTS=K (default 1): each simulated worker leases K runs per Lease, as `dolsim worker
#   --slots K` does when K slots are free, and heartbeats them in one call
#   PIN=1: dolsimd on the first CPU only, the simulated workers on the others (taskset), so that
#   the figures are those of a coordinator with one core of its own, as on a cluster, where the
#   workers run elsewhere (unpinned, the 1 000 client threads and dolsimd's share both cores)
set -euo pipefail
. "$(dirname "$0")/../lib/dolsimd.sh"
bench_init bench/workers/worker_bench worker_bench "${1:-}"
dolsimd_start coordinator warn --http-listen '' --workers 0 --lease-seconds 300 \
  --max-queued-runs-per-client 0
runner=()
if [ "${PIN:-0}" = 1 ]; then
  ncpu=$(nproc)
  [ "$ncpu" -ge 2 ] || { echo "PIN=1 needs 2 CPUs or more" >&2; exit 1; }
  taskset -a -p -c 0 "$pid" >/dev/null  # every thread so far; later ones inherit it
  runner=(taskset -c "1-$((ncpu - 1))")
  echo "pinned: dolsimd on CPU 0, the simulated workers on CPUs 1-$((ncpu - 1))"
fi
echo "== coordinator benchmark ($(bench_machine)) =="
"${runner[@]}" "$bench" "$addr" --workers "${WORKERS:-1000}" --runs "${RUNS:-20000}" \
  --trace-rows "${TRACE_ROWS:-20}" --slots "${SLOTS:-1}" | tee "$tmp/bench.txt"
completed=$(sed -n 's/^overall: \([0-9]*\) completed.*/\1/p' "$tmp/bench.txt")
hz=$(getconf CLK_TCK)
# utime + stime (fields 14, 15 of /proc/PID/stat; the comm field has no space here).
ticks() { awk '{print $14 + $15}' "$1"; }
writer=0
for t in /proc/"$pid"/task/*; do
  [ "$(cat "$t/comm" 2>/dev/null)" = dolsim-writer ] && writer=$(ticks "$t/stat")
done
awk -v all="$(ticks "/proc/$pid/stat")" -v w="$writer" -v hz="$hz" -v n="${completed:-0}" \
  'BEGIN {if (n > 0) printf "dolsimd CPU: %.2f s in all (%.3f ms per completion), writer thread %.2f s (%.3f ms per completion)\n", all / hz, 1000 * all / hz / n, w / hz, 1000 * w / hz / n}'
awk '/^VmHWM/ {printf "dolsimd peak RSS: %.1f MiB\n", $2/1024}' "/proc/$pid/status"

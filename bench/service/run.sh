#!/usr/bin/env bash
# Prints dolsimd's performance figures (issue 3, "Performance"), one line per figure with units:
#   * submissions per second of small specs (server with --workers 1 and a large
#     --max-queued-runs, so that the queue fills), 1 client and 16 clients;
#   * p50 / p99 latency of GetExperiment under 16 concurrent clients on loopback while the
#     workers are busy (--workers 2, two long runs), the handler time the server logged for
#     those calls, and for comparison 1 client busy and 16 clients idle. On 2 cores the 16
#     client threads compete with the 2 workers for CPU, which the end-to-end figure includes;
#   * time to read one run's full P_l trace (8 s-bots, 7200 s, VARIABLE_DELTA), also resampled
#     every second, over gRPC and over REST (curl);
#   * time to compute GetPlDistribution over one factor cell of 50 runs;
#   * peak RSS (VmHWM) of each dolsimd, the RSS held after large REST trace answers, and the
#     database sizes.
# Not a test: nothing is asserted. Each server gets ephemeral loopback ports and a temporary
# database, and is stopped with SIGTERM at the end.
#
#   bench/service/run.sh [BUILD_DIR]     (default: build)
#   SUBMISSIONS=N (default 2000), DIST_RUNS=N (default 50), DIST_DURATION=S (default 2400)
#   ONLY=load: only the load test (issue 10); LOAD_GRPC, LOAD_REST, LOAD_WATCHES, LOAD_SECONDS;
#   SMAPS_DIR=DIR: dolsimd's /proc/PID/smaps before and after the load (bench/service/smaps.py)
#   ONLY=slowloris: only the slowloris test (issue 10); SLOW_CONNECTIONS, SLOW_SECONDS
set -euo pipefail
. "$(dirname "$0")/../lib/dolsimd.sh"
bench_init bench/service/service_bench service_bench "${1:-}"

# start NAME LOG_LEVEL ARGS...: dolsimd with REST on an ephemeral port too; sets $addr and $pid.
start() { dolsimd_start "$1" "$2" --http-listen 127.0.0.1:0 "${@:3}"; }

# report NAME PID: peak and current RSS of a dolsimd, and its database size.
report() {
  local name=$1 pid=$2
  awk -v n="$name" '/^VmHWM/ {h=$2} /^VmRSS/ {r=$2} END {printf "dolsimd peak RSS (%s): %.1f MiB (VmHWM %d kB; now %d kB)\n", n, h/1024, h, r}' \
    "/proc/$pid/status"
  local bytes
  bytes=$(cat "$tmp/$name.db" "$tmp/$name.db-wal" 2>/dev/null | wc -c)
  echo "database size ($name): $((bytes / 1024)) KiB (with WAL)"
}

echo "== dolsimd service figures ($(bench_machine)) =="

if [ -z "${ONLY:-}" ]; then  # ONLY=load or ONLY=slowloris runs that test alone
echo "-- submissions: --workers 1 --max-queued-runs 100000000"
start submit warn --workers 1 --max-queued-runs 100000000
submit_pid=$pid
"$bench" submit "$addr" --count "${SUBMISSIONS:-2000}" --clients 1
"$bench" submit "$addr" --count "${SUBMISSIONS:-2000}" --clients 16
report submit "$submit_pid"

echo "-- reads: --workers 2 (log level info: the server logs each request's handler time)"
start reads info --workers 2
reads_pid=$pid
reads_addr=$addr
reads_http=$(sed -n 's/.* http=\([^ ]*\)$/\1/p' "$tmp/reads.out")
"$bench" latency "$addr" --clients 16 --seconds 5 --busy-runs 2
# Server-side handler time of those calls, from the request log (duration_ms).
grep -o 'method=GetExperiment status=OK duration_ms=[0-9.]*' "$tmp/reads.err" |
  awk -F= '{print $NF}' | sort -n |
  awk '{v[NR]=$1} END {if (NR) printf "GetExperiment handler time in dolsimd (16 clients, 2 workers busy): p50 %.3f ms, p99 %.3f ms (n=%d)\n", v[int(NR*0.5)], v[int(NR*0.99)], NR}'
# 16 clients that each poll every 10 ms (1 600 calls/s in all) rather than back to back.
"$bench" latency "$addr" --clients 16 --seconds 5 --busy-runs 2 --period-ms 10
"$bench" latency "$addr" --clients 1 --seconds 3 --busy-runs 2
"$bench" latency "$addr" --clients 16 --seconds 3 --busy-runs 0
"$bench" trace "$addr" --robots 8 --duration 7200 --repeat 20 | tee "$tmp/trace.txt"
run_id=$(sed -n 's/.*trace run id \([0-9]*\).*/\1/p' "$tmp/trace.txt")
if command -v curl >/dev/null && [ -n "$run_id" ]; then
  for target in "/v1/runs/$run_id/pl" "/v1/runs/$run_id/pl?stepS=1"; do
    curl -s -o /dev/null "http://$reads_http$target"  # warm-up
    best=$(for _ in 1 2 3 4 5; do curl -s -o /dev/null -w '%{time_total}\n' "http://$reads_http$target"; done | sort -n | head -1)
    awk -v t="$best" -v u="$target" 'BEGIN {printf "REST GET %s (NDJSON, curl): %.3f ms (best of 5)\n", u, t*1000}'
  done
fi
# Memory held after large REST answers: 4 reads of one 100000-point page merged into one JSON
# object (?format=json), then 4 as NDJSON.
if command -v curl >/dev/null && [ -n "$run_id" ]; then
  rss() { awk '/^VmRSS/ {print $2}' "/proc/$reads_pid/status"; }
  before=$(rss)
  for _ in 1 2 3 4; do curl -s -o /dev/null "http://$reads_http/v1/runs/$run_id/pl?stepS=0.01&format=json"; done
  after_json=$(rss)
  for _ in 1 2 3 4; do curl -s -o /dev/null "http://$reads_http/v1/runs/$run_id/pl?stepS=0.01"; done
  after_ndjson=$(rss)
  awk -v b="$before" -v j="$after_json" -v n="$after_ndjson" 'BEGIN {
    printf "dolsimd RSS around REST reads of 100000-point pages: %.1f MiB before, %.1f MiB after 4 x ?format=json, %.1f MiB after 4 x NDJSON\n", b/1024, j/1024, n/1024}'
fi
"$bench" distribution "$addr" --runs "${DIST_RUNS:-50}" --duration "${DIST_DURATION:-2400}" --repeat 20
report reads "$reads_pid"
fi

# Issue 10's slowloris test (ONLY=slowloris runs it alone): 140 connections dribbling header
# lines while /healthz is probed every 100 ms (target: < 100 ms).
if [ "${ONLY:-}" = slowloris ]; then
  echo "-- slowloris: --workers 2"
  start slowloris warn --workers 2
  slow_http=$(sed -n 's/.* http=\([^ ]*\)$/\1/p' "$tmp/slowloris.out")
  "$bench" slowloris "$addr" --http "$slow_http" --connections "${SLOW_CONNECTIONS:-140}" \
    --seconds "${SLOW_SECONDS:-20}"
  exit 0
fi

# Issue 10's load test: 1 000 Watch streams, 64 gRPC and 32 REST clients at once; latency and
# RSS before, during and after (the after figure follows 5 s without clients).
echo "-- load: --workers 2"
start load warn --workers 2
load_pid=$pid
load_http=$(sed -n 's/.* http=\([^ ]*\)$/\1/p' "$tmp/load.out")
# SMAPS_DIR=DIR: keep dolsimd's /proc/PID/smaps before and after the load there (where the RSS is).
[ -n "${SMAPS_DIR:-}" ] && mkdir -p "$SMAPS_DIR" && cat "/proc/$load_pid/smaps" >"$SMAPS_DIR/before.smaps"
"$bench" load "$addr" --http "$load_http" --pid "$load_pid" --grpc-clients "${LOAD_GRPC:-64}" \
  --rest-clients "${LOAD_REST:-32}" --watches "${LOAD_WATCHES:-1000}" --seconds "${LOAD_SECONDS:-10}"
[ -n "${SMAPS_DIR:-}" ] && cat "/proc/$load_pid/smaps" >"$SMAPS_DIR/after.smaps"
echo "database descriptors held by dolsimd after the load: $(ls -l /proc/$load_pid/fd | grep -c 'load.db')"
report load "$load_pid"

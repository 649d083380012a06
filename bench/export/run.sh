#!/usr/bin/env bash
# Wall time of GET /v1/experiments/ID:export and the peak RSS increase of dolsimd while it streams
# (VmRSS sampled every 20 ms), for experiment ID of DB (use a copy: dolsimd opens it read-write).
# Usage: bench/export/run.sh DOLSIMD DB ID [FORMAT...]   (FORMAT: zip, tar)
# The 2,000-run experiment of docs/dashboard.md ("Measured"): submit its spec, wait, then run this.
set -euo pipefail
BIN=$(realpath "$1"); DB=$(realpath "$2"); ID=$3; shift 3
OUT=$(mktemp -d)
cd "$OUT"
setsid "$BIN" --db "$DB" --grpc-listen 127.0.0.1:18940 --http-listen 127.0.0.1:18941 --workers 0 > eb.out 2> eb.err &
PID=$!
trap 'kill $PID 2>/dev/null; rm -rf "$OUT"' EXIT
for i in $(seq 50); do curl -sf localhost:18941/healthz >/dev/null 2>&1 && break; sleep 0.1; done
curl -s localhost:18941/v1/experiments/$ID > /dev/null
for fmt in "$@"; do
  base=$(awk '/VmRSS/{print $2}' /proc/$PID/status)
  peak=$base
  ( while kill -0 $PID 2>/dev/null; do awk '/VmRSS/{print $2}' /proc/$PID/status; sleep 0.02; done ) > rss.$fmt.log &
  SAMPLER=$!
  start=$(date +%s.%N)
  curl -s -o big-export.$fmt "localhost:18941/v1/experiments/$ID:export?format=$fmt"
  end=$(date +%s.%N)
  kill $SAMPLER
  peak=$(sort -n rss.$fmt.log | tail -1)
  after=$(awk '/VmRSS/{print $2}' /proc/$PID/status)
  printf '%s: %.2f s, %s bytes, RSS before %d KiB, peak %d KiB (+%d KiB), after %d KiB\n' "$fmt" \
    "$(echo "$end - $start" | bc)" "$(stat -c %s big-export.$fmt)" "$base" "$peak" $((peak - base)) "$after"
done

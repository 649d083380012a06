#!/usr/bin/env bash
# The Slurm executor against the in-process one (docs/cluster.md, "Measured"): the same spec
# (bench/slurm/spec.json, 8 runs) through dolsimd --executor thread --workers 2 and through
# dolsimd --executor slurm on a private local Slurm (scripts/slurm-local.sh, started and stopped
# here), REPS interleaved repetitions. Prints each wall time (submit to the end of `dolsim
# watch`) and the md5 of the summary without wall_seconds (equal for both executors).
# Needs root and Debian's slurm-wlm and munge. BUILD_DIR (default ./build), REPS (default 2).
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
build=${BUILD_DIR:-$here/build}
reps=${REPS:-2}
work=$(mktemp -d /tmp/dolsim-slurm-bench.XXXXXX)
cluster="$work/slurm"
pid=""
cleanup() {
  [ -n "$pid" ] && kill -TERM "$pid" 2>/dev/null && wait "$pid" 2>/dev/null || true
  "$here/scripts/slurm-local.sh" stop "$cluster" >/dev/null 2>&1 || true
  rm -rf "$work"
}
trap cleanup EXIT
eval "$("$here/scripts/slurm-local.sh" start "$cluster")"
D="$build/clients/cli/dolsim"
one() {
  local mode=$1 db="$work/$1.db"
  rm -f "$db"*
  if [ "$mode" = thread ]; then
    "$build/server/dolsimd/dolsimd" --db "$db" --grpc-listen 127.0.0.1:0 --http-listen '' \
      --workers 2 >"$work/out" 2>"$work/err" & pid=$!
  else
    "$build/server/dolsimd/dolsimd" --db "$db" --grpc-listen 127.0.0.1:0 --http-listen '' \
      --executor slurm --slurm-max-array 2 --slurm-runs-per-task 4 --slurm-poll-s 1 \
      --slurm-worker-command "$D" >"$work/out" 2>"$work/err" & pid=$!
  fi
  for _ in $(seq 100); do grep -q listening "$work/out" && break; sleep 0.1; done
  local addr start end id
  addr=$(sed -n 's/.*grpc=\([^ ]*\).*/\1/p' "$work/out")
  start=$(date +%s.%N)
  id=$("$D" submit "$here/bench/slurm/spec.json" --server "$addr")
  "$D" watch "$id" --server "$addr" >/dev/null 2>&1
  end=$(date +%s.%N)
  printf '%-6s %6.2f s wall  load %s  summary md5 %s\n' "$mode" "$(echo "$end - $start" | bc)" \
    "$(cut -d' ' -f1 /proc/loadavg)" \
    "$("$D" summary "$id" --json --server "$addr" | sed 's/"wall_seconds":[^,]*,//' | md5sum | cut -c1-12)"
  kill -TERM "$pid"; wait "$pid" || true; pid=""
}
for _ in $(seq "$reps"); do one thread; one slurm; done

# Shared start-up of the benchmarks that drive a real dolsimd (bench/service/run.sh,
# bench/workers/run.sh). Source it, then:
#
#   bench_init BENCH_BINARY TARGET [BUILD_DIR]
#       sets $here (the repository), $build (BUILD_DIR, default $here/build), $dolsimd and $bench
#       ($build/BENCH_BINARY), exits 1 naming the cmake target when one is not built, and makes
#       $tmp, a temporary directory removed at exit after every dolsimd started is stopped.
#   dolsimd_start NAME LOG_LEVEL ARGS...
#       starts dolsimd on the database $tmp/NAME.db with gRPC on an ephemeral loopback port and
#       ARGS (its stdout and stderr in $tmp/NAME.out and .err), waits until it listens, and sets
#       $addr (host:port of gRPC) and $pid. Exits 1 with its stderr if it dies first.
#   bench_machine
#       prints "N cores, load A B C" (the machine is shared: state it with every figure).
bench_init() {
  here=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
  build=${3:-$here/build}
  dolsimd="$build/server/dolsimd/dolsimd"
  bench="$build/$1"
  local f
  for f in "$dolsimd" "$bench"; do
    [ -x "$f" ] || { echo "missing $f (cmake --build $build --target dolsimd $2)" >&2; exit 1; }
  done
  tmp=$(mktemp -d)
  bench_pids=()
  trap bench_cleanup EXIT
}

bench_cleanup() {
  local p
  for p in "${bench_pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  for p in "${bench_pids[@]}"; do wait "$p" 2>/dev/null || true; done
  rm -rf "$tmp"
}

dolsimd_start() {
  local name=$1 level=$2
  shift 2
  "$dolsimd" --db "$tmp/$name.db" --grpc-listen 127.0.0.1:0 --log-level "$level" "$@" \
    >"$tmp/$name.out" 2>"$tmp/$name.err" &
  pid=$!
  bench_pids+=("$pid")
  local _
  for _ in $(seq 1 300); do
    addr=$(sed -n 's/^dolsimd listening grpc=\([^ ]*\) .*/\1/p' "$tmp/$name.out")
    [ -n "$addr" ] && return 0
    kill -0 "$pid" 2>/dev/null || { cat "$tmp/$name.err" >&2; exit 1; }
    sleep 0.05
  done
  echo "dolsimd $name did not start" >&2
  exit 1
}

bench_machine() {
  echo "$(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)"
}

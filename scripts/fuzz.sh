#!/usr/bin/env bash
# Builds and runs the libFuzzer targets (fuzz/README.md) under ASan and UBSan.
#
#   scripts/fuzz.sh [TARGET|all] [--time S | --runs N] [--build-only | --no-build]
#                   [--build-dir DIR] [-- LIBFUZZER_FLAGS...]
#   scripts/fuzz.sh --stats          # executions, time and crashes so far, per target
#
# TARGET: spec, rest, page_token, engine, or all (the default, one after the other). Default
# --time 600 (seconds per target). The build is clang++-14 in DIR (default ${BUILD_DIR:-build}-fuzz),
# configured with -DDOLSIM_FUZZ=ON; only the fuzzers and the libraries they link are built.
# Each target's working corpus is DIR/corpus/TARGET (kept between runs; new inputs go there), with
# fuzz/corpus/TARGET read as seeds (engine also reads fuzz/corpus/spec) and fuzz/TARGET.dict; crashing inputs are saved in DIR/artifacts/TARGET/, and each
# run appends one line (date, target, executions, seconds, exec/s, result) to DIR/fuzz-stats.tsv.
# Exit status: 0 when every target ran without a crash, 1 on a crash (its input is printed).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
all_targets=(spec rest page_token engine)
targets=()
time_s=600
runs=""
build=1
run=1
stats=0
dir=""
extra=()
while (($#)); do
  case "$1" in
    --time) time_s=$2; runs=""; shift 2 ;;
    --runs) runs=$2; shift 2 ;;
    --build-only) run=0; shift ;;
    --no-build) build=0; shift ;;
    --build-dir) dir=$2; shift 2 ;;
    --stats) stats=1; shift ;;
    --) shift; extra=("$@"); break ;;
    all) targets=("${all_targets[@]}"); shift ;;
    spec|rest|page_token|engine) targets+=("$1"); shift ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    *) echo "fuzz.sh: unknown argument '$1' (targets: ${all_targets[*]})" >&2; exit 2 ;;
  esac
done
((${#targets[@]})) || targets=("${all_targets[@]}")
dir=${dir:-${BUILD_DIR:-$here/build}-fuzz}

if ((stats)); then
  [ -f "$dir/fuzz-stats.tsv" ] || { echo "no runs recorded in $dir/fuzz-stats.tsv"; exit 0; }
  awk -F'\t' '{ n[$2] += $3; t[$2] += $4; runs[$2]++; if ($6 != "ok" && $6 != "interrupted") c[$2]++ }
    END { printf "%-11s %14s %10s %10s %5s %8s\n", "target", "executions", "seconds", "exec/s", "runs", "crashes";
          for (k in n) printf "%-11s %14d %10d %10.0f %5d %8d\n", k, n[k], t[k], t[k] ? n[k] / t[k] : 0, runs[k], c[k] }' \
    "$dir/fuzz-stats.tsv"
  exit 0
fi

if ((build)); then
  command -v clang++-14 >/dev/null || { echo "fuzz.sh: clang++-14 is missing (scripts/install-deps.sh installs it)" >&2; exit 1; }
  launcher=()
  command -v ccache >/dev/null && launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache -DCMAKE_C_COMPILER_LAUNCHER=ccache)
  if [ ! -f "$dir/CMakeCache.txt" ]; then
    cmake -S "$here" -B "$dir" -DDOLSIM_FUZZ=ON -DCMAKE_BUILD_TYPE=Debug \
          -DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_C_COMPILER=clang-14 "${launcher[@]}" >/dev/null
  fi
  cmake --build "$dir" -j"$(nproc)" --target $(printf 'fuzz_%s ' "${targets[@]}")
fi
((run)) || exit 0

status=0
for t in "${targets[@]}"; do
  bin=$dir/fuzz/fuzz_$t
  [ -x "$bin" ] || { echo "fuzz.sh: $bin is not built (scripts/fuzz.sh --build-only)" >&2; exit 1; }
  corpus=$dir/corpus/$t
  artifacts=$dir/artifacts/$t
  mkdir -p "$corpus" "$artifacts" "$dir/logs"
  log=$dir/logs/$t.log
  flags=(-timeout=30 -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="$artifacts/")
  [ -n "$runs" ] && flags+=(-runs="$runs") || flags+=(-max_total_time="$time_s")
  # engine_fuzzer reads specs too: the spec dictionary and seeds are its as well.
  dict=$t; [ "$t" = engine ] && dict=spec
  [ -f "$here/fuzz/$dict.dict" ] && flags+=(-dict="$here/fuzz/$dict.dict")
  seeds=()
  [ -d "$here/fuzz/corpus/$t" ] && seeds+=("$here/fuzz/corpus/$t")
  [ "$t" = engine ] && seeds+=("$here/fuzz/corpus/spec")
  start=$(date +%s)
  rc=0
  # ASan: leaks are checked; UBSan: stop at the first report with a stack.
  ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:allocator_may_return_null=1} \
  UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1} \
    "$bin" "${flags[@]}" "${extra[@]}" "$corpus" "${seeds[@]}" >"$log" 2>&1 || rc=$?
  seconds=$(($(date +%s) - start))
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
  result=ok
  if ((rc == 72)); then
    result=interrupted  # libFuzzer's exit code after SIGINT: final stats printed, nothing found
  elif ((rc)); then
    result=crash
    status=1
    echo "fuzz_$t: FAILED (exit $rc); log $log" >&2
    grep -E "ERROR: |runtime error|property failed|SUMMARY|Test unit written" "$log" | head -20 >&2 || true
  fi
  printf '%s\t%s\t%s\t%s\t%s\t%s\n' "$(date -u +%FT%TZ)" "$t" "${execs:-0}" "$seconds" "${rate:-0}" \
    "$result" >>"$dir/fuzz-stats.tsv"
  reached=$(sed -n 's/^engine runs: //p' "$log" | tail -1)
  echo "fuzz_$t: ${execs:-0} executions in ${seconds} s (${rate:-0} exec/s), $result; corpus $(ls "$corpus" | wc -l) inputs${reached:+; engine runs: $reached}"
done
exit $status

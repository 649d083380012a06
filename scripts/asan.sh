#!/usr/bin/env bash
# The engine's unit tests, the SANET stress run among them (SanetStressTest: more than 10,000 live
# packets), under AddressSanitizer + UBSan (issue 11). Own build dir (ASAN_BUILD_DIR, default
# build-asan; scripts/test.sh uses BUILD_DIR-asan); builds only the engine and its tests, at -O1;
# the tests run in two shards at once.
# Any sanitizer report fails the run (-fno-sanitize-recover, halt_on_error).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=${ASAN_BUILD_DIR:-$here/build-asan}
cmake -S "$here" -B "$build" -DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_FLAGS_DEBUG="-O1 -g1" \
  -DDOLSIM_SANITIZE=ON -DDOLSIM_BUILD_BENCH=OFF >/dev/null
cmake --build "$build" -j"$(nproc)" --target engine_tests
export ASAN_OPTIONS=${ASAN_OPTIONS:-halt_on_error=1:detect_leaks=1:strict_string_checks=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-halt_on_error=1:print_stacktrace=1}
shards=2
pids=()
for i in $(seq 0 $((shards - 1))); do
  GTEST_TOTAL_SHARDS=$shards GTEST_SHARD_INDEX=$i "$build/tests/engine_tests" --gtest_brief=1 \
    >"$build/engine_tests.shard$i.log" 2>&1 &
  pids+=($!)
done
status=0
for i in "${!pids[@]}"; do
  if ! wait "${pids[$i]}"; then
    status=1
    echo "asan: engine_tests shard $i failed:" >&2
    tail -n 60 "$build/engine_tests.shard$i.log" >&2
  fi
done
[ "$status" -eq 0 ] && echo "asan: engine_tests passed under AddressSanitizer + UBSan"
exit "$status"

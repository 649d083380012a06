#!/usr/bin/env bash
# Builds everything and runs every test: unit, CLI end to end, the statistical validation
# against the thesis (label "validation", a few minutes) and the fuzzers' fixed-count smoke (label
# "fuzz", from the clang build in BUILD_DIR-fuzz). `ctest -L unit` runs a subset.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
"$here/scripts/build.sh"
build=${BUILD_DIR:-$here/build}
"$here/scripts/fuzz.sh" --build-only --build-dir "$build-fuzz"
ctest --test-dir "$build" --output-on-failure -j"$(nproc)" --timeout 1500
# The engine's unit tests and the SANET stress run under ASan + UBSan (own build in BUILD_DIR-asan).
ASAN_BUILD_DIR="$build-asan" "$here/scripts/asan.sh"

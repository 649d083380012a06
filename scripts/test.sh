#!/usr/bin/env bash
# Builds everything and runs every test: unit, CLI end to end, and the statistical validation
# against the thesis (label "validation", a few minutes). `ctest -L unit` runs a subset.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
"$here/scripts/build.sh"
build=${BUILD_DIR:-$here/build}
ctest --test-dir "$build" --output-on-failure -j"$(nproc)" --timeout 1500

#!/bin/sh
# Builds the fidelity diagnostic drivers (docs/fidelity.md) against the engine libraries of a build
# tree: scripts/fidelity/build.sh [BUILD_DIR]  ->  BUILD_DIR/fidelity-diag, BUILD_DIR/fidelity-nest-probe
set -e
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
BUILD=${1:-$ROOT/build}
cmake --build "$BUILD" --target dolsim_foraging
INC="-I$ROOT/engine/core/include -I$ROOT/engine/ode/include -I$ROOT/engine/stats/include -I$ROOT/engine/foraging/include"
LIBS="$BUILD/engine/foraging/libdolsim_foraging.a $BUILD/engine/foraging/libdolsim_foraging_model.a $BUILD/engine/stats/libdolsim_stats.a $BUILD/engine/ode/libdolsim_ode.a $(pkg-config --libs ode) -ldl -lpthread"
g++ -O2 -std=c++20 $INC "$ROOT/scripts/fidelity/diag.cc" $LIBS -o "$BUILD/fidelity-diag"
g++ -O2 -std=c++20 $INC -I"$ROOT/engine" "$ROOT/scripts/fidelity/nest_probe.cc" $LIBS \
    -o "$BUILD/fidelity-nest-probe"

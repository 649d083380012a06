#!/bin/sh
# Builds the fidelity diagnostic driver (docs/fidelity.md) against the engine library of a build
# tree: scripts/fidelity/build.sh [BUILD_DIR]  ->  BUILD_DIR/fidelity-diag, BUILD_DIR/fidelity-nest-probe
set -e
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
BUILD=${1:-$ROOT/build}
cmake --build "$BUILD" --target dolsim_engine
g++ -O2 -std=c++20 -I"$ROOT/engine/include" "$ROOT/scripts/fidelity/diag.cc" \
    "$BUILD/engine/libdolsim_engine.a" $(pkg-config --libs ode) -lpthread -o "$BUILD/fidelity-diag"
g++ -O2 -std=c++20 -I"$ROOT/engine/include" -I"$ROOT/engine" "$ROOT/scripts/fidelity/nest_probe.cc" \
    "$BUILD/engine/libdolsim_engine.a" $(pkg-config --libs ode) -lpthread -o "$BUILD/fidelity-nest-probe"

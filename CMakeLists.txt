cmake_minimum_required(VERSION 3.25)
project(dolsim VERSION 0.1.0 LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

# Warnings for our own targets only (generated protobuf code is compiled without them).
add_library(dolsim_warnings INTERFACE)
target_compile_options(dolsim_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor)

find_package(PkgConfig REQUIRED)
pkg_check_modules(ODE REQUIRED IMPORTED_TARGET ode)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(SQLite3 REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(absl CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(Threads REQUIRED)
find_package(OpenSSL REQUIRED)  # bearer-token hashes, TLS (server/auth, the HTTPS front)
find_package(Boost 1.74 REQUIRED)

# AddressSanitizer + UBSan for every target of the build (scripts/asan.sh: the engine's tests).
option(DOLSIM_SANITIZE "Build with -fsanitize=address,undefined" OFF)
if(DOLSIM_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

option(DOLSIM_BUILD_TESTS "Build the tests" ON)
option(DOLSIM_BUILD_BENCH "Build the benchmarks" ON)
# The libFuzzer targets (fuzz/README.md): a clang build of its own (scripts/fuzz.sh makes it in
# build-fuzz/), with only the libraries they need, instrumented for coverage, ASan and UBSan.
option(DOLSIM_FUZZ "Build only the libFuzzer targets (clang; its own build directory)" OFF)
if(DOLSIM_FUZZ)
  include(fuzz/sanitize.cmake)
  set(DOLSIM_BUILD_TESTS OFF)
  set(DOLSIM_BUILD_BENCH OFF)
  # server/tasks: only the kinds' models there (ValidateSpec and ExpandRuns dispatch to them).
  foreach(dir proto engine common server/spec server/tasks fuzz)
    add_subdirectory(${dir})
  endforeach()
  dolsim_fuzz_engine_coverage()
  return()
endif()
# Before the subdirectories: clients/python registers its tests where it is.
if(DOLSIM_BUILD_TESTS)
  enable_testing()
endif()

foreach(dir proto engine common storage server clients)
  add_subdirectory(${dir})
endforeach()

if(DOLSIM_BUILD_TESTS)
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
  # The fuzzers' CI smoke (label fuzz): a fixed seed and count per target, from the clang build
  # next to this one.
  include(fuzz/smoke.cmake)
endif()
if(DOLSIM_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()

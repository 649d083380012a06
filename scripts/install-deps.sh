#!/usr/bin/env bash
# Installs the Debian packages dolsim builds and tests with, skipping those already present.
# libjs-chart.js: Chart.js, embedded into dolsimd with the dashboard (server/rest/CMakeLists.txt).
# chromium, chromium-driver, python3-selenium: the dashboard's browser test (tests/browser/).
# slurm-wlm, munge: the single-node Slurm of the Slurm executor tests (scripts/slurm-local.sh).
# libarchive-dev: the zip and tar archives of REST GET /v1/experiments/{id}:export (server/export/).
set -euo pipefail
pkgs=(build-essential cmake pkg-config
      libode-dev libeigen3-dev libsqlite3-dev sqlite3
      libprotobuf-dev protobuf-compiler libgrpc++-dev protobuf-compiler-grpc
      libgtest-dev libgmock-dev libbenchmark-dev
      libcli11-dev libspdlog-dev libfmt-dev libcpp-httplib-dev libboost-dev libabsl-dev
      rapidjson-dev libssl-dev openssl libarchive-dev
      clang-14 libclang-rt-14-dev libfuzzer-14-dev
      python3 python3-grpcio python3-protobuf python3-pandas python3-matplotlib
      libjs-chart.js
      chromium chromium-driver python3-selenium
      slurm-wlm munge
      git time)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "installing: ${missing[*]}" >&2
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

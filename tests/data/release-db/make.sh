#!/bin/sh
# Remakes release-v8.db from the three specs next to this script with the `dolsim` of BUILD
# (default: build), then records the answers the server gives on it (answers.txt):
#   tests/data/release-db/make.sh [BUILD]
# Only ever run on the commit whose answers the file must keep (the release that wrote schema
# version 8, main at e53a73d): a later commit must open, upgrade and serve this file unchanged
# (tests/e2e/release_db_test.cc). Runs are deterministic, so the database's rows (not its
# timestamps, wall times or placements) are the same on every remake on the same platform.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../../.." && pwd)
build=${1:-$root/build}
case $build in /*) ;; *) build=$root/$build ;; esac
dolsim=$build/clients/cli/dolsim
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for spec in foraging heterogeneous sanet; do
  nice -n 10 "$dolsim" sim "$here/$spec.json" --db "$tmp/release.db" --threads 1 >/dev/null
done
# One file (no -wal / -shm), compacted: what a copy of a stopped server's database looks like.
sqlite3 "$tmp/release.db" 'PRAGMA wal_checkpoint(TRUNCATE); PRAGMA journal_mode = DELETE; PRAGMA page_size = 1024; VACUUM;' >/dev/null
cp "$tmp/release.db" "$here/release-v8.db"
DOLSIM_UPDATE_RELEASE_DB_ANSWERS=1 DOLSIM_CLI="$dolsim" \
  DOLSIM_DOLSIMD="$build/server/dolsimd/dolsimd" \
  "$build/tests/e2e_tests" --gtest_filter='ReleaseDb*'
ls -l "$here"

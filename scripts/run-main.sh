#!/usr/bin/env bash
# The main job: builds everything and starts the service, dolsimd, with an embedded SQLite file
# (default ./dolsim.db) and in-process workers. gRPC on 127.0.0.1:50051, REST on 127.0.0.1:8080.
#   DB, GRPC_LISTEN, HTTP_LISTEN, WORKERS (default: all cores) override the defaults.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
"$here/scripts/build.sh"
build=${BUILD_DIR:-$here/build}
exec "$build/server/dolsimd/dolsimd" --db "${DB:-dolsim.db}" \
  --grpc-listen "${GRPC_LISTEN:-127.0.0.1:50051}" --http-listen "${HTTP_LISTEN:-127.0.0.1:8080}" \
  --workers "${WORKERS:-$(nproc)}"

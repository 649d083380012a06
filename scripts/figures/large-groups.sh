#!/usr/bin/env bash
# The README's large-groups figure (issue 14): runs examples/large-groups.json with `dolsim sim`
# (INSTANCES per cell, default the spec's 10) into DIR/large-groups.db, then draws
# docs/figures/large-groups-efficiency.png with scripts/figures/large_groups.py.
#   scripts/figures/large-groups.sh [BUILD_DIR] [DIR]   (INSTANCES=N, THREADS=N, OUT=PNG)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
build=${1:-$root/build}
dir=${2:-$root/large-groups-run}
out=${OUT:-$root/docs/figures/large-groups-efficiency.png}
mkdir -p "$dir"
args=()
[[ -n ${INSTANCES:-} ]] && args+=(--instances "$INSTANCES")
if [[ ! -f $dir/large-groups.db ]]; then
  "$build/clients/cli/dolsim" sim "$root/examples/large-groups.json" --db "$dir/large-groups.db" \
    --threads "${THREADS:-$(nproc)}" "${args[@]}" --json > "$dir/summary.json"
fi
/usr/bin/python3 "$here/large_groups.py" "$dir/large-groups.db" "$out"
echo "wrote $out"

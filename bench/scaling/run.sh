#!/usr/bin/env bash
# Multi-core scaling of a sweep (issue 14, item 3): `dolsim sim SPEC --threads N` as a whole
# process (its own SQLite file, every run in its own supervised process, the default), for N = 1
# and 2, then 4 and 8 on the same two cores (taskset -c CPUS). REPS interleaved rounds (1, 2, 4,
# 8, 1, 2, ...), medians of wall time; speedup S_N = T_1 / T_N, efficiency E_N = S_N / min(N,
# cores) (cores = the CPUs given), T_2 / T_1 against issue 14's target <= 0.55. Each result
# database is checked to hold the same runs bit for bit as the 1-thread one (determinism).
#   bench/scaling/run.sh [BUILD_DIR]   (REPS=5, THREADS='1 2 4 8', CPUS=0,1, SPEC=bench/scaling/sweep.json,
#                                      INSTANCES=K overrides the spec's)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
build=${1:-$here/../../build}
dolsim=$build/clients/cli/dolsim
reps=${REPS:-5}
threads=${THREADS:-1 2 4 8}
cpus=${CPUS:-0,1}
spec=${SPEC:-$here/sweep.json}
extra=()
[[ -n ${INSTANCES:-} ]] && extra+=(--instances "$INSTANCES")
ncpu=$(awk -F, '{print NF}' <<<"$cpus")
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
median() { sort -g | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR+1)/2] : (a[NR/2] + a[NR/2+1]) / 2}'; }
# The stored results of a database, every column of every run's metrics and robot rows, in run
# order: equal text means bit-identical results.
digest() {
  sqlite3 "$1" "SELECT * FROM run_results ORDER BY run_id; SELECT * FROM robot_results ORDER BY run_id, robot;" 2>/dev/null | sha256sum | cut -c1-16
}
run() {  # threads rep -> "wall cpu"
  local db=$tmp/t$1-r$2.db
  rm -f "$db"*
  /usr/bin/time -f "%e %U %S" -o "$tmp/time" taskset -c "$cpus" "$dolsim" sim "$spec" --db "$db" \
    --threads "$1" "${extra[@]}" >/dev/null 2>>"$tmp/err"
  awk '{printf "%.3f %.3f\n", $1, $2 + $3}' "$tmp/time"
}
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg); cpus $cpus; $reps interleaved reps; $(basename "$spec")"
for ((r = 0; r < reps; ++r)); do
  for n in $threads; do run "$n" "$r" >> "$tmp/w$n"; done
done
echo "load average after:  $(cut -d' ' -f1-3 /proc/loadavg)"
first=${threads%% *}
t1=$(cut -d' ' -f1 "$tmp/w$first" | median)
ref=$(digest "$tmp/t$first-r0.db")
printf '%-8s %9s %9s %9s %8s %10s %9s\n' threads wall_s min_s cpu_s speedup efficiency identical
for n in $threads; do
  w=$(cut -d' ' -f1 "$tmp/w$n" | median); lo=$(cut -d' ' -f1 "$tmp/w$n" | sort -g | head -1)
  c=$(cut -d' ' -f2 "$tmp/w$n" | median)
  same=yes
  for ((r = 0; r < reps; ++r)); do [[ $(digest "$tmp/t$n-r$r.db") == "$ref" ]] || same=no; done
  awk -v n="$n" -v w="$w" -v lo="$lo" -v c="$c" -v t1="$t1" -v k="$ncpu" -v same="$same" 'BEGIN {
    s = t1 / w; m = n < k ? n : k;
    printf "%-8d %9.2f %9.2f %9.2f %8.2f %10.2f %9s\n", n, w, lo, c, s, s / m, same }'
done
if [[ " $threads " == *" 2 "* ]]; then
  t2=$(cut -d' ' -f1 "$tmp/w2" | median)
  awk -v a="$t2" -v b="$t1" 'BEGIN { printf "T_2 / T_1 = %.3f (target <= 0.55)\n", a / b }'
fi

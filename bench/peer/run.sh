#!/usr/bin/env bash
# dolsim's side of issue 14's table against ARGoS 3's foraging example: 4, 8 and 20 s-bots, always
# out, 2400 s, at both fidelities. Each figure is whole-process time (user + sys CPU, and wall) of
# `dolsim sim SPEC --threads 1 --run-isolation thread`, minus the same for a 10-tick (1 s) set-up
# run of the same spec; medians of REPS interleaved reps (full, set-up, full, set-up, ...). The
# real-time factor is 2400 s over that difference; the ratio is against the ARGoS medians measured
# on the development machine (issue 14: dynamics2d, one thread).
#   bench/peer/run.sh [BUILD_DIR]      (REPS=5, ONLY='planar-4 wheeled-4 ...' picks specs)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
build=${1:-$here/../../build}
dolsim=$build/clients/cli/dolsim
reps=${REPS:-5}
only=${ONLY:-planar-4 planar-8 planar-20 wheeled-4 wheeled-8 wheeled-20}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
declare -A argos=([4]=1165 [8]=567 [20]=182)
median() { sort -g | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR+1)/2] : (a[NR/2] + a[NR/2+1]) / 2}'; }
run() {  # spec -> "cpu wall" of one whole process
  rm -f "$tmp"/r.db*
  /usr/bin/time -f "%U %S %e" -o "$tmp/t" "$dolsim" sim "$1" --db "$tmp/r.db" --threads 1 \
    --run-isolation thread >/dev/null 2>>"$tmp/err"
  awk '{printf "%.3f %.3f\n", $1 + $2, $3}' "$tmp/t"
}
echo "load average: $(cut -d' ' -f1-3 /proc/loadavg); $reps reps each"
printf '%-11s %9s %9s %9s %10s %8s\n' spec cpu_s setup_s rtf_cpu rtf_wall vs_argos
for name in $only; do
  spec=$here/$name.json
  sed 's/"durationS": 2400/"durationS": 1/' "$spec" > "$tmp/setup.json"
  : > "$tmp/full"; : > "$tmp/setup"
  for ((i = 0; i < reps; ++i)); do
    run "$spec" >> "$tmp/full"
    run "$tmp/setup.json" >> "$tmp/setup"
  done
  fc=$(cut -d' ' -f1 "$tmp/full" | median); fw=$(cut -d' ' -f2 "$tmp/full" | median)
  sc=$(cut -d' ' -f1 "$tmp/setup" | median); sw=$(cut -d' ' -f2 "$tmp/setup" | median)
  g=${name##*-}
  awk -v n="$name" -v fc="$fc" -v sc="$sc" -v fw="$fw" -v sw="$sw" -v a="${argos[$g]}" 'BEGIN {
    rc = 2400 / (fc - sc); rw = 2400 / (fw - sw);
    printf "%-11s %9.3f %9.3f %8.0fx %9.0fx %8.2f\n", n, fc, sc, rc, rw, rc / a }'
done

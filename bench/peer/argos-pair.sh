#!/usr/bin/env bash
# dolsim beside ARGoS 3 on one machine (issue 14): each pair runs dolsim's peer spec and ARGoS's
# foraging example with the same number of robots, one after the other, as whole processes (user +
# sys CPU from /usr/bin/time); each side's 1 s set-up run (median of 3) is subtracted, and the
# median over the pairs of (ARGoS CPU / dolsim CPU) is dolsim's speed in multiples of ARGoS's.
# Pairing pair by pair cancels the drift of a shared machine's speed.
#
# ARGoS is not part of dolsim or its build. Build it yourself (ARGoS 3, e.g. commit 421bd76, and
# argos3-examples' footbot_foraging controller and foraging_loop_functions), then:
#   ARGOS_PREFIX=/path/to/argos/install ARGOS_EXAMPLES_SRC=/path/to/argos3-examples \
#   ARGOS_EXAMPLES_BUILD=/path/to/argos3-examples/build bench/peer/argos-pair.sh [BUILD_DIR]
#   REPS=5 SIZES='4 8 20' FIDELITIES='planar wheeled'  SPEC_DIR=DIR (default: here)
# The example's experiments/foraging.argos is rewritten so that every robot always explores
# (rest -> explore probability 1, explore -> rest 0, every rule's delta 0, minimum resting time
# 0: robots rest one tick after each drop, 0.23 % of the time), 2400 s, no visualisation,
# N foot-bots; its other settings (dynamics2d, 10 ticks/s, 10 physics iterations a tick, 15 items,
# the range-and-bearing medium, the output file) are the example's.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
build=${1:-$here/../../build}
dolsim=$build/clients/cli/dolsim
: "${ARGOS_PREFIX:?set ARGOS_PREFIX to the ARGoS install prefix}"
: "${ARGOS_EXAMPLES_SRC:?set ARGOS_EXAMPLES_SRC to the argos3-examples source}"
: "${ARGOS_EXAMPLES_BUILD:?set ARGOS_EXAMPLES_BUILD to its build directory}"
reps=${REPS:-5}
sizes=${SIZES:-4 8 20}
fidelities=${FIDELITIES:-planar wheeled}
specdir=${SPEC_DIR:-$here}  # FIDELITY-N.json specs (e.g. copies with timing overrides)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
export LD_LIBRARY_PATH=$ARGOS_PREFIX/lib/argos3${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
export ARGOS_PLUGIN_PATH=$ARGOS_PREFIX/lib/argos3
median() { sort -g | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR+1)/2] : (a[NR/2] + a[NR/2+1]) / 2}'; }
cpu() {  # command... -> user + sys seconds of the whole process
  /usr/bin/time -f "%U %S" -o "$tmp/t" "$@" >/dev/null 2>>"$tmp/err"
  awk '{printf "%.3f\n", $1 + $2}' "$tmp/t"
}
argos_config() {  # robots length_s -> file
  python3 - "$ARGOS_EXAMPLES_SRC/experiments/foraging.argos" "$1" "$2" "$ARGOS_EXAMPLES_BUILD" \
      "$tmp/argos-out.txt" > "$tmp/argos-$1-$2.argos" <<'PY'
import re, sys
src, n, length, exbuild, out = sys.argv[1:]
s = open(src).read()
s = re.sub(r'<experiment length="\d+"', f'<experiment length="{length}"', s)
s = re.sub(r'<visualization>.*?</visualization>', '', s, flags=re.S)
s = re.sub(r'initial_rest_to_explore_prob="[^"]*"', 'initial_rest_to_explore_prob="1"', s)
s = re.sub(r'initial_explore_to_rest_prob="[^"]*"', 'initial_explore_to_rest_prob="0"', s)
s = re.sub(r'(\w+_rule_\w+_delta_prob)="[^"]*"', r'\1="0"', s)
s = re.sub(r'minimum_resting_time="[^"]*"', 'minimum_resting_time="0"', s)
s = s.replace('library="build/', f'library="{exbuild}/')
s = re.sub(r'output="[^"]*"', f'output="{out}"', s)
s = re.sub(r'<entity quantity="\d+"', f'<entity quantity="{n}"', s)
print(s, end='')
PY
  echo "$tmp/argos-$1-$2.argos"
}
echo "load average: $(cut -d' ' -f1-3 /proc/loadavg); $reps pairs each"
printf '%-11s %10s %10s %10s %10s %9s\n' spec dolsim_s argos_s dolsim_rtf argos_rtf dolsim/argos
for n in $sizes; do
  full=$(argos_config "$n" 2400); setup=$(argos_config "$n" 1)
  as=$(for i in 1 2 3; do cpu "$ARGOS_PREFIX/bin/argos3" -c "$setup"; done | median)
  for f in $fidelities; do
    spec=$specdir/$f-$n.json
    sed 's/"durationS": 2400/"durationS": 1/' "$spec" > "$tmp/setup.json"
    ds=$(for i in 1 2 3; do rm -f "$tmp"/r.db*; cpu "$dolsim" sim "$tmp/setup.json" --db "$tmp/r.db" --threads 1 --run-isolation thread; done | median)
    : > "$tmp/pairs"
    for ((i = 0; i < reps; ++i)); do
      rm -f "$tmp"/r.db*
      d=$(cpu "$dolsim" sim "$spec" --db "$tmp/r.db" --threads 1 --run-isolation thread)
      a=$(cpu "$ARGOS_PREFIX/bin/argos3" -c "$full")
      echo "$d $a" >> "$tmp/pairs"
    done
    md=$(awk -v ds="$ds" '{print $1 - ds}' "$tmp/pairs" | median)
    ma=$(awk -v as="$as" '{print $2 - as}' "$tmp/pairs" | median)
    awk -v ds="$ds" -v as="$as" '{print ($2 - as) / ($1 - ds)}' "$tmp/pairs" | sort -g > "$tmp/r"
    mr=$(median < "$tmp/r")
    awk -v n="$f-$n" -v md="$md" -v ma="$ma" -v mr="$mr" -v lo="$(head -1 "$tmp/r")" \
        -v hi="$(tail -1 "$tmp/r")" 'BEGIN {
      printf "%-11s %10.3f %10.3f %9.0fx %9.0fx %9.2f (pairs %.2f-%.2f)\n", n, md, ma, 2400 / md, 2400 / ma, mr, lo, hi }'
  done
done

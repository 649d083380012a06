#!/usr/bin/env bash
# A single-node Slurm cluster from Debian's packages (slurm-wlm, munge), in a directory of its own,
# for tests and for trying the Slurm executor on one machine (docs/cluster.md).
#
#   scripts/slurm-local.sh start [DIR]   start munged, slurmctld and slurmd; wait until the node
#                                        takes jobs; print `export SLURM_CONF=DIR/slurm.conf`
#   scripts/slurm-local.sh status [DIR]  sinfo of that cluster; exit 1 when it is not up
#   scripts/slurm-local.sh stop [DIR]    cancel its jobs, stop its daemons (SIGTERM, then SIGKILL),
#                                        remove DIR
#
# DIR defaults to $SLURM_LOCAL_DIR, else a new mktemp -d for start (printed) and the directory of
# $SLURM_CONF for status and stop. Every instance has its own munge key and socket, state and
# spool directories, logs and free TCP ports, so several can run at once (parallel tests); each
# instance's start and stop hold a lock on DIR/lock. Runs as root (SlurmUser=root): the
# facts of issue 12 (proctrack/linuxproc, task/none, cons_tres, no accounting).
#
# Exit codes: 0 ok; 1 a daemon did not start (its log's tail is printed); 3 Slurm or munge is not
# installed (scripts/install-deps.sh installs them); 4 not root.
set -euo pipefail

die() { echo "slurm-local: $*" >&2; exit "${2:-1}"; }

cmd=${1:-}
case "$cmd" in start|stop|status) ;; *) die "usage: $0 start|stop|status [DIR]" 2 ;; esac
dir=${2:-${SLURM_LOCAL_DIR:-}}
if [ -z "$dir" ] && [ "$cmd" != start ] && [ -n "${SLURM_CONF:-}" ]; then dir=$(dirname "$SLURM_CONF"); fi

# A free TCP port on 127.0.0.1 (the kernel's choice; a race with another binder is possible but
# the daemons then fail to bind and start reports it).
free_port() {
  python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'
}

pid_alive() { [ -n "${1:-}" ] && kill -0 "$1" 2>/dev/null; }

# Stop the daemons whose pids are in files "$@", together: SIGTERM, up to 10 s, then SIGKILL.
stop_pidfile() {
  local f pid pids=()
  for f in "$@"; do
    [ -f "$f" ] || continue
    pid=$(cat "$f" 2>/dev/null || true)
    if pid_alive "$pid"; then kill -TERM "$pid" 2>/dev/null || true; pids+=("$pid"); fi
  done
  for _ in $(seq 100); do
    local alive=0
    for pid in "${pids[@]}"; do pid_alive "$pid" && alive=1; done
    [ "$alive" = 0 ] && break
    sleep 0.1
  done
  for pid in "${pids[@]}"; do pid_alive "$pid" && kill -KILL "$pid" 2>/dev/null || true; done
  rm -f "$@"
}

do_stop() {
  [ -n "$dir" ] || die "stop: no DIR, \$SLURM_LOCAL_DIR or \$SLURM_CONF" 2
  [ -d "$dir" ] || return 0
  exec 9>"$dir/lock"; flock 9
  if [ -f "$dir/slurm.conf" ] && [ -f "$dir/slurmctld.pid" ] && pid_alive "$(cat "$dir/slurmctld.pid")"; then
    SLURM_CONF="$dir/slurm.conf" timeout 10 scancel --user=root --full >/dev/null 2>&1 || true
    # Let slurmd signal its job steps before it goes.
    for _ in $(seq 30); do
      [ -z "$(SLURM_CONF="$dir/slurm.conf" timeout 5 squeue --noheader --format=%i 2>/dev/null)" ] && break
      sleep 0.2
    done
  fi
  stop_pidfile "$dir/slurmd.pid" "$dir/slurmctld.pid"
  stop_pidfile "$dir/munged.pid"
  # What a killed slurmd may leave: slurmstepd processes of this cluster (their environment
  # names its slurm.conf) and everything below them (the job scripts, dolsim workers).
  local steps
  steps=$(grep -lzx -- "SLURM_CONF=$dir/slurm.conf" /proc/[0-9]*/environ 2>/dev/null |
          sed 's|/proc/\([0-9]*\)/environ|\1|' | while read -r p; do
            [ "$(cat "/proc/$p/comm" 2>/dev/null)" = slurmstepd ] && echo "$p"; done || true)
  if [ -n "$steps" ]; then
    ps -eo pid=,ppid= | awk -v roots="$steps" '
      BEGIN { n = split(roots, r, /[ \n]+/); for (i = 1; i <= n; i++) if (r[i] != "") mark[r[i]] = 1 }
      { parent[$1] = $2 }
      END { changed = 1
            while (changed) { changed = 0
              for (p in parent) if (!(p in mark) && (parent[p] in mark)) { mark[p] = 1; changed = 1 } }
            for (p in mark) print p }' | xargs -r kill -KILL 2>/dev/null || true
  fi
  rm -rf "$dir"
}

do_status() {
  [ -n "$dir" ] && [ -f "$dir/slurm.conf" ] || { echo "slurm-local: not running"; exit 1; }
  for d in munged slurmctld slurmd; do
    pid_alive "$(cat "$dir/$d.pid" 2>/dev/null || true)" || { echo "slurm-local: $d is not running ($dir)"; exit 1; }
  done
  echo "export SLURM_CONF=$dir/slurm.conf"
  SLURM_CONF="$dir/slurm.conf" sinfo
}

# The tail of a log, to say why a daemon did not start.
why() { echo "--- $1" >&2; tail -n 20 "$1" >&2 2>/dev/null || true; }

# A failed start: print the logs, stop what did start, keep DIR (its logs) for a look.
fail_start() {
  for f in "$dir"/log/*; do why "$f"; done
  stop_pidfile "$dir/slurmd.pid" "$dir/slurmctld.pid"; stop_pidfile "$dir/munged.pid"
  die "start: $1 (logs in $dir/log; '$0 stop $dir' removes it)"
}

do_start() {
  [ "$(id -u)" -eq 0 ] || die "start: needs root (SlurmUser=root in a private cluster)" 4
  for b in munged slurmctld slurmd sbatch squeue scancel scontrol sinfo python3; do
    command -v "$b" >/dev/null || die "start: '$b' is not installed (scripts/install-deps.sh installs slurm-wlm and munge)" 3
  done
  if [ -z "$dir" ]; then dir=$(mktemp -d /tmp/slurm-local.XXXXXX); fi
  mkdir -p "$dir"
  dir=$(cd "$dir" && pwd)
  exec 9>"$dir/lock"; flock 9
  if [ -f "$dir/slurmctld.pid" ] && pid_alive "$(cat "$dir/slurmctld.pid")"; then
    die "start: a cluster already runs in $dir (stop it first)"
  fi
  chmod 0755 "$dir"
  mkdir -p "$dir/state" "$dir/spool" "$dir/log" "$dir/munge"
  chmod 0700 "$dir/munge"
  # munge: a key of its own (munged refuses keys readable by others) and a socket in DIR.
  dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 status=none
  chmod 0400 "$dir/munge/munge.key"
  munged --key-file="$dir/munge/munge.key" --socket="$dir/munge/munge.socket" \
         --pid-file="$dir/munged.pid" --log-file="$dir/log/munged.log" \
         --seed-file="$dir/munge/munged.seed" --force 9>&- \
    || fail_start "munged did not start"
  local host ctld_port slurmd_port cpus mem
  host=$(hostname -s)
  ctld_port=$(free_port); slurmd_port=$(free_port)
  while [ "$slurmd_port" = "$ctld_port" ]; do slurmd_port=$(free_port); done
  cpus=$(nproc)
  mem=$(awk '/MemTotal/ {print int($2/1024*0.8)}' /proc/meminfo)
  cat >"$dir/slurm.conf" <<EOF
# Written by scripts/slurm-local.sh: a private single-node cluster in $dir.
ClusterName=dolsimlocal
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$dir/munge/munge.socket
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
SchedulerType=sched/builtin
# Finished jobs stay visible to squeue/scontrol for 60 s (the executor tracks with squeue).
MinJobAge=60
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
KillWait=2
MaxArraySize=10001
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
EOF
  export SLURM_CONF="$dir/slurm.conf"
  slurmctld -i -f "$SLURM_CONF" 9>&- 2>>"$dir/log/slurmctld.stderr" || fail_start "slurmctld did not start"
  slurmd -f "$SLURM_CONF" 9>&- 2>>"$dir/log/slurmd.stderr" || fail_start "slurmd did not start"
  # Up when the node is idle (takes jobs): at most 30 s.
  local state=""
  for _ in $(seq 150); do
    state=$(timeout 5 sinfo --noheader --nodes="$host" --format=%T 2>/dev/null | head -n1 || true)
    case "$state" in idle|idle~|mixed|allocated) break ;; esac
    sleep 0.2
  done
  case "$state" in
    idle|idle~|mixed|allocated) ;;
    *) fail_start "the node did not become idle (state '${state:-none}')" ;;
  esac
  echo "export SLURM_CONF=$SLURM_CONF"
}

"do_$cmd"

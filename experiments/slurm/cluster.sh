#!/usr/bin/env bash
# A private single-node Slurm cluster (munged + slurmctld + slurmd) living entirely under DIR.
#
#   cluster.sh start DIR    create DIR/slurm.conf etc., start the daemons, wait until the node is idle
#   cluster.sh stop DIR     cancel jobs, stop exactly the daemons started for DIR (idempotent)
#   cluster.sh status DIR   sinfo + squeue for the cluster in DIR
#
# Needs root and the Debian packages `slurm-wlm munge`; installs nothing. Never reads or writes
# the system Slurm/munge configuration: everything goes through SLURM_CONF=DIR/slurm.conf and a
# private munged socket (AuthInfo=socket=...). See README.md beside this file.
set -euo pipefail

PROG=$(basename "$0")
# The daemons live in /usr/sbin, which a CI or test environment's PATH may lack.
export PATH="$PATH:/usr/sbin:/sbin"
START_TIMEOUT=${CLUSTER_START_TIMEOUT:-60}

log() { echo "$PROG: $*" >&2; }
die() {
  local rc=$1
  shift
  log "error: $*"
  exit "$rc"
}

usage() {
  echo "usage: $PROG {start|stop|status} DIR" >&2
  exit 64
}

require_tools() {
  local missing=() t
  for t in munged munge unmunge slurmctld slurmd sbatch sinfo squeue scontrol scancel; do
    command -v "$t" >/dev/null 2>&1 || missing+=("$t")
  done
  if ((${#missing[@]})); then
    echo "$PROG: error: missing ${missing[*]}; install the Debian packages: apt-get install -y slurm-wlm munge" >&2
    exit 2
  fi
}

# --- process helpers --------------------------------------------------------------------------

# True when PID is a live, non-zombie process.
ours_alive_any() {
  local state
  state=$({ sed -E 's/^.*\) ([A-Za-z]).*$/\1/' "/proc/$1/stat"; } 2>/dev/null) || return 1
  [[ -n $state && $state != Z && $state != X ]]
}

# True when PID is a live (non-zombie) process whose command line mentions $DIR, i.e. one of ours.
ours_alive() {
  local pid=$1 cmd
  [[ $pid =~ ^[0-9]+$ ]] || return 1
  ours_alive_any "$pid" || return 1
  cmd=$({ tr '\0' ' ' <"/proc/$pid/cmdline"; } 2>/dev/null) || return 1
  [[ $cmd == *"$DIR/"* ]]
}

# Live slurmstepd processes started by this cluster's slurmd (they inherit SLURM_CONF=$DIR/slurm.conf).
our_stepds() {
  local p env
  for p in /proc/[0-9]*; do
    [[ $({ cat "$p/comm"; } 2>/dev/null) == slurmstepd ]] || continue
    env=$({ tr '\0' '\n' <"$p/environ"; } 2>/dev/null) || continue
    [[ $'\n'$env$'\n' == *$'\n'"SLURM_CONF=$DIR/slurm.conf"$'\n'* ]] || continue
    if ours_alive_any "${p#/proc/}"; then echo "${p#/proc/}"; fi
  done
  return 0
}

# The given pids and all their descendants.
with_descendants() {
  ps -e -o pid=,ppid= | awk -v roots="$*" '
    { parent[$1] = $2 }
    END {
      n = split(roots, r, " "); for (i = 1; i <= n; i++) keep[r[i]] = 1
      do { changed = 0; for (p in parent) if (!(p in keep) && (parent[p] in keep)) { keep[p] = 1; changed = 1 } } while (changed)
      for (p in keep) print p
    }'
}

# stop_pid NAME: SIGTERM the daemon recorded in $DIR/pids/NAME.pid, wait, SIGKILL after a grace period.
stop_pid() {
  local name=$1 f="$DIR/pids/$1.pid" pid i
  [[ -f $f ]] || return 0
  pid=$(cat "$f" 2>/dev/null || true)
  if ours_alive "$pid"; then
    kill -TERM "$pid" 2>/dev/null || true
    for ((i = 0; i < 150; i++)); do
      ours_alive "$pid" || break
      sleep 0.2
    done
    if ours_alive "$pid"; then
      log "$name (pid $pid) ignored SIGTERM for 30 s; sending SIGKILL"
      kill -KILL "$pid" 2>/dev/null || true
      for ((i = 0; i < 50; i++)); do
        ours_alive "$pid" || break
        sleep 0.2
      done
    fi
    ours_alive "$pid" && die 1 "$name (pid $pid) is still running"
    log "stopped $name (pid $pid)"
  fi
  rm -f "$f"
}

# spawn NAME CMD...: start CMD in the foreground mode of the daemon, detached into its own session,
# all fds redirected (so a caller reading our stdout is never held open), and record its pid.
spawn() {
  local name=$1
  shift
  setsid "$@" </dev/null >>"$DIR/log/$name.out" 2>&1 &
  echo $! >"$DIR/pids/$name.pid"
}

show_logs() {
  local f
  for f in "$DIR"/log/*; do
    [[ -s $f ]] || continue
    echo "---- tail $f" >&2
    tail -n 15 "$f" >&2
  done
}

fail_start() {
  log "error: $*"
  show_logs
  log "stopping what was started"
  do_stop || true
  exit 1
}

# --- configuration ----------------------------------------------------------------------------

port_free() {
  local out
  out=$(ss -Htan "( sport = :$1 )" 2>/dev/null) || return 1
  [[ -z $out ]]
}

# Two free consecutive TCP ports, starting from a base derived from DIR (so two clusters in two
# directories are unlikely to even try the same pair).
pick_ports() {
  local base p i
  base=$(($(printf '%s' "$DIR" | cksum | cut -d' ' -f1) % 10000))
  for ((i = 0; i < 500; i++)); do
    p=$((20000 + ((base + 2 * i) % 20000) / 2 * 2))
    if port_free "$p" && port_free "$((p + 1))"; then
      echo "$p"
      return 0
    fi
  done
  return 1
}

write_conf() {
  local host=$1 ctld_port=$2 slurmd_port=$3 hw cpus boards sockets cores threads mem real
  # slurmd -C prints this machine's real topology (it needs no slurm.conf).
  hw=$(slurmd -C 2>/dev/null | head -n1 || true)
  field() { sed -nE "s/.*[[:space:]]$1=([0-9]+).*/\1/p" <<<"$hw"; }
  cpus=$(field CPUs)
  boards=$(field Boards)
  sockets=$(field SocketsPerBoard)
  cores=$(field CoresPerSocket)
  threads=$(field ThreadsPerCore)
  mem=$(field RealMemory)
  [[ -n $cpus ]] || cpus=$(nproc)
  [[ -n $mem ]] || mem=$(($(awk '/^MemTotal:/ {print $2}' /proc/meminfo) / 1024))
  # A bit below physical: a node that reports less memory than configured is drained.
  real=$((mem * 95 / 100))
  local topo="CPUs=$cpus"
  if [[ -n $boards && -n $sockets && -n $cores && -n $threads ]]; then
    topo="CPUs=$cpus Boards=$boards SocketsPerBoard=$sockets CoresPerSocket=$cores ThreadsPerCore=$threads"
  fi

  cat >"$DIR/slurm.conf" <<EOF
# Generated by $PROG for a private single-node test cluster. Do not use system-wide.
ClusterName=beliefsteer
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port

AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$DIR/munge/munge.socket

StateSaveLocation=$DIR/state
SlurmdSpoolDir=$DIR/spool/slurmd
SlurmctldPidFile=$DIR/run/slurmctld.pid
SlurmdPidFile=$DIR/run/slurmd.pid
SlurmctldLogFile=$DIR/log/slurmctld.log
SlurmdLogFile=$DIR/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
PlugStackConfig=$DIR/plugstack.conf

ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobContainerType=job_container/none
SwitchType=switch/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
# Cancel jobs whose dependency can never be satisfied (afterok on a failed job) instead of leaving
# them pending forever with Reason=DependencyNeverSatisfied.
DependencyParameters=kill_invalid_depend
MailProg=/bin/true

AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none

SlurmctldTimeout=300
SlurmdTimeout=300
MessageTimeout=60
BatchStartTimeout=60
InactiveLimit=0
KillWait=10
Waittime=0
MinJobAge=3600
MaxJobCount=100000
MaxArraySize=100001

NodeName=$host NodeAddr=127.0.0.1 $topo RealMemory=$real State=UNKNOWN
PartitionName=main Nodes=$host Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
EOF
  # Empty SPANK plugin stack, so the system's /etc/slurm/plugstack.conf.d is not picked up.
  : >"$DIR/plugstack.conf"

  cat >"$DIR/env" <<EOF
# Source this file to use the private Slurm cluster in $DIR.
export SLURM_CONF=$DIR/slurm.conf
EOF
}

# --- subcommands ------------------------------------------------------------------------------

do_start() {
  require_tools
  [[ $(id -u) -eq 0 ]] || die 1 "must run as root (munged, slurmctld and slurmd run as root here)"
  local host ctld_port
  host=$(hostname -s)
  [[ -n $host ]] || die 1 "empty short hostname"
  # Unix socket paths are limited to 108 bytes; slurmd puts step sockets in its spool directory.
  local longest="$DIR/spool/slurmd/${host}_4294967294.4294967294"
  ((${#longest} < 108)) || die 1 "DIR path too long for Unix sockets (keep it under ~$((108 - ${#longest} + ${#DIR})) characters)"
  if [[ -e $DIR ]]; then
    [[ -d $DIR ]] || die 1 "$DIR exists and is not a directory"
    [[ -z $(ls -A "$DIR") ]] || die 1 "$DIR is not empty; give a fresh directory"
  fi
  mkdir -p "$DIR"
  # munged insists that every directory above its socket is executable by all.
  chmod 755 "$DIR"
  mkdir -p "$DIR"/{munge,state,spool/slurmd,run,log,pids}
  chmod 755 "$DIR/munge"
  chmod 700 "$DIR/state"

  ctld_port=$(pick_ports) || die 1 "no two free consecutive TCP ports found"
  write_conf "$host" "$ctld_port" "$((ctld_port + 1))"
  export SLURM_CONF="$DIR/slurm.conf"

  # munged with a private key and socket.
  local key="$DIR/munge/munge.key" sock="$DIR/munge/munge.socket" i
  (umask 077 && head -c 1024 /dev/urandom >"$key")
  chmod 600 "$key"
  spawn munged munged --foreground --force --socket="$sock" --key-file="$key" \
    --log-file="$DIR/log/munged.log" --pid-file="$DIR/run/munged.pid" --seed-file="$DIR/munge/munged.seed"
  for ((i = 0; i < 50; i++)); do
    if [[ -S $sock ]] && munge -S "$sock" -n 2>/dev/null | unmunge -S "$sock" >/dev/null 2>&1; then
      break
    fi
    ours_alive "$(cat "$DIR/pids/munged.pid")" || fail_start "munged exited"
    sleep 0.2
  done
  ((i < 50)) || fail_start "munged did not answer on $sock within 10 s"

  spawn slurmctld slurmctld -D -f "$SLURM_CONF"
  local deadline=$((SECONDS + START_TIMEOUT))
  until [[ $(scontrol ping 2>/dev/null || true) == *'is UP'* ]]; do
    ours_alive "$(cat "$DIR/pids/slurmctld.pid")" || fail_start "slurmctld exited"
    ((SECONDS < deadline)) || fail_start "slurmctld did not answer within ${START_TIMEOUT} s"
    sleep 0.5
  done

  spawn slurmd slurmd -D -f "$SLURM_CONF" -N "$host"
  local state=""
  while :; do
    state=$(sinfo -h -n "$host" -o '%T' 2>/dev/null | head -n1 || true)
    [[ $state == idle ]] && break
    ours_alive "$(cat "$DIR/pids/slurmd.pid")" || fail_start "slurmd exited"
    ((SECONDS < deadline)) || fail_start "node $host not idle within ${START_TIMEOUT} s (state: ${state:-unknown})"
    sleep 0.5
  done

  log "cluster up in $DIR: node $host idle, slurmctld port $ctld_port, slurmd port $((ctld_port + 1))"
  log "use it with: source $DIR/env"
  echo "export SLURM_CONF=$DIR/slurm.conf"
}

do_stop() {
  [[ -d $DIR ]] || {
    log "$DIR does not exist; nothing to stop"
    return 0
  }
  [[ -d $DIR/pids ]] || return 0
  export SLURM_CONF="$DIR/slurm.conf"
  local i pids
  # Cancel every job of this (private) cluster so no job processes outlive the daemons.
  if [[ -f $SLURM_CONF ]] && ours_alive "$(cat "$DIR/pids/slurmctld.pid" 2>/dev/null || true)"; then
    local jobs
    jobs=$(squeue -h -o '%A' 2>/dev/null || true)
    if [[ -n $jobs ]]; then
      # shellcheck disable=SC2086
      scancel $jobs 2>/dev/null || true
      for ((i = 0; i < 60; i++)); do
        [[ -z $(squeue -h -t R,CG,CF -o '%A' 2>/dev/null || true) && -z $(our_stepds) ]] && break
        sleep 0.5
      done
    fi
  fi
  stop_pid slurmd
  # Fallback when the controller could not cancel the jobs: kill leftover step daemons of this
  # cluster together with their job processes.
  pids=$(our_stepds)
  if [[ -n $pids ]]; then
    # shellcheck disable=SC2086
    pids=$(with_descendants $pids | tr '\n' ' ')
    log "killing leftover slurmstepd and job processes: $pids"
    # shellcheck disable=SC2086
    kill -KILL $pids 2>/dev/null || true
  fi
  stop_pid slurmctld
  stop_pid munged
  rm -f "$DIR/munge/munge.socket" "$DIR/munge/munge.socket.lock"
}

do_status() {
  [[ -f $DIR/slurm.conf ]] || die 1 "no cluster in $DIR (no slurm.conf)"
  export SLURM_CONF="$DIR/slurm.conf"
  local rc=0
  sinfo || rc=$?
  squeue || rc=$?
  return "$rc"
}

(($# == 2)) || usage
CMD=$1
DIR=$(realpath -m -- "$2")
[[ $DIR != / ]] || die 1 "refusing DIR=/"
case $CMD in
  start) do_start ;;
  stop) do_stop ;;
  status) do_status ;;
  *) usage ;;
esac

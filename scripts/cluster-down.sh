#!/usr/bin/env bash
# Stop the single-node SLURM that scripts/cluster-up.sh started from CLUSTER_DIR (default
# .cluster): cancel its jobs, then stop slurmd, slurmctld and munged by the PIDs it recorded
# (TERM, then KILL after a grace period), and any job step left in their sessions. The logs stay.
set -uo pipefail

DIR=${CLUSTER_DIR:-.cluster}
[ -d "$DIR/pids" ] || { echo "cluster-down: nothing started from $DIR"; exit 0; }
DIR=$(cd "$DIR" && pwd)
export SLURM_CONF="$DIR/slurm.conf"

alive() { [ -n "$1" ] && kill -0 "$1" 2>/dev/null && [ "$(ps -o stat= -p "$1" | cut -c1)" != Z ]; }
pid_of() { cat "$DIR/pids/$1.pid" 2>/dev/null; }

# the jobs first, while slurmctld and slurmd can still end them cleanly
if alive "$(pid_of slurmctld)"; then
  scancel --user="$(id -un)" 2>/dev/null || true
  for _ in $(seq 50); do
    [ -z "$(squeue -h -o %i 2>/dev/null)" ] && break
    sleep 0.2
  done
fi

# every process in the daemons' own sessions (each was started by setsid, so the session id is
# the PID recorded), job steps included
in_session() { ps -eo pid=,sid= | awk -v s="$1" '$2 == s && $1 != s {print $1}'; }

stop() {  # NAME: TERM the daemon and what runs in its session, wait, then KILL what is left
  local name=$1 pid
  pid=$(pid_of "$name")
  alive "$pid" || return 0
  local members
  members=$(in_session "$pid")
  kill -TERM "$pid" $members 2>/dev/null || true
  for _ in $(seq 50); do
    alive "$pid" || break
    sleep 0.1
  done
  members="$pid $(in_session "$pid")"
  for p in $members; do alive "$p" && kill -KILL "$p" 2>/dev/null; done
  echo "cluster-down: stopped $name (PID $pid)"
}

# a job step slurmd left behind (it runs in a session of its own): found by the SLURM_CONF of
# this cluster in its environment; TERM it and its session, then KILL
steps() {
  local p
  for p in $(pgrep -x slurmstepd); do
    tr '\0' '\n' 2>/dev/null <"/proc/$p/environ" | grep -qx "SLURM_CONF=$SLURM_CONF" && echo "$p"
  done
}
stop_steps() {
  local sig=$1 p
  for p in $(steps); do
    kill "-$sig" $(ps -eo pid=,sid= | awk -v s="$(ps -o sid= -p "$p")" '$2 == s {print $1}') "$p" 2>/dev/null
  done
}

stop slurmd
stop_steps TERM
for _ in $(seq 30); do [ -z "$(steps)" ] && break; sleep 0.1; done
stop_steps KILL
stop slurmctld
stop munged
rm -rf "$DIR/pids"

#!/usr/bin/env bash
# Start a single-node SLURM (munged, slurmctld, slurmd) on loopback, for tests and trying out
# the SLURM recipes of docs/guide/cluster.md. Everything it writes lives in one state folder:
#   CLUSTER_DIR  (default .cluster)  slurm.conf, the munge key, spools, logs, PID files, env
#   CLUSTER_CPUS (default 2)         CPUs of the one node
#   SLURMCTLD_PORT / SLURMD_PORT     (default 6817 / 6818)
# Prints the line to source (`. CLUSTER_DIR/env`) so sbatch & co. find this cluster, then waits
# until the node is idle. scripts/cluster-down.sh stops what this started, by PID.
set -euo pipefail

DIR=${CLUSTER_DIR:-.cluster}
CPUS=${CLUSTER_CPUS:-2}
CTLD_PORT=${SLURMCTLD_PORT:-6817}
SLURMD_PORT=${SLURMD_PORT:-6818}
WAIT_S=${CLUSTER_WAIT_S:-60}

for exe in munged mungekey slurmctld slurmd sinfo; do
  command -v "$exe" >/dev/null || {
    echo "cluster-up: $exe not found: install slurm-wlm and munge (make cluster-deps)" >&2
    exit 3
  }
done

mkdir -p "$DIR"
DIR=$(cd "$DIR" && pwd)
if [ -e "$DIR/pids" ]; then
  for name in munged slurmctld slurmd; do
    f="$DIR/pids/$name.pid"
    if [ -f "$f" ] && kill -0 "$(cat "$f")" 2>/dev/null; then
      echo "cluster-up: $name already runs from $DIR (PID $(cat "$f")); scripts/cluster-down.sh first" >&2
      exit 1
    fi
  done
fi
rm -rf "$DIR/spool" "$DIR/state" "$DIR/munge" "$DIR/log" "$DIR/pids"
mkdir -p "$DIR/spool" "$DIR/state" "$DIR/munge" "$DIR/log" "$DIR/pids"
# munged checks that its folders are not writable by others
chmod 0700 "$DIR/munge"
chmod 0755 "$DIR" "$DIR/pids" "$DIR/log"

USER_NAME=$(id -un)
MUNGE_SOCKET="$DIR/munge/munge.socket"
mungekey --create --keyfile="$DIR/munge/munge.key" --force
chmod 0600 "$DIR/munge/munge.key"

cat > "$DIR/slurm.conf" <<CONF
# written by scripts/cluster-up.sh: one node on loopback, state under $DIR
ClusterName=legoeca
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$CTLD_PORT
SlurmdPort=$SLURMD_PORT
SlurmUser=$USER_NAME
SlurmdUser=$USER_NAME
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$MUNGE_SOCKET
StateSaveLocation=$DIR/state
SlurmdSpoolDir=$DIR/spool
SlurmctldPidFile=$DIR/pids/slurmctld.own.pid
SlurmdPidFile=$DIR/pids/slurmd.own.pid
SlurmctldLogFile=$DIR/log/slurmctld.log
SlurmdLogFile=$DIR/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
MpiDefault=none
ReturnToService=2
SlurmdParameters=config_overrides
MailProg=/bin/true
SchedulerParameters=sched_interval=1
MessageTimeout=10
KillWait=2
InactiveLimit=0
MinJobAge=300
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=8192 State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF

cat > "$DIR/env" <<ENV
export SLURM_CONF=$DIR/slurm.conf
ENV
export SLURM_CONF="$DIR/slurm.conf"

start() {  # NAME CMD...: start a daemon in the foreground of its own session, record its PID
  local name=$1
  shift
  setsid "$@" >"$DIR/log/$name.out" 2>&1 </dev/null &
  echo $! >"$DIR/pids/$name.pid"
}

t0=$(date +%s.%N)
start munged munged --foreground --force --socket="$MUNGE_SOCKET" --key-file="$DIR/munge/munge.key" \
  --pid-file="$DIR/pids/munged.own.pid" --log-file="$DIR/log/munged.log" \
  --seed-file="$DIR/munge/munged.seed"
for _ in $(seq 50); do [ -S "$MUNGE_SOCKET" ] && break; sleep 0.1; done
start slurmctld slurmctld -D -i -f "$DIR/slurm.conf"
start slurmd slurmd -D -N localhost -f "$DIR/slurm.conf"

deadline=$(( $(date +%s) + WAIT_S ))
while :; do
  for name in munged slurmctld slurmd; do
    if ! kill -0 "$(cat "$DIR/pids/$name.pid")" 2>/dev/null; then
      echo "cluster-up: $name exited; its log:" >&2
      tail -n 20 "$DIR/log/$name.out" "$DIR/log/$name.log" 2>/dev/null >&2 || true
      CLUSTER_DIR=$DIR "$(dirname "$0")/cluster-down.sh" >/dev/null 2>&1 || true
      exit 1
    fi
  done
  state=$(sinfo -h -N -o %t 2>/dev/null | head -n1 || true)
  [ "$state" = idle ] && break
  if [ "$(date +%s)" -ge "$deadline" ]; then
    echo "cluster-up: the node is not idle after ${WAIT_S}s (state: ${state:-none}); logs in $DIR/log" >&2
    CLUSTER_DIR=$DIR "$(dirname "$0")/cluster-down.sh" >/dev/null 2>&1 || true
    exit 1
  fi
  sleep 0.2
done
t1=$(date +%s.%N)
printf 'cluster-up: SLURM is up in %.1f s (1 node, %s CPUs, ports %s/%s); state in %s\n' \
  "$(awk "BEGIN {print $t1 - $t0}")" "$CPUS" "$CTLD_PORT" "$SLURMD_PORT" "$DIR"
echo "cluster-up: use it with: . $DIR/env"

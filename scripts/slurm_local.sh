#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, without systemd, for tests and
# trying `ddpg study --launcher slurm`:
#   bash scripts/slurm_local.sh start [DIR]   # munged, slurmctld, slurmd; prints `export SLURM_CONF=...`
#   bash scripts/slurm_local.sh stop [DIR]    # stops only the daemons it started (their pid files in DIR)
# DIR (default /tmp/ddpg-slurm) holds the config, the state, the logs and the
# pid files. The node has this machine's CPUs; ProctrackType=proctrack/linuxproc
# and TaskPlugin=task/none need no cgroups. Debian: slurmctld slurmd slurm-client munge.
set -euo pipefail
cmd="${1:-}"
dir="$(realpath -m "${2:-/tmp/ddpg-slurm}")"
node="$(hostname -s)"
conf="$dir/slurm.conf"

stop_pid() {  # name, pid file
  [ -f "$2" ] || return 0
  local pid
  pid="$(cat "$2")"
  if kill -0 "$pid" 2>/dev/null; then
    kill "$pid"
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -0 "$pid" 2>/dev/null && kill -9 "$pid" 2>/dev/null || true
  fi
  rm -f "$2"
  echo "slurm_local: stopped $1 ($pid)"
}

case "$cmd" in
start)
  [ "$(id -u)" -eq 0 ] || { echo "slurm_local: run as root (slurmd runs jobs as their users)" >&2; exit 2; }
  for p in munged slurmctld slurmd sbatch; do
    command -v "$p" >/dev/null || { echo "slurm_local: $p not found (apt-get install slurmctld slurmd slurm-client munge)" >&2; exit 2; }
  done
  if [ -f "$dir/slurmctld.pid" ] && kill -0 "$(cat "$dir/slurmctld.pid")" 2>/dev/null; then
    echo "slurm_local: already running in $dir"; echo "export SLURM_CONF=$conf"; exit 0
  fi
  mkdir -p "$dir"/{state,spool,munge}
  chmod 700 "$dir/munge"
  # Our own munge key and socket: nothing shared with a munged the system may run.
  [ -f "$dir/munge/munge.key" ] || dd if=/dev/urandom of="$dir/munge/munge.key" bs=1 count=1024 status=none
  chmod 400 "$dir/munge/munge.key"
  munged --force --key-file="$dir/munge/munge.key" --socket="$dir/munge/munge.socket" \
         --pid-file="$dir/munged.pid" --log-file="$dir/munged.log" --seed-file="$dir/munge/munge.seed"
  cpus="$(nproc)"
  mem="$(awk '/MemTotal/ {print int($2 / 1024 * 0.9)}' /proc/meminfo)"
  cat > "$conf" <<EOF
# Written by scripts/slurm_local.sh: a one-node cluster for ddpg's tests.
ClusterName=ddpg-local
SlurmctldHost=$node(127.0.0.1)
SlurmctldPort=16817
SlurmdPort=16818
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
SchedulerParameters=sched_interval=2
MpiDefault=none
SwitchType=switch/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
ReturnToService=2
KillWait=10
MinJobAge=600
MessageTimeout=20
NodeName=$node NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
  export SLURM_CONF="$conf"
  slurmctld -f "$conf"
  slurmd -f "$conf" -N "$node"
  for _ in $(seq 100); do
    if sinfo -h -o %t 2>/dev/null | grep -qE "idle|mix|alloc"; then
      echo "slurm_local: one node ($node, $cpus CPUs) up in $dir"
      echo "export SLURM_CONF=$conf"
      exit 0
    fi
    sleep 0.2
  done
  echo "slurm_local: the node did not come up; see $dir/slurmctld.log and $dir/slurmd.log" >&2
  exit 1
  ;;
stop)
  stop_pid slurmd "$dir/slurmd.pid"
  stop_pid slurmctld "$dir/slurmctld.pid"
  stop_pid munged "$dir/munged.pid"
  ;;
*)
  echo "usage: $0 start|stop [DIR]" >&2
  exit 2
  ;;
esac

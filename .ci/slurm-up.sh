#!/usr/bin/env bash
# Start a one-node SLURM cluster (Debian 12: slurmctld slurmd slurm-client munge, SLURM 22.05) for
# the scheduler tests.  Run as root.  Idempotent: when the daemons recorded by a previous call are
# alive and the node answers, it returns at once.  The pids it starts go to $LJW_SLURM_PIDS
# (default /run/ljw-slurm.pids); .ci/slurm-down.sh stops exactly those.
set -euo pipefail

PIDS=${LJW_SLURM_PIDS:-/run/ljw-slurm.pids}
HOST=$(hostname -s)
CONF=/etc/slurm/slurm.conf

say() { echo "slurm-up: $*"; }

alive() {  # every recorded pid alive and the node usable
  [ -s "$PIDS" ] || return 1
  local name pid
  while read -r name pid; do kill -0 "$pid" 2>/dev/null || return 1; done <"$PIDS"
  sinfo -h -N -o '%T' 2>/dev/null | grep -Eq '^(idle|mixed|allocated)'
}

if alive; then say "already running ($(tr '\n' ' ' <"$PIDS"))"; exit 0; fi
[ "$(id -u)" = 0 ] || { say "must run as root (it installs packages and starts daemons)"; exit 1; }

# -- install -------------------------------------------------------------------------------
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v sbatch >/dev/null \
   || ! command -v munged >/dev/null; then
  say "installing slurmctld slurmd slurm-client munge"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends slurmctld slurmd slurm-client munge >/dev/null
fi

# -- munge ---------------------------------------------------------------------------------
install -d -o munge -g munge -m 700 /etc/munge /var/lib/munge /var/log/munge
install -d -o munge -g munge -m 755 /run/munge
if [ ! -s /etc/munge/munge.key ]; then
  dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
fi
chown munge:munge /etc/munge/munge.key && chmod 400 /etc/munge/munge.key

# -- slurm.conf (one node, no cgroups) -----------------------------------------------------
install -d -m 755 /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
cat >"$CONF.new" <<EOF
# written by ljworkflow .ci/slurm-up.sh: one-node test cluster
ClusterName=ljw
SlurmctldHost=$HOST
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/filetxt
JobCompLoc=/var/log/slurm/jobcomp.log
MinJobAge=600
KillWait=10
InactiveLimit=0
SchedulerType=sched/backfill
NodeName=$HOST CPUs=$(nproc) State=UNKNOWN
PartitionName=debug Nodes=$HOST Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
EOF
if cmp -s "$CONF.new" "$CONF"; then rm "$CONF.new"; else mv "$CONF.new" "$CONF"; fi

# -- start what is not running; record what this script started ---------------------------
: >"$PIDS.new"
start() {  # name pidfile command...
  local name=$1 pidfile=$2; shift 2
  if [ -s "$pidfile" ] && kill -0 "$(cat "$pidfile")" 2>/dev/null; then
    say "$name already running (pid $(cat "$pidfile")), not started here: left out of $PIDS"
    return
  fi
  "$@"
  for _ in $(seq 50); do [ -s "$pidfile" ] && kill -0 "$(cat "$pidfile")" 2>/dev/null && break; sleep 0.1; done
  [ -s "$pidfile" ] || { say "$name did not start; see its log"; exit 1; }
  echo "$name $(cat "$pidfile")" >>"$PIDS.new"
}
start munged /run/munge/munged.pid runuser -u munge -- munged
start slurmctld /run/slurmctld.pid slurmctld
start slurmd /run/slurmd.pid slurmd
# keep earlier records of daemons still alive (a second call that found them running)
{ [ -f "$PIDS" ] && while read -r name pid; do kill -0 "$pid" 2>/dev/null && echo "$name $pid"; done <"$PIDS"
  cat "$PIDS.new"; } >"$PIDS.tmp" || true
mv "$PIDS.tmp" "$PIDS" && rm -f "$PIDS.new"

# -- wait until the node takes jobs -------------------------------------------------------
for _ in $(seq 60); do
  state=$(sinfo -h -N -o '%T' 2>/dev/null | head -1 || true)
  case "$state" in
    idle|mixed|allocated) say "node $HOST $state (pids: $(tr '\n' ' ' <"$PIDS"))"; exit 0 ;;
    down*|drain*) scontrol update nodename="$HOST" state=resume 2>/dev/null || true ;;
  esac
  sleep 0.5
done
say "node did not become idle: sinfo says '${state:-nothing}'; see /var/log/slurm/*.log"
exit 1

#!/usr/bin/env bash
# Stop exactly the daemons .ci/slurm-up.sh recorded (by pid), newest first; nothing else.
set -uo pipefail
PIDS=${LJW_SLURM_PIDS:-/run/ljw-slurm.pids}
[ -s "$PIDS" ] || { echo "slurm-down: nothing recorded in $PIDS"; exit 0; }
tac "$PIDS" | while read -r name pid; do
  if kill -0 "$pid" 2>/dev/null; then
    kill -TERM "$pid"
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -0 "$pid" 2>/dev/null && kill -KILL "$pid"
    echo "slurm-down: stopped $name ($pid)"
  fi
done
rm -f "$PIDS"

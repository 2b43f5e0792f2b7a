#!/bin/bash
# down.sh - stop the single-node cluster started by up.sh, by PID (pid files).
# cannonball's copy of ../shared/slurm/down.sh.
# Order: cancel jobs, slurmd, slurmctld, munged.  SIGTERM, then wait.
SPOOL=${SLURM_SPOOL:-/var/spool/slurm}

stop_pidfile() {   # stop_pidfile NAME PIDFILE
  local name=$1 pf=$2 pid
  [ -s "$pf" ] || { echo "$name: no pid file"; return 0; }
  pid=$(cat "$pf")
  if ! kill -0 "$pid" 2>/dev/null; then echo "$name: not running"; rm -f "$pf"; return 0; fi
  kill -TERM "$pid"
  for _ in $(seq 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
  if kill -0 "$pid" 2>/dev/null; then echo "$name: still alive, SIGKILL $pid"; kill -KILL "$pid"; fi
  rm -f "$pf"
  echo "$name: stopped (pid $pid)"
}

if [ "${1:-}" != "--keep-jobs" ] && scontrol ping 2>/dev/null | grep -q 'is UP'; then
  squeue -h -o %i | xargs -r scancel 2>/dev/null || true     # every user's jobs
  for _ in $(seq 50); do [ -z "$(squeue -h -t R,CG -o %i 2>/dev/null)" ] && break; sleep 0.2; done
fi
stop_pidfile slurmd    "$SPOOL/slurmd.pid"
stop_pidfile slurmctld "$SPOOL/slurmctld.pid"
stop_pidfile munged    /run/munge/munged.pid

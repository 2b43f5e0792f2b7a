#!/usr/bin/env bash
# The Slurm executor's overhead, measured on a running Slurm (docs/sweeps.md's
# numbers): scenarios/quick.toml with 3 repetitions x 2 ball angles (3 beds,
# 6 runs), run locally (-j 2) and through Slurm (--max-parallel 2, one CPU
# per task), REPS times each, in a fresh temporary folder.
#
#   scripts/slurm-bench.sh [REPS]        (default 3; needs sbatch, squeue)
#
# Prints, per repetition: the local sweep's wall time, the Slurm sweep's
# (submission to the report job's end), and per shot task: the task's own
# time (read the job and config, load the bed, run, store) minus the run's
# wall time, and the gap from one task's end to the start of the task that
# took its slot (Slurm's launch latency).
set -euo pipefail
REPS=${1:-3}
B=${CANNONBALL:-$(dirname "$0")/../target/release/cannonball}
[ -x "$B" ] || B=$(command -v cannonball)
W=$(mktemp -d /tmp/cannonball-slurm-bench.XXXXXX)
( echo 'repetitions = 3'; cat "$(dirname "$0")/../scenarios/quick.toml"
  printf '\n[sweep]\n"ball.angle" = [80.0, 90.0]\n' ) > "$W/qb.toml"
echo "binary $B; $(nproc) CPUs; load $(cut -d' ' -f1-3 /proc/loadavg); $(sinfo --version)"
for r in $(seq "$REPS"); do
  "$B" sweep "$W/qb.toml" --root "$W/local$r" >/dev/null 2>&1 || true
  lw=$(python3 -c "import json,sys;print('%.2f'%json.load(open(sys.argv[1]))['wall_time_s'])" "$W/local$r/quick/sweep.json")
  t0=$(date +%s.%N)
  "$B" sweep "$W/qb.toml" --root "$W/slurm$r" --executor slurm --max-parallel 2 >/dev/null
  J=$(ls "$W/slurm$r/quick/jobs/")
  L="$W/slurm$r/quick/jobs/$J/logs"
  until grep -qs "finished job" "$L/report.out"; do sleep 0.05; done
  t1=$(date +%s.%N)
  python3 - "$L" "$lw" "$t0" "$t1" <<'PY'
import glob, re, sys
logs, lw, t0, t1 = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
tasks = []
for f in glob.glob(logs + "/*.out"):
    t = open(f).read()
    s = re.search(r"started at ([0-9.]+)", t)
    e = re.search(r"took ([0-9.]+) s, ended at ([0-9.]+)", t)
    w = re.search(r"wall=([0-9.]+)s", t)
    if s and e:
        tasks.append((float(s.group(1)), float(e.group(2)), float(e.group(1)), float(w.group(1)) if w else None, f))
over = [took - wall for (_, _, took, wall, _) in tasks if wall is not None]
runs = [wall for (_, _, _, wall, _) in tasks if wall is not None]
ends = sorted(e for (_, e, _, _, _) in tasks)
starts = sorted(s for (s, _, _, _, _) in tasks)
# Slot hand-over: each start after the first two (2 slots) follows an end.
gaps = [s - max(e for e in ends if e <= s) for s in starts[2:] if any(e <= s for e in ends)]
print("local %.2f s | slurm %.2f s (submit to report) | per shot task: overhead %.3f-%.3f s on runs of %.2f-%.2f s | slot hand-over gap %.2f-%.2f s"
      % (lw, t1 - t0, min(over), max(over), min(runs), max(runs), min(gaps), max(gaps)))
PY
done
echo "load after $(cut -d' ' -f1-3 /proc/loadavg); data in $W"

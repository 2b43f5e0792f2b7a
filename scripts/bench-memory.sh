#!/usr/bin/env bash
# Memory per bead on a large frictional bed (docs/speed.md, "what a bead
# carries"): issue 21's target is 500 B per bead beyond the binary's own
# footprint on a 10^6-bead bed settled and shot.
#
#   scripts/bench-memory.sh [--settled] [BEADS] BINARY...
#
#   e.g. scripts/bench-memory.sh 1000000 target/release/cannonball /tmp/cb-old
#        scripts/bench-memory.sh --settled 1000000 target/release/cannonball
#
# Each binary runs scenarios/uehara.toml (Coulomb friction with rotation,
# walls, the ball) on a generated bed of BEADS beads (default 10^6) in a
# box scaled to keep the bed's depth (0.57 m for 10^6), 1010 settle steps
# (the settle's time limit) and 500 shot steps on 1 thread, and a
# 400-bead run of the same scene (its footprint); it prints both peak
# resident sets (GNU time's %M, MB of 10^6 B), the run's wall time and
# the bytes per bead beyond the small run. The peak is the stepping and
# the list's rebuilds (a build's own buffers, the wall springs' second
# buffer), which a whole settle and shot only repeat for longer; 210
# steps saw too few builds (2026-12-25: 485 B per bead, 520 B in these
# 1510). A generated bed is loose (3.6 listed pairs per bead at a 3 mm
# skin); with --settled the bed is the
# settled 20 000-bead bed of shared/bench/lammps-friction tiled side by
# side (k x k copies, k the nearest to BEADS / 20 000's square root: 7 x 7
# = 980 000 beads in a 1.085 m box, 2.2 touching pairs per bead and, at
# uehara.toml's 1 mm skin, 4.3 listed (7.8 at 3 mm), as in the impact-law
# runs), settled and shot alike. The page
# cache is dropped first where that is allowed (a binary copied just
# before it runs is mapped with more of its pages resident); each small
# run is repeated and the larger figure kept.
set -euo pipefail
BEADS=1000000
SETTLED=
if [ "${1:-}" = --settled ]; then SETTLED=1; shift; fi
if [[ ${1:-} =~ ^[0-9]+$ ]]; then BEADS=$1; shift; fi
[ $# -ge 1 ] || { echo "usage: $0 [--settled] [BEADS] BINARY..." >&2; exit 2; }
ROOT=$(cd "$(dirname "$0")/.." && pwd)
SCEN=$ROOT/scenarios/uehara.toml
W=$(mktemp -d /tmp/cannonball-bench-memory.XXXXXX)
trap 'rm -rf "$W"' EXIT
SIDE=$(python3 -c "print(round(0.57 * ($BEADS / 1e6) ** 0.5, 4))")
BED=()
if [ -n "$SETTLED" ]; then
  DECKS=${BENCH_DIR:-$ROOT/../shared/bench/lammps-friction}
  K=$(python3 -c "print(max(1, round(($BEADS / 20000) ** 0.5)))")
  gunzip -c "$DECKS/settled20k.xyz.gz" > "$W/settled20k.xyz"
  # k x k copies of the bed (its box 0.155 m), each shifted by whole boxes.
  python3 - "$W/settled20k.xyz" "$W/tiled.xyz" "$K" <<'PY'
import sys
src, out, k = sys.argv[1], sys.argv[2], int(sys.argv[3])
box = 0.155
lines = open(src).read().splitlines()
n = int(lines[0])
head = lines[1].replace('Lattice="0.155 0 0 0 0.155 0 0 0 0.155"',
                        'Lattice="%g 0 0 0 %g 0 0 0 0.155"' % (box * k, box * k))
with open(out, "w") as f:
    f.write("%d\n%s\n" % (n * k * k, head))
    for t in range(k * k):
        a, b = divmod(t, k)
        for line in lines[2:2 + n]:
            p = line.split()
            p[0] = str(int(p[0]) + t * n)
            p[2] = repr(float(p[2]) + a * box)
            p[3] = repr(float(p[3]) + b * box)
            f.write(" ".join(p) + "\n")
PY
  BEADS=$((20000 * K * K))
  SIDE=$(python3 -c "print(round(0.155 * $K, 4))")
  BED=(--set bed.file="$W/tiled.xyz")
  rm "$W/settled20k.xyz"
fi
SHORT=(--set settle.min_time=0.01 --set settle.max_time=0.0101
       --set stop.min_time=0.005 --set stop.max_time=0.005)
sync; echo 1 > /proc/sys/vm/drop_caches 2>/dev/null || true
run() { # binary, beads, side, bed... -> "peak_KiB seconds"
  rm -rf "$W/run"
  /usr/bin/time -o "$W/t" -f "%M %e" "$1" run "$SCEN" -j 1 --out "$W/run" \
    --set bed.count="$2" --set box.side="$3" "${SHORT[@]}" "${@:4}" >/dev/null 2>&1
  cat "$W/t"
}
echo "$BEADS beads${SETTLED:+ (the settled bed tiled)}, box $SIDE m, 1010 + 500 steps, 1 thread; $(nproc) CPUs"
for b in "$@"; do
  read -r s1 _ <<<"$(run "$b" 400 0.057)"
  read -r big secs <<<"$(run "$b" "$BEADS" "$SIDE" "${BED[@]}")"
  read -r s2 _ <<<"$(run "$b" 400 0.057)"
  python3 - "$b" "$s1" "$s2" "$big" "$secs" "$BEADS" <<'PY'
import sys
b, s1, s2, big, secs, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5], int(sys.argv[6])
small = max(s1, s2) * 1024
big = big * 1024
print("%s: peak %.1f MB (%s s), 400 beads %.1f MB, %.0f B per bead beyond it" % (b, big / 1e6, secs, small / 1e6, (big - small) / n))
PY
done

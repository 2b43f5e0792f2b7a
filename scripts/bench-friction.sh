#!/usr/bin/env bash
# Side-by-side speed on the dense frictional bed (docs/speed.md, "dense
# frictional bed" table): LAMMPS gran/hooke/history and cannonball binaries,
# alternated, one thread each, on the beds of shared/bench/lammps-friction.
#
#   scripts/bench-friction.sh shot|settle|hertz|mindlin|rolling ROUNDS STEPS BINARY...
#
#   e.g. scripts/bench-friction.sh shot 3 3000 target/release/cannonball /tmp/cb-old
#
# `hertz` is the shot under frictionless Hertz with the Tsuji dashpot
# (scripts/bench-hertz.toml) against LAMMPS `pair granular hertz/material`
# on the same bed, and the binaries' frictionless Hooke shot beside it.
# `mindlin` is that shot with Mindlin's spring at mu = 0.5 against LAMMPS
# `tangential mindlin_rescale/force`, and the binaries' Hooke shot with
# Coulomb friction (uehara.toml's own, the `shot` bench) beside it.
# `rolling` is the `mindlin` shot with rolling resistance, mu_r = 0.1: ours
# the EPSD spring (`contact.rolling = "epsd"`) against LAMMPS `rolling sds`
# (its k_roll 2e3 N/m, about our 2.25 k_n mu_r^2 at these overlaps, no
# rolling dashpot), and the binaries' Mindlin shot without rolling beside.
#
# Needs `lmp` (Debian's lammps package) and python3. BENCH_DIR points at
# the LAMMPS decks (default ../shared/bench/lammps-friction beside the
# project). Prints one line per run: who, particle-steps per second, and
# the run's peak resident set (GNU time's %M, in MB of 10^6 B). Run it
# on an otherwise idle machine and compare within a round: the speed of
# these shared machines drifts between rounds.
set -euo pipefail
WHAT=$1; ROUNDS=$2; STEPS=$3; shift 3
ROOT=$(cd "$(dirname "$0")/.." && pwd)
DECKS=${BENCH_DIR:-$ROOT/../shared/bench/lammps-friction}
W=$(mktemp -d /tmp/cannonball-bench-friction.XXXXXX)
cp -r "$DECKS"/. "$W"
chmod -R u+w "$W"
( cd "$W"
  gunzip -kf settled20k.xyz.gz generated20k.xyz.gz
  python3 xyz2lmp.py settled20k.xyz settled.data 0.155 0.30 >/dev/null
  python3 xyz2lmp.py generated20k.xyz gen.data 0.155 0.30 >/dev/null )
T=$(python3 -c "print($STEPS * 1e-5)")
SCEN=$ROOT/scenarios/uehara.toml
EXTRA=()
OWN=()
# The second run of each round (hertz, mindlin, rolling): our Hooke shot,
# or for rolling our Mindlin shot without the rolling law.
SECOND=$ROOT/scenarios/uehara.toml
case $WHAT in
  hertz|mindlin|rolling) DECK=in.impact-hertz; DATA=settled.data; SCEN=$ROOT/scripts/bench-hertz.toml
        # The deck of the shot with every contact Hertz, frictionless, or
        # with Mindlin's spring at mu = 0.5 (its dashpot x_gamma_t = 0.936
        # of the normal one: ours, sqrt(4 G*/E*) for glass at nu = 0.22).
        TANG="linear_nohistory 0.0 0.0"
        if [ "$WHAT" = mindlin ]; then TANG="mindlin_rescale/force NULL 0.9360 0.5"; fi
        if [ "$WHAT" = rolling ]; then TANG="mindlin_rescale/force NULL 0.9360 0.5 rolling sds 2.0e3 0.0 0.1"; fi
        G="granular hertz/material \${E} \${e} \${nu} tangential $TANG damping tsuji"
        sed -e 's/^include model.lmp/include model-hertz.lmp/' \
            -e "s#^\(fix wc[xyz]  ball wall/gran\) hooke/history [^xyz]*\([xyz]plane\)#\1 $G \2#" \
            "$W/in.impact" > "$W/in.impact-hertz"
        cat > "$W/model-hertz.lmp" <<EOF
variable E  equal 5.0e7
variable e  equal 0.5
variable nu equal 0.22
pair_style  granular
pair_coeff  * * hertz/material \${E} \${e} \${nu} tangential $TANG damping tsuji
group beads type 1
fix wbx  beads wall/gran $G xplane 0.0 \${L}
fix wby  beads wall/gran $G yplane 0.0 \${L}
fix wbz  beads wall/gran $G zplane 0.0 NULL
EOF
        ARGS=(--set bed.file="$W/settled20k.xyz" --set settle.enabled=false
              --set stop.min_time="$T" --set stop.max_time="$T")
        EXTRA=(--set 'contact.tangential="none"')
        if [ "$WHAT" = mindlin ]; then
            OWN=(--set 'contact.tangential="mindlin"' --set materials.glass.friction=0.5)
            EXTRA=(--set 'contact.tangential="coulomb"')
        fi
        if [ "$WHAT" = rolling ]; then
            OWN=(--set 'contact.tangential="mindlin"' --set materials.glass.friction=0.5
                 --set 'contact.rolling="epsd"' --set materials.glass.rolling_friction=0.1)
            SECOND=$SCEN
            EXTRA=(--set 'contact.tangential="mindlin"' --set materials.glass.friction=0.5)
        fi ;;

  shot) DECK=in.impact; DATA=settled.data
        ARGS=(--set bed.file="$W/settled20k.xyz" --set settle.enabled=false
              --set stop.min_time="$T" --set stop.max_time="$T") ;;
  settle) DECK=in.settle; DATA=gen.data
        ARGS=(--set bed.file="$W/generated20k.xyz"
              --set settle.min_time="$(python3 -c "print($T / 2)")" --set settle.max_time="$T"
              --set stop.min_time=1e-5 --set stop.max_time=1e-5) ;;
  *) echo "shot, settle, hertz, mindlin or rolling, not $WHAT" >&2; exit 2 ;;
esac
# LAMMPS's skin is the scenario's (neighbor.skin, 3 mm where it sets
# none), so both codes list the same pairs.
SKIN=$(python3 -c "import sys, tomllib; print(tomllib.load(open(sys.argv[1], 'rb')).get('neighbor', {}).get('skin', 0.003))" "$SCEN")
# ", per CPU s X" (particle-steps per CPU second of the whole process,
# user + system, setup included: a second figure beside the wall clock's
# on a shared machine; whether time stolen by other guests is charged to
# the process depends on the kernel's steal accounting, and on this
# project's machine the two agreed within 2% on 2026-12-22) and ", peak N
# MB", from GNU time's "%U %S %M" in $1; $2 is the run's particle-steps.
cpu() {
  python3 - "$1" "$2" <<'PY'
import sys
u, s, m = open(sys.argv[1]).read().split()[-3:]
print(", per CPU s %.3e, peak %d MB" % (int(sys.argv[2]) / (float(u) + float(s)), int(m) * 1024 // 1000000))
PY
}
echo "$WHAT, $STEPS steps, skin $SKIN m; $(nproc) CPUs; load $(cut -d' ' -f1-3 /proc/loadavg)"
for r in $(seq "$ROUNDS"); do
  ( cd "$W" && OMP_NUM_THREADS=1 /usr/bin/time -o "$W/rss" -f "%U %S %M" lmp -echo none -screen none -log "$W/lmp.log" \
      -in "$DECK" -var DATA "$DATA" -var NSTEPS "$STEPS" -var skin "$SKIN" >/dev/null )
  python3 - "$W/lmp.log" <<'PY'
import re, sys
m = re.findall(r"Loop time of ([\d.e+-]+) on 1 procs for (\d+) steps with (\d+) atoms",
               open(sys.argv[1]).read())[-1]
print("round lammps %.3e" % (int(m[2]) * int(m[1]) / float(m[0])), end="")
PY
  cpu "$W/rss" "$(( $(sed -n 's/.*with \([0-9]*\) atoms/\1/p' "$W/lmp.log" | tail -1) * STEPS ))"
  for b in "$@"; do
    rm -rf "$W/run"
    /usr/bin/time -o "$W/rss" -f "%U %S %M" "$b" run "$SCEN" -j 1 --out "$W/run" "${ARGS[@]}" ${OWN[@]+"${OWN[@]}"} >/dev/null 2>&1 || true
    python3 -c "import json,sys; print('round', sys.argv[2], '%.3e' % json.load(open(sys.argv[1]))['particle_steps_per_second'], end='')" \
      "$W/run/meta.json" "$b"
    cpu "$W/rss" "$(python3 -c "import json,sys; m = json.load(open(sys.argv[1])); print(m['bodies'] * int(sys.argv[2]))" "$W/run/meta.json" "$STEPS" 2>/dev/null || echo 0)"
    if [ "$WHAT" = hertz ] || [ "$WHAT" = mindlin ] || [ "$WHAT" = rolling ]; then
      rm -rf "$W/run"
      "$b" run "$SECOND" -j 1 --out "$W/run" "${ARGS[@]}" "${EXTRA[@]}" >/dev/null 2>&1 || true
      python3 -c "import json,sys; print('round', sys.argv[2], sys.argv[3], '%.3e' % json.load(open(sys.argv[1]))['particle_steps_per_second'])" \
        "$W/run/meta.json" "$b" "$([ "$WHAT" = rolling ] && echo no-rolling || echo hooke)"
    fi
  done
done
rm -rf "$W"

#!/usr/bin/env bash
# Which test targets caught each mutant of a cargo-mutants run (see
# tests/MUTANTS.md). Run the audit with --cargo-test-arg=--no-fail-fast so
# that every target runs on every mutant; then one pass gives the counts with
# and without some targets (e.g. the tests on main, and those added for the
# audit):
#
#   tests/mutants_by_target.sh /tmp/mutants/contact [ADDED-TARGET...]
#
# prints one line per mutant: its outcome without the ADDED targets, with
# every target, the targets that failed on it, and its name; then the counts
# caught / missed / unviable / timeout both ways. Needs jq.
set -euo pipefail
out=${1:?usage: tests/mutants_by_target.sh MUTANTS_OUT [ADDED-TARGET...]}/mutants.out
shift
added=" $* "
declare -A n_all n_old
for k in caught missed unviable timeout; do n_all[$k]=0; n_old[$k]=0; done
while IFS=$'\t' read -r summary log name; do
    case $summary in
        CaughtMutant) outcome=caught ;;
        MissedMutant) outcome=missed ;;
        Unviable) outcome=unviable ;;
        Timeout) outcome=timeout ;;
        *) continue ;;
    esac
    # the test targets whose "test result" line says FAILED
    failed=$(awk '/^ +Running `.*\/deps\/[A-Za-z_0-9]+-[0-9a-f]+`/ { t = $2; sub(/.*\/deps\//, "", t); sub(/-[0-9a-f]+`$/, "", t) }
                  /^test result: FAILED/ { printf "%s ", t }' "$out/$log")
    old=$outcome
    if [ "$outcome" = caught ]; then
        old=missed
        for t in $failed; do [[ $added == *" $t "* ]] || old=caught; done
    fi
    n_all[$outcome]=$((n_all[$outcome] + 1))
    n_old[$old]=$((n_old[$old] + 1))
    printf '%-8s %-8s %-34s %s\n' "$old" "$outcome" "[${failed% }]" "$name"
done < <(jq -r '.outcomes[] | select(.scenario.Mutant) | [.summary, .log_path, .scenario.Mutant.name] | @tsv' "$out/outcomes.json")
echo "without [$(echo $added)]: caught ${n_old[caught]} / missed ${n_old[missed]} / unviable ${n_old[unviable]} / timeout ${n_old[timeout]}"
echo "with every target: caught ${n_all[caught]} / missed ${n_all[missed]} / unviable ${n_all[unviable]} / timeout ${n_all[timeout]}"

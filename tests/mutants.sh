#!/usr/bin/env bash
# Mutation audit of one source file with cargo-mutants (see tests/MUTANTS.md).
# A developer's audit, not part of .ci/run.
#
#   tests/mutants.sh FILE [CARGO-TEST-ARGS...] [-- TEST-BINARY-ARGS...]
#   tests/mutants.sh src/plan.rs --test sweep --lib
#   MUTANTS_ARGS="--iterate" tests/mutants.sh src/plan.rs --test sweep --lib
#
# It mutates FILE in place (--in-place) and builds in $CARGO_TARGET_DIR, so
# run it in a worktree and target dir of your own, with a clean tree, and do
# not edit that tree while it runs. Incremental compilation makes a mutant a
# rebuild of this crate only (about 15-30 s on 2 cores) instead of a full
# release build of it (2-3 min). Results: $MUTANTS_OUT/mutants.out/
# (caught.txt, missed.txt, unviable.txt, timeout.txt, outcomes.json).
set -euo pipefail
file=${1:?usage: tests/mutants.sh FILE [CARGO-TEST-ARGS...]}
shift
: "${CARGO_TARGET_DIR:?set CARGO_TARGET_DIR to a target dir of your own}"
if ! git diff --quiet; then
    echo "the tree has uncommitted changes: commit or stash them first" >&2
    exit 2
fi
command -v cargo-mutants >/dev/null || {
    echo "cargo-mutants is missing: cargo install cargo-mutants --locked" >&2
    exit 2
}
out=${MUTANTS_OUT:-/tmp/mutants/$(basename "$file" .rs)}
mkdir -p "$out"
echo "$(cargo mutants --list -f "$file" | wc -l) mutants in $file; results in $out/mutants.out"
start=$(date +%s)
# shellcheck disable=SC2086 # MUTANTS_ARGS is a list of options
CARGO_INCREMENTAL=1 nice -n 15 cargo mutants --in-place --profile release \
    -f "$file" --output "$out" ${MUTANTS_ARGS:-} -- "$@" || true
echo "wall time $(( $(date +%s) - start )) s"
git diff --quiet || { echo "WARNING: the tree is not clean after the run" >&2; exit 1; }

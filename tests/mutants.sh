#!/usr/bin/env bash
# Mutation audit of one source file with cargo-mutants (see tests/MUTANTS.md).
# A developer's audit, not part of .ci/run.
#
#   tests/mutants.sh FILE [CARGO-MUTANTS-ARGS...]
#   tests/mutants.sh src/plan.rs -C --test=sweep
#   tests/mutants.sh src/engine/contact.rs -C --test=physics -C --test=contact_laws \
#       --cargo-test-arg=--no-fail-fast --shard 0/4 --sharding round-robin
#   MUTANTS_ARGS="--iterate" tests/mutants.sh src/plan.rs -C --test=sweep
#
# Arguments after FILE go to cargo-mutants: `-C ARG` reaches every cargo
# command it runs (build and test), `--cargo-test-arg ARG` only `cargo test`.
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
echo "$(cargo mutants --list -f "$file" "$@" | wc -l) mutants in $file; results in $out/mutants.out"
start=$(date +%s)
# shellcheck disable=SC2086 # MUTANTS_ARGS is a list of options
CARGO_INCREMENTAL=1 nice -n 15 cargo mutants --in-place --profile release \
    -f "$file" --output "$out" --baseline=skip --timeout "${MUTANTS_TIMEOUT:-300}" \
    ${MUTANTS_ARGS:-} "$@" || true
echo "wall time $(( $(date +%s) - start )) s"
git diff --quiet || { echo "WARNING: the tree is not clean after the run" >&2; exit 1; }

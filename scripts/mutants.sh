#!/usr/bin/env bash
# Mutation testing of uvs-core with cargo-mutants (issue 15). Exits non-zero when a mutant in a
# gated area (control/, wang_liu/, leite.rs, dynamics/) is missed, i.e. survives the tests.
#
# Usage:
#   bash scripts/mutants.sh [options] [FILE...]        FILEs: paths or globs under crates/uvs-core/src
#   bash scripts/mutants.sh --in-diff [BASE]           only the code a change touches (gated areas)
# Options:
#   --in-diff [BASE]   mutate only lines changed since the merge base of HEAD with BASE (default:
#                      origin/main, else main); no base or an empty diff: skip with a message (exit 0)
#   --budget SECONDS   wall-clock cap of the whole run (default 2400); when it runs out the run is
#                      interrupted, the mutants tested so far are judged and a warning is printed
#   --max N            test at most about N mutants (default 150): with more, one round-robin shard
#                      k/n is chosen (k from the commit hash, so successive commits cover other parts)
#   --timeout SECONDS  per-mutant cargo timeout (default 600)
#   --re REGEX         only mutants whose name matches (cargo mutants -F), may repeat
#   -- ARGS            passed to `cargo test` (e.g. `-- --lib` to skip the integration tests)
# Environment: MUTANTS_JOBS (default 1), CARGO_TARGET_DIR (default: the repository's target/, so
# the dependencies built by `cargo test` are reused), MUTANTS_OUT (default: target/mutants).
# Output: $MUTANTS_OUT/mutants.out/{caught,missed,timeout,unviable}.txt and outcomes.json.
# Exit: 0 nothing missed in the gated areas (timeouts count as caught), 1 missed mutants or a
# failed baseline / cargo-mutants error, 2 usage.
set -euo pipefail
cd "$(dirname "$0")/.."

GATED='^crates/uvs-core/src/(control/|wang_liu/|leite\.rs|dynamics/)'
AREAS=(crates/uvs-core/src/control crates/uvs-core/src/wang_liu crates/uvs-core/src/leite.rs
    crates/uvs-core/src/dynamics)

in_diff=0 base="" budget=2400 max=150 timeout=600
files=() res=() test_args=()
while [ $# -gt 0 ]; do
    case "$1" in
    --in-diff)
        in_diff=1
        if [ $# -gt 1 ] && [ "${2#-}" = "$2" ]; then base=$2; shift; fi ;;
    --budget) budget=$2; shift ;;
    --max) max=$2; shift ;;
    --timeout) timeout=$2; shift ;;
    --re) res+=(-F "$2"); shift ;;
    --) shift; test_args=("$@"); break ;;
    -h|--help) sed -n '2,24p' "$0"; exit 0 ;;
    -*) echo "mutants.sh: unknown option $1" >&2; exit 2 ;;
    *) files+=("$1") ;;
    esac
    shift
done

export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$PWD/target}
out=${MUTANTS_OUT:-$CARGO_TARGET_DIR/mutants}
mkdir -p "$out"
args=(-p uvs-core --no-shuffle -j "${MUTANTS_JOBS:-1}" --timeout "$timeout" -o "$out" "${res[@]}")

if [ "$in_diff" = 1 ]; then
    mb=""
    for ref in ${base:-origin/main main}; do
        if git rev-parse --verify --quiet "$ref^{commit}" >/dev/null; then
            mb=$(git merge-base HEAD "$ref" 2>/dev/null || true)
            [ -n "$mb" ] && { base=$ref; break; }
        fi
    done
    if [ -z "$mb" ]; then
        echo "mutants.sh: no merge base with ${base:-origin/main or main} (shallow or single-branch clone?): skipped"
        exit 0
    fi
    diff_file="$out/in-diff.patch"
    git diff "$mb" -- "${AREAS[@]}" > "$diff_file"
    if [ ! -s "$diff_file" ]; then
        echo "mutants.sh: no change to control/, wang_liu/, leite.rs or dynamics/ since $base ($mb): skipped"
        exit 0
    fi
    echo "== mutants in the diff against $base ($(git rev-parse --short "$mb")): $(grep -c '^+++ ' "$diff_file") files"
    args+=(--in-diff "$diff_file")
else
    [ ${#files[@]} -eq 0 ] && files=("${AREAS[@]}")
    for f in "${files[@]}"; do
        if [ -d "$f" ]; then args+=(-f "${f%/}/**"); else args+=(-f "$f"); fi
    done
fi

if ! cargo mutants --version >/dev/null 2>&1; then
    echo "== installing cargo-mutants"
    cargo install --locked cargo-mutants
fi
cargo mutants --version

if ! list=$(cargo mutants "${args[@]}" --list); then
    echo "mutants.sh: cargo mutants --list failed" >&2
    exit 1
fi
n=$(printf '%s' "$list" | grep -c . || true)
if [ "$n" -eq 0 ]; then
    echo "mutants.sh: no mutants generated: nothing to test"
    exit 0
fi
if [ "$n" -gt "$max" ]; then
    shards=$(( (n + max - 1) / max ))
    k=$(( $(git rev-parse HEAD | cut -c1-7 | sed 's/^/0x/' | xargs printf '%d') % shards ))
    echo "== $n mutants > --max $max: testing round-robin shard $k/$shards (about $((n / shards)))"
    args+=(--shard "$k/$shards" --sharding round-robin)
else
    echo "== $n mutants"
fi

start=$(date +%s)
set +e
timeout -s INT -k 120 "$budget" cargo mutants "${args[@]}" -- "${test_args[@]}"
rc=$?
set -e
echo "== cargo mutants exit $rc after $(( $(date +%s) - start )) s"
mo="$out/mutants.out"
count() {
    local c=0
    [ -f "$mo/$1.txt" ] && c=$(grep -c . "$mo/$1.txt" || true)
    echo "${c:-0}"
}
echo "caught $(count caught), missed $(count missed), timeout $(count timeout), unviable $(count unviable)"
missed=$( { [ -f "$mo/missed.txt" ] && grep -E "$GATED" "$mo/missed.txt"; } || true)
if [ -n "$missed" ]; then
    echo "mutants.sh: MISSED mutants in a gated area (add a test that fails on each, or list it as" \
        "equivalent in docs/testing.md and exclude it in .cargo/mutants.toml):"
    echo "$missed"
    exit 1
fi
case $rc in
0|2|3) ;;  # 2: missed outside the gated areas only; 3: timeouts (count as caught)
124|130) echo "mutants.sh: WARNING: the --budget of $budget s ran out; only the mutants above were tested" ;;
*) echo "mutants.sh: cargo mutants failed (exit $rc; 4 = the unmutated tests fail)"; exit 1 ;;
esac
echo "mutants.sh: no missed mutant in control/, wang_liu/, leite.rs, dynamics/"

#!/usr/bin/env bash
# The test suite's time at two commits, side by side in one script (this machine's neighbours
# move such figures by a fifth from one hour to the next, so compare within one run):
#
#   bash studies/performance/suite_time_side_by_side.sh BASE [OUT_PREFIX]
#
# runs `make test`'s pytest command (2 workers, whole files, longest first) on a clean worktree
# of BASE, then on the working tree, each with --durations=25, and writes
# OUT_PREFIX_BASE.txt and OUT_PREFIX_HEAD.txt (default: studies/performance/test_durations_DATE_*).
# Each file's first line: wall seconds, and the CPU seconds of the whole machine over the run
# (from /proc/stat: it counts every process, forked or not, so run it with nothing else busy).
# The working tree's run also leaves $TMPDIR/suite_time_HEAD.junit.xml, from which
# `python -m tests.file_seconds` remakes the order of files (tests/file_seconds.json).
# SUITE=make runs each tree's own `make test` instead (the command a user ran at that commit,
# serial before xdist came; the shared venv's stamps taken as up to date, never reinstalled).
set -euo pipefail
cd "$(dirname "$0")/../.."
base=${1:?usage: suite_time_side_by_side.sh BASE [OUT_PREFIX]}
prefix=${2:-studies/performance/test_durations_$(date -u +%F)}
head=$(git rev-parse --short HEAD)$(git diff --quiet HEAD -- . || echo "+changes")
tree=$(mktemp -d)/base
git worktree add -q --detach "$tree" "$base"
ln -s "$PWD/.venv" "$tree/.venv"
trap 'git worktree remove --force "$tree"' EXIT

busy() {  # CPU seconds the whole machine has spent busy since boot
    awk -v hz="$(getconf CLK_TCK)" '/^cpu /{print ($2+$3+$4+$7+$8+$9)/hz}' /proc/stat
}

measure() {  # folder label out [pytest args]
    local t0 c0 t1 c1 folder=$1 label=$2 out=$3
    shift 3
    t0=$(date +%s.%N); c0=$(busy)
    if [ "${SUITE:-pytest}" = make ]; then
        (cd "$folder" && MPLBACKEND=Agg make -s -o .venv/.installed -o .venv/.tracking-installed \
            test) > "$out.tmp" 2>&1 || true
    else
        (cd "$folder" && MPLBACKEND=Agg .venv/bin/python -m pytest -q -p no:cacheprovider -n 2 \
            --dist loadfile --no-loadscope-reorder --durations=25 "$@") > "$out.tmp" 2>&1 || true
    fi
    t1=$(date +%s.%N); c1=$(busy)
    { printf '# %s: wall %.1f s, machine CPU %.1f s (%s)\n' "$label" "$(echo "$t1 - $t0" | bc)" \
        "$(echo "$c1 - $c0" | bc)" "$(date -u +%FT%TZ)"; cat "$out.tmp"; } > "$out"
    rm "$out.tmp"
    head -1 "$out"; tail -1 "$out"
}

measure "$tree" "$(git rev-parse --short "$base")" "${prefix}_$(git rev-parse --short "$base").txt"
measure "$PWD" "$head" "${prefix}_${head%+changes}.txt" \
    --junitxml="${TMPDIR:-/tmp}/suite_time_${head%+changes}.junit.xml"

#!/usr/bin/env bash
# Two builds' criterion benches in one run: another revision's bench binaries and this
# tree's, alternated round by round, each benchmark's median per round and its min–max
# range (issue 12's "both builds measured in one run"; docs/benchmarks.md).
#
#   benches/compare.sh REV [ID ...]     # default IDs: the control ticks of the report's stack
#
# Environment: ROUNDS (default 3), WARMUP and MEASURE (seconds per benchmark and round,
# default 1 and 2), BENCHES (bench target names to build, e.g. "tick whole_arm"; default all),
# CARGO_TARGET_DIR (this tree's; REV's benches go to its `compare-REV`).
# REV is checked out in a temporary git worktree, removed at the end. A benchmark that one
# build does not have is reported as missing there.
set -euo pipefail

[ $# -ge 1 ] || { sed -n '2,11p' "$0" | sed 's/^# \{0,1\}//'; exit 2; }
rev="$1"
shift
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
ids=("$@")
[ ${#ids[@]} -gt 0 ] || ids=(
    'control_tick/seed_report_points_on_danger_tpm'
    'control_tick/seed_report_points_always_tpm'
    'control_tick/pose_task_on_danger_tpm'
)
rounds="${ROUNDS:-3}"
warmup="${WARMUP:-1}"
measure="${MEASURE:-2}"
target="${CARGO_TARGET_DIR:-$root/target}"
sha="$(git rev-parse --short "$rev^{commit}")"
base_target="$target/compare-$sha"
export CARGO_TERM_COLOR=never

tree="$(mktemp -d)"
# Criterion's saved data go to the temporary folder, not into either tree.
export CRITERION_HOME="$tree/criterion"

trap 'git -C "$root" worktree remove --force "$tree/base" >/dev/null 2>&1 || true; rm -rf "$tree"' EXIT
git worktree add --detach --quiet "$tree/base" "$sha"

# Builds the benches of the tree $1 into the target $2 (only the bench targets named in
# BENCHES that the tree has, if set: an older revision may lack one), cargo's output in $3;
# stops the script if the build fails.
build() {
    local only=() have
    have="$(cd "$1" && cargo metadata --no-deps --format-version 1 | python3 -c '
import json, sys
for p in json.load(sys.stdin)["packages"]:
    for t in p["targets"]:
        if "bench" in t["kind"]:
            print(t["name"])')"
    for b in ${BENCHES:-}; do
        if grep -qxF "$b" <<< "$have"; then
            only+=(--bench "$b")
        else
            echo "   ($1 has no bench target $b)"
        fi
    done
    if [ -n "${BENCHES:-}" ] && [ ${#only[@]} -eq 0 ]; then
        echo "   no bench target of BENCHES in $1" > "$3"
        return
    fi
    (cd "$1" && CARGO_TARGET_DIR="$2" cargo bench --workspace --no-run "${only[@]}") > "$3" 2>&1 \
        || { tail -n 20 "$3"; exit 1; }
}
# The bench binaries a build's output ($1) names.
binaries() {
    grep -o '([^()]*/deps/[^()]*)' "$1" | tr -d '()'
}
echo "== building $sha's benches into $base_target"
build "$tree/base" "$base_target" "$tree/base.log"
echo "== building this tree's benches into $target"
build "$root" "$target" "$tree/head.log"
mapfile -t base_bins < <(binaries "$tree/base.log")
mapfile -t head_bins < <(binaries "$tree/head.log")

# The binary of a build that has benchmark $1, or nothing.
find_bin() {
    local id="$1"
    shift
    for bin in "$@"; do
        # grep reads the whole list (-q would stop early, and pipefail see the lister's SIGPIPE).
        if "$bin" --bench --list 2>/dev/null | grep -xF "$id: benchmark" > /dev/null; then
            echo "$bin"
            return
        fi
    done
}
# Each benchmark's binary in each build, found once.
declare -A bin_of
for id in "${ids[@]}"; do
    bin_of["$sha|$id"]="$(find_bin "$id" "${base_bins[@]}")"
    bin_of["this|$id"]="$(find_bin "$id" "${head_bins[@]}")"
done

results="$tree/results"
: > "$results"
for round in $(seq 1 "$rounds"); do
    echo "== round $round of $rounds"
    for id in "${ids[@]}"; do
        for side in "$sha" this; do
            bin="${bin_of["$side|$id"]}"
            if [ -z "$bin" ]; then
                echo "$id|$side|missing" >> "$results"
                continue
            fi
            line="$("$bin" --bench --exact "$id" --warm-up-time "$warmup" \
                --measurement-time "$measure" --noplot 2>/dev/null | grep -m1 'time:' || true)"
            echo "$id|$side|$line" >> "$results"
        done
    done
done

python3 - "$results" "$sha" <<'PY'
import re, sys
from collections import defaultdict
scale = {"ps": 1e-3, "ns": 1.0, "µs": 1e3, "us": 1e3, "ms": 1e6, "s": 1e9}
medians, missing = defaultdict(list), set()
for line in open(sys.argv[1], encoding="utf-8"):
    bench, side, rest = line.rstrip("\n").split("|", 2)
    m = re.search(r"\[\S+ \S+ (\S+) (\S+) \S+ \S+\]", rest)
    if m:
        medians[(bench, side)].append(float(m.group(1)) * scale[m.group(2)])
    else:
        missing.add((bench, side))
def show(ns):
    return f"{ns / 1e3:.2f} µs" if ns >= 1e3 else f"{ns:.0f} ns"
sha = sys.argv[2]
print(f"\n| benchmark | {sha} | this tree | this / {sha} |")
print("| --- | --- | --- | --- |")
for bench in dict.fromkeys(b for b, _ in list(medians) + list(missing)):
    cells, ranges = [], {}
    for side in (sha, "this"):
        v = medians.get((bench, side))
        if v:
            ranges[side] = (min(v), max(v))
            cells.append(f"{show(min(v))}–{show(max(v))}")
        else:
            cells.append("missing")
    ratio = ""
    if len(ranges) == 2:
        (blo, bhi), (hlo, hhi) = ranges[sha], ranges["this"]
        ratio = f"{hlo / bhi:.2f}–{hhi / blo:.2f}"
    print(f"| `{bench}` | {cells[0]} | {cells[1]} | {ratio} |")
PY

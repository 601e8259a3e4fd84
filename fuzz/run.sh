#!/usr/bin/env bash
# Builds the fuzz targets and runs each for SECONDS: fuzz/run.sh SECONDS [TARGET...]
# (default: every target, one after another). Prints, per target, the executions, executions
# per second, the corpus size, the peak memory and the outcome; exits 1 if any target found a
# crash (a panic), a hang (one input over TIMEOUT s) or an out-of-memory (over RSS_MB MiB).
#
# libFuzzer through cargo-fuzz, on the stable toolchain: RUSTC_BOOTSTRAP=1 lets stable rustc
# take cargo-fuzz's -Z flags, and `--sanitizer none` needs no sanitizer runtime (the targets
# are safe Rust: what they look for is panics, hangs and memory, not memory errors).
#
# New inputs go to fuzz/corpus/TARGET (not committed); the committed seeds fuzz/seeds/TARGET
# are only read. A failing input is saved under fuzz/artifacts/TARGET/; reproduce it with
#   RUSTC_BOOTSTRAP=1 cargo fuzz run --sanitizer none TARGET fuzz/artifacts/TARGET/crash-...
set -euo pipefail
cd "$(dirname "$0")/.."

seconds="${1:?usage: fuzz/run.sh SECONDS [TARGET...]}"
shift
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(scene urdf stack_json recover read_log)
: "${TIMEOUT:=10}" "${RSS_MB:=2048}"
export RUSTC_BOOTSTRAP=1

command -v cargo-fuzz >/dev/null || {
    echo "cargo-fuzz is missing: cargo install cargo-fuzz --locked" >&2
    exit 2
}

echo "== building the fuzz targets (cargo fuzz build --sanitizer none)"
cargo fuzz build --sanitizer none 2>&1 | tail -n 1

failed=0
rows=()
for t in "${targets[@]}"; do
    corpus="fuzz/corpus/$t"
    seeds="fuzz/seeds/$t"
    [ "$t" != read_log ] || seeds=fuzz/seeds/recover # both read logs
    mkdir -p "$corpus" "fuzz/artifacts/$t"
    log="fuzz/artifacts/$t/fuzz.log"
    echo "== $t: ${seconds} s (timeout ${TIMEOUT} s an input, RSS limit ${RSS_MB} MiB)"
    status=0
    start="$(date +%s)"
    cargo fuzz run --sanitizer none "$t" "$corpus" "$seeds" -- \
        -max_total_time="$seconds" -timeout="$TIMEOUT" -rss_limit_mb="$RSS_MB" \
        -print_final_stats=1 >"$log" 2>&1 || status=$?
    elapsed=$(($(date +%s) - start))
    stat() { sed -n "s/^stat::$1: *//p" "$log" | tail -n 1; }
    runs="$(stat number_of_executed_units)"
    speed="$(stat average_exec_per_sec)"
    rss="$(stat peak_rss_mb)"
    files="$(find "$corpus" "$seeds" -type f | wc -l)"
    bytes="$(cat "$corpus"/* "$seeds"/* 2>/dev/null | wc -c)"
    if [ "$status" -eq 0 ]; then
        outcome="ok: no crash, hang or out-of-memory"
    else
        failed=1
        what="$(grep -m1 -oE 'ERROR: libFuzzer: [a-z-]+|panicked at [^ ]+' "$log" || echo "exit $status")"
        input="$(sed -n 's/.*Test unit written to \(.*\)/\1/p' "$log" | tail -n 1)"
        outcome="FAILED: $what; input: ${input:-see $log}"
        grep -m1 -A14 -E 'panicked at|ERROR: libFuzzer' "$log" | cut -c1-240
    fi
    rows+=("$(printf '%-10s %6s s %12s runs %8s exec/s %6s files %9s bytes %6s MiB  %s' \
        "$t" "$elapsed" "${runs:-?}" "${speed:-?}" "$files" "$bytes" "${rss:-?}" "$outcome")")
done

echo "== summary ($(date -u +%Y-%m-%dT%H:%MZ), $(nproc) cores)"
printf '%s\n' "${rows[@]}"
exit "$failed"

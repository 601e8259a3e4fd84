#!/usr/bin/env bash
# Side by side with the peers: the kinematics tick against Pinocchio (C++) and the physics step
# against MuJoCo (C), same URDF, same points, same actuator gains and timestep, run interleaved
# with the project's criterion benches for a few rounds; prints each figure's median range over
# the rounds and the ratios tpm / peer (docs/benchmarks.md, "Against the peers").
#
#   benches/peers/run.sh [ROUNDS]        # default 5 rounds
#
# Environment: ROUNDS, WARMUP and MEASURE (seconds per benchmark and round, default 1 and 3),
# PEERS_DIR (venv, binaries and results; default $CARGO_TARGET_DIR/peers or target/peers).
# Idempotent: the venv, the peer binaries and the cargo benches are built once and reused
# until their inputs change. Needs python3 (venv), g++ and gcc, network access to PyPI once.
set -euo pipefail

here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
cd "$root"
rounds="${1:-${ROUNDS:-5}}"
warmup="${WARMUP:-1}"
measure="${MEASURE:-3}"
target="${CARGO_TARGET_DIR:-$root/target}"
work="${PEERS_DIR:-$target/peers}"
urdf="$root/robots/lwr4.urdf"
mkdir -p "$work"
export CARGO_TERM_COLOR=never
export CRITERION_HOME="$work/criterion"

# The peers, pinned so that figures stay comparable: Pinocchio's C++ library and headers
# (under cmeel.prefix), and mujoco-core, the part of `pip install mujoco` that holds
# libmujoco.so and its headers.
packages="pin==4.1.0 cmeel-eigen==3.4.1 cmeel-urdfdom-headers==3.0.0 mujoco-core==4.0.1"
venv="$work/venv"
if [ "$(cat "$venv/.installed" 2>/dev/null)" != "$packages" ]; then
    echo "== installing $packages into $venv"
    python3 -m venv "$venv"
    # shellcheck disable=SC2086
    "$venv/bin/pip" install --quiet --disable-pip-version-check $packages
    echo "$packages" > "$venv/.installed"
fi
py="$venv/bin/python"
site="$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
cmeel="$site/cmeel.prefix"
mj="$site/mujoco"
libmujoco="$(ls "$mj"/libmujoco.so.* | head -n 1)"

# Rebuilds $1 from the sources $2... when any is newer (or the flags changed).
stale() {
    local out="$1" flags="$2"
    shift 2
    [ -x "$out" ] || return 0
    [ "$(cat "$out.flags" 2>/dev/null)" = "$flags" ] || return 0
    for src in "$@"; do [ "$src" -nt "$out" ] && return 0; done
    return 1
}

# Pinocchio's headers compiled here (the algorithms inlined, not the shipped instantiations):
# the peer at its best. The defines are those of Pinocchio's CMake target; the Eigen alignment
# must match the shipped library's (16 bytes), or its Model crashes in this code on an AVX-512
# CPU. x86-64-v3 (AVX2, FMA): tpm's benches are built for the x86-64 baseline.
cxxflags="-std=c++17 -O3 -march=x86-64-v3 -DNDEBUG -Wall -Wextra -Werror
 -DEIGEN_MAX_ALIGN_BYTES=16 -DEIGEN_MALLOC_ALREADY_ALIGNED=1
 -DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30
 -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS -DBOOST_FUSION_INVOKE_MAX_ARITY=12
 -DPINOCCHIO_WITH_URDFDOM -DPINOCCHIO_URDFDOM_HEADERS_MAJOR_VERSION=3"
pin_bin="$work/pinocchio_tick"
if stale "$pin_bin" "$cxxflags" "$here/pinocchio_tick.cpp" "$here/timing.h"; then
    echo "== building $pin_bin (about a minute)"
    # shellcheck disable=SC2086
    g++ $cxxflags -isystem "$cmeel/include" -isystem "$cmeel/include/eigen3" \
        -isystem "$cmeel/include/urdfdom_headers" -isystem "$cmeel/include/urdfdom" \
        "$here/pinocchio_tick.cpp" -o "$pin_bin" \
        -L"$cmeel/lib" -Wl,-rpath,"$cmeel/lib" -lpinocchio_parsers -lpinocchio_default
    echo "$cxxflags" > "$pin_bin.flags"
fi
cflags="-std=c11 -O3 -march=x86-64-v3 -D_GNU_SOURCE -Wall -Wextra -Wpedantic -Werror"
mj_bin="$work/mujoco_step"
if stale "$mj_bin" "$cflags" "$here/mujoco_step.c" "$here/timing.h"; then
    echo "== building $mj_bin"
    # shellcheck disable=SC2086
    gcc $cflags -I"$mj/include" "$here/mujoco_step.c" -o "$mj_bin" \
        "$libmujoco" -Wl,-rpath,"$mj" -lm
    echo "$cflags" > "$mj_bin.flags"
fi

echo "== building the criterion benches and tpm (release)"
benches=(
    "tpm-kinematics tick"
    "tpm-sim physics"
    "tpm-control tick"
    "tpm-priority solve"
)
for b in "${benches[@]}"; do
    read -r pkg bench <<< "$b"
    cargo bench -q -p "$pkg" --bench "$bench" --no-run 2> "$work/build.log" || { cat "$work/build.log"; exit 1; }
done
cargo build -q --release --bin tpm

echo "== the same work: Pinocchio's Jacobians against tpm kinematics at q0"
"$pin_bin" "$urdf" 0 0 | tail -n 1 > "$work/pinocchio_check.json"
"$target/release/tpm" kinematics "$urdf" --q 0.2,-0.7,0.1,-0.85,1.5,1.0,0.0 \
    --point link_3:0,0,0.2 --point link_4:0,0,0 --point flange:0,0,0 \
    --point link_5:0,0,0 --point link_6:0,0,0 --json > "$work/tpm_check.json"
"$py" "$here/report.py" check "$work/pinocchio_check.json" "$work/tpm_check.json"
echo "== the same arm: MuJoCo's model"
"$mj_bin" "$urdf" 0 0.05 | tail -n 1

kin_id='lwr4 tick: fk + 3 point jacobians + elevation jacobian'
phys_id='physics_step_lwr4_one_ball'
# tpm's own figures the issue asks for (no peer): the control tick on the report's stack and
# the damped TPM against Siciliano–Slotine on every stack of the solve bench.
ctl_ids=('control_tick/seed_report_points_always_tpm' 'control_tick/seed_report_points_on_danger_tpm')
scene_id='tpm run scenes/near.toml --duration 10 (Rapier, log), wall'
solve_groups=('seed 3,1,1,1 n7' 'full 3,1,1,1,1 n7' 'over-full 6,1,1,1 n7' 'large 5x3 n30')

results="$work/rounds.jsonl"
: > "$results"
criterion() {
    local round="$1" pkg="$2" bench="$3" id="$4"
    cargo bench -q -p "$pkg" --bench "$bench" -- --exact "$id" \
        --warm-up-time "$warmup" --measurement-time "$measure" > "$work/last.log" 2>&1 \
        || { cat "$work/last.log"; exit 1; }
    "$py" "$here/report.py" criterion "$CRITERION_HOME" "$id" "$round" >> "$results"
}
peer() {
    local round="$1" bin="$2"
    "$bin" "$urdf" "$warmup" "$measure" | head -n 1 \
        | "$py" "$here/report.py" peer "$round" >> "$results"
}
for round in $(seq 1 "$rounds"); do
    echo "== round $round of $rounds"
    criterion "$round" tpm-kinematics tick "$kin_id"
    peer "$round" "$pin_bin"
    criterion "$round" tpm-sim physics "$phys_id"
    peer "$round" "$mj_bin"
    for id in "${ctl_ids[@]}"; do criterion "$round" tpm-control tick "$id"; done
    for g in "${solve_groups[@]}"; do
        criterion "$round" tpm-priority solve "$g/tpm"
        criterion "$round" tpm-priority solve "$g/ss"
    done
    "$py" "$here/report.py" wall "$round" "$scene_id" "$target/release/tpm" run scenes/near.toml \
        --duration 10 --out "$work/near.mcap" >> "$results"
done

"$py" "$here/report.py" table "$results" "$rounds" | tee "$work/results.md"
echo "(written to $work/results.md)"

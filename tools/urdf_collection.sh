#!/usr/bin/env bash
# The public collection of docs/robots.md, end to end: downloads example-robot-data 6.0.0 and
# pybullet 3.2.7 from PyPI (`pip download --no-deps`; each wheel is a zip), unzips them under
# DIR and runs every serial arm of the table through `tools/urdf_collection.py` with TPM (a
# release `tpm`). Prints the table.
#
#   tools/urdf_collection.sh TPM DIR        # e.g. target/release/tpm /tmp/collection
#
# VALIDATOR: the strict MCAP check (default: urdf_collection.py's, ../shared/tools/mcap-check).
set -euo pipefail
[ $# -eq 2 ] || { sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//'; exit 2; }
tpm="$(realpath "$1")"
dir="$(mkdir -p "$2" && realpath "$2")"
here="$(cd "$(dirname "$0")" && pwd)"

cd "$dir"
[ -d erd ] || {
    pip download --quiet --no-deps example-robot-data==6.0.0 -d wheels
    unzip -q -o wheels/example_robot_data-6.0.0-*.whl -d erd
}
[ -d pb ] || {
    pip download --quiet --no-deps pybullet==3.2.7 -d wheels
    unzip -q -o wheels/pybullet-3.2.7-*.whl 'pybullet_data/*' -d pb
}
share=erd/cmeel.prefix/share
r="$dir/$share/example-robot-data/robots"
p="$dir/pb/pybullet_data"
ur="$r/ur_description/urdf"
robots=(
    "panda=$r/panda_description/urdf/panda.urdf"
    "panda_collision=$r/panda_description/urdf/panda_collision.urdf"
    "ur3=$ur/ur3_robot.urdf"
    "ur3_joint_limited=$ur/ur3_joint_limited_robot.urdf"
    "ur3_gripper=$ur/ur3_gripper.urdf"
    "ur5=$ur/ur5_robot.urdf"
    "ur5_joint_limited=$ur/ur5_joint_limited_robot.urdf"
    "ur5_gripper=$ur/ur5_gripper.urdf"
    "ur10=$ur/ur10_robot.urdf"
    "ur10_joint_limited=$ur/ur10_joint_limited_robot.urdf"
    "kinova=$r/kinova_description/robots/kinova.urdf"
    "xarm7=$r/xarm_description/urdf/xarm7.urdf"
    "so100=$r/so_arm_description/urdf/so100.urdf"
    "so101=$r/so_arm_description/urdf/so101.urdf"
    "talos_left_arm=$r/talos_data/robots/talos_left_arm.urdf"
    "finger_edu=$r/finger_edu_description/robots/finger_edu.urdf"
    "double_pendulum=$r/double_pendulum_description/urdf/double_pendulum.urdf"
    "double_pendulum_simple=$r/double_pendulum_description/urdf/double_pendulum_simple.urdf"
    "double_pendulum_continuous=$r/double_pendulum_description/urdf/double_pendulum_continuous.urdf"
    "pybullet_kuka_iiwa=$p/kuka_iiwa/model.urdf"
    "z1=$r/z1_description/urdf/z1.urdf"
    "TwoDofs=$r/asr_twodof_description/urdf/TwoDofs.urdf"
    "pybullet_franka_panda=$p/franka_panda/panda.urdf"
    "pybullet_xarm6=$p/xarm/xarm6_robot.urdf"
    "tiago_no_hand=$r/tiago_description/robots/tiago_no_hand.urdf"
    "tiago=$r/tiago_description/robots/tiago.urdf"
    "baxter=$r/baxter_description/urdf/baxter.urdf"
    "pr2=$r/pr2_description/urdf/pr2.urdf"
    "romeo_small=$r/romeo_description/urdf/romeo_small.urdf"
    "icub_reduced=$r/icub_description/robots/icub_reduced.urdf"
)
validator=()
[ -z "${VALIDATOR:-}" ] || validator=(--validator "$(realpath "$VALIDATOR")")
python3 "$here/urdf_collection.py" --tpm "$tpm" --out "$dir/runs" "${validator[@]}" \
    --package-dir "$dir/$share" --package-dir "$p/franka_panda" --package-dir "$p/xarm" \
    "${robots[@]}"

#!/bin/bash
# Runs deploy/'s job files on this machine as their schedulers would, on a small sweep, and
# checks that their merged shards equal one unsharded run byte for byte (results.parquet,
# summary.md):
#   deploy/check-local.sh TPM [SHARDS] [COUNT]      # defaults: 3 shards of 3 scenes
# - Kubernetes: deploy/k8s-sweep-job.yaml against the Kubernetes schema (kubernetes-validate
#   --strict, from PyPI) and against what --shard auto reads, then its pods on this host, one
#   per index, with the container's env and command (deploy/k8s-local.py);
# - Slurm: deploy/slurm-sweep.sh submitted with `sbatch --wait` to a one-node Slurm started in
#   a temporary folder (deploy/slurm-local.sh: root, Debian's slurm-wlm and munge), stopped at
#   the end whatever happens.
# The job files call `tpm` by name: TPM's folder goes first on PATH.
set -euo pipefail
[ $# -ge 1 ] || { echo "usage: $0 TPM [SHARDS] [COUNT]" >&2; exit 2; }
tpm="$(realpath "$1")"
shards="${2:-3}"
count="${3:-3}"
cd "$(dirname "$0")/.."
export PATH="$(dirname "$tpm"):$PATH"
[ "$(command -v tpm)" = "$tpm" ] || { echo "$0: $tpm must be named tpm" >&2; exit 2; }
work="$(mktemp -d)"
chmod 755 "$work" # munged wants every folder above its socket open to all
cleanup() {
    deploy/slurm-local.sh stop "$work/slurm" || true
    rm -rf "$work"
}
trap cleanup EXIT
sweep=(scenes/sweeps/cluttered.toml --count "$count" --logs none)

# Runs a command into a log; shows its last lines, or the whole log if it fails.
quiet() {
    local log="$work/$1.log"
    shift
    "$@" > "$log" 2>&1 || { cat "$log" >&2; echo "$0: failed: $*" >&2; exit 1; }
    grep -E '^pod|OK|runs in' "$log" || true
}

same() {
    for file in results.parquet summary.md; do
        cmp "$1/$file" "$work/whole/$file"
    done
    echo "$2: $shards shards merged = the unsharded run, byte for byte (results.parquet, summary.md)"
}

echo "-- the unsharded run"
quiet whole tpm sweep "${sweep[@]}" --out "$work/whole"

echo "-- Kubernetes Indexed Job: schema, contract, then its $shards pods here"
kubernetes-validate --strict --quiet deploy/k8s-sweep-job.yaml
quiet k8s python3 -u deploy/k8s-local.py deploy/k8s-sweep-job.yaml --results "$work/k8s" \
    --shards "$shards" -- --count "$count" --logs none
quiet k8s-merge tpm sweep merge "$work"/k8s/shard-* --out "$work/k8s-merged"
same "$work/k8s-merged" "Kubernetes Indexed Job"

echo "-- Slurm array job on a one-node Slurm"
quiet slurm-start deploy/slurm-local.sh start "$work/slurm"
export SLURM_CONF="$work/slurm/slurm.conf"
status=0
OUT="$work/slurm-out" timeout 900 sbatch --wait --array=0-$((shards - 1)) --cpus-per-task=1 \
    --output="$work/slurm-%A_%a.log" deploy/slurm-sweep.sh "${sweep[@]:1}" || status=$?
sacct -c -o JobID,JobName,State,ExitCode,Elapsed,NCPUS 2> /dev/null
grep -h 'runs in' "$work"/slurm-*.log || true
[ "$status" = 0 ] || { cat "$work"/slurm-*.log >&2; echo "$0: sbatch --wait exited $status" >&2; exit 1; }
quiet slurm-merge tpm sweep merge "$work"/slurm-out/shard-* --out "$work/slurm-merged"
same "$work/slurm-merged" "Slurm array job"
echo "OK"

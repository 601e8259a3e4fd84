#!/bin/bash
# A Slurm array job: one array task per shard of the sweep; tpm reads the shard from
# SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_MIN/STEP and SLURM_ARRAY_TASK_COUNT (--array=A-B[:S]).
#   sbatch deploy/slurm-sweep.sh                      # from the repository root, tpm on PATH
#   sbatch --array=0-31 deploy/slurm-sweep.sh         # more shards: nothing else changes
#   sbatch --array=0-2 --cpus-per-task=2 deploy/slurm-sweep.sh --count 30 --logs none
# Arguments after the script's name go to `tpm sweep`; SWEEP=... and OUT=... change the sweep
# file and the output folder. A node with fewer CPUs than --cpus-per-task never runs the job
# (squeue shows PD, reason PartitionConfig): lower it with sbatch's --cpus-per-task.
# Then join the shards (same results.parquet and summary.md as one unsharded run):
#   tpm sweep merge sweep-out/shard-* --out sweep-out/merged
# docs/deploy.md has a whole run on a one-node Slurm (deploy/slurm-local.sh).
#SBATCH --job-name=tpm-sweep
#SBATCH --array=0-9
#SBATCH --cpus-per-task=4
#SBATCH --time=01:00:00
#SBATCH --output=sweep-%A_%a.log
set -euo pipefail
SWEEP="${SWEEP:-scenes/sweeps/cluttered.toml}"
OUT="${OUT:-sweep-out}"
# tpm is the batch step itself, not an srun step: at the time limit or on scancel, Slurm then
# sends it one SIGTERM, and it writes the finished runs and summary.md (INTERRUPTED) before
# exiting. Under srun a second SIGTERM follows at once and kills it while it writes.
exec tpm sweep "$SWEEP" --out "$OUT/shard-$SLURM_ARRAY_TASK_ID" --shard auto --jobs "${SLURM_CPUS_PER_TASK:-1}" "$@"

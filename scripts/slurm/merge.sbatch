#!/usr/bin/env bash
# The merge after a shard array: the same command, unsharded. Every frame is already cached by the shards (a frame
# counts as done when its record matches its inputs), so this run computes nothing per frame; it reads the records
# and writes what needs the whole split: the summary, tables and figures (run completion, run indoor), the
# frustums, F-PointNet inference and AP (run detection), the RGB-D export and ORB-SLAM runs (run slam).
# Usage (submit.sh queues it with --dependency=afterok:<array job>):
#     sbatch --dependency=afterok:<array job id> scripts/slurm/merge.sbatch run completion --split val
#SBATCH --job-name=denselidar-merge
#SBATCH --cpus-per-task=4
#SBATCH --time=04:00:00
#SBATCH --output=slurm-%x-%j.out
set -euo pipefail
# shellcheck source=common.sh
source "${DENSELIDAR_REPO:-${SLURM_SUBMIT_DIR:-$PWD}}/scripts/slurm/common.sh"

(($# > 0)) || die "usage: sbatch $0 <pipeline command> [args]  (the array job's command)"
has_option --shard "$@" && die "the merge runs unsharded: give no --shard"
extra=()
has_option --workers "$@" || extra=(--workers "${SLURM_CPUS_PER_TASK:-1}")

cd "$REPO"
exec srun --ntasks=1 "$PYTHON" -m pipeline.cli "$@" "${extra[@]}"

#!/usr/bin/env bash
# One shard of a per-frame pipeline command per array task: task i of an array of N runs
#     pipeline <command ...> --shard i/N --workers <cpus of the task>
# Usage (from the checkout; submit.sh also queues the merge after it):
#     sbatch --array=0-7 scripts/slurm/shard_array.sbatch run completion --split val
# Per-frame commands (they take --shard): run completion, run detection (depth maps), run slam (depth export),
# run indoor (evaluation), complete --data (the maps of a tree). Every shard writes its frames into the same --out (a shared file system); each frame
# is written atomically with its record, so shards never collide, and a cancelled task resumes where it stopped.
# Render the embedded world once before (pipeline data synth ...) or give --data: shards must not render it.
#SBATCH --job-name=denselidar-shard
#SBATCH --cpus-per-task=4
#SBATCH --time=04:00:00
#SBATCH --output=slurm-%x-%A_%a.out
set -euo pipefail
# shellcheck source=common.sh
source "${DENSELIDAR_REPO:-${SLURM_SUBMIT_DIR:-$PWD}}/scripts/slurm/common.sh"

(($# > 0)) || die "usage: sbatch --array=0-(N-1) $0 <pipeline command> [args]  (e.g. run completion --split val)"
has_option --shard "$@" && die "give no --shard: the array sets it (--shard <task>/<tasks>)"
[[ -n ${SLURM_ARRAY_TASK_ID:-} ]] || die "not an array task: submit with sbatch --array=0-(N-1)"
count=${SLURM_ARRAY_TASK_COUNT:?Slurm did not set SLURM_ARRAY_TASK_COUNT}
first=${SLURM_ARRAY_TASK_MIN:-0}
last=${SLURM_ARRAY_TASK_MAX:-$((first + count - 1))}
# shard i of N must cover frames i, i+N, ...: the array has to be the N indices first..first+N-1, step 1
((last - first + 1 == count)) || die "the array must be contiguous (--array=0-$((count - 1))), got indices $first..$last for $count tasks"
index=$((SLURM_ARRAY_TASK_ID - first))
extra=()
has_option --workers "$@" || extra=(--workers "${SLURM_CPUS_PER_TASK:-1}")

cd "$REPO"
echo "shard $index/$count of: pipeline $*" >&2
exec srun --ntasks=1 "$PYTHON" -m pipeline.cli "$@" "${extra[@]}" --shard "$index/$count"

#!/usr/bin/env bash
# Queue a per-frame pipeline command as N array tasks (one shard each) and its merge after them.
# Usage, from the checkout:
#     scripts/slurm/submit.sh N <pipeline command> [args]
#     scripts/slurm/submit.sh 8 run completion --split val --data /data/kitti/depth_completion
# sbatch options (partition, account, GPUs, ...) come from Slurm's own environment variables: SBATCH_PARTITION,
# SBATCH_ACCOUNT, SBATCH_GPUS_PER_TASK, ... (they apply to both jobs).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
# shellcheck source=common.sh
source "$here/common.sh"

(($# >= 2)) || die "usage: $0 N <pipeline command> [args]"
n=$1
shift
[[ $n =~ ^[1-9][0-9]*$ ]] || die "N must be a positive integer, got '$n'"
has_option --shard "$@" && die "give no --shard: the array sets it"

array=$(sbatch --parsable --array="0-$((n - 1))" "$here/shard_array.sbatch" "$@")
array=${array%%;*}  # --parsable prints "<id>" or "<id>;<cluster>"
[[ $array =~ ^[0-9]+$ ]] || die "sbatch did not return a job id (got '$array')"
merge=$(sbatch --parsable --dependency="afterok:$array" "$here/merge.sbatch" "$@")
merge=${merge%%;*}
echo "array job $array: $n shards of 'pipeline $*'; merge job $merge after it"

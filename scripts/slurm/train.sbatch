#!/usr/bin/env bash
# Multi-node training with torchrun: one torchrun per node (srun, one task per node), each starting one process
# per GPU; the ranks meet at a c10d rendezvous on the first node of the allocation.
# Usage, from the checkout:
#     sbatch --nodes=2 --gpus-per-node=4 scripts/slurm/train.sbatch completion --config configs/completion_default.yaml
#     sbatch --nodes=4 scripts/slurm/train.sbatch detection --input dense_pp --seed 0
# Processes per node: $NPROC_PER_NODE, else the GPUs Slurm gave the node ($SLURM_GPUS_ON_NODE), else 1.
# batch_size in the config is the global batch (over every rank of every node).
#SBATCH --job-name=denselidar-train
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=1
#SBATCH --gpus-per-node=4
#SBATCH --cpus-per-task=16
#SBATCH --time=24:00:00
#SBATCH --output=slurm-%x-%j.out
set -euo pipefail
# shellcheck source=common.sh
source "${DENSELIDAR_REPO:-${SLURM_SUBMIT_DIR:-$PWD}}/scripts/slurm/common.sh"

(($# > 0)) || die "usage: sbatch --nodes=K $0 completion|detection [train args]"
[[ -n ${SLURM_JOB_NODELIST:-} ]] || die "not inside a Slurm allocation (no SLURM_JOB_NODELIST)"
# the whole host list is read (no '| head': under pipefail a long list would kill scontrol with SIGPIPE)
hostlist=$(scontrol show hostnames "$SLURM_JOB_NODELIST")
mapfile -t hosts <<<"$hostlist"
((${#hosts[@]} > 0)) && [[ -n ${hosts[0]} ]] || die "scontrol listed no hosts for '$SLURM_JOB_NODELIST'"
head_node=${hosts[0]}
nnodes=${SLURM_NNODES:-${#hosts[@]}}
((nnodes == ${#hosts[@]})) || die "SLURM_NNODES is $nnodes but the node list holds ${#hosts[@]} hosts"
nproc=${NPROC_PER_NODE:-${SLURM_GPUS_ON_NODE:-1}}
port=${MASTER_PORT:-29500}

cd "$REPO"
echo "torchrun on $nnodes node(s) x $nproc process(es), rendezvous $head_node:$port" >&2
exec srun --nodes="$nnodes" --ntasks="$nnodes" --ntasks-per-node=1 \
    "$TORCHRUN" --nnodes "$nnodes" --nproc_per_node "$nproc" \
    --rdzv_id "${SLURM_JOB_ID:-0}" --rdzv_backend c10d --rdzv_endpoint "$head_node:$port" \
    -m pipeline.cli train "$@"

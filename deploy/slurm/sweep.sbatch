#!/usr/bin/env bash
# One shard of a `wmra sweep` per task of a Slurm array job; the merge is a second job that
# starts once every task has ended well (afterok). From a login node, on a folder every node
# sees:
#
#   jid=$(sbatch --parsable --array=0-7 deploy/slurm/sweep.sbatch sweep.toml /shared/sweep)
#   sbatch --dependency=afterok:$jid --job-name=wmra-merge \
#       --wrap 'wmra sweep merge /shared/sweep/shard-* --out /shared/sweep/merged'
#
# Task K of the N tasks (K = SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN,
# N = SLURM_ARRAY_TASK_COUNT) runs `wmra sweep FILE --shard K/N --out OUT/shard-K` on the
# task's CPUs (SLURM_CPUS_PER_TASK threads; else every core the task sees): the runs whose
# index i has i % N == K. N is the array's size: `--array=0-(N-1)` on the command line
# replaces the directive below. The array must be contiguous with step 1 (0-7, not 0-14:2),
# so that the task numbers are 0..N-1. A task that fails leaves no OUT/shard-K/shard.json;
# the merge is then not started (afterok), and `sbatch --array=K` of this script redoes that
# shard. The merge refuses missing, doubled or foreign shards, naming the runs.
#
# Arguments: FILE (the sweep file) OUT (the shards' parent folder), then any further `wmra
# sweep` flags (e.g. --records). Environment: WMRA, the wmra binary (default: wmra on PATH).
#
#SBATCH --job-name=wmra-sweep
#SBATCH --array=0-7
#SBATCH --cpus-per-task=2
#SBATCH --time=01:00:00
#SBATCH --output=wmra-sweep-%A_%a.out

set -euo pipefail

if [[ $# -lt 2 ]]; then
    echo "usage: sbatch --array=0-(N-1) $0 FILE.toml OUT [wmra sweep flags...]" >&2
    exit 2
fi
file="$1"
out="$2"
shift 2
wmra="${WMRA:-wmra}"

if [[ -z "${SLURM_ARRAY_TASK_ID:-}" || -z "${SLURM_ARRAY_TASK_COUNT:-}" ]]; then
    echo "$0: not a task of an array job (SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_COUNT unset): submit with sbatch --array=0-(N-1)" >&2
    exit 2
fi
if [[ "${SLURM_ARRAY_TASK_STEP:-1}" != 1 ]]; then
    echo "$0: the array's step is $SLURM_ARRAY_TASK_STEP: use a contiguous array (--array=0-(N-1))" >&2
    exit 2
fi
shards="$SLURM_ARRAY_TASK_COUNT"
shard=$((SLURM_ARRAY_TASK_ID - ${SLURM_ARRAY_TASK_MIN:-0}))
jobs="${SLURM_CPUS_PER_TASK:-$(nproc)}"

mkdir -p "$out"
exec "$wmra" sweep "$file" --shard "$shard/$shards" --jobs "$jobs" --out "$out/shard-$shard" "$@"

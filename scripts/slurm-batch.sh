#!/usr/bin/env bash
# A batch of captures over a Slurm job array, with nothing but `manipulens assess --shard` and
# the batch index: each array task assesses its share of the captures, no coordinator, the
# output folder shared. The arguments are `manipulens assess`'s (captures or folders,
# -o DIR, options); the script adds `--shard K/N` (and `--threads` from the allocation):
#
#   sbatch --array=1-8 scripts/slurm-batch.sh /data/captures --recursive -o /data/out
#
# then, once every task has ended, merge the shards' indexes into /data/out/index.json and
# /data/out/compare.html (chain it with --dependency=afterany:<array job id> to wait for the
# array):
#
#   manipulens report --compare /data/out/index-*-of-8.json -o /data/out
#
# The array must be contiguous (--array=1-N, or 0-(N-1)): K = SLURM_ARRAY_TASK_ID −
# SLURM_ARRAY_TASK_MIN + 1 (1-based, as --shard takes it), N = SLURM_ARRAY_TASK_COUNT. Run by
# hand, set SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT (SLURM_ARRAY_TASK_MIN defaults
# to 1). A task run again (requeued, or the whole array resubmitted) resumes: its finished logs
# are kept. Exit status: manipulens's (0 ok, 3 some capture of this share failed, 130
# interrupted). Environment: MANIPULENS (the binary; default `manipulens` on PATH), JOBS
# (captures side by side within a task; default 1).
#
#SBATCH --job-name=manipulens
#SBATCH --cpus-per-task=4
#SBATCH --mem=4G
#SBATCH --output=manipulens-%A_%a.out
set -euo pipefail

: "${SLURM_ARRAY_TASK_ID:?not a Slurm array task: submit with sbatch --array=1-N, or set SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT}"
: "${SLURM_ARRAY_TASK_COUNT:?SLURM_ARRAY_TASK_COUNT is not set (the number of array tasks)}"
min="${SLURM_ARRAY_TASK_MIN:-1}"
k=$((SLURM_ARRAY_TASK_ID - min + 1))
n="$SLURM_ARRAY_TASK_COUNT"
if ((k < 1 || k > n)); then
    echo "slurm-batch.sh: task ${SLURM_ARRAY_TASK_ID} is not in a contiguous array of $n starting at $min" >&2
    exit 2
fi
threads=()
if [[ -n "${SLURM_CPUS_PER_TASK:-}" ]]; then
    threads=(--threads "$SLURM_CPUS_PER_TASK")
fi
exec "${MANIPULENS:-manipulens}" assess "$@" --jobs "${JOBS:-1}" ${threads[@]+"${threads[@]}"} --shard "$k/$n"

#!/usr/bin/env bash
# One shard of a beliefsteer sweep per Slurm array task; experiments/slurm/submit.sh submits the
# array and the dependent aggregation (`beliefsteer report`). Submitted by hand:
#
#   SWEEP_FILE=experiments/sweeps/alpha_lambda.toml SWEEP_OUT=/shared/alpha_lambda \
#     sbatch --array=0-7 --cpus-per-task=4 experiments/slurm/sweep.sbatch
#
# Task k of an array of n runs `beliefsteer sweep SWEEP_FILE --out SWEEP_OUT --shard k/n` (k counted
# from the array's first index), so the n tasks split the sweep between them with no coordination
# beyond the shared SWEEP_OUT; a task that is preempted or requeued resumes from what it committed.
# BELIEFSTEER names the binary (default: `beliefsteer` on PATH); SWEEP_ARGS adds options (for
# example `--trials 20` or `--backend wgpu` on GPU nodes, with --gres=gpu:1).
#SBATCH --job-name=beliefsteer-sweep
#SBATCH --cpus-per-task=1
set -euo pipefail
: "${SWEEP_FILE:?set SWEEP_FILE to the sweep file}"
: "${SWEEP_OUT:?set SWEEP_OUT to the shared output directory}"
: "${SLURM_ARRAY_TASK_ID:?submit as an array: sbatch --array=0-N ...}"
count="${SLURM_ARRAY_TASK_COUNT:?}"
shard=$((SLURM_ARRAY_TASK_ID - ${SLURM_ARRAY_TASK_MIN:-0}))
# The threads Slurm gave this task, not the node's.
export RAYON_NUM_THREADS="${SLURM_CPUS_PER_TASK:-1}"
# shellcheck disable=SC2086 # SWEEP_ARGS is a list of options
exec "${BELIEFSTEER:-beliefsteer}" sweep "$SWEEP_FILE" --out "$SWEEP_OUT" \
    --shard "$shard/$count" ${SWEEP_ARGS:-}

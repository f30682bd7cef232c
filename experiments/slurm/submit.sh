#!/usr/bin/env bash
# Submits a beliefsteer sweep to Slurm as an array of SHARDS tasks (experiments/slurm/sweep.sbatch)
# and an aggregation job that runs `beliefsteer report OUT` once every task has succeeded.
#
#   experiments/slurm/submit.sh SWEEP_FILE OUT SHARDS [sbatch options...]
#
# OUT must be on a file system every node sees. Prints the two job ids ("ARRAY REPORT"); the
# tasks' logs go to OUT/slurm/. BELIEFSTEER names the binary (default: `beliefsteer` on PATH) and
# SWEEP_ARGS adds options to every shard's `beliefsteer sweep`.
set -euo pipefail
if [ "$#" -lt 3 ]; then
    echo "usage: $0 SWEEP_FILE OUT SHARDS [sbatch options...]" >&2
    exit 2
fi
file="$1" out="$2" shards="$3"
shift 3
case "$shards" in
    '' | *[!0-9]* | 0) echo "error: SHARDS = '$shards': must be a whole number >= 1" >&2; exit 2 ;;
esac
[ -f "$file" ] || { echo "error: $file: no such sweep file" >&2; exit 2; }
here="$(cd "$(dirname "$0")" && pwd)"
SWEEP_FILE="$(realpath "$file")"
SWEEP_OUT="$(realpath -m "$out")"
export SWEEP_FILE SWEEP_OUT
bin="${BELIEFSTEER:-beliefsteer}"
mkdir -p "$SWEEP_OUT/slurm"
array="$(sbatch --parsable --array=0-$((shards - 1)) \
    --output="$SWEEP_OUT/slurm/shard-%a.out" "$@" "$here/sweep.sbatch")"
array="${array%%;*}"
report="$(sbatch --parsable --job-name=beliefsteer-report --dependency="afterok:$array" \
    --output="$SWEEP_OUT/slurm/report.out" "$@" \
    --wrap "exec $(printf '%q' "$bin") report $(printf '%q' "$SWEEP_OUT")")"
report="${report%%;*}"
echo "$array $report"

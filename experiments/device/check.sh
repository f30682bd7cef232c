#!/usr/bin/env bash
# The one-shot GPU check, run on a machine with a real GPU from the device bundle (bundle.sh
# builds it here). It needs no toolchain and no network, and finishes in under 8 minutes:
#
#   BUNDLE/check.sh [OUTPUT_FOLDER]     # default: $OUT if set (the device tool's), else ./device-check
#
# Everything goes under the output folder: machine.txt (the machine, its GPU and Vulkan
# drivers), one .out/.err per step, gpu-check.json, evaluator.json, and summary.txt (each step's
# exit status and seconds). The steps, each under its own time limit:
#   1. gpu-info: the adapters wgpu sees;
#   2. gpu-check: the test suite's GPU parity checks on every adapter that computes;
#   3. bench evaluator --json: the evaluators side by side (CPU and every adapter);
#   4. bench planner: `ours` on 25 merge and 25 intersection trials on wgpu, then the same 50
#      on the CPU (step times, evaluation and QP split, success).
# It exits 1 if any step failed or ran out of time (exit status 124), after running the others.
# The limits (450 s in all) are sized for a GPU machine with many cores; on a 2-core machine with
# lavapipe, gpu-check and the two planner runs exceed them (gpu-check prints each check as it
# ends, so the finished ones are in its .out).
set -uo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
DEST="${1:-${OUT:-$PWD/device-check}}"
mkdir -p "$DEST"
export LD_LIBRARY_PATH="$HERE/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
B="$HERE/beliefsteer"
status=0
: > "$DEST/summary.txt"

{
    echo "bundle commit: $(cat "$HERE/COMMIT" 2>/dev/null)"
    uname -a
    nproc
    command -v nvidia-smi >/dev/null && nvidia-smi
    ls -l /usr/share/vulkan/icd.d /etc/vulkan/icd.d 2>/dev/null
} > "$DEST/machine.txt" 2>&1

step() {
    local name=$1 limit=$2
    shift 2
    local t0 ms rc
    t0=$(date +%s%N)
    timeout "$limit" "$@" > "$DEST/$name.out" 2> "$DEST/$name.err"
    rc=$?
    ms=$((($(date +%s%N) - t0) / 1000000))
    printf '%-12s rc %3d  %4d.%03d s  %s\n' "$name" "$rc" $((ms / 1000)) $((ms % 1000)) "$*" | tee -a "$DEST/summary.txt"
    [ "$rc" -eq 0 ] || status=1
}

step gpu-info 30 "$B" gpu-info
step gpu-check 180 "$B" gpu-check --json "$DEST/gpu-check.json"
step evaluator 60 sh -c "\"$B\" bench evaluator --json --budget-s 4 > \"$DEST/evaluator.json\""
step ours-wgpu 90 "$B" bench planner --planner ours --scenario merge,intersection --episodes 25 --backend wgpu
step ours-cpu 90 "$B" bench planner --planner ours --scenario merge,intersection --episodes 25 --backend cpu
exit "$status"

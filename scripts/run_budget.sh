#!/usr/bin/env bash
# The `budget` table on the shared real KITTI subset (train 00, 02, 05 / validation = test 07):
# RAM-VO's learned glimpses (anchored-256), 8 random glimpses, 1 centred glimpse and
# DeepVO-small, 3 seeds, each run given the same training CPU time, 1 thread a process.
#
#   bash scripts/run_budget.sh [CPU_SECONDS] [OUT]      # default 720 s, runs/experiments/budget
#
# Two processes share the 2 cores (configs split between them; the runs are folders of
# their own, the caches are locked); a last call, which trains nothing, writes the
# whole table and compute.png. Resumable: rerun the same command after an interruption.
set -euo pipefail
cd "$(dirname "$0")/.."
BUDGET=${1:-720}
OUT=${2:-runs/experiments/budget}
KITTI=${RAMVO_KITTI:-../shared/data/kitti}
experiment() {
    env OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 .venv/bin/ramvo experiment --preset budget --data "$KITTI" \
        --seeds 3 --out "$OUT" --no-progress --set budget_cpu_s="$BUDGET" --set hidden=256 \
        --set batch_size=16 --set lr=3e-4 --set flip_augment=true --set photometric_augment=0.1 \
        --set num_workers=0 "$@"
}
mkdir -p "$OUT"
experiment --configs anchored-256 center-1 > "$OUT/part-A.log" 2>&1 &
a=$!
sleep 60  # let the first process build the shared 1200x360 cache
experiment --configs random-8 deepvo-small > "$OUT/part-B.log" 2>&1 &
b=$!
wait "$a"; wait "$b"
/usr/bin/time -f "all parts: %e s wall for the table" experiment

#!/usr/bin/env bash
# The `budget` table with synthetic pretraining, on the shared real KITTI subset (train 00, 02,
# 05 / validation = test 07), 3 seeds: RAM-VO's learned glimpses (anchored-256), 8 random and
# 1 centred glimpse, each pretrained with its own glimpse policy on the synthetic streets along
# the real drives 04, 06, 09 (scripts/pretrain_synth.sh, 8 epochs), then fine-tuned FINETUNE
# CPU-seconds on the real pairs; DeepVO-small from scratch on the real pairs for DEEPVO
# CPU-seconds, about the pretraining plus the fine-tuning of anchored-256 (every pixel, no
# pretraining). The report and compute.png count each pretraining's CPU time.
#
#   POSES=DIR bash scripts/run_budget_pretrained.sh [FINETUNE] [DEEPVO] [OUT]
#   # default 360 s, 2600 s, runs/experiments/budget-pretrained; POSES as for pretrain_synth.sh
#   # PRETRAIN_ANCHORED=CKPT: the anchored pretraining (default runs/pretrain-synth's last)
#
# Two 1-thread processes share the 2 cores; resumable: rerun the same command.
set -euo pipefail
cd "$(dirname "$0")/.."
FINETUNE=${1:-360}
DEEPVO=${2:-2600}
OUT=${3:-runs/experiments/budget-pretrained}
KITTI=${RAMVO_KITTI:-../shared/data/kitti}
COMMON=(--set hidden=256 --set batch_size=16 --set lr=3e-4 --set flip_augment=true
        --set photometric_augment=0.1 --set num_workers=0)
if [ -z "${PRETRAIN_ANCHORED:-}" ]; then
    bash scripts/pretrain_synth.sh 8 runs/pretrain-synth  # resumable: trains nothing once done
    ANCHORED=runs/pretrain-synth/checkpoints/last.pt
else
    ANCHORED=$PRETRAIN_ANCHORED
    [ -f "$ANCHORED" ] || { echo "run_budget_pretrained.sh: PRETRAIN_ANCHORED=$ANCHORED is not a file" >&2; exit 2; }
fi
for c in random-8 center-1; do
    CONFIG=$c bash scripts/pretrain_synth.sh 8 "runs/pretrain-synth-$c" "${COMMON[@]}" --set val_every=1
done
experiment() {
    env OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 .venv/bin/ramvo experiment --preset budget --data "$KITTI" \
        --seeds 3 --out "$OUT" --no-progress --set budget_cpu_s="$FINETUNE" "${COMMON[@]}" \
        --set anchored-256:step_loss=1 --set random-8:step_loss=1 --set deepvo-small:budget_cpu_s="$DEEPVO" \
        --init-from anchored-256="$ANCHORED" \
        --init-from random-8=runs/pretrain-synth-random-8/checkpoints/last.pt \
        --init-from center-1=runs/pretrain-synth-center-1/checkpoints/last.pt "$@"
}
mkdir -p "$OUT"
experiment --configs anchored-256 random-8 center-1 > "$OUT/part-A.log" 2>&1 &
a=$!
sleep 60  # let the first process build the shared 1200x360 cache
experiment --configs deepvo-small > "$OUT/part-B.log" 2>&1 &
b=$!
wait "$a"; wait "$b"
/usr/bin/time -f "all parts: %e s wall for the table" experiment

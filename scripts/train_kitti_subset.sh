#!/usr/bin/env bash
# Train the bundled `kitti-subset` weights and install the best checkpoint into
# ramvo/weights/kitti-subset.pt.
#
#   bash scripts/train_kitti_subset.sh [RUN_DIR]
#
# Stage 1: synthetic pretraining (scripts/pretrain_synth.sh): `anchored-256` with
#          step_loss=1 on streets rendered along the real ground-truth drives 04, 06, 09
#          (validation 10), 8 epochs; no real image is used.
# Stage 2: from stage 1's last checkpoint, the same config on the shared real KITTI subset
#          (train 00, 02, 05: 897 frame pairs; validation 07) for 20 training CPU-minutes,
#          the leave-one-out recipe `anchored-step1-pretrain` (docs/experiments/kitti-subset-loo.md);
#          the checkpoint with the best validation RPE on 07 is installed.
# Resumable: rerunning continues each stage.
set -euo pipefail
cd "$(dirname "$0")/.."
RUN=${1:-runs/kitti-subset}
DATA=${RAMVO_KITTI:?set RAMVO_KITTI to a KITTI odometry root holding sequences 00 02 05 07}
resume() { [ -f "$1/checkpoints/last.pt" ] && echo --resume || true; }

bash scripts/pretrain_synth.sh 8 "$RUN/pretrain"
init="--init-from $RUN/pretrain/checkpoints/last.pt"
[ -n "$(resume "$RUN/finetune")" ] && init=--resume
env OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 .venv/bin/ramvo train --config anchored-256 --set step_loss=1 \
    --data "$DATA" --split shared-subset --out "$RUN/finetune" $init --epochs 1000 \
    --set budget_cpu_s=1200 --no-progress
.venv/bin/python -c "from ramvo.checkpoint import strip_checkpoint; strip_checkpoint('$RUN/finetune/checkpoints/best.pt', 'ramvo/weights/kitti-subset.pt')"
ls -l ramvo/weights/kitti-subset.pt

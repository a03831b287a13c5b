#!/usr/bin/env bash
# Train the bundled `kitti-subset` weights on the shared real KITTI subset
# (train 00, 02, 05: 897 frame pairs; validation 07) and install the best
# checkpoint of stage 2 (by validation RPE on 07) into ramvo/weights/kitti-subset.pt.
#
#   bash scripts/train_kitti_subset.sh [RUN_DIR]
#
# Stage 1: ppo-256, 24 epochs of 32 pairs, PPO from epoch 16.
# Stage 2: from stage 1's best checkpoint, 2 rollouts a pair (leave-one-out advantage),
#          PPO from the first epoch, photometric augmentation, 6 epochs.
# Resumable: rerunning continues each stage in RUN_DIR/stage1 and RUN_DIR/stage2.
set -euo pipefail
cd "$(dirname "$0")/.."
RUN=${1:-runs/kitti-subset}
DATA=${RAMVO_KITTI:?set RAMVO_KITTI to a KITTI odometry root holding sequences 00 02 05 07}
resume() { [ -f "$1/checkpoints/last.pt" ] && echo --resume || true; }

.venv/bin/ramvo train --config ppo-256 --data "$DATA" --split shared-subset --out "$RUN/stage1" \
    --epochs 24 --set batch_size=32 --set lr=3e-4 --set rl_lr=1e-5 --set rl_start_epoch=16 \
    --set flip_augment=true --set val_every=2 --set num_workers=0 --no-progress $(resume "$RUN/stage1")
.venv/bin/ramvo train --config ppo-256 --data "$DATA" --split shared-subset --out "$RUN/stage2" \
    --init-from "$RUN/stage1/checkpoints/best.pt" --epochs 6 --set batch_size=16 --set rollouts=2 \
    --set lr=1e-4 --set rl_lr=1e-5 --set rl_start_epoch=1 --set flip_augment=true \
    --set photometric_augment=0.1 --set val_every=1 --set num_workers=0 --no-progress $(resume "$RUN/stage2")
.venv/bin/python -c "from ramvo.checkpoint import strip_checkpoint; strip_checkpoint('$RUN/stage2/checkpoints/best.pt', 'ramvo/weights/kitti-subset.pt')"
ls -l ramvo/weights/kitti-subset.pt

#!/usr/bin/env bash
# Train the bundled `kitti-subset` weights on the shared real KITTI subset
# (train 00, 02, 05: 897 frame pairs; validation 07) and install the best
# checkpoint (by validation RPE on 07) into ramvo/weights/kitti-subset.pt.
#
#   bash scripts/train_kitti_subset.sh [RUN_DIR]
#
# Resumable: rerunning continues the run in RUN_DIR.
set -euo pipefail
cd "$(dirname "$0")/.."
RUN=${1:-runs/kitti-subset}
DATA=${RAMVO_KITTI:-../shared/data/kitti}
RESUME=""
[ -f "$RUN/checkpoints/last.pt" ] && RESUME="--resume"
.venv/bin/ramvo train --config ppo-256 --data "$DATA" --split shared-subset --out "$RUN" \
    --epochs 24 --set batch_size=32 --set lr=3e-4 --set rl_lr=1e-5 --set rl_start_epoch=16 \
    --set flip_augment=true --set val_every=2 --set num_workers=0 --no-progress $RESUME
.venv/bin/python -c "from ramvo.checkpoint import strip_checkpoint; strip_checkpoint('$RUN/checkpoints/best.pt', 'ramvo/weights/kitti-subset.pt')"
ls -l ramvo/weights/kitti-subset.pt

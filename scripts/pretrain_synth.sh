#!/usr/bin/env bash
# Synthetic pretraining: render streets along real ground-truth drives (04, 06, 09 train,
# 10 validation; scripts/synth_gt_poses.sh), then train the leave-one-out recipe's model on
# them for EPOCHS epochs (185 updates and about 5.5 CPU-minutes each on a 2-core AMD EPYC).
# The recipe `anchored-step1-pretrain` (scripts/run_loo.sh) and the bundled weights
# (scripts/train_kitti_subset.sh) fine-tune from its last checkpoint; the checkpoint they
# were measured with is that of 7 epochs and 100 batches (1,395 updates), where the run was
# interrupted: the default, 8 epochs (1,480 updates), is the nearest whole number.
#
#   bash scripts/pretrain_synth.sh [EPOCHS] [OUT]
#   # default 8 and runs/pretrain-synth; rerun to resume (a larger EPOCHS goes on)
#   # POSES=DIR: the folder of the ground-truth poses 04.txt, 06.txt, 09.txt, 10.txt
#   # (default $RAMVO_KITTI/poses: a full KITTI odometry root has them)
set -euo pipefail
cd "$(dirname "$0")/.."
EPOCHS=${1:-8}
OUT=${2:-runs/pretrain-synth}
bash scripts/synth_gt_poses.sh runs/synth-gt "${POSES:-}" > /dev/null
resume=""
[ -f "$OUT/checkpoints/last.pt" ] && resume=--resume
env OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 .venv/bin/ramvo train --config anchored-256 --set step_loss=1 \
    --data runs/synth-gt --split synthetic --out "$OUT" --epochs "$EPOCHS" --no-progress $resume

#!/usr/bin/env bash
# Synthetic pretraining: render streets along real ground-truth drives (04, 06, 09 train,
# 10 validation; scripts/synth_gt_poses.sh), then train the leave-one-out recipe's model on
# them for EPOCHS epochs (185 updates and about 5.5 CPU-minutes each on a 2-core AMD EPYC).
# The bundled weights (scripts/train_kitti_subset.sh) and the recipes `anchored-step1-pretrain14*`
# (scripts/run_loo.sh) fine-tune from the checkpoint of 14 epochs (2,590 updates); the recipes
# `anchored-step1-pretrain*` were measured from that of 7 epochs and 100 batches (1,395 updates),
# where the run was interrupted: the default, 8 epochs (1,480 updates), is the nearest whole
# number. The run is deterministic: rerun from scratch, every epoch matches to all digits.
#
#   bash scripts/pretrain_synth.sh [EPOCHS] [OUT] [--set key=value ...]
#   # default 8 and runs/pretrain-synth; rerun to resume (a larger EPOCHS goes on)
#   # POSES=DIR: the folder of the ground-truth poses 04.txt, 06.txt, 09.txt, 10.txt
#   # (default $RAMVO_KITTI/poses: a full KITTI odometry root has them)
#   # CONFIG=NAME: another config (default anchored-256, with step_loss=1); the arguments
#   # after OUT are passed to `ramvo train`, e.g. the Table II rows' own pretraining:
#   CONFIG=random-8 bash scripts/pretrain_synth.sh 8 runs/pretrain-synth-random-8 --set hidden=256 \
#       --set batch_size=16 --set lr=3e-4 --set flip_augment=true --set photometric_augment=0.1 \
#       --set num_workers=0 --set val_every=1
set -euo pipefail
cd "$(dirname "$0")/.."
EPOCHS=${1:-8}
OUT=${2:-runs/pretrain-synth}
CONFIG=${CONFIG:-anchored-256}
shift $(( $# < 2 ? $# : 2 ))
bash scripts/synth_gt_poses.sh runs/synth-gt "${POSES:-}" > /dev/null
resume=""
[ -f "$OUT/checkpoints/last.pt" ] && resume=--resume
env OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 .venv/bin/ramvo train --config "$CONFIG" \
    --set step_loss=1 --data runs/synth-gt --split train=04,06,09:val=10 --out "$OUT" --epochs "$EPOCHS" --no-progress \
    $resume "$@"

#!/usr/bin/env bash
# Train the bundled `kitti-subset` weights and install the best checkpoint into
# ramvo/weights/kitti-subset.pt.
#
#   bash scripts/train_kitti_subset.sh [RUN_DIR]
#
# Stage 1: synthetic pretraining (scripts/pretrain_synth.sh): `anchored-256` with
#          step_loss=1 on streets rendered along the real ground-truth drives 04, 06, 09
#          (validation 10), 14 epochs (2,590 updates); no real image is used.
# Stage 2: from stage 1's last checkpoint, the same config with static_augment=0.2 (1 pair in
#          5 is frame t twice, the identity its target) on the shared real KITTI subset
#          (train 00, 02, 05: 897 frame pairs; validation 07) for 6 training CPU-minutes, seed 3:
#          the leave-one-out recipe `anchored-step1-pretrain14-static`
#          (docs/experiments/kitti-subset-loo.md; of its seeds 0 to 4, seed 3 has the lowest
#          validation RPE, m + deg, on 07 at its best epoch); the checkpoint with the best
#          validation RPE on 07 is installed (epoch 2 for the bundled weights). The CPU budget
#          ends the run with the epoch that reaches it, so the number of epochs depends on the
#          machine's load (5 for the bundled weights, with two 1-thread processes on 2 cores).
# Resumable: rerunning continues each stage.
set -euo pipefail
cd "$(dirname "$0")/.."
RUN=${1:-runs/kitti-subset}
DATA=${RAMVO_KITTI:?set RAMVO_KITTI to a KITTI odometry root holding sequences 00 02 05 07}
resume() { [ -f "$1/checkpoints/last.pt" ] && echo --resume || true; }

bash scripts/pretrain_synth.sh 14 "$RUN/pretrain"
init="--init-from $RUN/pretrain/checkpoints/last.pt"
[ -n "$(resume "$RUN/finetune")" ] && init=--resume
env OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 .venv/bin/ramvo train --config anchored-256 --set step_loss=1 \
    --set static_augment=0.2 --set seed=3 --data "$DATA" --split shared-subset --out "$RUN/finetune" $init \
    --epochs 1000 --set budget_cpu_s=360 --no-progress
.venv/bin/python -c "from ramvo.checkpoint import strip_checkpoint; strip_checkpoint('$RUN/finetune/checkpoints/best.pt', 'ramvo/weights/kitti-subset.pt')"
ls -l ramvo/weights/kitti-subset.pt

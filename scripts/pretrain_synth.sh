#!/usr/bin/env bash
# Synthetic pretraining: render streets along real ground-truth drives (04, 06, 09 train,
# 10 validation; scripts/synth_gt_poses.sh), then train the leave-one-out recipe's model on
# them. The leave-one-out recipe `anchored-step1-pretrain` (scripts/run_loo.sh) fine-tunes
# from its best checkpoint (chosen on the synthetic validation drive 10).
#
#   bash scripts/pretrain_synth.sh [CPU_SECONDS] [OUT]
#   # default 2400 s and runs/pretrain-synth; rerun to resume (a larger CPU_SECONDS goes on)
set -euo pipefail
cd "$(dirname "$0")/.."
BUDGET=${1:-2400}
OUT=${2:-runs/pretrain-synth}
bash scripts/synth_gt_poses.sh runs/synth-gt > /dev/null
resume=""
[ -f "$OUT/checkpoints/last.pt" ] && resume=--resume
env OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 .venv/bin/ramvo train --config anchored-256 --set step_loss=1 \
    --data runs/synth-gt --split synthetic --out "$OUT" --epochs 1000 --set budget_cpu_s="$BUDGET" \
    --no-progress $resume

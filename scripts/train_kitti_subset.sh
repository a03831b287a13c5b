#!/usr/bin/env bash
# Train the bundled `kitti-subset` weights and install the best checkpoint into
# ramvo/weights/kitti-subset.pt: the pretraining `synth-gt` (scripts/pretrain_synth.sh, 14 epochs),
# then fold 07 of the leave-one-out recipe `kitti-subset`, seed 3 (train 00, 02, 05; validation 07;
# 6 training CPU-minutes), whose best validation checkpoint is installed. Of seeds 0-4, seed 3 had
# the lowest validation RPE on 07 (docs/bundled.md). Resumable.
#
#   RAMVO_KITTI=ROOT bash scripts/train_kitti_subset.sh [RUN_DIR]   # default runs/kitti-subset
set -euo pipefail
cd "$(dirname "$0")/.."
RUN=${1:-runs/kitti-subset}
DATA=${RAMVO_KITTI:?set RAMVO_KITTI to a KITTI odometry root holding sequences 00 02 05 07}
bash scripts/pretrain_synth.sh 14 "$RUN/pretrain"
OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 .venv/bin/python -c "import sys; from ramvo.experiment.loo import run_loo
from ramvo.checkpoint import strip_checkpoint
fold, = run_loo('kitti-subset', sys.argv[1], sys.argv[2], seeds=(3,), folds=('07',), init_from=sys.argv[3])
strip_checkpoint(fold / 'checkpoints' / 'best.pt', 'ramvo/weights/kitti-subset.pt')" \
    "$DATA" "$RUN/finetune" "$RUN/pretrain/checkpoints/last.pt"
ls -l ramvo/weights/kitti-subset.pt

#!/usr/bin/env bash
# The synthetic pretraining `synth-gt` (ramvo.experiment.pretraining): streets rendered along the
# real drives 04, 06, 09 (10 validates) into runs/synth-gt, then anchored-256 with step_loss=1 on
# them; 14 epochs (2,590 updates) are the bundled weights' stage 1. Resumable and deterministic.
#
#   bash scripts/pretrain_synth.sh [EPOCHS] [OUT] [--set key=value ...]   # default 8, runs/pretrain-synth
#   # POSES=DIR: the ground-truth poses 04.txt 06.txt 09.txt 10.txt (default $RAMVO_KITTI/poses);
#   # CONFIG=NAME: another preset with the same overrides (the paper tables' rows pretrain so)
set -euo pipefail
cd "$(dirname "$0")/.."
EPOCHS=${1:-8}; OUT=${2:-runs/pretrain-synth}; shift $(( $# < 2 ? $# : 2 ))
exec env OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 .venv/bin/ramvo experiment --preset pretrain --recipe synth-gt \
    --data "${POSES:-${RAMVO_KITTI:-}/poses}" --out "$OUT" --streets runs/synth-gt --epochs "$EPOCHS" \
    ${CONFIG:+--configs "$CONFIG"} --no-progress "$@"

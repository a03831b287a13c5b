#!/usr/bin/env bash
# Synthetic streets along the real ground-truth drives 04, 06, 09, 10 (4,164 frames), resumably:
# ramvo.experiment.pretraining.render_streets, what `ramvo experiment --preset pretrain` renders.
#
#   bash scripts/synth_gt_poses.sh [OUT] [POSES_DIR]   # default runs/synth-gt and $RAMVO_KITTI/poses
set -euo pipefail
cd "$(dirname "$0")/.."
exec .venv/bin/python -c "
import sys
from ramvo.errors import RamvoError
from ramvo.experiment.pretraining import render_streets
try:
    print(render_streets(sys.argv[2], sys.argv[1], ('04', '06', '09', '10')))
except RamvoError as e:
    sys.exit(f'synth_gt_poses.sh: {e}')" "${1:-runs/synth-gt}" "${2:-${RAMVO_KITTI:-}/poses}"

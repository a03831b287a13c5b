#!/usr/bin/env bash
# Synthetic streets along real KITTI ground-truth drives, for pretraining before the real
# subset: every frame pair a real driving motion (speeds, turns, stops), rendered with no
# download. The drives are 04, 06, 09 (training) and 10 (validation: the `synthetic` split
# validates on the highest-numbered sequence), those of the paper's training and validation
# drives that are not in the shared subset: a leave-one-out fold on 00, 02, 05 or 07 never
# pretrains on the motion of its held-out drive, and no test drive of the paper (03, 07) is used.
#
#   bash scripts/synth_gt_poses.sh [OUT] [POSES_DIR]
#   # default runs/synth-gt and $RAMVO_KITTI/poses; 4,164 frames
#
# Resumable: a sequence already written whole is skipped.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/synth-gt}
POSES=${2:-${RAMVO_KITTI:+$RAMVO_KITTI/poses}}
for seq in 04 06 09 10; do
    [ -f "$POSES/$seq.txt" ] || { echo "synth_gt_poses.sh: no ground-truth poses $seq.txt in '$POSES':" \
        "give the folder of 04.txt, 06.txt, 09.txt and 10.txt (KITTI's poses/) as the second argument or in \$RAMVO_KITTI/poses" >&2; exit 2; }
done
for seq in 04 06 09 10; do
    frames=$(grep -c . "$POSES/$seq.txt")
    have=$(ls "$OUT/sequences/$seq/image_0" 2>/dev/null | grep -c . || true)
    [ -f "$OUT/poses/$seq.txt" ] && [ "$have" -eq "$frames" ] && continue
    # each sequence name gets its own street
    .venv/bin/ramvo synth --out "$OUT" --sequences "$seq" --poses "$POSES/$seq.txt" \
        --frames "$frames" --no-progress
done
ls "$OUT/sequences"

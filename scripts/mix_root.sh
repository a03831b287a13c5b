#!/usr/bin/env bash
# A dataset folder of real and synthetic drives side by side, for fine-tuning on both: the
# sequences and poses of a KITTI root (links) and the synthetic street along 04 as s04.
#
#   bash scripts/mix_root.sh [OUT] [KITTI] [SYNTH]
#   # default runs/mix-root, $RAMVO_KITTI, runs/synth-gt (scripts/synth_gt_poses.sh makes it)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/mix-root}
KITTI=${2:-${RAMVO_KITTI:?give the KITTI root as the second argument or in RAMVO_KITTI}}
SYNTH=${3:-runs/synth-gt}
[ -d "$SYNTH/sequences/04/image_0" ] || { echo "mix_root.sh: $SYNTH has no sequence 04; run scripts/synth_gt_poses.sh $SYNTH first" >&2; exit 2; }
mkdir -p "$OUT/sequences" "$OUT/poses"
for seq in "$KITTI"/sequences/*/; do
    name=$(basename "$seq")
    ln -sfn "$(realpath "$seq")" "$OUT/sequences/$name"
    [ -f "$KITTI/poses/$name.txt" ] && ln -sf "$(realpath "$KITTI/poses/$name.txt")" "$OUT/poses/$name.txt"
done
ln -sfn "$(realpath "$SYNTH/sequences/04")" "$OUT/sequences/s04"
ln -sf "$(realpath "$SYNTH/poses/04.txt")" "$OUT/poses/s04.txt"
echo "$OUT: $(ls "$OUT/sequences" | tr '\n' ' ')"

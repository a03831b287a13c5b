#!/usr/bin/env bash
# The experiment tables of the README: table3, baselines, table2, uncertainty and
# reinforce-vs-ppo on the shared real KITTI subset (train 00, 02, 05 / test 07)
# and on a synthetic dataset (train 00, 01 / test 02, 300 frames each), 3 seeds, on the CPU.
#
#   bash scripts/run_experiments.sh [KITTI_EPOCHS] [SYNTH_EPOCHS] [OUT]
#   DATASETS=synthetic bash scripts/run_experiments.sh ...   # one dataset only
#
# Resumable: rerun the same command after an interruption and finished runs
# are reused, the interrupted one resumes. The budget, the same for every
# config of a dataset: KITTI_EPOCHS (default 5) and SYNTH_EPOCHS (default 4)
# epochs at batch 16, Adam 3e-4 (policy 1e-5), horizontal flips, bfloat16
# autocast; table2 at H=256 instead of the paper's 1024 to fit the machine.
# Results: OUT/{kitti-subset,synthetic}/<preset>/results.{md,csv,json}
set -euo pipefail
cd "$(dirname "$0")/.."
KITTI_EPOCHS=${1:-5}
SYNTH_EPOCHS=${2:-4}
OUT=${3:-runs/experiments}
KITTI=${RAMVO_KITTI:-../shared/data/kitti}
SYNTH=$OUT/synthetic-data
RAMVO=.venv/bin/ramvo
COMMON=(--seeds 3 --no-progress
        --set batch_size=16 --set lr=3e-4 --set rl_lr=1e-5 --set flip_augment=true
        --set precision=bf16 --set num_workers=0 --set val_every=100)

if [ ! -f "$SYNTH/poses/02.txt" ]; then  # the generator is deterministic: made once
    $RAMVO synth --out "$SYNTH" --sequences 00 01 02 --frames 300 --seed 0 --no-progress
fi

for data in ${DATASETS:-kitti-subset synthetic}; do
    root=$KITTI; epochs=$KITTI_EPOCHS
    [ "$data" = synthetic ] && root=$SYNTH && epochs=$SYNTH_EPOCHS
    for preset in table3 baselines table2 uncertainty reinforce-vs-ppo; do
        extra=(); [ "$preset" = table2 ] && extra=(--set hidden=256)
        dir=$OUT/$data/$preset
        if [ "$preset" != table3 ] && [ "$preset" != table2 ] && [ ! -e "$dir/runs" ]; then
            # the runs of table3 (folders named by config hash): PPO 256, PPO 1024 and
            # DeepVO-small are trained once for table3, the baselines, uncertainty and
            # reinforce-vs-ppo
            mkdir -p "$dir" && ln -s ../table3/runs "$dir/runs"
        fi
        echo "== $data $preset -> $dir ($(date -u +%H:%M:%S))"
        /usr/bin/time -f "   $data $preset: %e s wall" \
            $RAMVO experiment --preset "$preset" --data "$root" --out "$dir" --epochs "$epochs" \
            "${COMMON[@]}" "${extra[@]}"
    done
done

#!/usr/bin/env bash
# Leave-one-out recipe comparison on the shared real KITTI subset: each recipe is trained
# four times, on three of 00, 02, 05, 07, and tested on the fourth (splits loo-00 ... loo-07),
# every run with the same training CPU time, 1 thread a process. A fold's figure is the
# mean of its last three validated epochs (no epoch chosen by the held-out drive), a
# recipe's the mean over its four folds.
#
#   bash scripts/run_loo.sh [CPU_SECONDS] [OUT] [RECIPE ...]
#   # default 1200 s, runs/loo, recipes "anchored" and "anchored-step1"
#
# A recipe is a name from the table below; each runs in a process of its own, its folds
# one after the other (FOLDS="00 02" runs only those, e.g. to share one recipe's folds
# between two calls; each call logs to OUT/RECIPE/train-00-02.log). SEED=S trains with seed S
# (default: the config's, 0) into OUT/RECIPE-seedS. Resumable: rerun the same command after an interruption. The
# table: .venv/bin/python scripts/loo_table.py OUT --data $RAMVO_KITTI
set -euo pipefail
cd "$(dirname "$0")/.."
BUDGET=${1:-1200}
OUT=${2:-runs/loo}
shift 2 2>/dev/null || shift $#
RECIPES=("$@")
[ ${#RECIPES[@]} -gt 0 ] || RECIPES=(anchored anchored-step1)
KITTI=${RAMVO_KITTI:-../shared/data/kitti}
SUFFIX=${SEED:+-seed$SEED}  # a recipe's folder: OUT/RECIPE$SUFFIX

# the fine-tuning recipes start from the synthetic pretraining (scripts/pretrain_synth.sh);
# PRETRAIN names its checkpoint
INIT="--init-from ${PRETRAIN:-runs/pretrain-synth/checkpoints/last.pt}"

recipe_args() {  # the config and overrides of a recipe
    case "$1" in
        anchored)       echo "--config anchored-256" ;;
        anchored-step1) echo "--config anchored-256 --set step_loss=1" ;;
        # measured at 2098d15, when skipped targets were z-scored by the one-frame statistics;
        # since then both names run the same code (targets z-scored by the mixture's statistics)
        anchored-step1-skip|anchored-step1-skipmix)
                        echo "--config anchored-256 --set step_loss=1 --set skip_augment=0.3" ;;
        anchored-step1-reverse) echo "--config anchored-256 --set step_loss=1 --set reverse_augment=true" ;;
        anchored-step1-static) echo "--config anchored-256 --set step_loss=1 --set static_augment=0.2" ;;
        # -pretrain14: the same recipe, named after a longer pretraining (PRETRAIN=its checkpoint, 14 epochs)
        anchored-step1-pretrain|anchored-step1-pretrain14) echo "--config anchored-256 --set step_loss=1 $INIT" ;;
        # the fine-tuning with 3 pairs in 10 spanning two frames (up to 2.2 m a frame: 02's 1.2 inside)
        anchored-step1-pretrain-skip) echo "--config anchored-256 --set step_loss=1 --set skip_augment=0.3 $INIT" ;;
        anchored-step1-pretrain-lr1e-4) echo "--config anchored-256 --set step_loss=1 --set lr=1e-4 $INIT" ;;
        anchored-step1-pretrain-static|anchored-step1-pretrain14-static)
                        echo "--config anchored-256 --set step_loss=1 --set static_augment=0.2 $INIT" ;;
        # the fine-tuning also trains on the synthetic street along 04 (270 pairs at 1.46 m a
        # frame, where the real training excerpts go 0.57-1.19): scripts/mix_root.sh
        anchored-step1-pretrain-mix04) echo "--config anchored-256 --set step_loss=1 $INIT" ;;
        # the baseline in the same harness: DeepVO-small from scratch with the budget table's settings
        deepvo-small)   echo "--config deepvo-small --set hidden=256 --set batch_size=16 --set lr=3e-4" \
                             "--set flip_augment=true --set photometric_augment=0.1 --set num_workers=0 --set val_every=1" ;;
        *) echo "unknown recipe $1 (anchored, anchored-step1, anchored-step1-skip, anchored-step1-skipmix," \
                "anchored-step1-reverse, anchored-step1-static, anchored-step1-pretrain, anchored-step1-pretrain14, anchored-step1-pretrain14-static, anchored-step1-pretrain-skip," \
                "anchored-step1-pretrain-lr1e-4, anchored-step1-pretrain-static," \
                "anchored-step1-pretrain-mix04, deepvo-small)" >&2; exit 2 ;;
    esac
}

recipe_data() {  # "ROOT SPLIT" of a recipe's fold $2
    case "$1" in
        *-mix04) echo "runs/mix-root train=$(echo 00 02 05 07 | tr ' ' '\n' | grep -v "^$2\$" | paste -sd,),s04:val=$2" ;;
        *) echo "$KITTI loo-$2" ;;
    esac
}

run_recipe() {
    local recipe=$1 args
    args=$(recipe_args "$recipe")
    for fold in ${FOLDS:-00 02 05 07}; do
        local dir="$OUT/$recipe$SUFFIX/loo-$fold" resume=""
        [ -f "$dir/checkpoints/last.pt" ] && resume=--resume
        local init=$args
        [ -n "$resume" ] && init=${args%"$INIT"}  # a resumed fold keeps its own weights
        [ -f "$dir/done" ] && continue
        local data split
        read -r data split <<< "$(recipe_data "$recipe" "$fold")"
        # shellcheck disable=SC2086
        env OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 .venv/bin/ramvo train $init --data "$data" \
            --split "$split" --out "$dir" --epochs 1000 --set budget_cpu_s="$BUDGET" \
            --no-progress ${SEED:+--set seed=$SEED} $resume
        touch "$dir/done"
    done
}

mkdir -p "$OUT"
case " ${RECIPES[*]} " in *-mix04\ *) bash scripts/mix_root.sh runs/mix-root "$KITTI" runs/synth-gt ;; esac
pids=()
for recipe in "${RECIPES[@]}"; do
    recipe_args "$recipe" > /dev/null
    mkdir -p "$OUT/$recipe$SUFFIX"
    folds=${FOLDS:-00 02 05 07}
    run_recipe "$recipe" > "$OUT/$recipe$SUFFIX/train-${folds// /-}.log" 2>&1 &
    pids+=($!)
done
for pid in "${pids[@]}"; do wait "$pid"; done
.venv/bin/python scripts/loo_table.py "$OUT" --data "$KITTI"

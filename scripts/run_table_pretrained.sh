#!/usr/bin/env bash
# The paper's Table II (the number of observations) or Table III (PPO and the core's size) at
# the recipe of the bundled weights, on the shared real KITTI subset (train 00, 02, 05 /
# validation = test 07), 3 seeds. Every row is pretrained with its own glimpse policy on the
# synthetic streets along the real drives 04, 06, 09 (scripts/pretrain_synth.sh, 8 epochs), then
# fine-tuned FINETUNE training CPU-seconds on the real pairs; the last checkpoint is evaluated.
# The learned rows (glimpses-N, ppo-H) take the anchored PPO policy of `anchored-256` (2 rollouts
# a pair, leave-one-out advantage) instead of the paper's REINFORCE or plain PPO. Table II's rows
# have 256 hidden units; Table III's their own 256, 512 and 1024.
#
#   POSES=DIR bash scripts/run_table_pretrained.sh table2|table3 [FINETUNE] [OUT] [CONFIG ...]
#   # default 360 s, runs/experiments/PRESET-pretrained and all the preset's rows; POSES as for
#   # pretrain_synth.sh. PRETRAIN_8=CKPT: the pretraining of the 8 learned glimpses with 256
#   # hidden units (glimpses-8, ppo-256; default runs/pretrain-synth's last, that of the bundled
#   # weights)
#
# Table II's 1 centred and 8 random rows have the same configs as those of
# scripts/run_budget_pretrained.sh: with that table's runs in place, copy their folders into
# OUT/runs and they are not trained again. One process; resumable: rerun the same command.
set -euo pipefail
cd "$(dirname "$0")/.."
PRESET=${1:?give the table: table2 or table3}
FINETUNE=${2:-360}
OUT=${3:-runs/experiments/$PRESET-pretrained}
shift 3 2>/dev/null || shift $#
ROWS=("$@")
KITTI=${RAMVO_KITTI:-../shared/data/kitti}
COMMON=(--set batch_size=16 --set lr=3e-4 --set flip_augment=true --set photometric_augment=0.1
        --set num_workers=0)
case "$PRESET" in
    table2) ALL=(center-1 random-1 glimpses-4 glimpses-8 random-8 glimpses-12); COMMON=(--set hidden=256 "${COMMON[@]}") ;;
    table3) ALL=(ppo-256 ppo-512 ppo-1024) ;;
    *) echo "run_table_pretrained.sh: unknown table $PRESET (table2 or table3)" >&2; exit 2 ;;
esac
[ ${#ROWS[@]} -gt 0 ] || ROWS=("${ALL[@]}")
# anchored-256's policy and RL settings (ramvo/configs.py), for the learned rows
ANCHORED=(rl=ppo first_location=policy anchored=true std_init=0.03 std_min=0.01 std_max=0.1
          rollouts=2 rl_lr=3e-5 rl_start_epoch=4 step_loss=1)
learned() { case "$1" in glimpses-*|ppo-*) return 0 ;; *) return 1 ;; esac; }
bundled() { case "$1" in glimpses-8|ppo-256) return 0 ;; *) return 1 ;; esac; }  # = anchored-256

ckpt_of() {  # a row's pretraining checkpoint (once it is trained)
    if bundled "$1"; then echo "${PRETRAIN_8:-runs/pretrain-synth/checkpoints/last.pt}"
    else echo "runs/pretrain-synth-$1/checkpoints/last.pt"; fi
}

pretrain() {  # train a row's pretraining (resumable: nothing once it is done)
    local row=$1 args=()
    if bundled "$row"; then
        [ -n "${PRETRAIN_8:-}" ] || bash scripts/pretrain_synth.sh 8 runs/pretrain-synth
    else
        if learned "$row"; then for kv in "${ANCHORED[@]}"; do args+=(--set "$kv"); done; fi
        CONFIG=$row bash scripts/pretrain_synth.sh 8 "runs/pretrain-synth-$row" "${COMMON[@]}" \
            --set val_every=1 "${args[@]}"
    fi
}

experiment() {
    local sets=() inits=()
    for row in "${ALL[@]}"; do
        if learned "$row"; then for kv in "${ANCHORED[@]}"; do sets+=(--set "$row:$kv"); done; fi
        [ "$row" = random-8 ] && sets+=(--set "random-8:step_loss=1")
    done
    for row in "${!INIT[@]}"; do inits+=(--init-from "$row=${INIT[$row]}"); done
    env OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 .venv/bin/ramvo experiment --preset "$PRESET" --data "$KITTI" \
        --seeds 3 --out "$OUT" --no-progress --set budget_cpu_s="$FINETUNE" --epochs 10000 \
        --set val_every=1 "${COMMON[@]}" "${sets[@]}" "${inits[@]}" "$@"
}

declare -A INIT  # the pretraining of each row, once it is done
for row in "${ALL[@]}"; do
    ckpt=$(ckpt_of "$row")
    [ -f "$ckpt" ] && INIT[$row]=$ckpt
done
mkdir -p "$OUT"
for row in "${ROWS[@]}"; do
    pretrain "$row"
    INIT[$row]=$(ckpt_of "$row")
    experiment --configs "$row" >> "$OUT/$row.log" 2>&1
done
# the table: every row must be trained (all of the preset's rows, once each is done)
if [ ${#ROWS[@]} -eq ${#ALL[@]} ]; then experiment; fi

#!/usr/bin/env bash
# docs/experiment_07.png: KITTI 07 (frames 0-159) predicted by seed 0 of each model of the
# `baselines` experiment on the shared subset (run scripts/run_experiments.sh first).
#
#   bash scripts/plot_experiment_07.sh [EXPERIMENT_DIR] [OUT]
set -euo pipefail
cd "$(dirname "$0")/.."
DIR=${1:-runs/experiments/kitti-subset/baselines}
OUT=${2:-docs/experiment_07.png}
KITTI=${RAMVO_KITTI:-../shared/data/kitti}
if [ ! -f "$DIR/results.json" ]; then
    echo "error: no $DIR/results.json; run scripts/run_experiments.sh first" >&2
    exit 1
fi
run() {  # the run folder of seed 0 of a config, from the experiment's results.json
    .venv/bin/python -c 'import json, sys
runs = json.load(open(sys.argv[1]))["runs"]
print(next(r["run"] for r in runs if r["config"] == sys.argv[2] and r["seed"] == 0))' "$DIR/results.json" "$1"
}
.venv/bin/ramvo plot trajectories --gt "$KITTI/poses/07.txt" \
    --pred "RAM-VO PPO 256 (seed 0)=$(run ppo-256)/pred/07.txt" \
    --pred "DeepVO-small (seed 0)=$(run deepvo-small)/pred/07.txt" \
    --pred "classical VO (GT scale)=$DIR/baselines/classical/pred/07.txt" \
    --pred "constant motion=$DIR/baselines/constant/pred/07.txt" \
    --title "KITTI 07, frames 0-159 (test): 5 epochs on 00, 02, 05 (frames 0-299)" --out "$OUT"

"""How a checkpoint predicts a sequence with K sampled rollouts against its deterministic policy.

    python scripts/compare_rollouts.py --checkpoint kitti-subset --data $RAMVO_KITTI --seq 07 \
        --rollouts 0 1 2 4 8 --seeds 0 1 [--json OUT.json]

K = 0 is the policy's means (the first glimpse at the centre where it is random); K >= 1
averages the poses of K rollouts whose draws are fixed by the seed (what ``ramvo predict
--rollouts K --seed S`` runs). Prints one Markdown row per (K, seed): the normalised pose
loss, ATE (SE(3)-aligned) and RPE, and t_rel / r_rel where the sequence is long enough;
``--json`` also writes the rows, with the command and the CPU, to a file.
Judge on a sequence the checkpoint was not trained on.
"""

from __future__ import annotations

import argparse
import sys
import time


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--data", required=True, help="KITTI odometry root (sequences/XX/image_0, poses/XX.txt)")
    p.add_argument("--seq", default="07")
    p.add_argument("--rollouts", type=int, nargs="+", default=[0, 1, 2, 4])
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--batch-size", type=int, default=16)
    p.add_argument("--json", default=None, metavar="OUT", help="also write the rows to this JSON file")
    args = p.parse_args()

    import numpy as np
    import torch

    from ramvo.data.cache import build_cache
    from ramvo.data.dataset import PairDataset
    from ramvo.data.targets import integrate_targets
    from ramvo.device import cpu_info
    from ramvo.fileio import write_json
    from ramvo.geometry import rebase
    from ramvo.metrics import evaluate
    from ramvo.predict import Odometry
    from ramvo.train.validate import predict_dataset

    base = Odometry.from_checkpoint(args.checkpoint)
    seq = build_cache(args.data, args.seq, settings=base.settings, progress=False)
    if seq.poses is None:
        raise SystemExit(f"sequence {args.seq} has no poses/{args.seq}.txt to compare with")
    gt = rebase(seq.poses)
    ds = PairDataset([seq], base.image_stats, base.target_stats)
    print(f"{args.checkpoint} on {args.seq} ({len(ds)} pairs), {torch.get_num_threads()} thread(s)\n")
    print("| rollouts K | seed | loss | ATE m | RPE trans m | RPE rot deg | t_rel % | r_rel deg/100m | s |")
    print("|---|---|---|---|---|---|---|---|---|")
    rows = []
    for k in args.rollouts:
        for seed in (args.seeds if k > 0 else [0]):
            vo = Odometry.from_checkpoint(args.checkpoint, rollouts=k, seed=seed)
            t0 = time.monotonic()
            vectors, loss = predict_dataset(vo.model, ds, vo.target_stats, batch_size=args.batch_size)
            seconds = time.monotonic() - t0
            r = evaluate(gt, integrate_targets(vectors), align="se3").to_dict()

            def f(key: str, digits: int) -> str:
                v = r.get(key)
                return "n/a" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"

            label = "0 (means)" if k == 0 else str(k)
            print(f"| {label} | {seed if k else '-'} | {loss:.3f} | {f('ate', 3)} | {f('rpe_trans', 4)} | "
                  f"{f('rpe_rot', 4)} | {f('t_rel', 2)} | {f('r_rel', 2)} | {seconds:.0f} |", flush=True)
            rows.append({"rollouts": k, "seed": seed if k else None, "loss": loss, "seconds": seconds,
                         **{key: r.get(key) for key in ("ate", "rpe_trans", "rpe_rot", "t_rel", "r_rel")}})
    if args.json:
        write_json(args.json, {"command": "python scripts/compare_rollouts.py " + " ".join(sys.argv[1:]),
                               "checkpoint": args.checkpoint, "sequence": args.seq, "pairs": len(ds),
                               "threads": torch.get_num_threads(), "cpu": cpu_info().describe(), "rows": rows})


if __name__ == "__main__":
    main()

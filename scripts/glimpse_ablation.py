"""Which glimpse reads a drive's speed? Each glimpse's motion taken away in turn, then given back alone.

    python scripts/glimpse_ablation.py --data $RAMVO_KITTI --out DIR --drive 02=CKPT --drive 00=CKPT ...

Each drive XX is predicted by its checkpoint as `ramvo predict` does (its own camera), once as it
is and then with the glimpse sensor told, glimpse by glimpse, to cut both patches of a pair from
frame t (the glimpse sees no motion): "frozen k" freezes glimpse k alone, "only k" freezes every
glimpse but k, "all frozen" every glimpse (what the model says of a car standing still). For each
the mean read step length and its correlation with the true one, pair by pair. A glimpse whose
freezing drops the correlation is where the speed is read; the pixel (col, row at the model's
size) is the mean centre that glimpse looked at. Writes DIR/results.json and DIR/ablation.md.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch

from ramvo.baselines.classical import gt_step_lengths as step_lengths
from ramvo.data.kitti import read_sequence
from ramvo.fileio import write_json
from ramvo.model.glimpse import location_to_pixels
from ramvo.predict import Odometry
from ramvo.sources import sequence_camera


@contextmanager
def motion_seen_by(model: torch.nn.Module, moving: Callable[[int], bool],
                   seen: list[list[torch.Tensor]] | None = None) -> Iterator[None]:
    """Within the block, glimpse ``t`` of every forward pass of ``model`` (a RamVO) sees the motion
    of its pair only where ``moving(t)``; elsewhere both of its patches come from frame t.
    ``seen``, if given (one list per glimpse), collects each glimpse's locations ``[N, 2]``."""
    glimpse, T = model.glimpse, model.cfg.glimpses
    look = glimpse.look
    calls = [0]

    def patched(pair: torch.Tensor, l: torch.Tensor) -> torch.Tensor:
        t = calls[0] % T
        calls[0] += 1
        if seen is not None:
            seen[t].append(l.detach().cpu())
        if not moving(t):
            pair = pair[:, :1].expand(-1, 2, -1, -1)
        return look(pair, l)

    glimpse.look = patched
    try:
        yield
    finally:
        del glimpse.look


def ablate(vo: Odometry, frames: list, gt: np.ndarray) -> list[dict]:
    """The rows of one drive: as it is, each glimpse frozen, each glimpse alone, all frozen."""
    true = step_lengths(gt)
    T = vo.model.cfg.glimpses
    seen: list[list[torch.Tensor]] = [[] for _ in range(T)]
    cases: list[tuple[str, int | None, Callable[[int], bool]]] = [("as it is", None, lambda t: True)]
    cases += [(f"frozen {k}", k, lambda t, k=k: t != k) for k in range(T)]
    cases += [(f"only {k}", k, lambda t, k=k: t == k) for k in range(T)]
    cases += [("all frozen", None, lambda t: False)]
    rows = []
    for i, (case, k, moving) in enumerate(cases):
        with motion_seen_by(vo.model, moving, seen if i == 0 else None):
            read = step_lengths(vo.predict(frames).poses)
        corr = float(np.corrcoef(true, read)[0, 1]) if read.std() > 0 else float("nan")
        rows.append({"case": case, "glimpse": k, "read_step": float(read.mean()), "corr": corr})
    H, W = vo.config.height, vo.config.width
    centres = [location_to_pixels(torch.cat(s).mean(0), H, W).tolist() for s in seen]
    for r in rows:
        r["pixel"] = centres[r["glimpse"]] if r["glimpse"] is not None else None
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="KITTI-layout root")
    ap.add_argument("--out", type=Path, required=True, help="folder for results.json and ablation.md")
    ap.add_argument("--drive", action="append", required=True, metavar="XX=CKPT",
                    help="a drive and the checkpoint that reads it (repeatable)")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    drives = []
    lines = []
    for item in args.drive:
        name, ckpt = item.split("=", 1)
        seq = read_sequence(args.data, name)
        if seq.poses is None:
            raise SystemExit(f"glimpse_ablation: drive {name} has no ground truth (poses/{name}.txt in {args.data})")
        vo = Odometry.from_checkpoint(ckpt, camera=sequence_camera(seq))
        if not hasattr(vo.model, "glimpse") or not hasattr(vo.model.cfg, "glimpses"):
            raise SystemExit(f"glimpse_ablation: {ckpt} is not a RAM-VO checkpoint (no glimpses to freeze)")
        gt = seq.poses[: len(seq.frames)]
        rows = ablate(vo, seq.frames, gt)
        drives.append({"drive": name, "checkpoint": ckpt, "true_step": float(step_lengths(gt).mean()), "rows": rows})
        lines += [f"## {name} (true step {drives[-1]['true_step']:.3f} m; {ckpt})", "",
                  "| case | glimpse at (col, row) | read step m | corr |", "|---|---|---:|---:|"]
        for r in rows:
            px = "" if r["pixel"] is None else f"({r['pixel'][0]:.0f}, {r['pixel'][1]:.0f})"
            lines.append(f"| {r['case']} | {px} | {r['read_step']:.3f} | {r['corr']:.2f} |")
        lines.append("")
    (args.out / "ablation.md").write_text("\n".join(lines))
    write_json(args.out / "results.json", {"drives": drives})
    print("\n".join(lines))


if __name__ == "__main__":
    main()

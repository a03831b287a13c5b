"""``ramvo plot``: every figure from a 1-epoch tiny training, and one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import refused, run_main, tiny_overrides
from PIL import Image

from ramvo.configs import get_config
from ramvo.errors import PlotError
from ramvo.plots.training import plot_training, read_history


def _train(name: str, data: Path, cache: Path, out: Path, **extra: object) -> Path:
    from ramvo.train.trainer import TrainOptions, train

    cfg = get_config(name, tiny_overrides(**extra))
    train(cfg, TrainOptions(data=data, split="synthetic", out=out, epochs=1, cache_dir=cache, progress=False,
                            device="cpu", max_batches_per_epoch=1))
    return out


def _png(path: Path) -> tuple[int, int]:
    with Image.open(path) as im:
        assert im.format == "PNG"
        return im.size


def _ok(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    proc = run_main(capsys, "plot", *argv)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def _error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    return refused(run_main(capsys, "plot", *argv), "plot")


def test_glimpses_png_and_gif(tiny_run, tiny_data, tmp_path, capsys):
    ckpt = tiny_run / "checkpoints" / "best.pt"
    images = tiny_data / "sequences" / "02"  # a KITTI sequence folder: its image_0 is used
    out = _ok(["glimpses", "--checkpoint", str(ckpt), "--images", str(images), "--frame", "3",
               "--out", str(tmp_path / "g.png"), "--gif", str(tmp_path / "g.gif"), "--frames", "4"], capsys)
    assert "g.png" in out and "g.gif" in out
    w, h = _png(tmp_path / "g.png")
    assert w >= 900 and h > 200  # the 320x96 model input is drawn enlarged
    with Image.open(tmp_path / "g.gif") as gif:
        assert gif.format == "GIF" and gif.n_frames == 4 and gif.size == (w, h)
    # the GIF stops at the last pair of the sequence (12 frames: pairs 0..10)
    _ok(["glimpses", "--checkpoint", str(ckpt), "--images", str(images / "image_0"), "--frame", "9",
         "--out", str(tmp_path / "g2.png"), "--gif", str(tmp_path / "g2.gif"), "--frames", "50"], capsys)
    with Image.open(tmp_path / "g2.gif") as gif:
        assert gif.n_frames == 2


def test_heatmap(tiny_run, tiny_data, tmp_path, capsys):
    _ok(["heatmap", "--checkpoint", str(tiny_run / "checkpoints" / "best.pt"),
         "--images", str(tiny_data / "sequences" / "02"), "--out", str(tmp_path / "h.png")], capsys)
    w, h = _png(tmp_path / "h.png")
    assert w > h > 100


def test_trajectories(tiny_data, tmp_path, capsys):
    from ramvo.baselines.constant import constant_motion
    from ramvo.trajectory import read_kitti, write_kitti

    gt = tiny_data / "poses" / "02.txt"
    n = len(read_kitti(gt))
    write_kitti(tmp_path / "const.txt", constant_motion(n, 1.0))
    write_kitti(tmp_path / "zero.txt", np.tile(np.eye(4), (n, 1, 1)))
    _ok(["trajectories", "--gt", str(gt), "--pred", f"constant motion={tmp_path / 'const.txt'}",
         "--pred", str(tmp_path / "zero.txt"), "--out", str(tmp_path / "t.png"), "--title", "seq 02"], capsys)
    _png(tmp_path / "t.png")


def test_training_curves(tiny_run, tmp_path, capsys):
    _ok(["training", "--run", str(tiny_run), "--out", str(tmp_path / "c.png")], capsys)
    w, h = _png(tmp_path / "c.png")
    assert w > h > 300


def test_history_is_deduplicated_and_forgiving(tmp_path, caplog):
    lines = [{"epoch": 1, "loss": 3.0}, {"epoch": 2, "loss": 2.0}, {"epoch": 2, "loss": 1.5}]
    text = "\n".join(json.dumps(r) for r in lines) + '\n{"epoch": 3, "lo'  # a write cut short
    (tmp_path / "history.jsonl").write_text(text, encoding="utf-8")
    history = read_history(tmp_path)
    assert [(r["epoch"], r["loss"]) for r in history] == [(1, 3.0), (2, 1.5)]
    assert "skipped" in caplog.text
    assert read_history(tmp_path / "history.jsonl") == history


def test_plot_training_with_curriculum_and_long_sequences(tmp_path):
    history = []
    for e in range(1, 13):
        record = {"epoch": e, "loss": 2.0 / e, "loss_trans": 1.2 / e, "loss_rot": 0.8 / e,
                  "reward": 1 / (1 + 2.0 / e), "policy_std": 0.17 - 0.005 * max(0, e - 4), "rl": e > 4}
        if e % 2 == 0:
            record.update(val_t_rel=20.0 - e, val_r_rel=8.0 - e / 2, val_ate=30.0 - e, val_loss=1.0 / e,
                          val_rpe_trans=0.1, val_rpe_rot=0.05, select_metric="val_t_rel")
        history.append(record)
    plot_training(history, tmp_path / "c.png", title="synthetic history")
    _png(tmp_path / "c.png")
    for e, record in enumerate(history, 1):  # the policy diagnostics add a third row of panels
        record.update(reward_std_between=0.2, reward_std_within=0.01 * e, policy_mean_spread=0.001 * e,
                      advantage_std=0.02, critic_corr=0.1, ppo_clip_fraction=0.05 if e > 4 else None)
    plot_training(history, tmp_path / "d.png")
    from PIL import Image

    with Image.open(tmp_path / "c.png") as two_rows, Image.open(tmp_path / "d.png") as three_rows:
        assert three_rows.size[1] > 1.4 * two_rows.size[1]
    with pytest.raises(PlotError, match="empty"):
        plot_training([], tmp_path / "x.png")


def test_errors_are_one_line(tiny_run, tiny_data, tmp_path, capsys):
    ckpt = str(tiny_run / "checkpoints" / "best.pt")
    images = str(tiny_data / "sequences" / "02")
    png = str(tmp_path / "x.png")
    assert "does not exist" in _error(["glimpses", "--checkpoint", str(tmp_path / "no.pt"), "--images", images,
                                       "--out", png], capsys)
    assert "does not exist" in _error(["heatmap", "--checkpoint", ckpt, "--images", str(tmp_path / "none"),
                                       "--out", png], capsys)
    assert "--frame 11 is out of range" in _error(["glimpses", "--checkpoint", ckpt, "--images", images,
                                                   "--frame", "11", "--out", png], capsys)
    assert "folder" in _error(["glimpses", "--checkpoint", ckpt, "--images", images,
                               "--out", str(tmp_path / "no" / "x.png")], capsys)
    assert "does not exist" in _error(["training", "--run", str(tmp_path / "no-run"), "--out", png], capsys)
    empty = tmp_path / "empty-run"
    empty.mkdir()
    assert "no history.jsonl" in _error(["training", "--run", str(empty), "--out", png], capsys)
    (empty / "history.jsonl").write_text("", encoding="utf-8")
    assert "holds no epoch" in _error(["training", "--run", str(empty), "--out", png], capsys)
    gt = str(tiny_data / "poses" / "02.txt")
    assert "does not exist" in _error(["trajectories", "--gt", gt, "--pred", f"a={tmp_path / 'no.txt'}",
                                       "--out", png], capsys)
    assert "NAME=FILE" in _error(["trajectories", "--gt", gt, "--pred", f"={gt}", "--out", png], capsys)
    assert "twice" in _error(["trajectories", "--gt", gt, "--pred", f"a={gt}", "--pred", f"a={gt}",
                              "--out", png], capsys)
    assert not Path(png).exists()


def test_deepvo_checkpoint_has_no_glimpses(tiny_data, cache_dir, tmp_path, capsys):
    run = _train("deepvo-small", tiny_data, cache_dir, tmp_path / "deepvo", height=64, width=192)
    err = _error(["heatmap", "--checkpoint", str(run / "checkpoints" / "best.pt"),
                  "--images", str(tiny_data / "sequences" / "02"), "--out", str(tmp_path / "h.png")], capsys)
    assert "no glimpses" in err


def test_figures_take_the_format_of_their_suffix(tmp_path):
    """.pdf, .svg and .jpg names get those formats; any other name gets PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ramvo.plots import save_png
    from ramvo.plots.evaluation import save_figure

    magic = {"f.pdf": b"%PDF", "f.svg": b"<?xml", "f.jpg": b"\xff\xd8", "f.png": b"\x89PNG", "f.out": b"\x89PNG"}
    for name, head in magic.items():
        fig, ax = plt.subplots()
        ax.plot([0, 1], [0, 1])
        assert save_png(fig, tmp_path / name).read_bytes().startswith(head), name
    fig, ax = plt.subplots()
    assert save_figure(fig, tmp_path / "e.pdf").read_bytes().startswith(b"%PDF")
    plt.close("all")

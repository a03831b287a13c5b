"""Bad input never crashes or writes anything: every command, through the CLI.

The commands that import torch run in this process (:func:`conftest.run_here`: the same exit
status and stderr, seconds faster); one case of each of them, and every case of the commands
that do not import torch, runs in a subprocess, where only a real process shows what C
libraries print and the interpreter's own traceback. Each case checks that ``ramvo CMD`` exits with status 1, that stderr is one
``ramvo CMD: error: ...`` line (after OpenCV's own complaint, where it has one)
with no traceback that names the offending file, key or value, and that no
output was created. Cases about the output path also check that the command
failed before any work (no cache built, no checkpoint loaded, no progress bar).

Unreadable paths are paths *inside a regular file*: chmod 000 does not stop
root. Checkpoints that must never be loaded are made of a pickled object whose
``__reduce__`` creates a marker file: the marker must never appear.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import pytest
from conftest import code_checkpoint, refused, run_cli, run_here, tiny_overrides

TINY = [a for o in tiny_overrides() for a in ("--set", o)]
#: a command that fails before any work must not take longer than this (a loaded machine
#: needs a few seconds just to import torch)
FAST_S = 30.0


def nothing_under(folder: Path) -> None:
    assert not folder.exists() or not [p for p in folder.rglob("*") if p.is_file()], sorted(folder.rglob("*"))


# ---------------------------------------------------------------- fixtures


def _link_copy(src: Path, dst: Path) -> Path:
    """A copy of a dataset made of hard links (instant); replace files, never edit them."""
    shutil.copytree(src, dst, copy_function=os.link)
    return dst


def _replace(path: Path, data: bytes) -> None:
    path.unlink()
    path.write_bytes(data)


@pytest.fixture(scope="module")
def bad(tiny_data: Path, cache_dir: Path, tiny_run: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Bad datasets, image folders, checkpoints and files, made once for the module."""
    import cv2
    import numpy as np
    import torch

    from ramvo.checkpoint import FORMAT_VERSION, load_checkpoint

    root = tmp_path_factory.mktemp("bad-input")
    b: dict[str, Path] = {"root": root, "data": tiny_data, "cache": cache_dir}
    b["file"] = root / "regular-file"
    b["file"].write_text("not a folder\n")
    b["marker"] = root / "pwned"

    b["ckpt"] = tiny_run / "checkpoints" / "last.pt"  # a real checkpoint
    state = load_checkpoint(b["ckpt"])

    b["ckpt_random"] = root / "random.pt"
    b["ckpt_random"].write_bytes(np.random.default_rng(0).bytes(50_000))
    newer = dict(state, format_version=FORMAT_VERSION + 1)
    b["ckpt_newer"] = root / "newer.pt"
    torch.save(newer, b["ckpt_newer"])
    weights = dict(state["model"])
    key = next(k for k, v in weights.items() if v.ndim == 2)
    weights[key] = torch.zeros(weights[key].shape[0] + 1, weights[key].shape[1])  # one row too many
    mismatched = dict(state, model=weights)
    b["ckpt_shapes"] = root / "shapes.pt"
    torch.save(mismatched, b["ckpt_shapes"])
    b["ckpt_code"] = code_checkpoint(root / "code.pt", b["marker"], state)

    frames = sorted((tiny_data / "sequences" / "02" / "image_0").glob("*.png"))
    png = frames[2].read_bytes()

    def folder(name: str, n: int = 4) -> Path:
        d = root / name
        d.mkdir()
        for f in frames[:n]:
            os.link(f, d / f.name)
        return d

    b["imgs_truncated"] = folder("imgs-truncated")
    _replace(b["imgs_truncated"] / frames[2].name, png[: len(png) // 3])
    b["imgs_mixed"] = folder("imgs-mixed")
    small = cv2.resize(cv2.imread(str(frames[2]), cv2.IMREAD_GRAYSCALE), (620, 188))
    _replace(b["imgs_mixed"] / frames[2].name, cv2.imencode(".png", small)[1].tobytes())
    b["imgs_one"] = folder("imgs-one", 1)
    b["imgs_good"] = folder("imgs-good")

    # KITTI-layout datasets: a truncated frame in a training sequence; a 1-frame training sequence
    b["data_truncated"] = _link_copy(tiny_data, root / "data-truncated")
    b["bad_frame"] = b["data_truncated"] / "sequences" / "00" / "image_0" / "000005.png"
    _replace(b["bad_frame"], b["bad_frame"].read_bytes()[:4000])
    one = b["data_one"] = _link_copy(tiny_data, root / "data-one")
    for f in sorted((one / "sequences" / "01" / "image_0").glob("*.png"))[1:]:
        f.unlink()
    for text in (one / "sequences" / "01" / "times.txt", one / "poses" / "01.txt"):
        _replace(text, text.read_bytes().splitlines(keepends=True)[0])

    b["poses_garbage"] = root / "garbage-poses.txt"
    b["poses_garbage"].write_text("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 zero 0 1 0 0 0 0 1 0\n")
    return b


@pytest.fixture(autouse=True)
def _no_code_ran(request: pytest.FixtureRequest):
    yield
    if "bad" in request.fixturenames:
        marker = request.getfixturevalue("bad")["marker"]
        assert not marker.exists(), "a pickled object in a checkpoint was executed"


# ---------------------------------------------------------------- train


def _train(b: dict[str, Path], out: Path, *extra: object, data: Path | None = None, cache: Path | None = None):
    return run_here("train", "--config", "ppo-256", "--data", data or b["data"], "--split", "synthetic",
                   "--out", out, "--cache", cache or b["cache"], "--epochs", "1", "--no-progress", "--device", "cpu",
                   *TINY, *extra)


def test_train_unknown_config_lists_names(bad, tmp_path):
    out = tmp_path / "run"
    last = refused(run_cli("train", "--config", "ppo-257", "--data", bad["data"], "--out", out), "train", "'ppo-257'")
    assert "valid names" in last and "ppo-256" in last and "demo" in last
    assert not out.exists()


def test_train_unknown_override_lists_keys(bad, tmp_path):
    out = tmp_path / "run"
    last = refused(_train(bad, out, "--set", "hiden=64"), "train", "'hiden'")
    assert "valid keys" in last and "hidden" in last and "batch_size" in last
    assert not out.exists()


@pytest.mark.parametrize("where", ["missing", "inside-file"])
def test_train_missing_data(bad, tmp_path, where):
    data = tmp_path / "nope" if where == "missing" else bad["file"] / "data"
    out, cache = tmp_path / "run", tmp_path / "cache"
    refused(_train(bad, out, data=data, cache=cache), "train", str(data))
    assert not out.exists() and not cache.exists()


def test_train_truncated_frame_named(bad, tmp_path):
    out = tmp_path / "run"
    refused(_train(bad, out, data=bad["data_truncated"], cache=tmp_path / "cache"), "train", str(bad["bad_frame"]))
    assert not out.exists()


def test_train_one_frame_sequence(bad, tmp_path):
    out = tmp_path / "run"
    last = refused(_train(bad, out, data=bad["data_one"], cache=tmp_path / "cache"), "train", "sequence 01")
    assert "1 frame" in last
    assert not out.exists()


def test_train_out_under_a_file_fails_before_work(bad, tmp_path):
    out, cache = bad["file"] / "run", tmp_path / "cache"
    t0 = time.monotonic()
    refused(_train(bad, out, cache=cache), "train", str(out))
    assert time.monotonic() - t0 < FAST_S
    assert not cache.exists(), "the cache was built before the output folder was checked"


def test_train_init_from_code_is_refused_before_work(bad, tmp_path):
    out, cache = tmp_path / "run", tmp_path / "cache"
    last = refused(_train(bad, out, "--init-from", bad["ckpt_code"], cache=cache), "train", str(bad["ckpt_code"]))
    assert "could run code" in last
    assert not cache.exists() and not out.exists()


# ---------------------------------------------------------------- predict


def _predict(b: dict[str, Path], out: Path, images: Path, ckpt: Path | None = None, cli=run_here):
    return cli("predict", "--checkpoint", ckpt or b["ckpt"], "--images", images, "--out", out, "--no-progress")


@pytest.mark.parametrize("kind, words", [
    ("ckpt_random", "not a ramvo checkpoint"),
    ("ckpt_newer", "newer than this ramvo"),
    ("ckpt_shapes", "do not match"),
    ("ckpt_code", "could run code"),
    ("inside-file", "does not exist"),
])
def test_predict_bad_checkpoint(bad, tmp_path, kind, words):
    ckpt = bad["file"] / "best.pt" if kind == "inside-file" else bad[kind]
    out = tmp_path / "traj.txt"
    cli = run_cli if kind == "ckpt_code" else run_here  # the unsafe checkpoint in a real process
    last = refused(_predict(bad, out, bad["imgs_good"], ckpt, cli), "predict", str(ckpt))
    assert words in last
    assert not out.exists()


@pytest.mark.parametrize("kind, file, words", [
    ("imgs_truncated", "000002.png", "cannot decode"),
    ("imgs_mixed", "000002.png", "620x188"),
    ("imgs_one", None, "at least 2 are needed"),
    ("missing", None, "does not exist"),
    ("inside-file", None, "does not exist"),
])
def test_predict_bad_images(bad, tmp_path, kind, file, words):
    images = {"missing": tmp_path / "nope", "inside-file": bad["file"] / "frames"}.get(kind) or bad[kind]
    out = tmp_path / "traj.txt"
    last = refused(_predict(bad, out, images), "predict", str(images / file) if file else str(images))
    assert words in last
    assert not out.exists()


def test_predict_mixed_sizes_refused_before_the_checkpoint_is_read(bad, tmp_path):
    """The frame sizes are read from the headers of the whole folder first: a folder of mixed
    sizes is refused with the checkpoint still unread (an unsafe one would be named otherwise)."""
    out = tmp_path / "traj.txt"
    last = refused(_predict(bad, out, bad["imgs_mixed"], bad["ckpt_code"]), "predict", "000002.png")
    assert "620x188" in last and "code.pt" not in last
    assert not out.exists()


def test_predict_missing_video(bad, tmp_path):
    out, video = tmp_path / "traj.txt", tmp_path / "drive.mp4"
    proc = run_here("predict", "--checkpoint", bad["ckpt_code"], "--video", video, "--out", out)
    refused(proc, "predict", str(video))  # checked before the checkpoint is read (the marker tells)
    assert not out.exists()


@pytest.mark.parametrize("where", ["missing-folder", "under-file"])
def test_predict_unwritable_out_fails_before_work(bad, tmp_path, where):
    out = tmp_path / "nodir" / "traj.txt" if where == "missing-folder" else bad["file"] / "traj.txt"
    t0 = time.monotonic()
    # the checkpoint would create the marker if it were read: the output is checked first
    last = refused(_predict(bad, out, bad["imgs_mixed"], bad["ckpt_code"]), "predict", str(out))
    assert time.monotonic() - t0 < FAST_S
    assert ("does not exist" if where == "missing-folder" else "not a folder") in last
    assert not out.exists()


@pytest.mark.parametrize("case", ["out-is-checkpoint", "out-is-frame", "two-outputs-one-file", "proc-folder"])
def test_predict_outputs_that_would_destroy_inputs_or_cannot_be_made(bad, tmp_path, case):
    """An output path naming an input (or another output), or a folder that takes no new
    file, is refused before the model is loaded (the code checkpoint's marker tells)."""
    images = tmp_path / "frames"
    shutil.copytree(bad["imgs_mixed"], images)
    ckpt = tmp_path / "code.pt"
    shutil.copy(bad["ckpt_code"], ckpt)
    before = {p: p.read_bytes() for p in [ckpt, *images.iterdir()]}
    extra: list[object] = []
    if case == "out-is-checkpoint":
        out, name = ckpt, "checkpoint"
    elif case == "out-is-frame":
        out = images / sorted(p.name for p in images.iterdir())[1]
        name = "input frame"
    elif case == "two-outputs-one-file":
        out, name = tmp_path / "traj.txt", "trajectory"
        extra = ["--glimpses-out", out]
    else:
        if not Path("/proc/self").is_dir():
            pytest.skip("needs Linux /proc")
        out, name = Path("/proc/ramvo-traj.txt"), "takes no new file"
    proc = run_here("predict", "--checkpoint", ckpt, "--images", images, "--out", out, "--no-progress", *extra)
    last = refused(proc, "predict", str(out))
    assert name in last
    assert {p: p.read_bytes() for p in before} == before and not (tmp_path / "traj.txt").exists()


@pytest.mark.parametrize("case", ["cuda-without-gpu", "video-is-folder", "video-garbage"])
def test_predict_device_and_video_refused_before_work(bad, tmp_path, case):
    import torch

    out = tmp_path / "traj.txt"
    if case == "cuda-without-gpu":
        if torch.cuda.is_available():
            pytest.skip("this machine has a GPU")
        proc = run_here("predict", "--checkpoint", bad["ckpt_code"], "--images", bad["imgs_mixed"], "--out", out,
                       "--device", "cuda", "--no-progress")
        assert "no CUDA GPU" in refused(proc, "predict")
    elif case == "video-is-folder":
        proc = run_here("predict", "--checkpoint", bad["ckpt"], "--video", bad["imgs_mixed"], "--out", out)
        assert "is a folder" in refused(proc, "predict", str(bad["imgs_mixed"]))
    else:  # FFmpeg's own complaint ("moov atom not found") is not printed before ramvo's line (a real process)
        video = tmp_path / "drive.mp4"
        video.write_bytes(bytes(range(256)) * 20)
        proc = run_cli("predict", "--checkpoint", bad["ckpt"], "--video", video, "--out", out)
        assert "cannot open video" in refused(proc, "predict", str(video))
    assert not out.exists()


def test_train_resume_with_init_from_is_refused(bad, tmp_path):
    last = refused(_train(bad, tmp_path / "run", "--resume", "--init-from", bad["ckpt"]), "train", "--init-from")
    assert "--resume" in last
    nothing_under(tmp_path / "run")


# ---------------------------------------------------------------- synth


@pytest.mark.parametrize("case", ["out-under-file", "one-frame", "poses-missing", "poses-garbage", "bad-name"])
def test_synth_bad_input(bad, tmp_path, case):
    out = tmp_path / "synth"
    args: list[object] = ["--out", out, "--frames", "3", "--workers", "1"]
    if case == "out-under-file":
        out = bad["file"] / "synth"
        args = ["--out", out, "--frames", "3"]
        names = [str(out)]
    elif case == "one-frame":
        args = ["--out", out, "--frames", "1"]
        names = ["frames", "got 1"]
    elif case == "poses-missing":
        args += ["--poses", tmp_path / "poses.txt"]
        names = [str(tmp_path / "poses.txt"), "does not exist"]
    elif case == "poses-garbage":
        args += ["--poses", bad["poses_garbage"]]
        names = [str(bad["poses_garbage"]), "line 2"]
    else:
        args += ["--sequences", "7"]
        names = ["'7'", "two digits"]
    t0 = time.monotonic()
    refused(run_cli("synth", *args), "synth", *names)
    assert time.monotonic() - t0 < FAST_S
    assert not out.exists()


# ---------------------------------------------------------------- prepare


def test_prepare_missing_data(tmp_path):
    cache = tmp_path / "cache"
    refused(run_cli("prepare", "--data", tmp_path / "nope", "--cache", cache), "prepare", str(tmp_path / "nope"))
    assert not cache.exists()


@pytest.mark.parametrize("kind", ["truncated", "not-an-image"])
def test_prepare_bad_frame_named(bad, tmp_path, kind):
    from ramvo.data.cache import dataset_cache_dir

    data, frame = bad["data_truncated"], bad["bad_frame"]
    if kind == "not-an-image":
        data = _link_copy(bad["data"], tmp_path / "data")
        frame = data / "sequences" / "01" / "image_0" / "000007.png"
        _replace(frame, b"GIF89a, or maybe a text file\n")
    cache = tmp_path / "cache"
    proc = run_cli("prepare", "--data", data, "--cache", cache, "--workers", "1", "--no-progress")
    # OpenCV logs its own complaint about a file that starts like a GIF
    refused(proc, "prepare", str(frame), "cannot decode", library_lines=1 if kind == "not-an-image" else 0)
    # a failed build leaves at most its (hidden, resumable) partial folder, never a cache that looks done
    assert not (dataset_cache_dir(data, cache) / frame.parts[-3]).exists()


def test_prepare_unknown_sequence_lists_available(bad, tmp_path):
    last = refused(run_cli("prepare", "--data", bad["data"], "--sequences", "07", "--cache", tmp_path / "c"),
                   "prepare", "07")
    assert "available: 00, 01, 02" in last
    assert not (tmp_path / "c").exists()


def test_prepare_cache_under_a_file(bad):
    cache = bad["file"] / "cache"
    refused(run_cli("prepare", "--data", bad["data"], "--cache", cache, "--no-progress"), "prepare", str(cache))


# ---------------------------------------------------------------- evaluate (light; see test_cli_evaluate.py)


def test_evaluate_missing_gt(bad, tmp_path):
    gt = tmp_path / "gt.txt"
    refused(run_cli("evaluate", "--gt", gt, "--pred", bad["data"] / "poses" / "00.txt"), "evaluate", str(gt))


def test_evaluate_plot_under_a_file(bad):
    poses = bad["data"] / "poses" / "00.txt"
    plots = bad["file"] / "plots"
    refused(run_cli("evaluate", "--gt", poses, "--pred", poses, "--plot", plots), "evaluate", str(plots))


# ---------------------------------------------------------------- experiment, plot, bench, export


@pytest.mark.parametrize("case", ["preset", "key", "out-under-file", "missing-data"])
def test_experiment_bad_input(bad, tmp_path, case):
    out = tmp_path / "exp"
    args: dict[str, object] = {"--preset": "table3", "--data": bad["data"], "--split": "synthetic", "--out": out,
                               "--cache": tmp_path / "cache", "--epochs": "1"}
    extra: list[object] = []
    if case == "preset":
        args["--preset"] = "table9"
        names = ["'table9'", "table2", "table3"]
    elif case == "key":
        extra = ["--set", "hiden=3"]
        names = ["'hiden'", "valid keys"]
    elif case == "out-under-file":
        out = args["--out"] = bad["file"] / "exp"
        names = [str(out)]
    else:
        args["--data"] = tmp_path / "nope"
        names = [str(tmp_path / "nope")]
    t0 = time.monotonic()
    cli = run_cli if case == "preset" else run_here  # one case in a real process
    refused(cli("experiment", *[x for kv in args.items() for x in kv], *extra, "--no-progress"), "experiment", *names)
    assert time.monotonic() - t0 < FAST_S
    assert not out.exists() and not (tmp_path / "cache").exists()


def test_plot_out_checked_before_the_checkpoint(bad, tmp_path):
    out = tmp_path / "nodir" / "glimpses.png"
    refused(run_here("plot", "glimpses", "--checkpoint", bad["ckpt_code"], "--images", bad["imgs_mixed"], "--out", out),
            "plot", str(out))


def test_plot_trajectories_missing_gt(tmp_path):
    gt, out = tmp_path / "gt.txt", tmp_path / "traj.png"
    refused(run_cli("plot", "trajectories", "--gt", gt, "--pred", gt, "--out", out), "plot", str(gt))
    assert not out.exists()


@pytest.mark.parametrize("case", ["config", "key"])
def test_bench_bad_config(case):
    if case == "config":
        last = refused(run_here("bench", "--config", "ppo-2048", "--no-timing"), "bench", "'ppo-2048'")
        assert "ppo-256" in last
    else:
        last = refused(run_here("bench", "--config", "ppo-256", "--set", "glimps=4", "--no-timing"), "bench", "'glimps'")
        assert "glimpses" in last


def test_bench_missing_data_folder():
    proc = run_cli("bench", "--config", "ppo-256", "--no-timing", "--data", "/nonexistent-kitti")
    assert "sequences/00/image_0" in refused(proc, "bench", "/nonexistent-kitti")


def test_export_checkpoint_with_code_refused(bad, tmp_path):
    out = tmp_path / "model.onnx"
    proc = run_cli("export", "--checkpoint", bad["ckpt_code"], "--onnx", out)
    assert "could run code" in refused(proc, "export", str(bad["ckpt_code"]))
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("where", ["missing-folder", "under-file"])
def test_export_unwritable_out_fails_before_work(bad, tmp_path, where):
    out = tmp_path / "nodir" / "model.onnx" if where == "missing-folder" else bad["file"] / "model.onnx"
    t0 = time.monotonic()
    refused(run_here("export", "--checkpoint", bad["ckpt_code"], "--onnx", out), "export", str(out))
    assert time.monotonic() - t0 < FAST_S
    assert not out.exists()

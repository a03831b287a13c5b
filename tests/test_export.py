"""ONNX export, the onnxruntime engine, OnnxOdometry and `ramvo export` / `ramvo predict --engine onnx`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import KITTI, needs_kitti

from ramvo.cli import main
from ramvo.configs import get_config
from ramvo.errors import ExportError
from ramvo.model.ramvo import RamVO

ort = pytest.importorskip("onnxruntime")

from ramvo.export import (  # noqa: E402 - after the importorskip
    InferenceOutput,
    OnnxModel,
    OnnxOdometry,
    TorchInference,
    export_onnx,
    fast_model,
    max_abs_diff,
)


def small(name: str = "ppo-256", *extra: str):
    """A learned-policy config small enough to export in a second."""
    return get_config(name, ["height=96", "width=320", "hidden=32", "glimpses=3", *extra])


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A checkpoint of a randomly initialised small model, saved like `ramvo train` does."""
    from ramvo.checkpoint import save_checkpoint
    from ramvo.data.preprocess import PreprocessSettings

    cfg = small()
    torch.manual_seed(0)
    model = RamVO(cfg)
    path = tmp_path_factory.mktemp("ckpt") / "small.pt"
    save_checkpoint(path, {
        "config": cfg.to_dict(),
        "model": model.state_dict(),
        "image_stats": {"mean": 90.0, "std": 55.0},
        "target_stats": {"mean": [0.0, 0.001, 0.0, 0.0, 0.0, 0.8],
                         "std": [0.002, 0.02, 0.003, 0.02, 0.01, 0.3]},
        "preprocess": PreprocessSettings(width=cfg.width, height=cfg.height).to_dict(),
    })
    return path


@pytest.fixture(scope="module")
def odometries(checkpoint: Path) -> tuple:
    """The checkpoint loaded by ``Odometry`` (PyTorch) and by ``OnnxOdometry``."""
    from ramvo.predict import Odometry

    return Odometry.from_checkpoint(checkpoint), OnnxOdometry.from_checkpoint(checkpoint)


@pytest.fixture(scope="module")
def exported() -> tuple:
    """A small eager model and its onnxruntime engine."""
    model = RamVO(small()).eval()
    return model, OnnxModel.from_model(model)


# ---- the engine ------------------------------------------------------------------

@needs_kitti
def test_onnx_equals_torch_on_real_frames(odometries: tuple):
    """Two real KITTI frames, preprocessed and normalised as in prediction: the exported
    graph and PyTorch agree to 1e-4 on the pose and the glimpse locations."""
    paths = sorted((KITTI / "sequences" / "00" / "image_0").iterdir())[:2]
    vo, onnx_vo = odometries
    pair = np.stack([vo._prepare(p, i) for i, p in enumerate(paths)])[None]
    x = torch.from_numpy(pair)
    with torch.no_grad():
        ref = vo.model.infer(x)
    out = onnx_vo.model(x)
    np.testing.assert_allclose(out.pose.numpy(), ref.pose.numpy(), atol=1e-4)
    np.testing.assert_allclose(out.locations.numpy(), ref.locations.numpy(), atol=1e-4)
    assert not torch.allclose(ref.locations[0, 1:], torch.zeros(2, 2))  # the policy moved

    a, b = vo.predict(paths), onnx_vo.predict(paths)
    np.testing.assert_allclose(b.relative, a.relative, atol=1e-4)
    np.testing.assert_allclose(b.locations, a.locations, atol=1e-4)
    np.testing.assert_allclose(b.poses, a.poses, atol=1e-4)


def test_onnx_model_has_a_dynamic_batch_and_checks_its_input(exported: tuple):
    model, engine = exported
    cfg = model.cfg
    for batch in (1, 3):
        x = torch.randn(batch, 2, cfg.height, cfg.width)
        out = engine(x)
        assert isinstance(out, InferenceOutput)
        assert out.pose.shape == (batch, 6) and out.locations.shape == (batch, cfg.glimpses, 2)
        assert max_abs_diff(engine, model, x) < 1e-5
    assert isinstance(engine(x.numpy()).pose, torch.Tensor)  # arrays are accepted too
    with pytest.raises(ExportError, match=r"\[B, 2, 96, 320\]"):
        engine(torch.randn(1, 2, 90, 320))


@pytest.mark.parametrize("name", ["random-8", "center-1"])
def test_fixed_policies_export(name: str):
    cfg = get_config(name, ["height=64", "width=160", "hidden=16", "glimpses=3"])
    model = RamVO(cfg).eval()
    assert max_abs_diff(OnnxModel.from_model(model), model, batch=2) < 1e-5


@pytest.mark.parametrize("engine", ["auto", "torch"])
def test_fast_model_is_exact(engine: str):
    model = RamVO(get_config("glimpses-4", ["height=64", "width=160", "hidden=16"])).eval()
    fast = fast_model(model, engine)
    assert isinstance(fast, TorchInference if engine == "torch" else OnnxModel)
    assert max_abs_diff(fast, model, batch=2) < 1e-5
    with pytest.raises(ExportError, match="unknown engine"):
        fast_model(model, "tensorrt")


def test_onnx_odometry_streams_like_odometry(odometries: tuple, checkpoint: Path):
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (120, 400), dtype=np.uint8) for _ in range(4)]
    a, b = odometries
    a.reset(), b.reset()
    for f in frames:
        np.testing.assert_allclose(b.step(f), a.step(f), atol=1e-4)
    with pytest.raises(ExportError, match="CPU only"):
        OnnxOdometry.from_checkpoint(checkpoint, device="cuda")


# ---- files and the command line ------------------------------------------------------

def test_export_writes_a_checked_file_atomically(tmp_path: Path):
    cfg = get_config("center-1", ["height=64", "width=160", "hidden=16"])
    model = RamVO(cfg).eval()
    path = export_onnx(model, tmp_path / "m.onnx")
    assert [p.name for p in tmp_path.iterdir()] == ["m.onnx"]  # no temporary left
    engine = OnnxModel(path, cfg)
    assert max_abs_diff(engine, model, batch=2) < 1e-5
    with pytest.raises(Exception, match="does not exist"):
        export_onnx(model, tmp_path / "missing" / "m.onnx")


def test_cli_export_and_reload(checkpoint: Path, tmp_path: Path, capsys: pytest.CaptureFixture):
    from ramvo.predict import Odometry

    out = tmp_path / "model.onnx"
    assert main(["export", "--checkpoint", str(checkpoint), "--onnx", str(out)]) == 0
    assert "pose [B, 6], locations [B, 3, 2]" in capsys.readouterr().out
    session = ort.InferenceSession(str(out))
    assert [i.name for i in session.get_inputs()] == ["pair"]
    assert [o.name for o in session.get_outputs()] == ["pose", "locations"]
    vo = Odometry.from_checkpoint(checkpoint)
    x = torch.randn(3, 2, vo.config.height, vo.config.width)
    pose, locations = session.run(None, {"pair": x.numpy()})
    with torch.no_grad():
        ref = vo.model.infer(x)
    np.testing.assert_allclose(pose, ref.pose.numpy(), atol=1e-4)
    np.testing.assert_allclose(locations, ref.locations.numpy(), atol=1e-4)


def test_cli_export_checks_the_folder_first(checkpoint: Path, tmp_path: Path,
                                            capsys: pytest.CaptureFixture):
    assert main(["export", "--checkpoint", str(tmp_path / "nope.pt"),
                 "--onnx", str(tmp_path / "no" / "m.onnx")]) == 1
    err = capsys.readouterr().err
    assert "folder" in err and "does not exist" in err  # the folder, before the checkpoint
    assert main(["export", "--checkpoint", str(tmp_path / "nope.pt"),
                 "--onnx", str(tmp_path / "m.onnx")]) == 1
    assert "checkpoint" in capsys.readouterr().err
    assert not (tmp_path / "m.onnx").exists()


def test_cli_predict_with_the_onnx_engine(checkpoint: Path, tmp_path: Path):
    import cv2

    from ramvo.trajectory import read_kitti

    images = tmp_path / "images"
    images.mkdir()
    rng = np.random.default_rng(1)
    base = cv2.GaussianBlur(rng.integers(0, 256, (140, 460), dtype=np.uint8), (0, 0), 2)
    for k in range(5):
        cv2.imwrite(str(images / f"{k:06d}.png"), np.ascontiguousarray(base[10:130, 4 * k:4 * k + 400]))
    outs = {}
    for engine in ("torch", "onnx"):
        outs[engine] = tmp_path / f"{engine}.txt"
        assert main(["predict", "--checkpoint", str(checkpoint), "--images", str(images),
                     "--out", str(outs[engine]), "--engine", engine, "--no-progress"]) == 0
    a, b = read_kitti(outs["torch"]), read_kitti(outs["onnx"])
    assert a.shape == b.shape == (5, 4, 4)
    np.testing.assert_allclose(b, a, atol=1e-4)


@pytest.mark.parametrize("extra", [["predict_rollouts=3", "predict_seed=4"],
                                   ["first_location=policy", "anchored=true", "predict_rollouts=2"],
                                   ["first_location=policy", "anchored=true", "predict_rollouts=2",
                                    "road_glimpse=true"]])
def test_onnx_runs_the_seeded_rollouts_of_prediction(extra: list[str]):
    """The exported graph averages the same seeded rollouts as ``infer``, to 1e-4."""
    cfg = get_config("ppo-256", ["height=64", "width=160", "hidden=16", "glimpses=3", *extra])
    model = RamVO(cfg).eval()
    engine = OnnxModel.from_model(model)
    x = torch.randn(3, 2, 64, 160)
    out = engine(x)
    k = cfg.predict_rollouts
    assert out.locations.shape == (3, k * 3, 2)
    assert max_abs_diff(engine, model, x) < 1e-4
    with torch.no_grad():
        assert not torch.allclose(model(x, deterministic=True).pose, out.pose, atol=1e-4)


def test_cli_predict_takes_the_rollouts(checkpoint: Path, tmp_path: Path, capsys: pytest.CaptureFixture):
    """--rollouts and --seed replace the checkpoint's prediction settings, on both engines."""
    import cv2

    from ramvo.trajectory import read_kitti

    rng = np.random.default_rng(0)
    images = tmp_path / "frames"
    images.mkdir()
    for i in range(3):
        cv2.imwrite(str(images / f"{i:06d}.png"), rng.integers(0, 256, (120, 400), dtype=np.uint8))

    def predict(*extra: str) -> np.ndarray:
        out = tmp_path / f"traj{len(list(tmp_path.glob('traj*')))}.txt"
        assert main(["predict", "--checkpoint", str(checkpoint), "--images", str(images), "--out", str(out),
                     "--no-progress", *extra]) == 0
        return read_kitti(out)

    default, again = predict(), predict()
    np.testing.assert_array_equal(default, again)  # the draws come from a seed
    means, three = predict("--rollouts", "0"), predict("--rollouts", "3", "--seed", "1")
    assert not np.allclose(means, default) and not np.allclose(three, default)
    np.testing.assert_allclose(predict("--rollouts", "3", "--seed", "1", "--engine", "onnx"), three, atol=1e-4)
    capsys.readouterr()
    assert main(["predict", "--checkpoint", str(checkpoint), "--images", str(images), "--out",
                 str(tmp_path / "x.txt"), "--rollouts", "-1"]) != 0
    assert "--rollouts" in capsys.readouterr().err

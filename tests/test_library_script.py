"""The documented library calls work from a plain script with no ``__main__`` guard."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def _script(tmp_path: Path, body: str) -> subprocess.CompletedProcess:
    script = tmp_path / "quick.py"
    script.write_text(body)
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120,
                          cwd=tmp_path)


def test_build_cache_from_a_guardless_script(tiny_data: Path, tmp_path: Path):
    """The cache's workers are threads: a plain script needs no main guard, with any workers."""
    for workers in (1, 2):
        call = (f"build_cache({str(tiny_data)!r}, '01', cache_dir={str(tmp_path / f'cache{workers}')!r}, "
                f"workers={workers}, progress=False)")
        proc = _script(tmp_path, f"from ramvo.data.cache import build_cache\nprint('frames', len({call}))\n")
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.count("frames 12") == 1  # the script ran once


def test_the_readme_library_calls_run_from_a_guardless_script(tiny_data: Path, tmp_path: Path):
    """Training (its cache built with the default workers), prediction and evaluation, as the
    README's Library section shows them, from a script without a main guard: it runs once."""
    from conftest import tiny_overrides

    body = f"""
from pathlib import Path
from ramvo import Odometry, evaluate, get_config, load_trajectory, write_kitti
from ramvo.train import TrainOptions, train
print("top level")
cfg = get_config("ppo-256", {tiny_overrides(num_workers=2)!r})
run = train(cfg, TrainOptions(data=Path({str(tiny_data)!r}), split="synthetic", out=Path("run"), epochs=1,
                              max_batches_per_epoch=1, progress=False))
vo = Odometry.from_checkpoint(run.best_checkpoint)
frames = sorted(Path({str(tiny_data)!r}, "sequences", "02", "image_0").glob("*.png"))
pred = vo.predict(frames)
write_kitti("traj.txt", pred.poses)
res = evaluate(load_trajectory(Path({str(tiny_data)!r}, "poses", "02.txt")).poses, pred.poses)
print("ate", res.ate.rmse)
"""
    proc = _script(tmp_path, body)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.count("top level") == 1 and "ate " in proc.stdout
    assert (tmp_path / "traj.txt").is_file()


def test_synthesize_from_a_guardless_script(tmp_path: Path):
    """The render workers are threads: the same frames as one worker, from a plain script."""
    proc = _script(tmp_path, (
        "from ramvo.synth import synthesize\n"
        "print('top level')\n"
        f"synthesize({str(tmp_path / 'two')!r}, ['00'], 4, seed=1, workers=2, progress=False)\n"
        f"synthesize({str(tmp_path / 'one')!r}, ['00'], 4, seed=1, workers=1, progress=False)\n"))
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.count("top level") == 1
    for k in range(4):
        name = f"sequences/00/image_0/{k:06d}.png"
        assert (tmp_path / "two" / name).read_bytes() == (tmp_path / "one" / name).read_bytes()

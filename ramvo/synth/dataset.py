"""Synthetic datasets in the KITTI odometry layout, so everything runs with no download.

:func:`synthesize` writes, for each sequence ``XX``::

    OUT/sequences/XX/image_0/000000.png ...   grayscale 8-bit 1241x376 (the camera's size)
    OUT/sequences/XX/calib.txt                KITTI P0..P3, Tr lines (fx = fy = 718.856)
    OUT/sequences/XX/times.txt                0.1 s steps, "%e"
    OUT/poses/XX.txt                          camera-to-world of frame k in frame 0

The street (road with lane markings and sidewalks, facades, parked cars,
poles, trees, distant towers, sky) follows the trajectory and is built in
chunks seeded by ``(seed, sequence, chunk)``: see :mod:`ramvo.synth.world`.
Frames are rendered by :mod:`ramvo.synth.render`. The same arguments give
byte-identical files; every file is written atomically, so an interrupted run
can simply be run again. ``camera`` renders through other intrinsics (and size), written
to ``calib.txt`` in the same form.
"""

from __future__ import annotations

import logging
import os
import threading
import re
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from ..errors import RamvoError, SynthError
from ..fileio import atomic_open, atomic_path, check_output_dir
from ..geometry import rebase
from ..progress import progress_bar
from ..trajectory import read_kitti, write_kitti
from .render import KITTI_CAMERA, Camera, Renderer, render
from .world import LOOKAHEAD, World, build_world, car_trajectory, smooth_noise

logger = logging.getLogger(__name__)

__all__ = [
    "synthesize",
    "SequencePlan",
    "plan_sequence",
    "sequence_renderer",
    "render",
    "Renderer",
    "Camera",
    "KITTI_CAMERA",
    "World",
    "car_trajectory",
    "calib_text",
    "image_statistics",
    "FRAME_DT",
]

FRAME_DT = 0.1
#: Right camera baseline times fx, as in KITTI's P1.
_P1_TX = -386.1448
_SALT_EXPOSURE, _SALT_FRAME = 21, 22
_EXTRA_FRAMES = 1000  # generated past the last frame so the world ahead of it exists
#: Generated trajectories are kept clear of objects over at least this many frames,
#: so the world of shorter runs does not depend on the number of frames.
_CLEAR_FRAMES = 6000
_PNG = re.compile(r"^(\d{6})\.png$")


@dataclass
class SequencePlan:
    """Everything needed to render one sequence.

    ``poses [N, 4, 4]`` camera-to-world (first identity), ``exposure [N]`` global
    gains, ``noise_offsets [N, 2]``, and the static ``world``.
    """

    name: str
    poses: np.ndarray
    exposure: np.ndarray
    noise_offsets: np.ndarray
    world: World


# ------------------------------------------------------------------ validation


def _check_sequences(sequences: Iterable[str]) -> list[str]:
    names = [str(s) for s in sequences]
    if not names:
        raise SynthError("no sequence given; pass sequence names such as --sequences 00 01")
    for s in names:
        if not re.fullmatch(r"\d{2}", s):
            raise SynthError(f"bad sequence name {s!r}: a sequence name is two digits, such as 00 or 07")
    dup = sorted({s for s in names if names.count(s) > 1})
    if dup:
        raise SynthError(f"sequence {dup[0]} is given more than once; list each sequence once")
    return names


def _check_int(value: object, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise SynthError(f"{name} must be a whole number, got {value!r}")
    if int(value) < minimum:
        hint = {"frames": "at least 2 frames make one motion", "seed": "use 0 or a positive seed", "workers": "use 1 or more"}
        raise SynthError(f"{name} must be >= {minimum}, got {value} ({hint.get(name, '')})")
    return int(value)


# ------------------------------------------------------------------ planning


def _horizontal_length(cams: np.ndarray) -> np.ndarray:
    d = np.diff(cams, axis=0)
    return np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 2]))])


def _frame_params(seed: int, seq: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Exposure drift (a few percent, smooth, plus a small flicker) and noise offsets per frame."""
    drift = smooth_noise(seed, seq, _SALT_EXPOSURE, n, 15)
    flick = np.empty(n)
    offsets = np.empty((n, 2), np.int64)
    for k in range(n):
        rng = np.random.default_rng([seed, seq, _SALT_FRAME, k])
        flick[k] = rng.uniform(-1.0, 1.0)
        offsets[k] = rng.integers(0, 1 << 20, 2)
    return 1.0 + 0.04 * (drift - drift[0]) + 0.006 * flick, offsets


def _relative_to_first(poses: np.ndarray) -> np.ndarray:
    return rebase(poses)


def plan_sequence(
    name: str, frames: int, seed: int = 0, poses: np.ndarray | None = None
) -> SequencePlan:
    """Trajectory, exposure and world for sequence ``name``.

    ``poses [M, 4, 4]`` (``M >= frames``): follow them (re-expressed so the first is
    the identity); the poses after ``frames`` only shape the street ahead. ``None``:
    a car-like trajectory from ``(seed, name)``.
    """
    name = _check_sequences([name])[0]
    frames = _check_int(frames, "frames", 2)
    if poses is not None and len(poses) < frames:
        raise SynthError(f"{len(poses)} poses are fewer than the {frames} frames asked for")
    seq = int(name)
    if poses is None:
        ext = car_trajectory(max(frames + _EXTRA_FRAMES, _CLEAR_FRAMES), seed, seq)
    else:
        ext = _relative_to_first(np.asarray(poses, np.float64))
    traj = ext[:frames].copy()
    traj[0] = np.eye(4)
    cams = ext[:, :3, 3]
    s = _horizontal_length(cams)
    s_last = float(s[frames - 1])
    cut = int(np.searchsorted(s, s_last + LOOKAHEAD + 100.0)) + 1
    world = build_world(cams[: max(cut, frames)], s_last, seed, seq, keep_clear=cams)
    exposure, offsets = _frame_params(seed, seq, frames)
    return SequencePlan(name, traj, exposure, offsets, world)


def sequence_renderer(plan: SequencePlan, seed: int = 0, camera: Camera = KITTI_CAMERA) -> Renderer:
    """The renderer for ``plan`` (noise pattern seeded by ``seed``)."""
    return Renderer(plan.world, camera, noise_seed=seed)


def calib_text(camera: Camera = KITTI_CAMERA) -> str:
    """KITTI ``calib.txt``: P0..P3 (P2 = P0, P3 = P1) and an identity ``Tr``."""
    P0 = np.array([[camera.fx, 0, camera.cx, 0], [0, camera.fy, camera.cy, 0], [0, 0, 1, 0]], float)
    P1 = P0.copy()
    P1[0, 3] = _P1_TX
    Tr = np.hstack([np.eye(3), np.zeros((3, 1))])
    lines = [(f"P{i}", P) for i, P in enumerate((P0, P1, P0, P1))] + [("Tr", Tr)]
    return "".join(f"{k}: " + " ".join(f"{v:.12e}" for v in P.reshape(-1)) + "\n" for k, P in lines)


def image_statistics(image: np.ndarray) -> dict[str, float]:
    """Contrast and texture statistics of a grayscale uint8 image ``[H, W]``.

    ``mean`` and ``std`` of intensity; ``gradient``: mean of
    ``(|Sobel_x| + |Sobel_y|) / 2`` (3x3); ``corners``: percentage of pixels whose
    Shi-Tomasi response (``cornerMinEigenVal``, block 5) exceeds 0.02; ``features``:
    number of ``goodFeaturesToTrack`` corners (quality 0.01, distance 5, at most 5000).
    """
    import cv2

    img = np.asarray(image)
    f = img.astype(np.float32)
    gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3)
    feats = cv2.goodFeaturesToTrack(img, 5000, 0.01, 5)
    return {
        "mean": float(f.mean()),
        "std": float(f.std()),
        "gradient": float(0.5 * (np.abs(gx) + np.abs(gy)).mean()),
        "corners": float((cv2.cornerMinEigenVal(img, 5, 3) > 0.02).mean() * 100.0),
        "features": float(0 if feats is None else len(feats)),
    }


# ------------------------------------------------------------------ writing


def _encode_png(img: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", img)
    if not ok:  # pragma: no cover - OpenCV always encodes uint8 images
        raise SynthError("OpenCV could not encode a PNG image")
    return buf.tobytes()


def _write_bytes(path: Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


_WORKER = threading.local()


def _worker_init(renderer: Renderer) -> None:
    """Initialiser of a render thread: a renderer of its own (scratch buffers are per thread)."""
    _WORKER.renderer = renderer.for_thread()


def _render_job(job: tuple[int, np.ndarray, float, tuple[int, int], str]) -> int:
    k, pose, exposure, offset, path = job
    renderer = _WORKER.renderer
    assert isinstance(renderer, Renderer)
    img, _ = renderer.render(pose, exposure=exposure, noise_offset=offset)
    _write_bytes(Path(path), _encode_png(img))
    return k


def _clean_stale(image_dir: Path, frames: int) -> None:
    """Remove temp files of an interrupted run and frames beyond ``frames`` of a longer one."""
    for p in image_dir.iterdir():
        m = _PNG.match(p.name)
        if (p.name.startswith(".") and p.name.endswith(".tmp")) or (m and int(m.group(1)) >= frames):
            p.unlink(missing_ok=True)


def _write_sequence(root: Path, plan: SequencePlan, seed: int, workers: int, progress: bool,
                    camera: Camera) -> Path:
    seq_dir = root / "sequences" / plan.name
    image_dir = seq_dir / "image_0"
    try:
        image_dir.mkdir(parents=True, exist_ok=True)
        (root / "poses").mkdir(exist_ok=True)
    except OSError as exc:
        raise SynthError(f"cannot create {image_dir}: {exc.strerror or exc}; choose a writable --out") from None
    _clean_stale(image_dir, len(plan.poses))
    n = len(plan.poses)
    with atomic_open(seq_dir / "calib.txt", "w", encoding="utf-8", newline="\n") as fh:
        fh.write(calib_text(camera))
    with atomic_open(seq_dir / "times.txt", "w", encoding="utf-8", newline="\n") as fh:
        fh.write("".join(f"{k * FRAME_DT:e}\n" for k in range(n)))
    write_kitti(root / "poses" / f"{plan.name}.txt", plan.poses)

    renderer = sequence_renderer(plan, seed, camera)
    jobs = [
        (k, plan.poses[k], float(plan.exposure[k]), tuple(int(o) for o in plan.noise_offsets[k]), str(image_dir / f"{k:06d}.png"))
        for k in range(n)
    ]
    bar = progress_bar(total=n, desc=f"synth {plan.name}", unit="frame", disable=not progress, leave=False)
    try:
        if workers <= 1:
            _WORKER.renderer = renderer
            for job in jobs:
                _render_job(job)
                bar.update(1)
        else:  # threads: numpy's array work releases the GIL, and no process outlives the call
            with ThreadPoolExecutor(workers, thread_name_prefix="ramvo-synth", initializer=_worker_init,
                                    initargs=(renderer,)) as pool:
                for _ in pool.map(_render_job, jobs):
                    bar.update(1)
    finally:
        bar.close()
        _WORKER.__dict__.clear()
    return seq_dir


def synthesize(
    out: str | os.PathLike[str],
    sequences: Sequence[str],
    frames: int,
    seed: int = 0,
    poses_file: str | os.PathLike[str] | None = None,
    workers: int = 1,
    progress: bool = False,
    camera: Camera = KITTI_CAMERA,
) -> list[Path]:
    """Write a synthetic dataset in the KITTI odometry layout; returns the sequence folders.

    ``sequences``: two-digit names (``"00"``...); each gets its own trajectory
    and street from ``(seed, name)``. ``poses_file``: a KITTI pose file to follow
    instead (its first ``frames`` poses, re-expressed so the first is the
    identity), the same for every sequence. ``workers`` threads render frames
    in parallel; the files do not depend on it. ``camera``: the intrinsics and frame size
    to render with (KITTI 00's camera 0 by default), written to each ``calib.txt``.
    """
    names = _check_sequences(sequences)
    frames = _check_int(frames, "frames", 2)
    seed = _check_int(seed, "seed", 0)
    workers = _check_int(workers, "workers", 1)
    file_poses = None
    if poses_file is not None:
        file_poses = read_kitti(poses_file)
        if len(file_poses) < frames:
            raise SynthError(
                f"{poses_file} has {len(file_poses)} poses, fewer than the {frames} frames asked for; "
                f"ask for at most {len(file_poses)} frames or give a longer pose file"
            )
    try:
        root = check_output_dir(out, "synthetic dataset folder")
    except RamvoError as exc:
        raise SynthError(str(exc)) from None
    written = []
    for name in names:
        plan = plan_sequence(name, frames, seed, file_poses)
        logger.info("sequence %s: %d frames, %d primitives -> %s", name, frames, plan.world.size, root / "sequences" / name)
        written.append(_write_sequence(root, plan, seed, workers, progress, camera))
    return written

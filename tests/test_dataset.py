"""PairDataset (shapes, normalisation, borders, exact flip), training statistics, split presets."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import KITTI, make_kitti, needs_kitti, synthetic_poses
from torch.utils.data import DataLoader

from ramvo.data.cache import CachedSequence, build_cache
from ramvo.data.dataset import (
    FLIP_SIGNS,
    PairDataset,
    mirror_frames,
    stats_from_sequences,
)
from ramvo.data.preprocess import ImageStats, PreprocessSettings
from ramvo.data.splits import SPLITS, get_split
from ramvo.data.targets import TargetStats, relative_targets
from ramvo.errors import DataError

H, W = 36, 120
KITTI_P0 = np.array([[718.856, 0, 607.1928, 0], [0, 718.856, 185.2157, 0], [0, 0, 1, 0]])
MIRROR = np.diag([-1.0, 1.0, 1.0, 1.0])


def _sequence(name: str, n: int, seed: int = 0, poses: bool = True) -> CachedSequence:
    rng = np.random.default_rng(seed)
    return CachedSequence(
        name=name,
        frames=rng.integers(0, 256, (n, H, W), dtype=np.uint8),
        poses=synthetic_poses(n, seed) if poses else None,
        P0=KITTI_P0,
        times=np.arange(n) / 10.0,
        source=Path("/nonexistent") / name,
        source_size=(1241, 376),
    )


@pytest.fixture()
def seqs() -> list[CachedSequence]:
    return [_sequence("00", 5, 0), _sequence("01", 4, 1)]


def test_items_shapes_and_normalisation(seqs: list[CachedSequence]) -> None:
    image_stats, target_stats = stats_from_sequences(seqs, stride=1)
    ds = PairDataset(seqs, image_stats, target_stats)
    assert len(ds) == 4 + 3 and ds.has_targets
    pair, target = ds[5]
    assert pair.shape == (2, H, W) and pair.dtype == torch.float32
    assert target.shape == (6,) and target.dtype == torch.float32
    assert ds.locate(5) == (1, 1)
    expected = (seqs[1].frames[1:3].astype(np.float64) - image_stats.mean) / image_stats.std
    np.testing.assert_allclose(pair.numpy(), expected, rtol=1e-5, atol=1e-5)
    raw = relative_targets(seqs[1].poses)[1]
    np.testing.assert_allclose(target.numpy(), (raw - target_stats.mean) / target_stats.std, rtol=1e-5, atol=1e-5)


def test_batch_equals_collated_items_flips_included(seqs: list[CachedSequence]) -> None:
    image_stats, target_stats = stats_from_sequences(seqs, stride=1)
    ds = PairDataset(seqs, image_stats, target_stats, flip=True)
    indices = [6, 0, 3, 4, 1, 5, 2]  # across both sequences
    torch.manual_seed(7)
    items = torch.utils.data.default_collate([ds[i] for i in indices])
    torch.manual_seed(7)
    pairs, targets = ds.batch(indices)
    assert torch.equal(pairs, items[0]) and torch.equal(targets, items[1])
    flips = items[1][:, 0] != ds.batch(indices)[1][:, 0]  # some items were mirrored (roll sign)
    assert flips.any()
    buffer = torch.full((8, 2, H, W), float("nan"))  # larger than the batch, reused
    torch.manual_seed(7)
    in_buffer, targets2 = ds.batch(indices, out=buffer)
    assert torch.equal(in_buffer, items[0]) and torch.equal(targets2, items[1])
    assert in_buffer.data_ptr() == buffer.data_ptr()
    with pytest.raises(ValueError, match="cannot hold"):
        ds.batch(indices, out=torch.zeros(3, 2, H, W))


def test_time_reversal_swaps_the_frames_and_inverts_the_motion(seqs: list[CachedSequence]) -> None:
    from ramvo.geometry import invert, pose_to_vector, vector_to_pose

    image_stats, target_stats = stats_from_sequences(seqs, stride=1)
    ds = PairDataset(seqs, image_stats, target_stats, reverse=True)
    forward_pair, forward_target = ds.item(5)
    back_pair, back_target = ds.item(5, reversed=True)
    assert torch.equal(back_pair, forward_pair.flip(0))
    raw = relative_targets(seqs[1].poses)[1]
    inverse = pose_to_vector(invert(vector_to_pose(raw)))
    np.testing.assert_allclose(ds.raw_target(5, reversed=True), inverse, atol=1e-12)
    # composing the motion and its reversal is the identity
    np.testing.assert_allclose(vector_to_pose(raw) @ vector_to_pose(inverse), np.eye(4), atol=1e-12)
    np.testing.assert_allclose(back_target.numpy(), target_stats.normalize(inverse), rtol=1e-5, atol=1e-5)
    # flipped and reversed: the mirrored inverse
    np.testing.assert_allclose(ds.raw_target(5, flipped=True, reversed=True), inverse * FLIP_SIGNS, atol=1e-12)
    torch.manual_seed(3)
    drawn = [ds._draw()[1] for _ in range(200)]
    assert 60 < sum(drawn) < 140


def _assert_drawn_and_batched(ds: PairDataset, field: int, draws: int, bounds: tuple[int, int]) -> None:
    """Field ``field`` of the item draws comes up between ``bounds`` times in ``draws``, and
    a batch draws what its items draw."""
    torch.manual_seed(1)
    drawn = [ds._draw()[field] for _ in range(draws)]
    assert bounds[0] < sum(drawn) < bounds[1]
    torch.manual_seed(7)
    items = torch.utils.data.default_collate([ds[i] for i in range(len(ds))])
    torch.manual_seed(7)
    pairs, targets = ds.batch(list(range(len(ds))))
    assert torch.equal(pairs, items[0]) and torch.equal(targets, items[1])


def test_frame_skip_pairs_t_with_t_plus_2_and_composes_the_motion(seqs: list[CachedSequence]) -> None:
    from ramvo.geometry import invert, pose_to_vector, vector_to_pose

    image_stats, target_stats = stats_from_sequences(seqs, stride=1)
    ds = PairDataset(seqs, image_stats, target_stats, flip=True, reverse=True, skip=0.5)
    # pair 5 is frames 1, 2 of sequence 01 (4 frames); skipped: frames 1 and 3
    pair, target = ds.item(5, skipped=True)
    expected = (seqs[1].frames[[1, 3]].astype(np.float64) - image_stats.mean) / image_stats.std
    np.testing.assert_allclose(pair.numpy(), expected, rtol=1e-5, atol=1e-5)
    steps = relative_targets(seqs[1].poses)
    composed = pose_to_vector(vector_to_pose(steps[1]) @ vector_to_pose(steps[2]))
    np.testing.assert_allclose(ds.raw_target(5, skipped=True), composed, atol=1e-12)
    np.testing.assert_allclose(target.numpy(), target_stats.normalize(composed), rtol=1e-5, atol=1e-5)
    # reversed and flipped as any pair: the inverse, mirrored
    inverse = pose_to_vector(invert(vector_to_pose(composed)))
    np.testing.assert_allclose(ds.raw_target(5, flipped=True, reversed=True, skipped=True), inverse * FLIP_SIGNS,
                               atol=1e-12)
    back, _ = ds.item(5, reversed=True, skipped=True)
    assert torch.equal(back, pair.flip(0))
    # the last pair of a sequence (frames 2, 3 of 01) has nothing to skip to: it stays a plain pair
    assert not ds.can_skip(6) and ds.can_skip(5)
    plain_last, plain_target = ds.item(6)
    last, last_target = ds.item(6, skipped=True)
    assert torch.equal(last, plain_last) and torch.equal(last_target, plain_target)
    with pytest.raises(IndexError, match="no frame to skip to"):
        ds.raw_target(6, skipped=True)
    # drawn with probability skip, and the batch draws what the items draw
    _assert_drawn_and_batched(ds, 3, 200, (60, 140))
    # off, nothing is drawn for it: the other augmentations' draws are those of before
    off = PairDataset(seqs, image_stats, target_stats, flip=True, reverse=True)
    torch.manual_seed(2)
    first = [off._draw()[:2] for _ in range(20)]
    torch.manual_seed(2)
    assert [(bool(torch.rand(()) < 0.5), bool(torch.rand(()) < 0.5)) for _ in range(20)] == first
    assert not any(off._draw()[3] for _ in range(50))
    with pytest.raises(DataError, match="probability"):
        PairDataset(seqs, image_stats, target_stats, skip=1.5)


def test_frame_skip_target_statistics_are_those_of_the_drawn_mixture(seqs: list[CachedSequence]) -> None:
    """With skip=p the targets are z-scored by the statistics of what training draws."""
    p = 0.3
    _, one = stats_from_sequences(seqs, stride=1)
    _, mixed = stats_from_sequences(seqs, stride=1, skip=p)
    ds = PairDataset(seqs, *stats_from_sequences(seqs, stride=1), skip=p)
    # every pair's two outcomes with their probabilities (the last pair of a drive never skips)
    values, weights = [], []
    for i in range(len(ds)):
        values.append(ds.raw_target(i))
        weights.append(1 - p if ds.can_skip(i) else 1.0)
        if ds.can_skip(i):
            values.append(ds.raw_target(i, skipped=True))
            weights.append(p)
    v, w = np.array(values), np.array(weights)
    mean = (w[:, None] * v).sum(0) / w.sum()
    std = np.sqrt((w[:, None] * (v - mean) ** 2).sum(0) / w.sum())
    np.testing.assert_allclose(mixed.mean, mean, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(mixed.std, std, rtol=1e-12, atol=1e-12)
    # the forward step (z) of the mixture is larger and wider than the one-frame step
    assert mixed.mean[5] > one.mean[5] and mixed.std[5] > one.std[5]
    # off, the statistics are the one-frame ones, bit for bit
    _, off = stats_from_sequences(seqs, stride=1, skip=0.0)
    assert np.array_equal(off.mean, one.mean) and np.array_equal(off.std, one.std)
    with pytest.raises(DataError, match="probability"):
        stats_from_sequences(seqs, skip=-0.1)


def test_frame_skip_only_in_the_sequences_that_may(seqs: list[CachedSequence]) -> None:
    """``skipping`` keeps a sequence's pairs one frame apart (the rehearsed streets with
    skip_rehearsed=false); the statistics take one skip probability per sequence."""
    image_stats, target_stats = stats_from_sequences(seqs, stride=1)
    ds = PairDataset(seqs, image_stats, target_stats, skip=1.0, skipping=[False, True])
    both = PairDataset(seqs, image_stats, target_stats, skip=1.0)
    k0 = [i for i in range(len(ds)) if ds.locate(i)[0] == 0 and ds.can_skip(i)]
    k1 = [i for i in range(len(ds)) if ds.locate(i)[0] == 1 and ds.can_skip(i)]
    assert k0 and k1
    for i in k0:  # sequence 00 may not skip: its pair is the plain one
        assert all(torch.equal(a, b) for a, b in zip(ds.item(i, skipped=True), ds.item(i)))
    for i in k1:  # sequence 01 skips as without the flags
        assert all(torch.equal(a, b) for a, b in zip(ds.item(i, skipped=True), both.item(i, skipped=True)))
        assert not torch.equal(ds.item(i, skipped=True)[1], ds.item(i)[1])
    # the draws stay those of every item, the batch those of its items
    torch.manual_seed(3)
    first = [ds._draw() for _ in range(10)]
    torch.manual_seed(3)
    assert [both._draw() for _ in range(10)] == first
    _assert_drawn_and_batched(ds, 3, 50, (49, 51))
    # one probability for each sequence: the same as a scalar when they are equal, and a
    # sequence at 0 weighs only its one-frame motion
    _, scalar = stats_from_sequences(seqs, stride=1, skip=0.3)
    _, listed = stats_from_sequences(seqs, stride=1, skip=[0.3, 0.3])
    assert np.array_equal(scalar.mean, listed.mean) and np.array_equal(scalar.std, listed.std)
    _, mixed = stats_from_sequences(seqs, stride=1, skip=[0.0, 0.3])
    values = [ds.raw_target(i) for i in range(len(ds))]
    weights = [1.0 if ds.locate(i)[0] == 0 or not ds.can_skip(i) else 0.7 for i in range(len(ds))]
    values += [ds.raw_target(i, skipped=True) for i in k1]
    weights += [0.3] * len(k1)
    v, w = np.array(values), np.array(weights)
    np.testing.assert_allclose(mixed.mean, (w[:, None] * v).sum(0) / w.sum(), rtol=1e-12, atol=1e-12)
    with pytest.raises(DataError, match="one flag per sequence"):
        PairDataset(seqs, image_stats, target_stats, skipping=[True])
    with pytest.raises(DataError, match="one probability per sequence"):
        stats_from_sequences(seqs, skip=[0.3])


@pytest.mark.parametrize("skip", [0.0, 0.3])
def test_time_reversal_target_statistics_are_those_of_the_drawn_mixture(seqs: list[CachedSequence], skip: float) -> None:
    """With reverse, half the drawn pairs are played backwards: the statistics are those of both halves."""
    _, mixed = stats_from_sequences(seqs, stride=1, skip=skip, reverse=True)
    ds = PairDataset(seqs, *stats_from_sequences(seqs, stride=1), skip=skip, reverse=True)
    values, weights = [], []
    for i in range(len(ds)):
        for backwards in (False, True):
            values.append(ds.raw_target(i, reversed=backwards))
            weights.append((1 - skip if ds.can_skip(i) else 1.0) / 2)
            if ds.can_skip(i) and skip > 0:
                values.append(ds.raw_target(i, reversed=backwards, skipped=True))
                weights.append(skip / 2)
    v, w = np.array(values), np.array(weights)
    mean = (w[:, None] * v).sum(0) / w.sum()
    np.testing.assert_allclose(mixed.mean, mean, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(mixed.std, np.sqrt((w[:, None] * (v - mean) ** 2).sum(0) / w.sum()), rtol=1e-10)
    # the forward steps of the two halves cancel: the mean forward motion is about 0
    assert abs(mixed.mean[5]) < 0.05 < stats_from_sequences(seqs, stride=1)[1].mean[5]
    # a one-frame sequence has no pair to reverse; it is refused by the dataset, not here
    stats_from_sequences([*seqs, _sequence("02", 1)], stride=1, reverse=True)


def test_static_pair_is_one_frame_twice_with_the_identity_as_target(seqs: list[CachedSequence]) -> None:
    image_stats, target_stats = stats_from_sequences(seqs, stride=1)
    ds = PairDataset(seqs, image_stats, target_stats, flip=True, reverse=True, skip=0.5, static=0.25)
    # pair 5 is frames 1, 2 of sequence 01: static, frame 1 twice, whatever else was drawn
    for flipped, reversed, skipped in [(False, False, False), (True, True, True)]:
        pair, target = ds.item(5, flipped, reversed, None, skipped, static=True)
        assert torch.equal(pair[0], pair[1])
        plain, _ = ds.item(5, flipped, reversed)
        assert torch.equal(pair[0], plain[1] if reversed else plain[0])
        np.testing.assert_allclose(target.numpy(), (-target_stats.mean / target_stats.std).astype(np.float32))
        assert np.array_equal(ds.raw_target(5, flipped, reversed, skipped, static=True), np.zeros(6))
    # photometric draws still differ between the two copies
    photometric = np.array([[0.1, 0.0], [-0.1, 0.05]])
    pair, _ = ds.item(5, photometric=photometric, static=True)
    assert not torch.equal(pair[0], pair[1])
    # drawn with probability static, last, and the batch draws what the items draw
    _assert_drawn_and_batched(ds, 4, 400, (60, 140))
    with pytest.raises(DataError, match="static is a probability"):
        PairDataset(seqs, image_stats, target_stats, static=-0.5)
    # the statistics of the mixture: the pairs weighted 1 - q, the identity q
    _, mixed = stats_from_sequences(seqs, stride=1, skip=0.5, reverse=True, static=0.25)
    _, moving = stats_from_sequences(seqs, stride=1, skip=0.5, reverse=True)
    _, plain_stats = stats_from_sequences(seqs, stride=1)
    np.testing.assert_allclose(mixed.mean, 0.75 * moving.mean, atol=1e-12)
    np.testing.assert_allclose(mixed.std ** 2, 0.75 * (moving.std ** 2 + moving.mean ** 2) - mixed.mean ** 2, rtol=1e-10)
    _, only_static = stats_from_sequences(seqs, stride=1, static=0.25)
    np.testing.assert_allclose(only_static.mean, 0.75 * plain_stats.mean, atol=1e-12)


def test_photometric_changes_each_frame_and_not_the_label(seqs: list[CachedSequence]) -> None:
    image_stats, target_stats = stats_from_sequences(seqs, stride=1)
    ds = PairDataset(seqs, image_stats, target_stats, photometric=0.2)
    plain, target = ds.item(2)
    jitter = np.array([[0.1, -0.2], [-0.05, 0.15]])  # (gain - 1, offset) of each frame
    changed, same_target = ds.item(2, photometric=jitter)
    for f in range(2):
        np.testing.assert_allclose(changed[f].numpy(), plain[f].numpy() * (1 + jitter[f, 0]) + jitter[f, 1],
                                   rtol=1e-5, atol=1e-5)
    assert torch.equal(target, same_target)
    torch.manual_seed(0)
    draws = np.stack([ds._draw()[2] for _ in range(100)])
    assert draws.shape == (100, 2, 2) and np.abs(draws).max() <= 0.2
    torch.manual_seed(7)  # batch() draws the same augmentation as the items, in the same order
    items = torch.utils.data.default_collate([ds[i] for i in (0, 3, 5)])
    torch.manual_seed(7)
    pairs, targets = ds.batch([0, 3, 5])
    assert torch.equal(pairs, items[0]) and torch.equal(targets, items[1])


def test_no_pair_straddles_a_border(seqs: list[CachedSequence]) -> None:
    image_stats, target_stats = stats_from_sequences(seqs)
    ds = PairDataset(seqs, image_stats, target_stats)
    located = [ds.locate(i) for i in range(len(ds))]
    assert located == [(0, 0), (0, 1), (0, 2), (0, 3), (1, 0), (1, 1), (1, 2)]
    assert ds.locate(-1) == (1, 2)
    with pytest.raises(IndexError):
        ds.locate(len(ds))
    for i, (k, t) in enumerate(located):
        z = ds[i][0].numpy() * image_stats.std + image_stats.mean
        np.testing.assert_allclose(z, seqs[k].frames[t : t + 2], atol=1e-3)


def test_stats_from_sequences_matches_a_direct_computation(seqs: list[CachedSequence]) -> None:
    image_stats, target_stats = stats_from_sequences(seqs, stride=2)
    picked = np.concatenate([s.frames[::2].ravel() for s in seqs]).astype(np.float64)
    assert image_stats.mean == pytest.approx(picked.mean(), rel=1e-12)
    assert image_stats.std == pytest.approx(picked.std(), rel=1e-12)
    vectors = np.concatenate([relative_targets(s.poses) for s in seqs])
    np.testing.assert_allclose(target_stats.mean, vectors.mean(axis=0))
    np.testing.assert_allclose(target_stats.std, vectors.std(axis=0))
    with pytest.raises(DataError, match="no ground-truth poses"):
        stats_from_sequences([_sequence("09", 3, poses=False)])


def test_prediction_without_poses() -> None:
    seq = _sequence("11", 4, poses=False)
    stats = ImageStats(100.0, 50.0)
    ds = PairDataset([seq], stats, None)
    assert not ds.has_targets and len(ds) == 3
    pair, target = ds[2]
    assert pair.shape == (2, H, W) and torch.equal(target, torch.zeros(6))
    with pytest.raises(DataError, match="no ground-truth poses"):
        PairDataset([seq], stats, TargetStats(np.zeros(6), np.ones(6)))
    with pytest.raises(DataError, match="at least 2"):
        PairDataset([_sequence("12", 1, poses=False)], stats, None)


def test_flipped_target_equals_target_of_mirrored_poses(seqs: list[CachedSequence]) -> None:
    image_stats, target_stats = stats_from_sequences(seqs)
    ds = PairDataset(seqs, image_stats, target_stats)
    for i in range(len(ds)):
        k, t = ds.locate(i)
        mirrored = MIRROR @ seqs[k].poses @ MIRROR
        expected = relative_targets(mirrored)[t]
        np.testing.assert_allclose(ds.raw_target(i, flipped=True), expected, atol=1e-12)
        _, target = ds.item(i, flipped=True)
        np.testing.assert_allclose(target.numpy(), target_stats.normalize(expected), rtol=1e-5, atol=1e-5)
    assert FLIP_SIGNS.tolist() == [-1, 1, -1, -1, 1, 1]


def test_flipped_image_is_what_a_mirrored_camera_sees() -> None:
    """A 3-D point X projects to u; its mirror (-X, Y, Z) must land at the mirrored image's bright column."""
    seq = _sequence("00", 2)
    cx = seq.principal_point_x()
    assert cx == pytest.approx((607.1928 + 0.5) * W / 1241 - 0.5)
    fx = KITTI_P0[0, 0] * W / 1241
    point = np.array([-3.0, 0.5, 20.0])
    u = fx * point[0] / point[2] + cx
    u_mirrored = fx * -point[0] / point[2] + cx
    frames = np.zeros((2, H, W), np.float32)
    col = int(round(u))
    frames[:, :, col] = 1.0
    out = mirror_frames(frames, cx)
    centroid = (out[0].sum(axis=0) * np.arange(W)).sum() / out[0].sum()
    assert centroid == pytest.approx(u_mirrored + (col - u) * -1, abs=1e-4)
    assert out[0].sum() == pytest.approx(frames[0].sum(), rel=1e-5)
    # a plain fliplr would put it elsewhere: KITTI's principal point is off centre
    naive = (W - 1) - col
    assert abs(centroid - naive) > 1.0


def test_mirror_twice_is_identity_away_from_the_borders() -> None:
    rng = np.random.default_rng(3)
    frames = rng.normal(size=(2, H, W)).astype(np.float32)
    cx = 57.0  # an integer 2*cx shifts whole pixels: exact, no interpolation
    twice = mirror_frames(mirror_frames(frames, cx), cx)
    np.testing.assert_array_equal(twice[..., : 2 * int(cx) + 1], frames[..., : 2 * int(cx) + 1])
    once = mirror_frames(frames, cx)
    np.testing.assert_array_equal(once[..., 10], frames[..., 2 * 57 - 10])
    assert np.all(once[..., 2 * 57 + 1 :] == 0)


def test_random_flip_flips_about_half(seqs: list[CachedSequence]) -> None:
    image_stats, target_stats = stats_from_sequences(seqs)
    ds = PairDataset(seqs, image_stats, target_stats, flip=True)
    plain, mirrored = ds.item(0, False)[1], ds.item(0, True)[1]
    torch.manual_seed(0)
    flips = [bool(torch.allclose(ds[0][1], mirrored)) for _ in range(200)]
    assert 60 < sum(flips) < 140
    assert not torch.allclose(plain, mirrored)
    assert not any(torch.allclose(PairDataset(seqs, image_stats, target_stats)[0][1], mirrored) for _ in range(20))


def test_dataloader_over_a_memmapped_cache(tmp_path: Path) -> None:
    settings = PreprocessSettings(width=W, height=H)
    root = make_kitti(tmp_path / "data", "00", n=6)
    make_kitti(root, "01", n=5, seed=1)
    seqs = [build_cache(root, n, cache_dir=tmp_path / "cache", settings=settings, workers=1, progress=False)
            for n in ("00", "01")]
    image_stats, target_stats = stats_from_sequences(seqs)
    ds = PairDataset(seqs, image_stats, target_stats, flip=True)
    blob = pickle.dumps(ds)  # as sent to spawned DataLoader workers
    assert len(blob) < 200_000  # the memmaps travel as paths
    copy = pickle.loads(blob)
    assert isinstance(copy.sequences[1].frames, np.memmap)
    assert torch.equal(copy.item(7, True)[0], ds.item(7, True)[0])
    batches = list(DataLoader(ds, batch_size=4, shuffle=True))
    assert sum(b[0].shape[0] for b in batches) == len(ds) == 9
    assert batches[0][0].shape == (4, 2, H, W) and batches[0][1].shape == (4, 6)


@needs_kitti
def test_real_cached_pairs(tmp_path: Path) -> None:
    seq = build_cache(KITTI, "07", cache_dir=tmp_path / "cache", workers=2, progress=False)
    image_stats, target_stats = stats_from_sequences([seq], stride=10)
    assert 60 < image_stats.mean < 160 and 30 < image_stats.std < 100
    ds = PairDataset([seq], image_stats, target_stats)
    pair, target = ds[100]
    assert pair.shape == (2, 360, 1200) and abs(float(pair.mean())) < 1.0
    assert seq.principal_point_x() == pytest.approx((601.8873 + 0.5) * 1200 / 1226 - 0.5)
    flipped, _ = ds.item(100, flipped=True)
    # shift of 2 cx - (W - 1) = -20.8 pixels: the last 20 columns come from outside the image
    assert torch.all(flipped[..., -20:] == 0) and not torch.any(flipped[..., -21] == 0)


# ---------------------------------------------------------------- splits


def test_split_presets() -> None:
    paper = get_split("paper")
    assert paper.train == ["00", "02", "04", "05", "06", "08", "09"] and paper.val == ["10"] and paper.test == ["03", "07"]
    subset = get_split("shared-subset")
    assert (subset.train, subset.val, subset.test) == (["00", "02", "05"], ["07"], ["07"])
    assert subset.sequences == ["00", "02", "05", "07"]
    subset.train.append("99")
    assert get_split("shared-subset").train == ["00", "02", "05"]
    assert set(SPLITS) == {"paper", "shared-subset", "synthetic", "loo-00", "loo-02", "loo-05", "loo-07"}
    for out in ("00", "02", "05", "07"):  # leave one sequence of the shared subset out
        loo = get_split(f"loo-{out}")
        assert loo.val == loo.test == [out] and sorted(loo.train + [out]) == ["00", "02", "05", "07"]


def test_split_errors(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="unknown split 'nope'; choose one of paper, shared-subset, loo-00, "
                                        "loo-02, loo-05, loo-07, synthetic, or write one out"):
        get_split("nope")
    with pytest.raises(DataError, match="give its root"):
        get_split("synthetic")
    make_kitti(tmp_path, "00", n=2)
    with pytest.raises(DataError, match="at least 2 sequences"):
        get_split("synthetic", tmp_path)
    with pytest.raises(DataError, match=r"needs sequence\(s\) 02, 05, 07, missing in .*sequences"):
        get_split("shared-subset", tmp_path)


def test_split_written_out(tmp_path: Path) -> None:
    split = get_split("train=00, 02,05:val=07")
    assert (split.train, split.val, split.test) == (["00", "02", "05"], ["07"], ["07"])
    split = get_split("val=05:train=00,04:test=07,05")
    assert (split.train, split.val, split.test) == (["00", "04"], ["05"], ["07", "05"])
    for text, words in (("train=00", "needs train=... and val=..."), ("train=00:val=", "is not one of"),
                        ("train=00:vla=02", "'vla=02' is not one of"), ("train=00:val=02:val=03", "'val=03'"),
                        ("train=00,02:val=02", r"sequence\(s\) 02 both train and validate")):
        with pytest.raises(DataError, match=words):
            get_split(text)
    for name in ("00", "04"):
        make_kitti(tmp_path, name, n=2)
    assert get_split("train=00:val=04", tmp_path).train == ["00"]
    with pytest.raises(DataError, match=r"needs sequence\(s\) 07, missing in"):
        get_split("train=00,04:val=07", tmp_path)


def test_synthetic_split_from_folder(tmp_path: Path) -> None:
    for name in ("00", "01", "02", "10"):
        make_kitti(tmp_path, name, n=2)
    split = get_split("synthetic", tmp_path)
    assert (split.train, split.val, split.test) == (["00", "01", "02"], ["10"], ["10"])


@needs_kitti
def test_splits_against_the_shared_subset() -> None:
    assert get_split("shared-subset", KITTI).train == ["00", "02", "05"]
    with pytest.raises(DataError, match=r"04, 06, 08, 09, 10, 03, missing in"):
        get_split("paper", KITTI)

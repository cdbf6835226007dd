"""Augmentation on sample arrays: flips move every map together, photometric jitter touches the
gray channel only, stays in [0,1] and is a function of (seed, epoch, index) alone."""

from __future__ import annotations

import numpy as np
import pytest

from spdnn_compiler.runtime.data.augment import augment_batch, flips

H, W = 12, 20


def _batch(count: int) -> dict[str, np.ndarray]:
    """A batch whose gray channel is a left-to-right ramp and whose maps are all distinct."""
    rng = np.random.default_rng(0)
    ramp = np.linspace(0.1, 0.9, W, dtype=np.float32)[None, :].repeat(H, 0)
    gray = np.stack([ramp + 0.05 * b / count for b in range(count)])  # (B,H,W)
    seg = rng.integers(0, 11, (count, H, W)).astype(np.float32) / 10
    depth = rng.uniform(0, 80, (count, 1, H, W)).astype(np.float32)
    return {
        "input": np.stack([gray, seg], axis=1),  # (B,2,H,W)
        "target": rng.uniform(0, 1, (count, 1, H, W)).astype(np.float32),
        "target_valid": rng.random((count, 1, H, W)) < 0.7,
        "depth": depth,
        "valid": depth > 20,
    }


def _copy(batch: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {k: v.copy() for k, v in batch.items()}


def test_random_flips_move_every_map_together() -> None:
    base = _batch(32)
    out = _copy(base)
    applied = augment_batch(out, range(32), "random", seed=5, epoch=2, count=32)
    for b in range(32):
        h, v = np.random.Generator(np.random.PCG64([5, 2, b])).random(2) < 0.5  # today's rule
        assert tuple(applied[b]) == (h, v)
        for key in base:
            expected = base[key][b]
            expected = expected[..., ::-1] if h else expected
            expected = expected[..., ::-1, :] if v else expected
            assert np.array_equal(out[key][b], expected), (b, key)
    assert applied[:, 0].any() and applied[:, 1].any() and not applied.all()


def test_photometric_jitters_the_gray_channel_only() -> None:
    base = _batch(64)
    out = _copy(base)
    applied = augment_batch(out, range(64), "photometric", seed=1, epoch=0, count=64)
    assert not applied[:, 1].any() and 10 < applied[:, 0].sum() < 54  # hflip p = 0.5, no vflip
    for b in range(64):
        hflip = bool(applied[b, 0])
        for key in ("target", "target_valid", "depth", "valid"):
            expected = base[key][b][..., ::-1] if hflip else base[key][b]
            assert np.array_equal(out[key][b], expected), (b, key)
        seg = base["input"][b, 1][..., ::-1] if hflip else base["input"][b, 1]
        assert np.array_equal(out["input"][b, 1], seg)
        # the jitter is monotonic: the ramp still rises left to right unless it was flipped
        slope = np.mean(out["input"][b, 0][:, -4:]) - np.mean(out["input"][b, 0][:, :4])
        assert (slope < 0) == hflip, b
    gray = out["input"][:, 0]
    assert 0.0 <= gray.min() and gray.max() <= 1.0
    unflipped = ~applied[:, 0]
    changed = np.abs(gray[unflipped] - base["input"][unflipped, 0]).max(axis=(1, 2))
    assert (changed > 1e-3).all()  # every item is jittered


def test_photometric_is_a_function_of_seed_epoch_index() -> None:
    base = _batch(8)
    runs = []
    for _ in range(2):
        out = _copy(base)
        augment_batch(out, range(8), "photometric", seed=3, epoch=4, count=8)
        runs.append(out["input"])
    assert np.array_equal(runs[0], runs[1])
    one_by_one = []
    for b in range(8):  # a batch equals its items one at a time
        item = {k: v[b : b + 1].copy() for k, v in base.items()}
        augment_batch(item, [b], "photometric", seed=3, epoch=4, count=8)
        one_by_one.append(item["input"][0])
    np.testing.assert_allclose(np.stack(one_by_one), runs[0], atol=1e-6)
    other = _copy(base)
    augment_batch(other, range(8), "photometric", seed=3, epoch=5, count=8)
    assert not np.allclose(other["input"], runs[0])


@pytest.mark.parametrize("mode", ["none", "expand"])
def test_modes_without_randomness(mode: str) -> None:
    base = _batch(3)
    out = _copy(base)
    indices = [0, 4, 8, 11] if mode == "expand" else [0, 1, 2]
    rows = {k: v[[i % 3 for i in indices]] for k, v in base.items()}
    applied = augment_batch(rows, indices, mode, seed=0, epoch=9, count=3)
    expected = [flips(mode, 0, 9, i, 3) for i in indices]
    assert [tuple(f) for f in applied] == expected
    if mode == "expand":
        assert expected == [(False, False), (True, False), (False, True), (True, True)]
        assert np.array_equal(rows["target"][3], base["target"][2][..., ::-1, ::-1])
    else:
        assert all(np.array_equal(rows[k], out[k]) for k in base)

"""The torch Dataset: shapes, channels, normalisation, flips, DataLoader workers, bad files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from spdnn_compiler.errors import DataError
from spdnn_compiler.runtime.data import camera, io
from spdnn_compiler.runtime.data.dataset import DepthDataset


def _all_names(root: Path) -> list[str]:
    split = json.loads((root / "manifest.json").read_text())["split"]
    return sorted(split["train"] + split["val"] + split["test"])


@pytest.fixture
def train(synth_dir: Path) -> DepthDataset:
    return DepthDataset(synth_dir, split="train", inputs="gray+seg", target="post")


def test_item_shapes_and_ranges(train: DepthDataset) -> None:
    item = train[0]
    assert item["input"].shape == (2, 80, 264) and item["input"].dtype == torch.float32
    assert 0.0 <= float(item["input"].min()) and float(item["input"].max()) <= 1.0
    for key in ("target", "target_valid", "depth", "valid"):
        assert item[key].shape == (1, 80, 264)
    assert item["target_valid"].dtype == torch.bool
    assert float(item["target"].max()) <= 1.0
    assert bool(item["target_valid"].all())  # post is dense
    assert train.channels == 2


def test_target_is_normalised_depth_and_inverts(synth_dir: Path) -> None:
    data = DepthDataset(synth_dir, split="train", target="exact", size=(64, 212))
    item = data[0]
    exact = io.read_png16(synth_dir / "depth" / f"{item['name']}.png")  # full size = item size
    target = item["target"][0].numpy()
    np.testing.assert_allclose(target, np.clip(exact / 80.0, 0, 1), rtol=1e-6)
    back = camera.denormalise_depth(target)
    near = (exact > 0) & (exact <= 80)
    np.testing.assert_allclose(back[near], exact[near], rtol=1e-6)
    np.testing.assert_array_equal(item["depth"][0].numpy(), exact)
    np.testing.assert_array_equal(item["valid"][0].numpy(), exact > 0)
    assert data.channels == 1 and item["input"].shape == (1, 64, 212)


def test_raw_target_keeps_its_holes(synth_dir: Path) -> None:
    data = DepthDataset(synth_dir, split="train", target="raw", size=(64, 212))
    item = data[0]
    disp = io.read_png16(synth_dir / "disp_raw" / f"{item['name']}.png")
    np.testing.assert_array_equal(item["target_valid"][0].numpy(), disp > 0)
    calib = data.source.calib(item["name"])  # each synth sample has its own rig
    fb = calib.focal * calib.baseline
    ok = disp > 0
    expected = np.clip(fb / disp[ok] / 80.0, 0, 1)
    np.testing.assert_allclose(item["target"][0].numpy()[ok], expected, rtol=1e-5)
    assert (item["target"][0].numpy()[~ok] == 0).all()


def test_lidar_truth_samples_the_exact_depth(synth_dir: Path) -> None:
    item = DepthDataset(synth_dir, split="train", truth="lidar", size=(64, 212))[0]
    exact = io.read_png16(synth_dir / "depth" / f"{item['name']}.png")
    lidar, valid = item["depth"][0].numpy(), item["valid"][0].numpy()
    assert valid.any() and (valid <= (exact > 0)).all()
    np.testing.assert_array_equal(lidar[valid], exact[valid])
    rig = camera.Rig.kitti(64, 212)
    top = round(rig.cy - rig.focal * np.tan(np.deg2rad(2.0)))  # the +2 deg laser
    assert not valid[: top - 1].any()  # nothing above the top laser (lines curve downwards)


def test_expand_gives_the_four_flips(synth_dir: Path) -> None:
    base = DepthDataset(synth_dir, split="train", inputs="gray+seg")
    big = DepthDataset(synth_dir, split="train", inputs="gray+seg", augment="expand")
    n = len(base)
    assert len(big) == 4 * n
    plain = base[0]
    for k, dims in enumerate([(), (-1,), (-2,), (-2, -1)]):
        item = big[k * n]
        assert item["name"] == plain["name"]
        for key in ("input", "target", "depth", "valid"):
            expected = plain[key].flip(dims) if dims else plain[key]
            assert torch.equal(item[key], expected), (k, key)


def test_random_flips_are_seeded(synth_dir: Path) -> None:
    a = DepthDataset(synth_dir, split="val", augment="random", seed=3)
    b = DepthDataset(synth_dir, split="val", augment="random", seed=3)
    flips_a = [a._flip(i) for i in range(64)]
    assert flips_a == [b._flip(i) for i in range(64)]
    assert len(set(flips_a)) == 4  # all four combinations occur
    a.set_epoch(1)
    assert [a._flip(i) for i in range(64)] != flips_a


def test_dataloader_with_workers(synth_dir: Path) -> None:
    data = DepthDataset(synth_dir, split="train", target="raw", augment="expand")
    loader = DataLoader(data, batch_size=4, num_workers=2, shuffle=False)
    batches = list(loader)
    assert sum(b["input"].shape[0] for b in batches) == len(data)
    assert batches[0]["target"].shape[1:] == (1, 80, 264)


def test_bad_files(synth_copy: Path) -> None:
    (synth_copy / "disp_raw" / "000000_10.png").unlink()
    names = _all_names(synth_copy)
    with pytest.raises(DataError, match="not found") as info:
        for split in ("train", "val", "test"):
            DepthDataset(synth_copy, split=split, target="raw")
    assert "000000_10.png" in str(info.value)
    kept = sum(
        len(DepthDataset(synth_copy, split=s, target="raw", skip_bad=True))
        for s in ("train", "val", "test")
    )
    assert kept == len(names) - 1
    # A corrupt image fails when read, naming the file.
    train = DepthDataset(synth_copy, split="train", target="post")
    (synth_copy / "image_2" / f"{train.names[0]}.png").write_bytes(b"not a png")
    with pytest.raises(DataError, match="corrupt") as info:
        train[0]
    assert train.names[0] in str(info.value)
    with pytest.raises(DataError, match="unknown split"):
        DepthDataset(synth_copy, split="holdout")

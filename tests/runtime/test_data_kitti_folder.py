"""``data targets``/``data stats`` and the Dataset on a real-KITTI-layout folder (no manifest)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from click.testing import CliRunner
from synth_fixture import SIZE

from spdnn_compiler.errors import DataError
from spdnn_compiler.runtime.data import camera, io, kitti, layout, sources
from spdnn_compiler.runtime.data.cli import data_group
from spdnn_compiler.runtime.data.dataset import DepthDataset

GT_FRACTION = 0.3  # KITTI's LIDAR ground truth covers roughly a third of the pixels


@pytest.fixture(scope="module")
def kitti_base(synth_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A KITTI 2015 ``training`` folder made from the synth set: images, sparse GT, calibration."""
    root = tmp_path_factory.mktemp("kitti") / "data_scene_flow" / "training"
    rng = np.random.Generator(np.random.PCG64(0))
    rig = camera.Rig.kitti(*SIZE)
    calib = kitti.StereoCalib(rig.focal, rig.baseline, rig.cx, rig.cy)
    for path in sorted((synth_dir / "image_2").glob("*_10.png")):
        for folder in ("image_2", "image_3"):
            (root / folder).mkdir(parents=True, exist_ok=True)
            shutil.copy(synth_dir / folder / path.name, root / folder / path.name)
        for folder in ("disp_occ_0", "disp_noc_0"):
            disp = io.read_png16(synth_dir / folder / path.name)
            keep = rng.random(disp.shape) < GT_FRACTION
            (root / folder).mkdir(exist_ok=True)
            io.write_png16(root / folder / path.name, np.where(keep, disp, 0.0))
        index = path.stem.split("_")[0]
        kitti.write_calib(root / "calib_cam_to_cam" / f"{index}.txt", calib, SIZE)
    return root


@pytest.fixture(scope="module")
def kitti_dir(kitti_base: Path) -> Path:
    """The KITTI folder with targets written by ``data targets``; tests must not modify it."""
    result = CliRunner().invoke(data_group, ["targets", str(kitti_base), "--jobs", "1"])
    assert result.exit_code == 0, result.output
    return kitti_base


def test_layout_detection_and_split(kitti_dir: Path) -> None:
    source = sources.open_source(kitti_dir.parent)  # the folder above training/ works too
    assert source.layout == "kitti" and source.root == kitti_dir
    names = sorted(p.stem for p in (kitti_dir / "image_2").glob("*.png"))
    assert source.names() == names
    assert source.split == layout.split_names(names, sources.KITTI_SPLIT_SEED)
    assert sorted(n for part in source.split.values() for n in part) == names
    assert [len(source.split[k]) for k in ("train", "val", "test")] == [3, 1, 0]
    assert source.target_folders == ("disp_raw", "disp_post")


def test_targets_written_and_resumable(kitti_dir: Path, tmp_path: Path) -> None:
    kitti_copy = shutil.copytree(kitti_dir, tmp_path / "training")  # a copy this test damages
    names = sources.open_source(kitti_dir).names()
    for folder in ("disp_raw", "disp_post"):
        for name in names:
            assert io.read_png16_raw(kitti_dir / folder / f"{name}.png").shape == SIZE
    assert not (kitti_dir / "lidar").exists()  # disp_occ_0 is the LIDAR ground truth
    runner = CliRunner()
    result = runner.invoke(data_group, ["targets", str(kitti_copy), "--jobs", "1"])
    assert result.exit_code == 0 and f"0 written, {len(names)} already there" in result.output
    (kitti_copy / "disp_post" / f"{names[1]}.png").unlink()
    bad = kitti_copy / "image_3" / f"{names[2]}.png"
    bad.write_bytes(bad.read_bytes()[:100])
    (kitti_copy / "disp_raw" / f"{names[2]}.png").unlink()
    result = runner.invoke(data_group, ["targets", str(kitti_copy), "--skip-bad", "--jobs", "1"])
    assert result.exit_code == 0, result.output
    assert "1 written, 2 already there, 1 skipped" in result.output
    assert (kitti_copy / "disp_post" / f"{names[1]}.png").is_file()
    result = runner.invoke(data_group, ["targets", str(kitti_copy), "--jobs", "2"])
    assert result.exit_code == 2 and str(bad) in result.output and "corrupt" in result.output
    assert not list(kitti_copy.rglob(".*.tmp*"))


def test_stats_against_the_sparse_ground_truth(kitti_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "q.json"
    result = CliRunner().invoke(data_group, ["stats", str(kitti_dir), "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert "4 samples (0 skipped)" in result.output and "Abs Rel" in result.output
    figures = json.loads(out.read_text())["targets"]
    raw, post = figures["raw"], figures["post"]
    assert post["coverage_pct"] > 99.0 and 50.0 < raw["coverage_pct"] < 99.0
    assert post["bad2_all_pct"] < raw["bad2_all_pct"] and post["d1_all_pct"] < raw["d1_all_pct"]
    assert 0.0 < post["abs_rel"] < 0.2
    result = CliRunner().invoke(data_group, ["stats", str(kitti_dir), "--split", "train"])
    assert result.exit_code == 0 and "3 samples" in result.output


def test_stats_without_targets_hints(kitti_base: Path, tmp_path: Path) -> None:
    bare = tmp_path / "training"
    shutil.copytree(kitti_base, bare, ignore=shutil.ignore_patterns("disp_raw", "disp_post"))
    result = CliRunner().invoke(data_group, ["stats", str(bare)])
    assert result.exit_code == 2 and "data targets" in result.output


def test_dataset_shapes_and_depth_from_disparity(kitti_dir: Path) -> None:
    data = DepthDataset(kitti_dir, split="train", inputs="gray", target="raw", truth="exact")
    assert len(data) == 3 and data.channels == 1
    item = data[0]
    assert item["input"].shape == (1, 80, 264) and item["target"].shape == (1, 80, 264)
    assert item["depth"].shape == (1, 80, 264) and item["valid"].dtype == torch.bool
    # At the native size nothing is resized: check depth = f·B/d by hand on one GT pixel.
    native = DepthDataset(kitti_dir, split="train", target="post", size=SIZE)[0]
    name = native["name"]
    raw = io.read_png16_raw(kitti_dir / "disp_occ_0" / f"{name}.png")
    v, u = np.argwhere(raw > 0)[len(np.argwhere(raw > 0)) // 2]
    calib = kitti.read_stereo_calib(kitti_dir / "calib_cam_to_cam" / f"{name[:6]}.txt")
    expected = calib.focal * calib.baseline / (raw[v, u] / 256.0)
    assert float(native["depth"][0, v, u]) == pytest.approx(expected, rel=1e-5)
    valid = native["valid"].float().mean().item()
    assert 0.1 < valid < GT_FRACTION + 0.05  # sparse ground truth
    assert native["target_valid"].float().mean().item() == 1.0  # post is dense


def test_gray_seg_needs_a_segmentation(kitti_dir: Path) -> None:
    with pytest.raises(DataError, match="segmentation") as info:
        DepthDataset(kitti_dir, split="train", inputs="gray+seg")
    assert info.value.hint and "inputs='gray'" in info.value.hint


def test_unknown_layout_names_the_folder(tmp_path: Path) -> None:
    (tmp_path / "pictures").mkdir()
    with pytest.raises(DataError, match="not a data folder") as info:
        sources.open_source(tmp_path)
    assert str(tmp_path) in str(info.value)
    assert info.value.hint and "image_2/" in info.value.hint and "manifest.json" in info.value.hint
    for command in ("targets", "stats"):
        result = CliRunner().invoke(data_group, [command, str(tmp_path)])
        assert result.exit_code == 2 and "calib_cam_to_cam/" in result.output
    with pytest.raises(DataError, match="not found"):
        DepthDataset(tmp_path / "missing")

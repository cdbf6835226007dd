"""``spdnnc eval --pred --gt-dir`` on sparse ground truth: matching, crops, file lists, caps.

The reference is monodepth2's ``compute_errors`` and its evaluation loop (mask, crop, median
scaling, clamping), written out here in numpy.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from spdnn_compiler.cli import main
from spdnn_compiler.errors import DataError
from spdnn_compiler.runtime.data.cli import data_group
from spdnn_compiler.runtime.data.io import read_png16, write_png16
from spdnn_compiler.runtime.infer.evalrecords import FolderEval, FolderInfo, read_eval_json
from spdnn_compiler.runtime.infer.lidar_eval import (
    SparseEval,
    crop_mask,
    evaluate_folders,
    read_file_list,
)


def _compute_errors(gt: np.ndarray, pred: np.ndarray) -> dict[str, float]:
    thresh = np.maximum((gt / pred), (pred / gt))
    return {
        "a1": (thresh < 1.25).mean(),
        "a2": (thresh < 1.25**2).mean(),
        "a3": (thresh < 1.25**3).mean(),
        "rmse_m": np.sqrt(((gt - pred) ** 2).mean()),
        "rmse_log": np.sqrt(((np.log(gt) - np.log(pred)) ** 2).mean()),
        "abs_rel": np.mean(np.abs(gt - pred) / gt),
        "sq_rel": np.mean(((gt - pred) ** 2) / gt),
    }


def _monodepth2(pred: np.ndarray, gt: np.ndarray, scale: bool, cap: float, crop: bool) -> dict:
    """monodepth2's evaluate_depth on one frame (depth in, no disparity; gt <= cap kept)."""
    h, w = gt.shape
    mask = (gt > 1e-3) & (gt <= cap)
    if crop:
        c = np.array([0.40810811 * h, 0.99189189 * h, 0.03594771 * w, 0.96405229 * w]).astype(
            np.int32
        )
        crop_m = np.zeros(mask.shape)
        crop_m[c[0] : c[1], c[2] : c[3]] = 1
        mask &= crop_m > 0
    p, g = pred[mask].astype(np.float64), gt[mask].astype(np.float64)
    if scale:
        p = p * np.median(g) / np.median(p)
    return _compute_errors(g, np.clip(p, 1e-3, cap))


def _sparse(shape: tuple[int, int], seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    gt = np.where(rng.random(shape) < 0.1, rng.uniform(2, 100, shape), 0.0)
    pred = np.clip(gt * rng.lognormal(0.1, 0.3, shape) + rng.uniform(1, 5, shape), 1, 200)
    return np.round(gt * 256) / 256, np.round(pred * 256) / 256  # as the PNGs store them


@pytest.mark.parametrize(
    ("scale", "cap", "crop"), [(False, 80.0, False), (True, 80.0, False), (True, 50.0, True)]
)
def test_folder_metrics_match_monodepth2(
    tmp_path: Path, scale: bool, cap: float, crop: bool
) -> None:
    gt, pred = _sparse((60, 200), 1)
    (tmp_path / "gt").mkdir()
    (tmp_path / "pred").mkdir()
    write_png16(tmp_path / "gt" / "f.png", gt)
    write_png16(tmp_path / "pred" / "f_depth.png", pred)
    options = SparseEval(median_scaling=scale, max_depth=cap, crop="garg" if crop else None)
    result = evaluate_folders(str(tmp_path / "pred"), str(tmp_path / "gt"), options)
    want = _monodepth2(pred, gt, scale, cap, crop)
    for key, value in want.items():
        assert result.metrics[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key


def test_crop_bounds_are_monodepth2s() -> None:
    h, w = 375, 1242
    crops = {
        "garg": (0.40810811, 0.99189189, 0.03594771, 0.96405229),
        "eigen": (0.3324324, 0.91351351, 0.0359477, 0.96405229),
    }
    for name, fractions in crops.items():
        t, b, left, r = (np.array(fractions) * [h, h, w, w]).astype(np.int32)
        mask = crop_mask((h, w), name)  # type: ignore[arg-type]
        rows, cols = np.nonzero(mask)
        assert (rows.min(), rows.max() + 1, cols.min(), cols.max() + 1) == (t, b, left, r)
        assert mask.sum() == (b - t) * (r - left)


def test_prediction_of_another_size_is_resized_to_the_ground_truth(tmp_path: Path) -> None:
    gt = np.zeros((40, 120))
    gt[10, 10], gt[30, 100] = 10.0, 20.0
    (tmp_path / "gt").mkdir()
    (tmp_path / "p").mkdir()
    write_png16(tmp_path / "gt" / "a.png", gt)
    write_png16(tmp_path / "p" / "a.png", np.full((20, 60), 12.5))  # constant: any resize keeps it
    result = evaluate_folders(str(tmp_path / "p"), str(tmp_path / "gt"))
    assert isinstance(result.info, FolderInfo) and result.info.resized == 1
    assert result.metrics["abs_rel"] == pytest.approx((2.5 / 10 + 7.5 / 20) / 2)


def _eigen_tree(root: Path) -> None:
    for drive, frame, depth in (("0002", 69, 10.0), ("0002", 70, 20.0), ("0005", 69, 30.0)):
        folder = root / f"2011_09_26/2011_09_26_drive_{drive}_sync/image_02/data"
        folder.mkdir(parents=True, exist_ok=True)
        write_png16(folder / f"{frame:010d}.png", np.full((8, 12), depth))


def test_eigen_file_list_and_matching_by_path(tmp_path: Path) -> None:
    gt, preds = tmp_path / "gt", tmp_path / "preds"
    _eigen_tree(gt)
    # predictions as `spdnnc predict DATE -r` names them: below the date folder, + _depth
    for drive, frame, depth in (("0002", 69, 10.0), ("0005", 69, 15.0), ("0002", 70, 20.0)):
        folder = preds / f"2011_09_26_drive_{drive}_sync/image_02/data"
        folder.mkdir(parents=True, exist_ok=True)
        write_png16(folder / f"{frame:010d}_depth.png", np.full((8, 12), depth))
    listed = tmp_path / "test_files.txt"
    listed.write_text(
        "2011_09_26/2011_09_26_drive_0002_sync 0000000069 l\n"
        "2011_09_26/2011_09_26_drive_0005_sync 69 l\n"
    )
    result = evaluate_folders(str(preds), str(gt), SparseEval(files=listed))
    assert result.images == 2  # frame 70 is not listed
    assert result.metrics["abs_rel"] == pytest.approx((0.0 + 0.5) / 2)
    whole = evaluate_folders(str(preds), str(gt))
    assert isinstance(whole.info, FolderInfo) and whole.info.missing_predictions == []
    assert whole.images == 3


def test_ambiguous_and_missing_names(tmp_path: Path) -> None:
    gt, flat = tmp_path / "gt", tmp_path / "flat"
    _eigen_tree(gt)
    flat.mkdir()
    write_png16(flat / "0000000069_depth.png", np.full((8, 12), 10.0))
    with pytest.raises(DataError, match="answers two ground truths"):
        evaluate_folders(str(flat), str(gt))
    listed = tmp_path / "list.txt"
    listed.write_text("2011_09_26/2011_09_26_drive_0009_sync 0000000001 l\n")
    with pytest.raises(DataError, match="1 of 1 listed frames have no ground truth"):
        evaluate_folders(str(flat), str(gt), SparseEval(files=listed))
    listed.write_text("a b\n")
    with pytest.raises(DataError, match="FOLDER FRAME") as error:
        read_file_list(listed)
    assert error.value.location is not None and error.value.location.line == 1
    listed.write_text("../../etc/passwd\n")
    with pytest.raises(DataError, match="relative path inside"):
        read_file_list(listed)


def test_lidar_end_to_end_on_exact_truth(tmp_path: Path) -> None:
    runner = CliRunner()
    ds, gt, preds = tmp_path / "ds", tmp_path / "gt", tmp_path / "preds"
    args = [
        "synth",
        "--out",
        str(ds),
        "--count",
        "2",
        "--size",
        "64x212",
        "--velodyne",
        "--jobs",
        "1",
    ]
    assert runner.invoke(data_group, args).exit_code == 0
    assert (
        runner.invoke(data_group, ["lidar", str(ds), "-o", str(gt), "--jobs", "1"]).exit_code == 0
    )
    preds.mkdir()
    for name in ("000000_10", "000001_10"):  # the exact rendered depth, twice too far
        depth = read_png16(ds / "depth" / f"{name}.png")
        write_png16(preds / f"{name}_depth.png", np.where(depth > 0, 2 * depth, 80.0))
    out = tmp_path / "m.json"
    command = ["eval", "--pred", str(preds), "--gt-dir", str(gt), "--json", str(out)]
    result = runner.invoke(main, command)
    assert result.exit_code == 0, result.output
    body = json.loads(out.read_text())
    assert body["images"] == 2 and sorted(body["per_image"]) == [
        "image_2/000000_10.png",
        "image_2/000001_10.png",
    ]
    # Doubled depth: Abs Rel 1 on every point nearer than 40 m; the cap clamps the rest.
    assert 0.5 < body["metrics"]["abs_rel"] <= 1.0 and body["metrics"]["a1"] < 0.5
    result = runner.invoke(main, [*command, "--median-scaling", "--crop", "eigen"])
    assert result.exit_code == 0, result.output
    scaled = json.loads(out.read_text())
    assert scaled["crop"] == "eigen" and scaled["median_scaling"] is True
    assert scaled["metrics"]["abs_rel"] < 0.05 and scaled["metrics"]["a1"] > 0.95
    typed = read_eval_json(out)  # the document read back typed, every key as written
    assert isinstance(typed, FolderEval) and typed.crop == "eigen" and typed.images == 2
    assert typed.given() == scaled
    refused = runner.invoke(main, ["eval", "x.pt", "--data", str(ds), "--crop", "garg"])
    assert refused.exit_code == 2 and "apply to --pred" in refused.output


def test_predictions_beside_their_photos_are_the_ones_scored(tmp_path: Path) -> None:
    """predict -o into the input folder leaves a.png (the photo) beside a_depth.png: eval --pred
    scores a_depth.png (and a_depth.npy over both)."""
    gt = tmp_path / "gt"
    gt.mkdir()
    write_png16(gt / "a.png", np.full((8, 12), 10.0))
    pred = tmp_path / "pred"
    pred.mkdir()
    write_png16(pred / "a.png", np.full((8, 12), 10.0))  # the "photo": a perfect score if read
    write_png16(pred / "a_depth.png", np.full((8, 12), 20.0))
    assert evaluate_folders(str(pred), str(gt)).metrics["abs_rel"] == pytest.approx(1.0)
    np.save(pred / "a_depth.npy", np.full((8, 12), 15.0, np.float32))
    assert evaluate_folders(str(pred), str(gt)).metrics["abs_rel"] == pytest.approx(0.5)

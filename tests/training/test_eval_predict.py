"""spdnnc eval (checkpoint and PNG folders) and spdnnc predict, checked against by-hand values."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from spdnn_compiler.cli import main
from spdnn_compiler.runtime.data.io import read_png16, write_png16
from spdnn_compiler.runtime.infer.metrics import METRIC_KEYS
from spdnn_compiler.runtime.infer.predict import BAR_WIDTH, colour_map

KEYS = "psnr mse rmse snr mae ssim uqi pcc abs_rel sq_rel rmse_m rmse_log a1 a2 a3".split()


def _ok(*args: str) -> str:
    result = CliRunner().invoke(main, list(args))
    assert result.exit_code == 0, result.output
    return result.output


def test_metric_keys_are_the_documented_ones() -> None:
    import re

    from helpers import ROOT

    documented = set(re.findall(r"`([a-z][a-z0-9_]*)`", (ROOT / "docs/metrics.md").read_text()))
    assert set(METRIC_KEYS) <= documented, set(METRIC_KEYS) - documented
    assert list(METRIC_KEYS) == KEYS  # and in the order of the JSON and the tables


def test_eval_checkpoint_prints_tables_and_json(
    tiny_run: Path, train_data: Path, tmp_path: Path
) -> None:
    out = tmp_path / "m.json"
    text = _ok("eval", str(tiny_run / "last.pt"), "--data", str(train_data), "--json", str(out))
    assert "PSNR (dB)" in text and "Abs Rel" in text and "d<1.25" in text
    body = json.loads(out.read_text())
    assert sorted(body["metrics"]) == sorted(KEYS)
    assert body["images"] == 2 and body["split"] == "test" and body["truth"] == "exact"
    per_image = list(body["per_image"].values())
    for key in ("mse", "abs_rel", "a1"):  # the mean is the mean over images
        assert body["metrics"][key] == pytest.approx(np.mean([r[key] for r in per_image]))
    lidar = tmp_path / "l.json"
    _ok(
        "eval",
        str(tiny_run / "last.pt"),
        "--data",
        str(train_data),
        "--truth",
        "lidar",
        "--json",
        str(lidar),
    )
    assert json.loads(lidar.read_text())["metrics"]["mse"] != body["metrics"]["mse"]


def _depth_dir(folder: Path, maps: dict[str, np.ndarray]) -> Path:
    folder.mkdir()
    for name, depth in maps.items():
        write_png16(folder / name, depth)
    return folder


def test_eval_png_folders_against_hand_computed_values(tmp_path: Path) -> None:
    gt = np.full((4, 6), 20.0, np.float32)
    gt[0, 0] = 0  # invalid pixel: ignored
    pred = np.full((4, 6), 40.0, np.float32)
    gt_dir = _depth_dir(tmp_path / "gt", {"a.png": gt, "b.png": gt})
    pred_dir = _depth_dir(tmp_path / "pred", {"a.png": gt.copy() + (gt == 0) * 7, "b.png": pred})
    out = tmp_path / "m.json"
    _ok("eval", "--pred", str(pred_dir), "--gt-dir", str(gt_dir), "--json", str(out))
    body = json.loads(out.read_text())
    perfect, off = body["per_image"]["a.png"], body["per_image"]["b.png"]
    assert perfect["mse"] == 0 and perfect["abs_rel"] == 0 and perfect["a1"] == 1
    # b: normalised 0.25 vs 0.5 everywhere: MSE 0.0625, MAE 0.25; depth doubled: Abs Rel 1.
    assert off["mse"] == pytest.approx(0.0625) and off["mae"] == pytest.approx(0.25)
    assert off["psnr"] == pytest.approx(10 * np.log10(1 / 0.0625))
    assert off["abs_rel"] == pytest.approx(1.0) and off["a3"] == 0.0
    assert off["pcc"] is None  # constant maps: undefined, not a crash
    assert body["metrics"]["mse"] == pytest.approx(0.0625 / 2)


def test_eval_folder_errors(tmp_path: Path) -> None:
    gt_dir = _depth_dir(tmp_path / "gt", {"a.png": np.zeros((4, 6), np.float32)})
    pred_dir = _depth_dir(tmp_path / "pred", {"a.png": np.ones((4, 6), np.float32)})
    result = CliRunner().invoke(main, ["eval", "--pred", str(pred_dir), "--gt-dir", str(gt_dir)])
    assert result.exit_code == 2 and "no valid pixel" in result.output
    result = CliRunner().invoke(main, ["eval", "--pred", str(pred_dir)])
    assert result.exit_code == 2 and "--gt-dir" in result.output


@pytest.mark.parametrize("bits", [8, 16])
def test_predict_full_size_images(tiny_run: Path, tmp_path: Path, bits: int) -> None:
    from skimage import data

    photo = data.camera()[:300, :500]  # 8-bit gray, not the model's 32x96 nor its aspect
    image = photo if bits == 8 else photo.astype(np.uint16) * 257
    path = tmp_path / f"cam{bits}.png"
    cv2.imwrite(str(path), image)
    _ok("predict", str(tiny_run / "last.pt"), str(path), "-o", str(tmp_path / "out"), "--engine",
        "torch")  # fmt: skip
    depth = read_png16(tmp_path / "out" / f"cam{bits}_depth.png")
    assert depth.shape == (300, 500) and depth.min() > 0 and depth.max() <= 80
    colour = cv2.imread(str(tmp_path / "out" / f"cam{bits}_color.png"))
    assert colour.shape == (300, 500 + BAR_WIDTH, 3)


def test_predict_bilinear_matches_plain_resize(tiny_run: Path, tmp_path: Path) -> None:
    import torch

    from spdnn_compiler.runtime.data.inputs import model_input
    from spdnn_compiler.runtime.infer.predict import read_image
    from spdnn_compiler.runtime.model.load import load_for_inference

    path = tmp_path / "img.png"
    cv2.imwrite(str(path), (np.arange(64 * 192) % 251).reshape(64, 192).astype(np.uint8))
    _ok(
        "predict",
        str(tiny_run / "last.pt"),
        str(path),
        "-o",
        str(tmp_path / "o"),
        "--upsample",
        "bilinear",
        "--engine",
        "torch",
    )
    loaded = load_for_inference([str(tiny_run / "last.pt")])
    with torch.inference_mode():
        x = torch.from_numpy(model_input(read_image(path), None, loaded.size)[None])
        small = loaded.model(x)[0, 0].numpy() * 80
    expected = cv2.resize(small, (192, 64), interpolation=cv2.INTER_LINEAR)
    got = read_png16(tmp_path / "o" / "img_depth.png")
    assert np.abs(got - expected).max() <= 1 / 256 + 1e-4  # the PNG's 1/256 m quantisation


def test_colour_map_is_red_near_blue_far() -> None:
    depth = np.array([[1.0, 79.0]], np.float32).repeat(20, axis=0)
    rgb = colour_map(depth)
    near, far = rgb[10, 0].astype(int), rgb[10, 1].astype(int)
    assert near[0] > near[2] and far[2] > far[0]


def test_flip_averaged_is_the_mean_with_the_mirrored_run() -> None:
    import torch

    from spdnn_compiler.runtime.infer.evaluate import flip_averaged

    x = torch.arange(2 * 1 * 3 * 4, dtype=torch.float32).reshape(2, 1, 3, 4)
    ramp = torch.linspace(0, 1, 4)  # a position-dependent "model": mirroring changes its output

    def run(t: torch.Tensor) -> torch.Tensor:
        return t * ramp

    expected = 0.5 * (x * ramp + x * ramp.flip(0))
    assert torch.allclose(flip_averaged(run, x), expected)
    assert torch.equal(flip_averaged(lambda t: t * 2, x), x * 2)  # equivariant: unchanged


def test_eval_flip_average_equals_evaluating_the_mirror_averaged_model(
    tiny_run: Path, train_data: Path, tmp_path: Path
) -> None:
    import torch

    from spdnn_compiler.runtime.infer.evaluate import evaluate_model
    from spdnn_compiler.runtime.model.load import load_for_inference

    out = tmp_path / "f.json"
    _ok("eval", str(tiny_run / "last.pt"), "--data", str(train_data), "--flip-average",
        "--json", str(out))  # fmt: skip
    body = json.loads(out.read_text())
    assert body["flip_average"] is True
    loaded = load_for_inference([str(tiny_run / "last.pt")], None)

    class Mirrored(torch.nn.Module):
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return 0.5 * (loaded.model(x) + loaded.model(x.flip(-1)).flip(-1))

    ref = evaluate_model(Mirrored(), str(train_data), inputs=loaded.inputs.value,
                         size=loaded.size)  # fmt: skip
    for key in ("mse", "ssim", "abs_rel", "a1"):
        assert body["metrics"][key] == pytest.approx(ref.metrics[key], rel=1e-5)
    plain = evaluate_model(loaded.model, str(train_data), inputs=loaded.inputs.value,
                           size=loaded.size)  # fmt: skip
    assert plain.metrics["mse"] != pytest.approx(body["metrics"]["mse"], rel=1e-6)
    refused = CliRunner().invoke(main, ["eval", "--pred", str(tmp_path), "--gt-dir",
                                        str(tmp_path), "--flip-average"])  # fmt: skip
    assert refused.exit_code == 2 and "--flip-average needs a CHECKPOINT" in refused.output
    both = CliRunner().invoke(main, ["eval", str(tiny_run / "last.pt"), "--data", str(train_data),
                                     "--flip-average", "--photometric"])  # fmt: skip
    assert both.exit_code == 2 and "drop --flip-average" in both.output

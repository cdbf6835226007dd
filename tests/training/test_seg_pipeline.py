"""predict with a gray+seg model: no --seg runs the shipped segmenter first; --seg DIR takes the
maps by image name. The segmenter here is a tiny one trained in the test (1 epoch), shipped
through $SPDNNC_WEIGHTS beside the shipped paper-gray-seg; the reference map is its logits'
argmax, computed by hand and resized with OpenCV's nearest neighbour."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from conftest import spdnnc
from PIL import Image

from spdnn_compiler.runtime.data.inputs import model_input
from spdnn_compiler.runtime.model.load import load_for_inference
from spdnn_compiler.runtime.model.shipped import SEGMENTER, shipped_path

pytestmark = pytest.mark.skipif(
    shipped_path("paper-gray-seg") is None, reason="weights/paper-gray-seg.pt not present"
)


@pytest.fixture(scope="module")
def weights(tmp_path_factory: pytest.TempPathFactory, tiny_segmenter: Path) -> Path:
    """A weights folder: the shipped paper-gray-seg and a tiny trained segmenter."""
    folder = tmp_path_factory.mktemp("seg") / "weights"
    folder.mkdir()
    shutil.copy(tiny_segmenter, folder / f"{SEGMENTER}.pt")
    shipped = shipped_path("paper-gray-seg")
    assert shipped is not None
    shutil.copy(shipped, folder / "paper-gray-seg.pt")
    return folder


def _photo(path: Path) -> np.ndarray:
    rng = np.random.default_rng(2)
    rows = np.linspace(230, 40, 60)[:, None] * np.ones((1, 180))
    pixels = np.clip(rows + rng.normal(0, 12, rows.shape), 0, 255).astype(np.uint8)
    Image.fromarray(pixels).save(path)
    return pixels


def _labels(weights: Path, gray: np.ndarray) -> np.ndarray:
    net = load_for_inference([str(weights / f"{SEGMENTER}.pt")]).model
    x = torch.from_numpy(model_input(gray, None, (32, 96))[None])
    with torch.no_grad():
        ids = net(x)[0].argmax(0).numpy().astype(np.uint8)
    return cv2.resize(ids, (gray.shape[1], gray.shape[0]), interpolation=cv2.INTER_NEAREST)


def test_no_seg_runs_the_segmenter_then_depth(tmp_path: Path, weights: Path) -> None:
    env = {**os.environ, "SPDNNC_WEIGHTS": str(weights)}
    pixels = _photo(tmp_path / "photo.png")
    auto = spdnnc(
        "predict",
        "paper-gray-seg",
        str(tmp_path / "photo.png"),
        "-o",
        str(tmp_path / "auto"),
        "--no-colour",
        env=env,
    )
    assert f"segmenting with {SEGMENTER}" in auto.stderr
    maps = tmp_path / "maps"
    maps.mkdir()
    Image.fromarray(_labels(weights, pixels.astype(np.float32) / 255)).save(maps / "photo.png")
    by_file = spdnnc(
        "predict",
        "paper-gray-seg",
        str(tmp_path / "photo.png"),
        "--seg",
        str(maps / "photo.png"),
        "-o",
        str(tmp_path / "file"),
        "--no-colour",
        env=env,
    )
    assert "segmenting" not in by_file.stderr
    by_dir = spdnnc(
        "predict",
        "paper-gray-seg",
        str(tmp_path / "photo.png"),
        "--seg",
        str(maps),
        "-o",
        str(tmp_path / "dir"),
        "--no-colour",
        env=env,
    )
    assert "segmenting" not in by_dir.stderr
    depth = [(tmp_path / d / "photo_depth.png").read_bytes() for d in ("auto", "file", "dir")]
    assert depth[0] == depth[1] == depth[2]


def test_a_folder_without_the_map_and_no_segmenter_are_errors(
    tmp_path: Path, weights: Path
) -> None:
    _photo(tmp_path / "photo.png")
    (tmp_path / "maps").mkdir()
    env = {**os.environ, "SPDNNC_WEIGHTS": str(weights)}
    args = ["predict", "paper-gray-seg", str(tmp_path / "photo.png"), "-o", str(tmp_path / "o")]
    missing = spdnnc(*args, "--seg", str(tmp_path / "maps"), env=env, check=False)
    assert missing.returncode == 2 and "no segmentation map" in missing.stderr
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copy(weights / "paper-gray-seg.pt", alone / "paper-gray-seg.pt")
    none = spdnnc(*args, env={**os.environ, "SPDNNC_WEIGHTS": str(alone)}, check=False)
    assert none.returncode == 2 and f"no segmenter ({SEGMENTER}) is shipped" in none.stderr

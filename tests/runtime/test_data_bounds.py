"""Input bounds and decoder noise (issue 30 items 12, 13, the .hdr; issue 29 item 6):

- a glob or recursive folder with symlink loops ends (each real folder once, capped);
- ``--fit pad`` refuses an image whose padding passes the pixel cap before allocating it;
- a valid Radiance ``.hdr`` is read, not called corrupt;
- libjpeg's "Corrupt JPEG data" becomes one warning line of ours;
- an input enlarged more than 4x is warned about.
"""

from __future__ import annotations

import glob
import os
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import pytest
from skimage import data

from spdnn_compiler.errors import DataError
from spdnn_compiler.runtime.data import walk
from spdnn_compiler.runtime.data.inputs import read_gray_unit, upscale_factor
from spdnn_compiler.runtime.data.io import image_size
from spdnn_compiler.runtime.infer.predict import Engine, Predictor, fit_image
from spdnn_compiler.runtime.infer.sources import expand, predict_all


def _looped_tree(root: Path) -> Path:
    """L/a/b/{x.png, up -> .., top -> ../..}: two loops, as in the attack."""
    deep = root / "L" / "a" / "b"
    deep.mkdir(parents=True)
    for name in ("x.png", "y.jpg"):
        cv2.imwrite(str(deep / name), np.zeros((4, 4), np.uint8))
    cv2.imwrite(str(root / "L" / "top.png"), np.zeros((4, 4), np.uint8))
    os.symlink("..", deep / "up")
    os.symlink("../..", deep / "top")
    return root / "L"


def test_glob_and_folder_with_symlink_loops_end(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _looped_tree(tmp_path)
    monkeypatch.chdir(tmp_path)
    start = time.monotonic()
    found = expand(["L/**/*.png"], recursive=True)
    assert sorted(s.path.resolve() for s in found) == sorted(
        [(tmp_path / "L/a/b/x.png").resolve(), (tmp_path / "L/top.png").resolve()]
    )
    assert len(expand(["L"], recursive=True)) == 3
    assert time.monotonic() - start < 5
    # without loops the pattern means what glob.glob says
    for link in ("up", "top"):
        (tmp_path / "L" / "a" / "b" / link).unlink()
    assert walk.glob_paths("L/**/*.png", True) == sorted(glob.glob("L/**/*.png", recursive=True))
    assert walk.glob_paths("L/*/b/*.jpg") == glob.glob("L/*/b/*.jpg")


def test_walk_caps_entries(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    root = tmp_path / "many"
    root.mkdir()
    for i in range(30):
        (root / f"{i}.png").touch()
    monkeypatch.setattr(walk, "MAX_ENTRIES", 20)
    with pytest.raises(DataError, match="more than 20 files and folders"):
        walk.glob_paths(f"{root}/**/*.png", True)
    with pytest.raises(DataError, match="more than 20 files and folders"):
        walk.walk_files(root)


@pytest.mark.parametrize("shape", [(1, 60000), (60000, 1)])
def test_fit_pad_refuses_a_huge_padding_before_allocating(
    tmp_path: Path, shape: tuple[int, int]
) -> None:
    path = tmp_path / "thin.png"
    cv2.imwrite(str(path), np.zeros(shape, np.uint8))
    assert path.stat().st_size < 1000
    gray = read_gray_unit(path)
    start = time.monotonic()
    with pytest.raises(DataError, match="--fit pad would make .* pixels") as error:
        fit_image(gray, (80, 264), "pad", str(path))
    assert time.monotonic() - start < 0.5
    assert error.value.location is not None and error.value.location.file == str(path)
    fitted, _ = fit_image(gray, (80, 264), "crop", str(path))  # crop and stretch stay small
    assert fitted.size <= gray.size


def test_valid_hdr_is_read(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    rgb = (rng.random((24, 40, 3)) * 1.5).astype(np.float32)
    path = tmp_path / "sky.hdr"
    assert cv2.imwrite(str(path), rgb)
    assert image_size(path) == (24, 40)
    want = np.clip(
        cv2.cvtColor(cv2.imread(str(path), cv2.IMREAD_UNCHANGED), cv2.COLOR_BGR2GRAY), 0, 1
    )
    np.testing.assert_array_equal(read_gray_unit(path), want)
    broken = tmp_path / "broken.hdr"
    broken.write_bytes(path.read_bytes().replace(b"-Y 24 +X 40", b"-Y 24 +Q 40"))
    with pytest.raises(DataError, match="cannot decode"):
        read_gray_unit(broken)
    exr = tmp_path / "x.exr"  # OpenEXR's magic and version: not "corrupt", but not readable here
    exr.write_bytes(b"\x76\x2f\x31\x01\x02\x00\x00\x00" + bytes(64))
    with pytest.raises(DataError, match="OpenEXR image, which this OpenCV build cannot"):
        read_gray_unit(exr)


def _corrupt_jpeg(path: Path) -> Path:
    ok, buf = cv2.imencode(".jpg", data.astronaut())
    encoded = buf.tobytes()
    path.write_bytes(encoded[: len(encoded) // 2] + b"\xff\xd9")  # cut short, end marker added
    return path


def test_libjpeg_warnings_become_one_line(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    path = _corrupt_jpeg(tmp_path / "cut.jpg")
    gray = read_gray_unit(path)
    assert gray.shape == (512, 512)
    err = capfd.readouterr().err
    lines = [line for line in err.splitlines() if line]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"warning: {path}: damaged JPEG") and "Corrupt JPEG data" in lines[0]
    cv2.imwrite(str(tmp_path / "fine.jpg"), data.camera())
    read_gray_unit(tmp_path / "fine.jpg")
    assert capfd.readouterr().err == ""
    with ThreadPoolExecutor(4) as pool:  # descriptor 2 is shared: the threads take turns
        list(pool.map(read_gray_unit, [path] * 8))
    os.write(2, b"still stderr\n")
    lines = capfd.readouterr().err.splitlines()
    assert lines.count(lines[0]) == 8 and lines[-1] == "still stderr" and len(lines) == 9


class _Flat(Engine):
    """A model that says 10 m everywhere (output = depth / 80 m)."""

    name = "flat"

    def run(self, x: np.ndarray) -> np.ndarray:
        return np.full((x.shape[0], 1, *x.shape[2:]), 0.125, np.float32)


def test_upscaled_inputs_are_warned_about(tmp_path: Path) -> None:
    assert upscale_factor((10, 10), (80, 264)) == pytest.approx(26.4)
    assert upscale_factor((160, 528), (80, 264)) == 0.5
    small, fine = tmp_path / "small.png", tmp_path / "fine.png"
    cv2.imwrite(str(small), np.zeros((10, 10), np.uint8))
    cv2.imwrite(str(fine), np.zeros((30, 99), np.uint8))  # 2.7x: no warning
    lines: list[str] = []
    predictor = Predictor(_Flat("fp32", 1), (80, 264), 1)
    predict_all(
        predictor, expand([str(small), str(fine)]), [], tmp_path / "out", False, lines.append
    )
    warnings = [line for line in lines if "enlarged" in line]
    assert len(warnings) == 1 and f"first: {small}" in warnings[0] and "1 input(s)" in warnings[0]
    assert (tmp_path / "out" / "small_depth.png").exists()

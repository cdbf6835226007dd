"""Faults round three (issue 30), predict's video and map outputs: a FIFO, a device or a file
where a video output goes, undecodable frames counted, segmentation maps checked, --format."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from spdnn_compiler.cli import main
from spdnn_compiler.runtime.data.io import read_png16

GRAY_SEG_SPEC = """\
name: tinyseg
input: {channels: 2, height: 16, width: 32}
defaults: {filters: 4}
layers:
  - 3C
  - 3C
"""


def _photo(path: Path, shape: tuple[int, ...], seed: int = 0) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    cv2.imwrite(str(path), (rng.random(shape) * 255).astype(np.uint8))
    return path


def _predict(spec: str, *args: str) -> tuple[int, str]:
    result = CliRunner().invoke(
        main, ["predict", spec, *args, "--random-weights", "--engine", "torch"]
    )
    assert "Traceback" not in result.output, result.output
    return result.exit_code, result.output


# -- video outputs through the gate, honest frame counts -------------------------------------------


def _video(path: Path, count: int = 60, corrupt: bool = False) -> Path:
    rng = np.random.default_rng(0)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), 10, (64, 32))
    for _ in range(count):
        writer.write((rng.random((32, 64, 3)) * 255).astype(np.uint8))
    writer.release()
    if corrupt:  # random bytes over a stretch a third of the way in: a few frames undecodable
        data = bytearray(path.read_bytes())
        cut = len(data) // 3
        data[cut : cut + 3000] = rng.integers(0, 256, 3000, dtype=np.uint8).tobytes()
        path.write_bytes(bytes(data))
    return path


def _predict_cli(*args: str) -> subprocess.CompletedProcess[str]:
    """predict in a child process, bounded: the FIFO attack hung the old predict for ever."""
    cmd = [
        sys.executable,
        "-m",
        "spdnn_compiler",
        "predict",
        *args,
        "--random-weights",
        "--engine",
        "torch",
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def test_a_fifo_or_a_device_at_the_video_output_is_refused(
    tiny_spec_path: str, tmp_path: Path
) -> None:
    clip = _video(tmp_path / "clip.mp4", count=4)
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "clip_depth.mp4")
    result = _predict_cli(tiny_spec_path, str(clip), "-o", str(out))
    assert result.returncode == 2, result.stderr  # was: hung for ever opening the FIFO
    assert "cannot write: it is a FIFO (named pipe)" in result.stderr
    (out / "clip_depth.mp4").unlink()
    (out / "clip_depth.mp4").symlink_to("/dev/null")  # was: written to
    code, text = _predict(tiny_spec_path, str(clip), "-o", str(out))
    assert code == 2 and "it is a character device" in text, text


def test_a_file_at_the_frames_folder_is_a_clear_error_and_no_video_is_left(
    tiny_spec_path: str, tmp_path: Path
) -> None:
    clip = _video(tmp_path / "clip.mp4", count=4)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "clip_frames").write_text("mine")
    code, text = _predict(tiny_spec_path, str(clip), "-o", str(tmp_path / "out"), "--frames")
    assert code == 2 and "cannot write the depth frames here" in text, text
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["clip_frames"]


def test_corrupt_video_frames_are_counted_and_strict_makes_them_an_error(
    tiny_spec_path: str, tmp_path: Path
) -> None:
    clip = _video(tmp_path / "clip.mp4", corrupt=True)
    out = tmp_path / "out"
    code, text = _predict(tiny_spec_path, str(clip), "-o", str(out), "--frames")
    assert code == 0, text
    written = len(list((out / "clip_frames").iterdir()))
    assert 0 < written < 60  # OpenCV decodes past the corrupt stretch (the old loop stopped)
    assert f"{60 - written} of the 60 frames the container declares could not be decoded" in text
    assert int(cv2.VideoCapture(str(out / "clip_depth.mp4")).get(cv2.CAP_PROP_FRAME_COUNT)) == (
        written
    )
    code, text = _predict(tiny_spec_path, str(clip), "-o", str(tmp_path / "strict"), "--strict")
    assert code == 2 and "could not be decoded" in text, text
    assert not (tmp_path / "strict" / "clip_depth.mp4").exists()
    assert not list(out.glob(".*tmp*"))


# -- segmentation maps checked -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("shape", "value", "words"),
    [
        ((20, 40), 255, "class id 255 (800 pixels), outside the model's"),
        ((10, 40), 3, "the segmentation map is 40x10, the image 40x20"),
    ],
)
def test_a_segmentation_map_outside_the_classes_or_size_is_refused(
    tmp_path: Path, shape: tuple[int, int], value: int, words: str
) -> None:
    spec = tmp_path / "seg.yaml"
    spec.write_text(GRAY_SEG_SPEC, encoding="utf-8")
    photo = _photo(tmp_path / "a.png", (20, 40))
    seg = tmp_path / "a_seg.png"
    cv2.imwrite(str(seg), np.full(shape, value, np.uint8))
    code, text = _predict(str(spec), str(photo), "--seg", str(seg), "-o", str(tmp_path / "out"))
    assert code == 2 and words in text, text  # was: accepted, the depth silently changed


# -- --format ------------------------------------------------------------------------------------


def test_format_npy_writes_float32_metres_and_both_writes_both(
    tiny_spec_path: str, tmp_path: Path
) -> None:
    photo = _photo(tmp_path / "a.png", (20, 40))
    code, text = _predict(tiny_spec_path, str(photo), "-o", str(tmp_path / "b"), "--format", "both")
    assert code == 0, text
    depth = np.load(tmp_path / "b" / "a_depth.npy")
    assert depth.dtype == np.float32 and depth.shape == (20, 40)
    png = read_png16(tmp_path / "b" / "a_depth.png")
    assert np.abs(png - depth).max() <= 0.5 / 256 + 1e-6  # the PNG is the npy rounded to 1/256
    code, text = _predict(
        tiny_spec_path, str(photo), "-o", str(tmp_path / "n"), "--format", "npy", "--no-colour"
    )
    assert code == 0, text
    assert sorted(p.name for p in (tmp_path / "n").iterdir()) == ["a_depth.npy"]
    assert np.load(tmp_path / "n" / "a_depth.npy").dtype == np.float32

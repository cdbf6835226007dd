"""Hostile input to the data side: absurd option values, files that are not what they claim.

Every case must end in a usage message or a DataError naming the file (exit status 2), never a
traceback, a silent wrong result, or an attempt to allocate gigabytes.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from spdnn_compiler.errors import DataError
from spdnn_compiler.runtime.data import io, kitti, layout, sources
from spdnn_compiler.runtime.data.cli import data_group, stereo_command


def _png_header_only(path: Path, width: int, height: int) -> None:
    """A PNG whose IHDR declares ``width`` x ``height`` 8-bit RGB and whose data is a stub."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    idat = zlib.compress(b"\0" * 1000)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat))


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--count", str(10**20)], "--count"),
        (["--count", "1", "--size", "100000x100000"], "too large"),
        (["--count", "1", "--size", "8x8"], "too small"),
        (["--count", "1", "--size", "1" * 5000 + "x10"], "HxW"),
        (["--count", "1", "--seed", str(2**64)], "--seed"),
    ],
)
def test_absurd_synth_options_are_usage_errors(tmp_path: Path, args: list[str], words: str) -> None:
    out = tmp_path / "ds"
    result = CliRunner().invoke(data_group, ["synth", "--out", str(out), *args])
    assert result.exit_code == 2 and words in result.output, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert not out.exists()  # refused before anything was written


def test_absurd_max_disp_is_a_usage_error(synth_dir: Path) -> None:
    result = CliRunner().invoke(data_group, ["targets", str(synth_dir), "--max-disp", "4096"])
    assert result.exit_code == 2 and "--max-disp" in result.output


def test_too_many_jobs_are_capped_with_a_note(tmp_path: Path) -> None:
    from spdnn_compiler.runtime.workers import max_jobs

    args = ["synth", "--out", str(tmp_path / "ds"), "--count", "2", "--size", "32x96"]
    result = CliRunner().invoke(data_group, [*args, "--jobs", "100000"])
    assert result.exit_code == 0, result.output
    assert f"--jobs 100000 is more than 2 workers per CPU; using {max_jobs()}" in result.stderr


def _stereo(left: Path, right: Path, out: Path) -> tuple[int, str]:
    result = CliRunner().invoke(stereo_command, [str(left), str(right), "-o", str(out)])
    return result.exit_code, result.output


def test_stereo_names_a_disparity_map_given_as_an_image(synth_dir: Path, tmp_path: Path) -> None:
    disp = synth_dir / "disp_occ_0" / "000000_10.png"
    right = synth_dir / "image_3" / "000000_10.png"
    code, output = _stereo(disp, right, tmp_path / "d.png")
    assert code == 2 and str(disp) in output
    assert "000000_10.png is a 16-bit single-channel image" in output
    assert "looks like a depth or disparity map, not a photo" in output
    assert not (tmp_path / "d.png").exists()


def test_stereo_names_a_label_map_given_as_an_image(synth_dir: Path, tmp_path: Path) -> None:
    labels = synth_dir / "semantic" / "000000_10.png"
    left = synth_dir / "image_2" / "000000_10.png"
    code, output = _stereo(left, labels, tmp_path / "d.png")
    assert code == 2 and str(labels) in output and "looks like a label map" in output


def test_stereo_accepts_gray_photos(synth_dir: Path, tmp_path: Path) -> None:
    """8-bit gray views (KITTI 2012 image_0/1) are photos, not label maps."""
    pair = []
    for folder in ("image_2", "image_3"):
        gray = tmp_path / f"{folder}.png"
        Image.open(synth_dir / folder / "000000_10.png").convert("L").save(gray)
        pair.append(gray)
    code, output = _stereo(pair[0], pair[1], tmp_path / "d.png")
    assert code == 0 and "% covered" in output and " 0.0% covered" not in output


def test_stereo_says_so_when_nothing_matches(tmp_path: Path) -> None:
    flat = tmp_path / "flat.png"
    Image.fromarray(np.full((48, 160, 3), 128, dtype=np.uint8)).save(flat)
    result = CliRunner().invoke(
        stereo_command, [str(flat), str(flat), "-o", str(tmp_path / "d.png")]
    )
    assert result.exit_code == 0 and "0.0% covered" in result.output
    assert "almost no pixel matched" in result.stderr


@pytest.mark.parametrize("reader", ["read_rgb", "read_gray", "read_png16", "read_labels"])
@pytest.mark.parametrize("case", ["empty", "text", "truncated", "huge_header", "bomb_header"])
def test_readers_refuse_hostile_files(tmp_path: Path, reader: str, case: str) -> None:
    path = tmp_path / "x.png"
    if case == "empty":
        path.write_bytes(b"")
    elif case == "text":
        path.write_text("<html>not an image</html>")
    elif case == "truncated":
        Image.fromarray(np.zeros((40, 50), dtype=np.uint16)).save(path)
        path.write_bytes(path.read_bytes()[:60])
    elif case == "huge_header":  # 100 MP: past our limit, under PIL's own bomb check
        _png_header_only(path, 10000, 10000)
    else:  # 10^10 pixels: PIL's own decompression-bomb check fires first
        _png_header_only(path, 100000, 100000)
    with pytest.raises(DataError) as info:
        getattr(io, reader)(path)
    assert info.value.location is not None and info.value.location.file == str(path)
    words = "more than" if "header" in case else "cannot decode"
    assert words in info.value.message


def test_photo_readers_refuse_16bit_maps(tmp_path: Path) -> None:
    path = tmp_path / "depth.png"
    io.write_png16(path, np.full((8, 9), 12.5, dtype=np.float32))
    for reader in (io.read_rgb, io.read_gray):
        with pytest.raises(DataError, match="looks like a depth or disparity map"):
            reader(path)
    assert io.read_png16(path)[0, 0] == 12.5  # the map reader still takes it


def test_oversized_file_is_refused_before_reading(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "big.png"
    noise = np.random.default_rng(0).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    Image.fromarray(noise).save(path)
    monkeypatch.setattr(io, "MAX_IMAGE_BYTES", 100)
    with pytest.raises(DataError, match="more than the 100 an image may have"):
        io.read_rgb(path)


def test_manifest_names_cannot_leave_the_folder(synth_copy: Path) -> None:
    path = synth_copy / "manifest.json"
    manifest = json.loads(path.read_text())
    manifest["split"]["train"].append("../../../evil")
    path.write_text(json.dumps(manifest))
    with pytest.raises(DataError, match="is not of the form NNNNNN_10") as info:
        sources.open_source(synth_copy)
    assert info.value.location is not None and info.value.location.file == str(path)


@pytest.mark.parametrize(
    "text", ["[1, 2, 3]", '{"split": 5, "calib": {"focal": 1}, "size": [1, 2]}', "\x00\xff"]
)
def test_malformed_manifest_is_a_data_error(synth_copy: Path, text: str) -> None:
    (synth_copy / "manifest.json").write_text(text, encoding="latin-1")
    result = CliRunner().invoke(data_group, ["stats", str(synth_copy)])
    assert result.exit_code == 2 and "manifest" in result.output
    assert "Traceback" not in result.output


@pytest.mark.parametrize(
    ("line", "words"),
    [
        ("P_rect_02: nan 0 1 0 0 1 1 0 0 0 1 0", "finite"),
        ("P_rect_02: 700 0 1 -400 0 700 1 0 0 0 1 0", "baseline must be positive"),
    ],
)
def test_hostile_calibration_values(tmp_path: Path, line: str, words: str) -> None:
    path = tmp_path / "000000.txt"
    path.write_text(line + "\nP_rect_03: 700 0 1 -300 0 700 1 0 0 0 1 0\n")
    with pytest.raises(DataError, match=words):
        kitti.read_stereo_calib(path)


def test_huge_calibration_file_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "000000.txt"
    path.write_bytes(b"x: 1\n" * (kitti.MAX_CALIB_BYTES // 5 + 1))
    with pytest.raises(DataError, match="calibration file"):
        kitti.read_stereo_calib(path)


def test_calibration_path_that_is_no_file_is_refused_by_name(tmp_path: Path) -> None:
    folder = tmp_path / "000000.txt"
    folder.mkdir()
    with pytest.raises(DataError, match="cannot read the calibration file: it is a folder"):
        kitti.read_stereo_calib(folder)
    with pytest.raises(DataError, match="calibration file not found"):
        kitti.read_stereo_calib(tmp_path / "missing.txt")
    if hasattr(os, "mkfifo"):
        os.mkfifo(tmp_path / "pipe.txt")  # opened without blocking, then refused
        with pytest.raises(DataError, match="it is a FIFO"):
            kitti.read_stereo_calib(tmp_path / "pipe.txt")


def test_opening_a_kitti_folder_imports_no_synthesiser(tmp_path: Path) -> None:
    """The KITTI path needs neither the synthesiser nor the ray caster (nor skimage's data)."""
    root = tmp_path / "training"
    for folder in (layout.LEFT, layout.RIGHT):
        (root / folder).mkdir(parents=True)
        Image.fromarray(np.zeros((8, 40, 3), dtype=np.uint8)).save(root / folder / "000000_10.png")
    code = (
        "import sys; from spdnn_compiler.runtime.data import sources; "
        f"s = sources.open_source({str(root)!r}); assert s.layout == 'kitti', s; "
        "heavy = ('synth', 'raycast', 'scene', 'textures'); "
        "print(sorted(m for m in sys.modules if m.rsplit('.', 1)[-1] in heavy "
        "or m.startswith('skimage')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"

"""16-bit PNG encoding, error messages naming the bad file, atomic writes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from spdnn_compiler.errors import DataError
from spdnn_compiler.runtime.data import io


def test_png16_round_trip_matches_pillow(tmp_path: Path) -> None:
    values = np.array([[0.0, 1.0, 12.5], [255.99, -3.0, np.nan]], dtype=np.float32)
    path = tmp_path / "d.png"
    io.write_png16(path, values)
    # Pillow reads the same file independently of cv2: mode I;16 holds round(v * 256).
    raw = np.array(Image.open(path), dtype=np.int64)
    assert raw.tolist() == [[0, 256, 3200], [65533, 0, 0]]
    back = io.read_png16(path)
    assert back.dtype == np.float32
    np.testing.assert_allclose(back, [[0, 1, 12.5], [65533 / 256, 0, 0]])


def test_pillow_written_16bit_png_reads_back(tmp_path: Path) -> None:
    raw = np.array([[0, 512, 65535]], dtype=np.uint16)
    path = tmp_path / "p.png"
    Image.fromarray(raw).save(path)
    np.testing.assert_allclose(io.read_png16(path), [[0.0, 2.0, 65535 / 256]])


def test_tiny_positive_value_stays_valid() -> None:
    assert io.to_png16(np.array([0.001]))[0] == 1  # never encoded as 0 = invalid


def test_8bit_disparity_png_is_rejected_with_the_file_name(tmp_path: Path) -> None:
    path = tmp_path / "disp8.png"
    Image.fromarray(np.full((4, 5), 7, dtype=np.uint8)).save(path)
    with pytest.raises(DataError) as info:
        io.read_png16(path)
    assert str(path) in str(info.value)
    assert "16-bit" in str(info.value) and "8-bit" in str(info.value)


def test_corrupt_and_missing_files_name_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    with pytest.raises(DataError, match="corrupt") as info:
        io.read_rgb(bad)
    assert info.value.location is not None and info.value.location.file == str(bad)
    with pytest.raises(DataError, match="not found") as info:
        io.read_gray(tmp_path / "missing.png")
    assert "missing.png" in str(info.value)
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    with pytest.raises(DataError, match="corrupt"):
        io.read_png16(empty)


def test_atomic_write_leaves_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "f.bin"
    io.atomic_write_bytes(path, b"abc")
    io.atomic_write_bytes(path, b"defg")
    assert path.read_bytes() == b"defg"
    assert sorted(p.name for p in path.parent.iterdir()) == ["f.bin"]


def test_rgb_png_round_trip(tmp_path: Path) -> None:
    rgb = np.random.default_rng(0).integers(0, 256, (6, 7, 3), dtype=np.uint8)
    io.write_png(tmp_path / "c.png", rgb)
    assert np.array_equal(np.array(Image.open(tmp_path / "c.png")), rgb)  # RGB order kept
    assert np.array_equal(io.read_rgb(tmp_path / "c.png"), rgb)

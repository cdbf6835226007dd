"""Hostile files on the data side (issue 18, item 9): deep JSON, special files as samples,
duplicate or overlapping splits. Each ends in a DataError naming the file, never a traceback."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from spdnn_compiler.errors import DataError
from spdnn_compiler.fileio import json_depth, parse_json
from spdnn_compiler.runtime.data import io, layout, sources


def test_a_100000_deep_manifest_is_a_clean_error(synth_copy: Path) -> None:
    manifest = synth_copy / "manifest.json"
    manifest.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(DataError) as info:
        sources.open_source(synth_copy)
    assert "nests 100,000 levels deep, more than the 64 allowed" in info.value.message
    assert info.value.location is not None and info.value.location.file == str(manifest)


def test_json_depth_ignores_brackets_in_strings() -> None:
    assert json_depth('{"a": "[[[[{{{\\"[[", "b": [[1]]}') == 3
    assert parse_json('{"a": [1, {"b": 2}]}', "x", "x.json") == {"a": [1, {"b": 2}]}
    with pytest.raises(DataError, match="malformed x"):
        parse_json(b"\xff", "x", "x.json")


@pytest.mark.parametrize(
    ("text", "words"),
    [
        (
            '{"count": 1' + "0" * 60 + "}",
            "the number 10000000000000000000...0000000000 has more than 30",
        ),
        ("[-" + "9" * 31 + "]", "has more than 30 digits"),
        ('{"a": 1e999}', "the number 1e999 is too large for a double"),
        ("[-2.5e400]", "the number -2.5e400 is too large for a double"),
        ('{"a": NaN}', "the number NaN is not JSON"),
        ("[Infinity]", "the number Infinity is not JSON"),
        ("[-Infinity]", "the number -Infinity is not JSON"),
    ],
)
def test_json_numbers_that_overflow_are_refused(text: str, words: str) -> None:
    with pytest.raises(DataError) as info:
        parse_json(text, "x", "dir/x.json")
    assert info.value.message.startswith("malformed x: ") and words in info.value.message
    assert info.value.location is not None and info.value.location.file == "dir/x.json"


def test_ordinary_json_numbers_still_read() -> None:
    text = "[0, -7, 18446744073709551616, 123456789012345678901234567890, 1.5e308, -0.0, 1e-999]"
    values = parse_json(text, "x", "x.json")
    assert values == [0, -7, 2**64, 123456789012345678901234567890, 1.5e308, -0.0, 0.0]
    assert [type(v) for v in values] == [int, int, int, int, float, float, float]


def test_a_manifest_with_a_huge_number_is_a_clean_error(synth_copy: Path) -> None:
    manifest = synth_copy / "manifest.json"
    data = json.loads(manifest.read_text())
    manifest.write_text(json.dumps(data)[:-1] + ', "count": ' + "9" * 5000 + "}")
    with pytest.raises(DataError) as info:
        sources.open_source(synth_copy)
    assert "malformed manifest: the number 99999999999999999999...9999999999" in info.value.message
    assert info.value.location is not None and info.value.location.file == str(manifest)


def _sample_image(root: Path) -> Path:
    name = layout.read_manifest(root).split["train"][0]
    image = next(p for p in root.rglob(f"{name}*.png") if "depth" not in str(p))
    return image


@pytest.mark.parametrize(
    ("kind", "words"),
    [
        ("fifo", "not an image file: it is a FIFO (named pipe)"),
        ("folder", "not an image file: it is a folder"),
        ("zero", "not an image file: it is a character device (through a symlink)"),
        ("loop", "not a readable image: a symlink loop"),
        ("dangling", "a dangling symlink"),
    ],
)
def test_a_special_file_as_a_sample_is_named(synth_copy: Path, kind: str, words: str) -> None:
    image = _sample_image(synth_copy)
    image.unlink()
    if kind == "fifo":
        os.mkfifo(image)
    elif kind == "folder":
        image.mkdir()
    elif kind == "zero":
        image.symlink_to("/dev/zero")
    elif kind == "loop":
        image.symlink_to(image)
    else:
        image.symlink_to(synth_copy / "nowhere.png")
    with pytest.raises(DataError) as info:
        io.read_rgb(image)  # returns at once: a FIFO is never opened for blocking reads
    assert info.value.message.startswith(words), info.value.message
    assert info.value.location is not None and info.value.location.file == str(image)
    if kind == "fifo":
        assert stat.S_ISFIFO(os.lstat(image).st_mode)


def test_a_regular_image_still_reads(synth_copy: Path) -> None:
    rgb = io.read_rgb(_sample_image(synth_copy))
    assert rgb.ndim == 3 and rgb.shape[2] == 3 and rgb.dtype == np.uint8


@pytest.mark.parametrize("where", ["twice", "both"])
def test_duplicate_or_overlapping_splits_are_refused(synth_copy: Path, where: str) -> None:
    manifest = synth_copy / "manifest.json"
    data = json.loads(manifest.read_text())
    first = data["split"]["train"][0]
    if where == "twice":
        moved = data["split"]["val"].pop()
        data["split"]["test"] = [moved, moved]  # one test sample listed twice
        said = f"sample {moved} is listed twice in 'test'"
    else:
        data["split"]["test"].append(first)  # a training sample also tested
        said = f"sample {first} is listed in both 'test' and 'train'"  # the manifest's order
    manifest.write_text(json.dumps(data))
    with pytest.raises(DataError) as info:
        sources.open_source(synth_copy)
    assert said in info.value.message, info.value.message
    assert "'test'" in info.value.message and info.value.hint

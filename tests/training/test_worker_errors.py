"""A data worker's error is printed as one clean line (issue 18, item 10)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from torch._utils import ExceptionWrapper

from spdnn_compiler.errors import DataError, Location
from spdnn_compiler.runtime.data import layout


def test_torchs_wrapped_error_is_unwrapped_to_the_workers_own() -> None:
    try:
        raise DataError("not a PNG image", Location("img/a.png"), hint="re-make the data set")
    except DataError:
        wrapped = ExceptionWrapper(where="in DataLoader worker process 0")
    with pytest.raises(DataError) as info:
        wrapped.reraise()
    assert info.value.message == "img/a.png: not a PNG image"
    assert info.value.hint == "re-make the data set"
    assert info.value.format() == "img/a.png: not a PNG image\nhint: re-make the data set"
    plain = DataError("Caught nothing here")  # not torch's wrapper: kept as it is
    assert plain.message == "Caught nothing here" and plain.hint is None


def test_a_bad_image_with_workers_prints_one_line(
    tiny_spec: Path, train_data: Path, tmp_path: Path
) -> None:
    data = tmp_path / "data"
    shutil.copytree(train_data, data)
    name = layout.read_manifest(data).split["train"][0]
    bad = data / "image_2" / f"{name}.png"  # the left view, read only by the loader's workers
    assert bad.is_file()
    bad.write_bytes(b"\x89PNG\r\n\x1a\n not really")
    spdnnc = Path(sys.executable).with_name("spdnnc")
    args = [str(spdnnc), "train", str(tiny_spec), "--data", str(data), "--out",
            str(tmp_path / "run"), "--epochs", "1", "--batch-size", "4", "--workers", "1",
            "--no-cache", "--device", "cpu"]  # fmt: skip
    result = subprocess.run(args, capture_output=True, text=True, timeout=240)
    assert result.returncode == 2, result.stderr[-2000:]
    err = result.stderr
    assert "Caught" not in err and "Traceback" not in err and "\\n" not in err, err[-2000:]
    lines = [line for line in err.splitlines() if str(bad) in line]
    assert len(lines) == 1 and "cannot decode the image" in lines[0], err[-2000:]
    assert lines[0].startswith("error: "), lines  # came through the worker: location in the text
    assert err.count("\n") <= 3, err  # the line and its hint


def test_the_pixel_limit_messages_read_well() -> None:
    from spdnn_compiler.runtime.data import io

    bomb = io._too_large(Path("x.png"), "far more").message
    assert bomb.startswith("the image header declares far more than the 67,108,864 pixels")
    size = io._too_large(Path("x.png"), "9000x9000 pixels, more").message
    assert "declares 9000x9000 pixels, more than the" in size and "more more" not in size

"""benchmarks/flat_road.py: the ground's depth per row from the camera (hand-computed), Abs Rel
of a prediction on road boxes raw and median-scaled, rows beyond 80 m left out, and a bad
photos file or a box outside the photo refused with one line; one run on a shipped model."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import cv2
import numpy as np
import pytest
from helpers import ROOT

from spdnn_compiler.errors import SpdnnError


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("flat_road", ROOT / "benchmarks/flat_road.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["flat_road"] = module
    spec.loader.exec_module(module)
    return module


def test_the_ground_depth_is_focal_times_height_over_the_rows_below_the_horizon(
    bench: ModuleType,
) -> None:
    photo = bench.Photo(photo="p.png", boxes=[(0, 1, 0, 1)], focal=700.0, cy=99.5, height=1.5)
    got = bench.ground_depth(np.array([109.0, 99.0, 50.0]), photo)
    assert got[0] == pytest.approx(700 * 1.5 / 10)  # row 109: its centre 10 px below cy
    assert np.isinf(got[1:]).all()  # on and above the horizon


def test_abs_rel_on_the_boxes_raw_and_scaled(bench: ModuleType) -> None:
    photo = bench.Photo(photo="p.png", boxes=[(120, 130, 0, 4), (130, 140, 2, 6)], cy=99.5)
    rows = np.arange(200, dtype=np.float64)[:, None]
    ground = np.broadcast_to(bench.ground_depth(rows, photo), (200, 8)).copy()
    ground[np.isinf(ground)] = 0.0
    exact = bench.scores(ground, photo)
    assert exact["abs_rel"] == pytest.approx(0.0) and exact["pixels"] == 80
    far = bench.scores(1.25 * ground, photo)
    assert far["abs_rel"] == pytest.approx(0.25) and far["abs_rel_scaled"] == pytest.approx(0.0)
    # Rows 100-113 lie beyond 80 m (721.5377 * 1.65 / 80 = 14.9 px below cy): left out.
    edge = bench.scores(ground, bench.Photo(photo="p.png", boxes=[(100, 120, 0, 1)], cy=99.5))
    assert edge["pixels"] == 120 - 100 - 14
    with pytest.raises(SpdnnError, match="no ground within 80 m"):
        bench.scores(ground, bench.Photo(photo="p.png", boxes=[(0, 50, 0, 1)], cy=99.5))


def test_a_bad_file_or_box_is_refused(bench: ModuleType, tmp_path: Path) -> None:
    path = tmp_path / "photos.json"
    for text, message in (
        ("{", "Expecting"),
        ("[]", "a list of 1 to 1000 photos"),
        (
            '[{"photo": "a.png", "boxes": [], "x": 1}]',
            "'boxes' is invalid: List should have at least 1",
        ),
    ):
        path.write_text(text)
        with pytest.raises(SpdnnError, match=message):
            bench.read_photos(path)
    photo = bench.Photo(photo="a.png", boxes=[(0, 10, 0, 500)])
    with pytest.raises(SpdnnError, match=r"not inside the 400x300 photo"):
        bench.check(photo, np.zeros((300, 400)))


def test_a_run_on_the_shipped_model(
    bench: ModuleType,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    rng = np.random.default_rng(0)
    cv2.imwrite(str(tmp_path / "street.png"), rng.integers(0, 255, (375, 1242), dtype=np.uint8))
    boxes = [[260, 375, 400, 720]]
    (tmp_path / "photos.json").write_text(json.dumps([{"photo": "street.png", "boxes": boxes}]))
    monkeypatch.setattr(sys, "argv", ["flat_road.py", str(tmp_path / "photos.json")])
    assert bench.main() == 0
    out = capsys.readouterr().out
    line, body = out.split("\n", 1)
    assert line.startswith("paper-gray street.png: Abs Rel ")
    scores = json.loads(body)["paper-gray"]["street.png"]
    assert scores["pixels"] == 115 * 320 and 0 <= scores["abs_rel_scaled"] <= scores["abs_rel"] + 1
    (tmp_path / "photos.json").write_text(json.dumps([{"photo": "gone.png", "boxes": boxes}]))
    assert bench.main() == 2
    assert capsys.readouterr().err.startswith("flat_road: ")

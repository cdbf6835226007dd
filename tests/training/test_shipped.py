"""Every shipped model loads with this code and reproduces its recorded metrics.

The check set (tools/ship.py: CHECK_COUNT scenes of CHECK_SEED) is rendered again here, so a
change to the emitted model, the synthesiser, the targets or the metrics that moves a shipped
model's figures fails this test instead of silently breaking the weights.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from conftest import spdnnc
from helpers import ROOT

from spdnn_compiler.runtime.data.inputs import Inputs
from spdnn_compiler.runtime.model.load import load_for_inference
from spdnn_compiler.runtime.model.shipped import shipped_models
from spdnn_compiler.runtime.model.shiprecord import ShippedRecord, read_record

WEIGHTS = sorted((ROOT / "weights").glob("*.pt"))


def _ship_tool():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("ship", ROOT / "tools/ship.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_models_are_shipped_with_a_record_and_a_card() -> None:
    assert WEIGHTS, "weights/ holds no model"
    names = {m.name for m in shipped_models()}
    for path in WEIGHTS:
        assert path.stem in names
        assert path.with_suffix(".json").is_file() and path.with_suffix(".md").is_file()
        assert path.stat().st_size < 8 * 1024 * 1024  # a few MB, no optimizer state


@pytest.fixture(scope="module")
def check_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    ship = _ship_tool()
    return ship.check_set(tmp_path_factory.mktemp("check") / "data")


@pytest.mark.parametrize("path", WEIGHTS, ids=[p.stem for p in WEIGHTS])
def test_a_shipped_model_reproduces_its_recorded_metrics(path: Path, check_data: Path) -> None:
    record = read_record(path.with_suffix(".json"))  # a depth model's or the segmenter's
    loaded = load_for_inference([path.stem])  # by name
    assert loaded.trained and loaded.checkpoint is not None
    assert loaded.checkpoint.optimizer is None
    now = _ship_tool().check_metrics(loaded, check_data)
    for split, metrics in record.check.metrics.items():
        for key, value in metrics.items():
            if value is None:
                assert now[split][key] is None
            else:
                assert now[split][key] == pytest.approx(value, rel=1e-4, abs=1e-6), (split, key)


def test_predict_takes_a_shipped_model_by_name(tmp_path: Path) -> None:
    import cv2

    records = {p: read_record(p.with_suffix(".json")) for p in WEIGHTS}
    gray = [
        p for p, r in records.items() if isinstance(r, ShippedRecord) and r.input is Inputs.GRAY
    ]
    assert gray, "no shipped gray-input model"
    photo = tmp_path / "street.png"
    rows = np.linspace(40, 200, 120, dtype=np.float32)[:, None].repeat(200, axis=1)
    cv2.imwrite(str(photo), rows.astype(np.uint8))
    result = spdnnc("predict", gray[0].stem, str(photo), "-o", str(tmp_path / "out"))
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "out" / "street_depth.png").is_file()
    listing = spdnnc("weights")
    assert all(p.stem in listing.stdout for p in WEIGHTS) and "test PSNR" in listing.stdout

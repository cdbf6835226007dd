"""The results the tools commit (the recipe sweep, the training-throughput records) are typed
records: the committed files read and write back byte for byte, and a bad file is a located
spdnnc error naming the bad key."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import ROOT

from spdnn_compiler.errors import ModelError
from spdnn_compiler.runtime.model.toolrecords import (
    SweepRecord,
    ToolRecord,
    TrainLedger,
    TrainSpeedRecord,
)

FILES: list[tuple[type[ToolRecord], str]] = [
    (SweepRecord, "results/sweep/sweep.json"),
    (SweepRecord, "results/sweep/losses.json"),
    (TrainSpeedRecord, "results/bench/train_speed.json"),
    (TrainSpeedRecord, "results/bench/train_speed-avx2.json"),
    (TrainLedger, "results/bench/train_ledger-avx2.json"),
]


@pytest.mark.parametrize(("model", "name"), FILES, ids=[n for _, n in FILES])
def test_a_committed_result_reads_and_writes_back_byte_for_byte(
    model: type[ToolRecord], name: str
) -> None:
    path = ROOT / name
    if not path.is_file():
        pytest.skip(f"{name} not committed")
    assert model.read(path).text() == path.read_text()


def test_a_sweep_row_shows_a_missing_metric_as_a_dash() -> None:
    record = SweepRecord.read(ROOT / "results/sweep/sweep.json")
    row = record.results[0]
    assert row.cells().count(" | ") == 3
    blank = row.model_copy(update={"test": {**row.test, "ssim": None}})
    assert blank.cells().split(" | ")[1] == "–"


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("{", "malformed sweep record"),
        ('{"data": "d", "limit": -1}', "sweep record: 'limit' is invalid"),
        (
            '{"data": "d", "limit": 1, "epochs": 1, "command": "c", "results": [{"recipe": 3}]}',
            "sweep record: 'results.0.recipe' is invalid",
        ),
        (
            '{"data": "d", "limit": 1, "epochs": 1, "command": "c", "results": [], "x": 1}',
            "sweep record: 'x' is invalid: Extra inputs are not permitted",
        ),
    ],
)
def test_a_bad_sweep_record_is_a_located_model_error(
    tmp_path: Path, body: str, message: str
) -> None:
    path = tmp_path / "sweep.json"
    path.write_text(body)
    with pytest.raises(ModelError, match=message) as caught:
        SweepRecord.read(path)
    assert caught.value.location is not None and caught.value.location.file == str(path)


def test_a_ledger_with_a_wrong_row_names_the_row(tmp_path: Path) -> None:
    body = json.loads((ROOT / "results/bench/train_ledger-avx2.json").read_text())
    body["paths"]["fp32"]["gflops"] = "fast"
    path = tmp_path / "ledger.json"
    path.write_text(json.dumps(body))
    with pytest.raises(ModelError, match="training ledger: 'paths.fp32.gflops' is invalid"):
        TrainLedger.read(path)

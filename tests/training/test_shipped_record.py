"""The shipped models' record (weights/NAME.json) is one typed ShippedRecord: the committed
records read and write back byte for byte, and a bad record is a located spdnnc error."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from helpers import ROOT

from spdnn_compiler.cli import main
from spdnn_compiler.errors import ModelError
from spdnn_compiler.runtime.model.shiprecord import SegmenterRecord, ShippedRecord, read_record

RECORDS = sorted((ROOT / "weights").glob("*.json"))


@pytest.mark.parametrize("path", RECORDS, ids=[p.stem for p in RECORDS])
def test_a_committed_record_reads_and_writes_back_byte_for_byte(path: Path) -> None:
    record = read_record(path)  # a depth model's or the segmenter's
    assert record.text() == path.read_text()
    headline = "miou" if isinstance(record, SegmenterRecord) else "psnr"
    assert record.model_test[headline] is not None and record.baselines
    again = type(record).model_validate(json.loads(record.text()))
    assert again == record


def test_the_replaced_model_keeps_its_headline() -> None:
    record = ShippedRecord.read(ROOT / "weights" / "paper-gray.json")
    old = record.replaced()
    assert old.commit == record.commit and old.test == record.model_test
    assert old.loss == record.recipe.loss.value and old.photos == record.photos


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{", "malformed model record"),
        ('{"name": 1e999}', "malformed model record: the number 1e999 is too large"),
        ("[]", "model record: 'the file' is invalid"),
        ('{"name": "x"}', "model record: 'input' is invalid: Field required"),
    ],
)
def test_a_bad_record_is_a_located_model_error(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(ModelError, match=message) as caught:
        ShippedRecord.read(path)
    assert caught.value.location is not None and caught.value.location.file == str(path)


def test_a_record_with_a_wrong_field_names_it(tmp_path: Path) -> None:
    body = json.loads((ROOT / "weights" / "paper-gray.json").read_text())
    body["data"]["train"] = "many"
    path = tmp_path / "x.json"
    path.write_text(json.dumps(body))
    with pytest.raises(ModelError, match="'data.train' is invalid"):
        ShippedRecord.read(path)


def test_the_listing_shows_a_valid_record_and_names_one_that_is_not_json(tmp_path: Path) -> None:
    (tmp_path / "good.pt").write_bytes(b"")
    (tmp_path / "good.json").write_text((ROOT / "weights" / "paper-gray.json").read_text())
    listing = CliRunner().invoke(main, ["weights"], env={"SPDNNC_WEIGHTS": str(tmp_path)})
    assert listing.exit_code == 0, listing.output
    shipped = ShippedRecord.read(ROOT / "weights" / "paper-gray.json")
    psnr = shipped.model_test["psnr"]
    assert psnr is not None
    head = f"good: {shipped.input} -> {shipped.target}, {shipped.epochs} epochs; test PSNR"
    assert f"{head} {psnr:.2f} dB" in listing.output
    (tmp_path / "good.json").write_text("{")
    broken = CliRunner().invoke(main, ["weights"], env={"SPDNNC_WEIGHTS": str(tmp_path)})
    assert broken.exit_code == 2 and "Traceback" not in broken.output
    assert f"{tmp_path / 'good.json'}: malformed model record" in broken.output

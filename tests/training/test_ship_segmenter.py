"""tools/ship.py on a segmentation run: the record (a SegmenterRecord: scores on the test split
beside the majority class and the per-pixel class prior), the card and the example it writes,
and `spdnnc weights` listing the segmenter by its mIoU. The run is made here without training
(a tiny segmentation spec with seeded weights, its checkpoints and config.json), and the check
set is the 12-sample fixture, so nothing is rendered."""

from __future__ import annotations

from pathlib import Path

import cv2
import model_card
import numpy as np
import pytest
import ship
import ship_segmenter
import torch
from click.testing import CliRunner
from conftest import SEG_SPEC
from fakerun import made_run

from spdnn_compiler.cli import main
from spdnn_compiler.errors import ModelError
from spdnn_compiler.runtime.data.classes import NUM_CLASSES
from spdnn_compiler.runtime.data.dataset import DepthDataset
from spdnn_compiler.runtime.model.records import EpochRow
from spdnn_compiler.runtime.model.shiprecord import SegmenterRecord, read_record
from spdnn_compiler.runtime.train.segmentation import split_input

NAME = "paper-segmenter"


def _run(folder: Path, data: Path) -> Path:
    """A finished 1-epoch segmentation run (not trained: seeded weights)."""
    given = {"task": "segmentation", "input": "gray", "target": "exact", "epochs": 1}
    row = EpochRow(epoch=1, step=2, train_loss=2.1, val_loss=2.0, val_miou=0.1, val_accuracy=0.4)
    return made_run(folder, SEG_SPEC, data, {**given, "batch_size": 4}, row, seed=3)


def _labels(data: Path, split: str) -> torch.Tensor:
    """The class ids (N, H, W) of a split at the tiny spec's size."""
    dataset = DepthDataset(data, split, "gray+seg", "exact", (32, 96))
    return split_input(dataset.batch(range(len(dataset)))["input"])[1]


@pytest.fixture(scope="module")
def shipped(train_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The weights folder tools/ship.py wrote for the tiny segmentation run (shipped twice: the
    second record names the first as the model it replaced)."""
    root = tmp_path_factory.mktemp("ship_seg")
    run = _run(root, train_data)
    out = root / "weights"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(ship, "check_set", lambda folder: train_data)  # nothing rendered
        for _ in range(2):
            ship.main([NAME, "--run", str(run), "--data", str(train_data), "--out", str(out)])
    return out


def test_the_record_scores_the_segmenter_beside_the_baselines(
    shipped: Path, train_data: Path
) -> None:
    path = shipped / f"{NAME}.json"
    record = read_record(path)
    assert isinstance(record, SegmenterRecord)
    assert record.text() == path.read_text()  # reads and writes back byte for byte
    assert len(record.classes) == NUM_CLASSES and record.epochs == 1
    baselines = {ship_segmenter.MAJORITY, ship_segmenter.PIXEL_PRIOR}
    assert set(record.test) == {"model"} | baselines == set(record.baselines) | {"model"}
    for scores in record.test.values():
        assert {f"iou_{c}" for c in record.classes} | {"miou", "pixel_accuracy"} == set(scores)
    assert set(record.check.metrics) == {"train", "val", "test"}
    assert "--task segmentation" in record.commands[-1]
    assert record.commands[0].startswith(f"spdnnc data synth --out {train_data} --count 12")
    assert record.previous is not None and record.previous.test == record.model_test
    # The majority class's pixel accuracy is the share of test pixels of that class.
    train, test = (_labels(train_data, split) for split in ("train", "test"))
    majority = int(torch.bincount(train.flatten(), minlength=NUM_CLASSES).argmax())
    share = float((test == majority).double().mean())
    assert record.test[ship_segmenter.MAJORITY]["pixel_accuracy"] == pytest.approx(share)


def test_the_card_and_the_example_are_written(shipped: Path) -> None:
    record = read_record(shipped / f"{NAME}.json")
    assert isinstance(record, SegmenterRecord)
    text = (shipped / f"{NAME}.md").read_text()
    assert text == model_card.segmenter_card(record)
    assert "| | mIoU | pixel accuracy |" in text and "| Per-pixel class prior |" in text
    assert "### IoU by class" in text and "Against the segmenter it replaced" in text
    image = cv2.imread(str(shipped / f"{NAME}-example.png"))
    assert image is not None and image.shape == (3 * 32, 96, 3)
    assert np.isin(image[32:].reshape(-1, 3)[:, ::-1], ship_segmenter.PALETTE).all()


def test_the_listing_shows_the_segmenter_by_its_miou(shipped: Path) -> None:
    record = read_record(shipped / f"{NAME}.json")
    listing = CliRunner().invoke(main, ["weights"], env={"SPDNNC_WEIGHTS": str(shipped)})
    assert listing.exit_code == 0, listing.output
    miou = record.model_test["miou"]
    assert miou is not None
    assert f"{NAME}: gray -> 11 classes, 1 epochs; test mIoU {miou:.3f}" in listing.output
    assert "pixel accuracy" in listing.output and "PSNR" not in listing.output


def test_a_bad_segmenter_record_is_a_located_model_error(tmp_path: Path) -> None:
    path = tmp_path / "bad.json"
    path.write_text('{"name": "x", "task": "segmentation"}')
    with pytest.raises(ModelError, match="model record: 'input' is invalid: Field required"):
        read_record(path)
    (tmp_path / "bad.pt").write_bytes(b"")  # listed without figures, as a bad depth record
    listing = CliRunner().invoke(main, ["weights"], env={"SPDNNC_WEIGHTS": str(tmp_path)})
    assert listing.exit_code == 0 and "bad: ? -> ?, ? epochs; no test record" in listing.output


def test_eval_and_predict_refuse_a_segmenter_in_one_located_line(
    train_data: Path, tmp_path: Path
) -> None:
    best = _run(tmp_path, train_data) / "best.pt"
    photo = sorted((train_data / "image_2").iterdir())[0]
    calls = (
        ["eval", str(best), "--data", str(train_data)],
        ["predict", str(best), str(photo), "-o", str(tmp_path / "out")],
    )
    for args in calls:
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 2, result.output
        assert f"{best}: this checkpoint is a segmenter" in result.output
        assert "depth model" in result.output and "Traceback" not in result.output

"""tools/ship.py on a gray+seg depth run: the record weighs the model against the class-pixel
mean of the labels it is fed and says whose labels those are (the renderer's; a segmenter's for
a `spdnnc data labels` overlay, whose commands it names); a model that replaces one shipped on
other data has the old one evaluated again on the new test split. The run is made here without
training (the tiny spec with seeded weights, 2 input channels), the check set is the 12-sample
fixture, so nothing is rendered; the same run is shipped on the data, then on an overlay."""

from __future__ import annotations

from pathlib import Path

import model_card
import pytest
import ship
from conftest import TINY_SPEC, cli
from fakerun import made_run

from spdnn_compiler.runtime.model.records import EpochRow
from spdnn_compiler.runtime.model.shiprecord import ShippedRecord, read_record

NAME = "tiny-gray-seg"


def _run(folder: Path, data: Path) -> Path:
    """A finished 1-epoch gray+seg depth run (not trained: seeded weights)."""
    text = TINY_SPEC.replace("channels: 1", "channels: 2")
    given = {"input": "gray+seg", "target": "post", "epochs": 1, "batch_size": 4}
    row = EpochRow(epoch=1, step=2, train_loss=0.1, val_loss=0.1, val_psnr=12.0, val_rmse=0.2)
    return made_run(folder, text, data, given, row, seed=5)


@pytest.fixture(scope="module")
def shipped(
    train_data: Path, tiny_segmenter: Path, tmp_path_factory: pytest.TempPathFactory
) -> tuple[ShippedRecord, ShippedRecord, Path, Path]:
    """The records of the run shipped on the data (renderer's labels), then on an overlay of
    the tiny segmenter's labels; the weights folder and the overlay."""
    root = tmp_path_factory.mktemp("ship_depth")
    overlay = root / "predicted"
    got = cli("data", "labels", str(train_data), "--model", str(tiny_segmenter), "-o", str(overlay))
    assert got.returncode == 0, got.stderr
    run, out = _run(root, train_data), root / "weights"
    records = []
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(ship, "check_set", lambda folder: train_data)  # nothing rendered
        for data in (train_data, overlay):
            ship.main([NAME, "--run", str(run), "--data", str(data), "--out", str(out)])
            record = read_record(out / f"{NAME}.json")
            assert isinstance(record, ShippedRecord)
            records.append(record)
    return records[0], records[1], out, overlay


def test_the_prior_on_the_labels_it_is_fed(
    shipped: tuple[ShippedRecord, ShippedRecord, Path, Path],
) -> None:
    first, second, _, _ = shipped
    assert first.data.labels == "exact" and second.data.labels == "predicted"
    assert "Class-pixel mean (exact labels)" in first.test
    prior = second.test["Class-pixel mean (predicted labels)"]
    assert "Class-pixel mean (exact labels)" not in second.test
    # Different labels, a different prior; the label-blind priors are the same data's.
    assert prior["psnr"] != first.test["Class-pixel mean (exact labels)"]["psnr"]
    assert second.test["Mean depth map"] == first.test["Mean depth map"]


def test_the_overlay_s_commands_and_the_card(
    shipped: tuple[ShippedRecord, ShippedRecord, Path, Path], train_data: Path
) -> None:
    _, second, out, overlay = shipped
    labels = [c for c in second.commands if c.startswith("spdnnc data labels ")]
    assert labels == [f"spdnnc data labels {train_data} --model SEGMENTER.pt -o {overlay}"]
    assert second.commands.index(labels[0]) == len(second.commands) - 2  # before the training
    text = (out / f"{NAME}.md").read_text()
    assert text == model_card.card(second)
    assert "the class-id map the shipped segmenter predicts" in text
    assert (
        "(Class-pixel mean (predicted labels))" in text or "| Class-pixel mean (predicted" in text
    )
    assert "--seg labels.png" not in text.splitlines()[2]


def test_the_replaced_model_is_evaluated_again_on_the_new_data(
    shipped: tuple[ShippedRecord, ShippedRecord, Path, Path],
) -> None:
    first, second, out, overlay = shipped
    previous = second.previous
    assert previous is not None and previous.data == str(overlay)
    # The same weights on the same test split: the old model's figures are the new one's.
    assert previous.test == second.model_test != first.model_test
    assert previous.photometric == second.photometric
    assert "Both on this model's test split" in (out / f"{NAME}.md").read_text()

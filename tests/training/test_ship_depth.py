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
import torch
from conftest import TINY_SPEC, cli

from spdnn_compiler.runtime.model import checkpoint
from spdnn_compiler.runtime.model.build import instantiate, parameter_count
from spdnn_compiler.runtime.model.checkpoint import Checkpoint
from spdnn_compiler.runtime.model.config import Precision, TrainConfig
from spdnn_compiler.runtime.model.plan import plan_from_spec_yaml
from spdnn_compiler.runtime.model.records import EpochRow, RunRecord, RunStatus
from spdnn_compiler.runtime.model.shiprecord import ShippedRecord, read_record

NAME = "tiny-gray-seg"


def _run(folder: Path, data: Path) -> Path:
    """A finished 1-epoch gray+seg depth run: best.pt, last.pt and config.json (not trained)."""
    text = TINY_SPEC.replace("channels: 1", "channels: 2")
    spec = folder / "tiny2.yaml"
    spec.write_text(text, encoding="utf-8")
    run = folder / "run"
    run.mkdir()
    plan = plan_from_spec_yaml(text, str(spec))
    torch.manual_seed(5)
    net = instantiate(plan)
    given = {"input": "gray+seg", "target": "post", "epochs": 1, "batch_size": 4}
    cfg = TrainConfig.model_validate(
        {"data": str(data), "out": str(run), "model": [str(spec)], **given}
    )
    row = EpochRow(epoch=1, step=2, train_loss=0.1, val_loss=0.1, val_psnr=12.0, val_rmse=0.2)
    ckpt = Checkpoint(cfg, net.state_dict(), plan.source_sha256, spec_yaml=plan.spec_yaml, epoch=1)
    ckpt.best_epoch, ckpt.history, ckpt.parameters = 1, [row], parameter_count(net)
    for name in ("best.pt", "last.pt"):
        checkpoint.save(run / name, ckpt)
    status = RunStatus(epochs_trained=1, best_epoch=1, best_val_loss=0.1, converged=False)
    RunRecord(
        **dict(cfg),
        precision_used=Precision.FP32,
        device_used="cpu",
        processes=1,
        model_origin=str(spec),
        source_sha256=plan.source_sha256,
        settings=cfg.resolved(),
        spec_yaml=plan.spec_yaml,
        parameters=ckpt.parameters,
        torch=torch.__version__,
        status=status,
    ).write(run)
    return run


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

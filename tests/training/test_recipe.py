"""The recipe as code: the lr per step, convergence, precision, and the checkpoint's schema."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from spdnn_compiler.errors import ModelError
from spdnn_compiler.runtime.model import checkpoint, safefile
from spdnn_compiler.runtime.model.checkpoint import Checkpoint
from spdnn_compiler.runtime.model.config import Precision, TrainConfig, TrainSettings
from spdnn_compiler.runtime.model.device import resolve_precision
from spdnn_compiler.runtime.model.records import EpochRow
from spdnn_compiler.runtime.train import segmentation
from spdnn_compiler.runtime.train.recipe import (
    convergence,
    lr_at,
    plateau,
    run_convergence,
)


def _settings(**values: object) -> TrainSettings:
    return TrainSettings.model_validate(values).resolved()


def test_cosine_warms_up_then_decays_to_one_percent() -> None:
    s = _settings(lr=1.0, warmup_epochs=1.0, schedule="cosine")
    lrs = [lr_at(k, 100, 10, s) for k in range(100)]
    assert lrs[0] == pytest.approx(1 / 11) and lrs[9] == pytest.approx(10 / 11)
    assert lrs[10] == pytest.approx(1.0)
    assert all(a >= b for a, b in zip(lrs[10:], lrs[11:], strict=False))
    assert lr_at(100, 100, 10, s) == pytest.approx(0.01)


def test_constant_and_onecycle_shapes() -> None:
    const = _settings(recipe="paper")
    assert {lr_at(k, 50, 5, const) for k in range(50)} == {0.01}
    one = _settings(lr=1.0, schedule="onecycle")
    lrs = [lr_at(k, 100, 10, one) for k in range(101)]
    peak = max(range(101), key=lambda k: lrs[k])
    assert peak == 30 and lrs[0] == pytest.approx(0.04) and lrs[100] == pytest.approx(1e-4)


def test_convergence_is_under_one_percent_over_the_window() -> None:
    assert not convergence([1.0, 0.9, 0.8], 3).converged  # too short to tell
    assert not convergence([1.0, 0.9, 0.8, 0.7], 3).converged
    assert convergence([1.0, 0.5, 0.499, 0.4995, 0.498], 3).converged  # 0.4 % better
    assert not convergence([1.0, 0.5, 0.499, 0.4995, 0.49], 3).converged  # 2 % better
    assert convergence([1.0, 0.5, 0.6, 0.7, 0.8], 3).converged  # worse is no gain


def test_plateau_divides_the_lr_at_each_plateau_then_converges() -> None:
    losses = [1.0, 0.8, 0.6, 0.5, 0.4999, 0.4998]  # window 2: flat over epochs 5-6
    assert plateau(losses[:5], 2)[0] == 0
    level, state = plateau(losses, 2)
    assert level == 1 and not state.converged
    s = _settings(lr=1.0, warmup_epochs=0.0, schedule="plateau", patience=2)
    assert [lr_at(0, 100, 10, s, n) for n in (0, 1, 2)] == pytest.approx([1.0, 0.1, 0.01])
    assert plateau(losses + [0.4998], 2)[0] == 1  # a level trains the whole window first
    flat = losses + [0.4998, 0.4998]
    assert plateau(flat, 2)[0] == 2 and not plateau(flat, 2)[1].converged
    level, state = plateau(flat + [0.4998, 0.4998], 2)
    assert level == 2 and state.converged  # a plateau at lr / 100: converged
    assert plateau([1 / (k + 1) for k in range(20)], 2)[0] == 0  # falling: never divided


def test_the_plateau_schedule_converges_only_at_its_last_level() -> None:
    losses = [1.0, 0.8, 0.6, 0.5, 0.4999, 0.4998]
    assert run_convergence(losses, _settings(schedule="cosine", patience=2)).converged
    assert not run_convergence(losses, _settings(schedule="plateau", patience=2)).converged


def test_fp32_is_always_possible_and_bf16_is_asked_only_where_fast() -> None:
    cpu = torch.device("cpu")
    assert resolve_precision(Precision.FP32, cpu) is Precision.FP32
    assert resolve_precision(Precision.AUTO, cpu) in (Precision.FP32, Precision.BF16)


def _ckpt() -> Checkpoint:
    cfg = TrainConfig(data="d", out="o", model=["a.yaml"])
    return Checkpoint(cfg, {"w": torch.ones(2)}, "ab" * 32, spec_yaml="name: x\n", epoch=3,
                      step=12, best_val_loss=0.5, history=[EpochRow(epoch=1)])  # fmt: skip


def test_checkpoint_round_trips_through_a_file(tmp_path: Path) -> None:
    path = tmp_path / "c.pt"
    checkpoint.save(path, _ckpt())
    back = checkpoint.load(path)
    assert back.epoch == 3 and back.step == 12 and back.config == _ckpt().config
    assert torch.equal(back.model["w"], torch.ones(2)) and back.history == [EpochRow(epoch=1)]


@pytest.mark.parametrize(
    "field, value, message",
    [("epoch", -5, "'epoch'"), ("best_val_loss", "nan", "'best_val_loss'"),
     ("best_val_loss", math.nan, "'best_val_loss'"), ("model", [1, 2], "'model'"),
     ("model", None, "'model'"), ("config", None, "'config'"), ("config", {"data": 1}, "config"),
     ("history", "x", "'history'"), ("model", {"w": torch.tensor([math.nan])}, "NaN")],
)  # fmt: skip
def test_tampered_fields_are_named(field: str, value: object, message: str) -> None:
    payload = _ckpt().to_payload() | {field: value}
    with pytest.raises(ModelError, match=message):
        Checkpoint.from_payload(payload, "c.pt")


def test_a_zip_that_inflates_past_the_cap_is_refused_unread(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "big.pt"
    checkpoint.save(path, _ckpt())
    monkeypatch.setattr(safefile, "MAX_UNPACKED", 100)
    with pytest.raises(ModelError, match="would inflate"):
        checkpoint.load(path)


def test_iou_against_a_hand_computed_case_and_torchmetrics() -> None:
    from torchmetrics.functional.classification import multiclass_jaccard_index

    labels = torch.tensor([[[0, 0, 1, 1], [2, 2, 2, 3]]])  # (1,2,4)
    pred = torch.tensor([[[0, 1, 1, 1], [2, 2, 3, 3]]])
    logits = torch.nn.functional.one_hot(pred, 11).permute(0, 3, 1, 2).float()
    scores = segmentation.iou(segmentation.confusion(logits, labels))
    assert scores["iou_sky"] == pytest.approx(1 / 2)  # class 0: 1 hit, union 2
    assert scores["iou_building"] == pytest.approx(2 / 3)
    assert scores["iou_pole"] == pytest.approx(2 / 3) and scores["iou_road"] == 0.5
    assert scores["iou_car"] is None and scores["pixel_accuracy"] == pytest.approx(6 / 8)
    reference = multiclass_jaccard_index(pred, labels, num_classes=11, average="none")
    present = [float(v) for i, v in enumerate(reference) if i < 4]
    assert scores["miou"] == pytest.approx(sum(present) / 4)

"""bf16 autocast follows fp32: the same run's loss over a few hundred steps, within 10 %.

Skipped (with the reason) where the CPU has neither AMX nor AVX-512 BF16, since there
``--precision auto`` never picks bf16 and ``--precision bf16`` is refused.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from spdnn_compiler.runtime.model.config import Precision, TrainConfig
from spdnn_compiler.runtime.model.device import bf16_is_fast
from spdnn_compiler.runtime.model.plan import plan_from_specs
from spdnn_compiler.runtime.train.distributed import Dist
from spdnn_compiler.runtime.train.trainer import Trainer

STEPS_PER_EPOCH, EPOCHS = 4, 60  # 8 training samples, batch 2: 240 optimizer steps
TOLERANCE = 0.10  # relative difference of the epoch's mean training loss


class _Bar:
    def update(self, n: int) -> None:
        pass

    def set_postfix(self, **values: object) -> None:
        pass


def _losses(spec: Path, data: Path, out: Path, precision: Precision) -> list[float]:
    cfg = TrainConfig(data=str(data), out=str(out), model=[str(spec)], batch_size=2,
                      epochs=EPOCHS, seed=1, precision=precision, augment="none",
                      cache=False)  # fmt: skip
    torch.set_num_threads(1)
    trainer = Trainer(cfg, plan_from_specs([str(spec)]), Dist())
    assert trainer.precision is precision and trainer.steps_per_epoch == STEPS_PER_EPOCH
    losses = []
    for epoch in range(EPOCHS):
        trainer.epoch = epoch
        losses.append(trainer.train_epoch(_Bar()))
    return losses


@pytest.mark.skipif(not bf16_is_fast(torch.device("cpu")), reason="no AMX / AVX-512 BF16 here")
def test_bf16_loss_follows_fp32(tiny_spec: Path, train_data: Path, tmp_path: Path) -> None:
    fp32 = _losses(tiny_spec, train_data, tmp_path / "a", Precision.FP32)
    bf16 = _losses(tiny_spec, train_data, tmp_path / "b", Precision.BF16)
    assert fp32 != bf16  # the two really ran in different arithmetic
    assert fp32[-1] < 0.7 * fp32[0] and bf16[-1] < 0.7 * bf16[0]  # both learned
    worst = max(abs(b - a) / a for a, b in zip(fp32, bf16, strict=True))
    assert worst < TOLERANCE, f"bf16 strays {worst:.1%} from fp32"

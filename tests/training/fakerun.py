"""A finished 1-epoch run made without training, for the tests of tools/ship.py: a spec with
seeded weights, its best.pt and last.pt (one epoch row as their history) and config.json."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from spdnn_compiler.runtime.model import checkpoint
from spdnn_compiler.runtime.model.build import instantiate, parameter_count
from spdnn_compiler.runtime.model.checkpoint import Checkpoint
from spdnn_compiler.runtime.model.config import Precision, TrainConfig
from spdnn_compiler.runtime.model.plan import plan_from_spec_yaml
from spdnn_compiler.runtime.model.records import EpochRow, RunRecord, RunStatus


def made_run(
    folder: Path, spec_text: str, data: Path, given: dict[str, Any], row: EpochRow, seed: int
) -> Path:
    """``folder/run``: the spec (``folder/spec.yaml``) with weights seeded by ``seed``, trained
    for 1 epoch as far as its files say (``row``; ``given``: the run's config beyond data, out
    and model)."""
    spec = folder / "spec.yaml"
    spec.write_text(spec_text, encoding="utf-8")
    run = folder / "run"
    run.mkdir()
    plan = plan_from_spec_yaml(spec_text, str(spec))
    torch.manual_seed(seed)
    net = instantiate(plan)
    cfg = TrainConfig.model_validate(
        {"data": str(data), "out": str(run), "model": [str(spec)], **given}
    )
    ckpt = Checkpoint(cfg, net.state_dict(), plan.source_sha256, spec_yaml=plan.spec_yaml, epoch=1)
    ckpt.best_epoch, ckpt.history, ckpt.parameters = 1, [row], parameter_count(net)
    for name in ("best.pt", "last.pt"):
        checkpoint.save(run / name, ckpt)
    status = RunStatus(epochs_trained=1, best_epoch=1, best_val_loss=row.val_loss, converged=False)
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

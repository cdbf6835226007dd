"""What a run writes besides its checkpoints: log.csv, loss.png, steps.jsonl, TensorBoard.

``log.csv`` and ``loss.png`` are rewritten from the checkpoint's history (so a resume never
repeats or loses a row); ``steps.jsonl`` gets one JSON line per logged step and is cut back to
the checkpoint's step on resume; with ``--tensorboard`` the same scalars, per epoch the
validation metrics, and example depth maps go to ``RUN/tensorboard/`` (needs the tensorboard
extra: pip install 'spdnn_compiler[tensorboard]').
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import torch
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ...errors import ModelError
from ...fileio import output_folder, output_target, read_bounded, write_atomic
from ..model.records import EpochRow
from ..plots import loss_curves

LOG_COLUMNS = (
    "epoch",
    "step",
    "train_loss",
    "val_loss",
    "val_psnr",
    "val_rmse",
    "lr",
    "seconds",
    "converged",
)
STEP_EVERY = 20  # optimizer steps between step-log lines (and progress-bar updates)
MAX_STEP_LOG = 1 << 28  # bytes of steps.jsonl read on resume (~2 million lines, 40M steps)
MAX_STEP_LINE = 1000  # characters of one line (the log's own are ~130)


class StepRow(BaseModel):
    """One line of ``steps.jsonl``: the optimizer step, its epoch, the training loss, the
    learning rate and the samples/s (what older logs lack is None)."""

    model_config = ConfigDict(frozen=True)

    step: Annotated[int, Field(ge=0)]
    epoch: int | None = None
    train_loss: float | None = None
    lr: float | None = None
    samples_per_s: float | None = None

    def line(self) -> str:
        """The log's line (with its newline)."""
        return json.dumps(self.model_dump()) + "\n"


SEG_COLUMNS = tuple(
    {"val_psnr": "val_miou", "val_rmse": "val_accuracy"}.get(c, c) for c in LOG_COLUMNS
)


def write_logs(run: Path, history: list[EpochRow]) -> None:
    """log.csv and loss.png from the whole history (segmentation: mIoU and accuracy)."""
    columns = SEG_COLUMNS if history and history[0].segmentation else LOG_COLUMNS
    lines = [",".join(columns)]
    for row in history:
        lines.append(",".join(_cell(getattr(row, c)) for c in columns))
    write_atomic(run / "log.csv", "\n".join(lines) + "\n")
    write_atomic(run / "loss.png", loss_curves({"": history}))


def _cell(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "yes" if value else "no"
    return f"{value:.6g}" if isinstance(value, float) else str(value)


class StepLog:
    """steps.jsonl (always, rank 0) and TensorBoard scalars and images (when asked)."""

    def __init__(self, run: Path, step: int, tensorboard: bool, enabled: bool) -> None:
        self.enabled = enabled
        self.path = run / "steps.jsonl"
        self.writer: Any = None
        if not enabled:
            return
        output_target(self.path)  # a FIFO would block the first append, a device never end
        _truncate(self.path, step)
        if tensorboard:
            output_folder(run / "tensorboard", "TensorBoard folder")  # a file there: named
            try:
                from torch.utils.tensorboard import SummaryWriter  # late: optional (tensorboard)
            except ImportError:
                raise ModelError(
                    "--tensorboard needs the tensorboard package",
                    hint="pip install 'spdnn_compiler[tensorboard]' (or pip install tensorboard)",
                ) from None
            self.writer = SummaryWriter(str(run / "tensorboard"), purge_step=step or None)

    def step(self, step: int, epoch: int, loss: float, lr: float, rate: float) -> None:
        """One line of the step log."""
        if not self.enabled:
            return
        row = StepRow(step=step, epoch=epoch, train_loss=loss, lr=lr, samples_per_s=rate)
        with self.path.open("a", encoding="utf-8") as handle:
            handle.write(row.line())
        if self.writer is not None:
            self.writer.add_scalar("train/loss", loss, step)
            self.writer.add_scalar("train/lr", lr, step)
            self.writer.add_scalar("train/samples_per_s", rate, step)

    def epoch(self, row: EpochRow, examples: torch.Tensor | None) -> None:
        """Per-epoch scalars, and (B,1,H,W) predictions beside their truth as images."""
        if self.writer is None:
            return
        step = row.step or 0
        values = row.model_dump()
        for key in [k for k in values if k == "train_loss" or k.startswith("val_")]:
            self.writer.add_scalar(f"epoch/{key}", float(values[key]), step)
        if examples is not None:
            self.writer.add_images("val/prediction_and_truth", examples.clamp(0, 1), step)
        self.writer.flush()

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


def _truncate(path: Path, step: int) -> None:
    """Drop the lines past ``step`` (written after the checkpoint a run resumes from), and any
    line that is not one of the log's (read bounded: at most :data:`MAX_STEP_LOG` bytes)."""
    if not path.is_file():
        return
    raw = read_bounded(path, MAX_STEP_LOG, "the step log", ModelError)
    kept = []
    for line in raw.decode("utf-8", errors="replace").splitlines(keepends=True):
        try:
            if len(line) <= MAX_STEP_LINE and StepRow.model_validate_json(line).step <= step:
                kept.append(line)
        except ValidationError:
            continue
    write_atomic(path, "".join(kept))

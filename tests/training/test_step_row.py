"""A line of a run's step log (steps.jsonl) is one typed StepRow: written as the log always
was, read back equal; an older line (step and epoch only) still reads, a foreign one does not."""

from __future__ import annotations

import json

import pytest
from pydantic import ValidationError

from spdnn_compiler.runtime.train.logs import StepRow


def test_a_step_line_reads_back_as_written() -> None:
    row = StepRow(step=40, epoch=2, train_loss=0.25, lr=0.002, samples_per_s=11.5)
    line = row.line()
    assert json.loads(line) == {
        "step": 40,
        "epoch": 2,
        "train_loss": 0.25,
        "lr": 0.002,
        "samples_per_s": 11.5,
    }
    assert StepRow.model_validate_json(line) == row
    assert StepRow.model_validate_json('{"step": 20, "epoch": 1}').train_loss is None


@pytest.mark.parametrize("line", ['{"step": "x"}', '{"step": -1}', "[1]", '{"epoch": 1}'])
def test_a_foreign_line_is_not_a_step_row(line: str) -> None:
    with pytest.raises(ValidationError):
        StepRow.model_validate_json(line)

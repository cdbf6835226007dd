"""--init from a checkpoint of the same model (fine-tuning), and its refusals."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from spdnn_compiler.errors import ModelError
from spdnn_compiler.runtime.model import checkpoint
from spdnn_compiler.runtime.train.warmstart import initial_weights


def test_a_checkpoint_of_the_same_model_gives_its_weights(tiny_run: Path) -> None:
    ckpt = checkpoint.load(tiny_run / "best.pt")
    weights = initial_weights(str(tiny_run / "best.pt"), ckpt.source_sha256)
    assert weights.keys() == ckpt.model.keys()
    assert all(torch.equal(weights[k], ckpt.model[k]) for k in weights)


def test_a_checkpoint_of_another_model_is_refused(tiny_run: Path) -> None:
    with pytest.raises(ModelError, match="trained for another model"):
        initial_weights(str(tiny_run / "best.pt"), "0" * 64)


def test_a_file_that_is_neither_names_the_init_format(tmp_path: Path) -> None:
    junk = tmp_path / "junk.pt"
    torch.save({"format": "something-else"}, junk)
    with pytest.raises(ModelError, match="spdnnc-init"):
        initial_weights(str(junk), "0" * 64)

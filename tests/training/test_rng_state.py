"""A checkpoint's RNG states are one typed RngState: saved and loaded they continue the same
streams, and a damaged one is a located ModelError naming it, not a KeyError on resume."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest
import torch

from spdnn_compiler.errors import ModelError
from spdnn_compiler.runtime.model import checkpoint
from spdnn_compiler.runtime.model.checkpoint import Checkpoint, RngState
from spdnn_compiler.runtime.model.config import TrainConfig


def _ckpt(rng: RngState | None) -> Checkpoint:
    config = TrainConfig(data="d", out="o")
    return Checkpoint(config=config, model={}, source_sha256="0" * 64, rng=rng)


def _draws() -> tuple[float, float, float]:
    return random.random(), float(np.random.rand()), float(torch.rand(1))


def test_a_saved_rng_state_continues_the_same_streams(tmp_path: Path) -> None:
    path = tmp_path / "c.pt"
    checkpoint.save(path, _ckpt(RngState.capture()))
    expected = _draws()
    loaded = checkpoint.load(path).rng
    assert loaded is not None
    loaded.restore()
    assert _draws() == expected
    assert set(loaded.to_payload()) == {"python", "numpy", "torch", "cuda"}


@pytest.mark.parametrize(
    ("change", "name"),
    [
        ({}, "rng.python"),
        ({"python": (3, (1, 2), None)}, "rng.python"),
        ({"numpy": ("MT19937", torch.zeros(3, dtype=torch.int64), 0, 0, 0.0)}, "rng.numpy"),
        ({"torch": torch.zeros(4)}, "rng.torch"),
        ({"cuda": "x"}, "rng.cuda"),
    ],
)
def test_a_damaged_rng_state_is_named(change: dict[str, object], name: str) -> None:
    rng = RngState.capture().to_payload()
    rng = {} if not change else rng | change
    payload = _ckpt(None).to_payload() | {"rng": rng}
    with pytest.raises(ModelError, match=f"the checkpoint's '{name}' is not") as info:
        Checkpoint.from_payload(payload, "c.pt")
    assert info.value.location is not None and info.value.location.file == "c.pt"

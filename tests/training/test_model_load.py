"""Loading a model for inference opens its checkpoint once (``runtime.model.load``)."""

from __future__ import annotations

import builtins
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import torch
from conftest import TINY_SPEC

from spdnn_compiler.runtime.model import checkpoint
from spdnn_compiler.runtime.model.build import instantiate
from spdnn_compiler.runtime.model.checkpoint import Checkpoint
from spdnn_compiler.runtime.model.config import TrainConfig
from spdnn_compiler.runtime.model.load import load_for_inference
from spdnn_compiler.runtime.model.plan import plan_from_spec_yaml


def _tiny_checkpoint(path: Path) -> dict[str, torch.Tensor]:
    plan = plan_from_spec_yaml(TINY_SPEC, "tiny")
    torch.manual_seed(5)
    weights = instantiate(plan).state_dict()
    cfg = TrainConfig(data="d", out="o", model=["tiny.yaml"])
    checkpoint.save(
        path, Checkpoint(cfg, weights, plan.source_sha256, spec_yaml=plan.spec_yaml, epoch=1)
    )
    return weights


def _count_opens(monkeypatch: pytest.MonkeyPatch, target: Path) -> list[str]:
    """Every open of ``target`` through os.open or open() from now on (by resolved path)."""
    opened: list[str] = []
    wanted = os.path.realpath(target)

    def counting(real: Callable[..., Any], how: str) -> Callable[..., Any]:
        def call(file: Any, *args: Any, **kwargs: Any) -> Any:
            if isinstance(file, str | os.PathLike) and os.path.realpath(file) == wanted:
                opened.append(how)
            return real(file, *args, **kwargs)

        return call

    monkeypatch.setattr(os, "open", counting(os.open, "os.open"))
    monkeypatch.setattr(builtins, "open", counting(builtins.open, "open"))
    return opened


@pytest.mark.parametrize("name", ["run.pt", "run.weights"])  # by suffix, or by content only
def test_a_checkpoint_is_opened_once_per_load(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str
) -> None:
    path = tmp_path / name
    weights = _tiny_checkpoint(path)
    opened = _count_opens(monkeypatch, path)
    loaded = load_for_inference([str(path)])
    assert len(opened) == 1, opened
    assert loaded.trained and (loaded.channels, loaded.size) == (1, (32, 96))
    for key, tensor in loaded.model.state_dict().items():
        assert torch.equal(tensor, weights[key]), key


def test_a_spec_file_loads_untrained(tmp_path: Path) -> None:
    spec = tmp_path / "tiny.yaml"
    spec.write_text(TINY_SPEC, encoding="utf-8")
    loaded = load_for_inference([str(spec)])
    assert not loaded.trained and loaded.checkpoint is None and loaded.channels == 1


def test_an_init_file_is_checked_field_by_field(tmp_path: Path) -> None:
    from spdnn_compiler.errors import ModelError
    from spdnn_compiler.runtime.model.initfile import InitFile, load_init

    init = InitFile({"w": torch.ones(2)}, "name: x\n", "ab" * 32, {"a": "a.pt"}, {"n": ["a"]}, [])
    path = tmp_path / "init.pt"
    checkpoint.save(path, init.to_payload())
    back = InitFile.read(path)
    assert (back.parts, back.sources, back.random) == ({"a": "a.pt"}, {"n": ["a"]}, [])
    assert torch.equal(load_init(str(path), "ab" * 32)["w"], torch.ones(2))
    with pytest.raises(ModelError, match="built for another merged model"):
        load_init(str(path), "cd" * 32)
    for key, bad in (("parts", {"a": 1}), ("sources", {"n": "a"}), ("random", None)):
        checkpoint.save(path, init.to_payload() | {key: bad})
        with pytest.raises(ModelError, match=f"the init file's '{key}' is"):
            InitFile.read(path)

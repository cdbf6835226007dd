"""spdnnc eval --photometric: PSNR under brightness and gamma changes of the gray input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from conftest import spdnnc

from spdnn_compiler.runtime.infer.photometric import VARIANTS, photometric_invariance
from spdnn_compiler.runtime.model.load import load_for_inference


def test_eval_reports_each_variant_beside_the_unchanged_set(
    tiny_run: Path, train_data: Path, tmp_path: Path
) -> None:
    out = tmp_path / "m.json"
    result = spdnnc("eval", str(tiny_run / "best.pt"), "--data", str(train_data),
                    "--photometric", "--json", str(out))  # fmt: skip
    assert "photometric invariance" in result.stdout
    for name in VARIANTS:
        assert name in result.stdout
    record = json.loads(out.read_text())["photometric_psnr"]
    assert set(record) == set(VARIANTS)
    assert record["as is"] == pytest.approx(json.loads(out.read_text())["metrics"]["psnr"])


def test_a_brightness_blind_model_is_invariant(tiny_run: Path, train_data: Path) -> None:
    loaded = load_for_inference([str(tiny_run / "best.pt")])
    for p in loaded.model.parameters():  # a model that ignores its input: PSNR cannot move
        torch.nn.init.zeros_(p)
    psnr = {k: v["psnr"] for k, v in photometric_invariance(
        loaded.model, str(train_data), "gray", loaded.size).items()}  # fmt: skip
    assert len(set(round(v, 9) for v in psnr.values())) == 1

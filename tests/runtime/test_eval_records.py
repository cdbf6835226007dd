"""The typed records of ``spdnnc eval --json`` (infer/evalrecords.py): the fields given are
the document's keys (sorted), those never given are left out, and the file reads back typed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from spdnn_compiler.errors import ModelError
from spdnn_compiler.runtime.infer.evalrecords import (
    CheckpointEval,
    CheckpointInfo,
    EngineSettings,
    read_eval_json,
)
from spdnn_compiler.runtime.infer.evaluate import Evaluation, write_json

METRICS = {"psnr": 20.5, "ssim": None}
KEYS = "data flip_average images median_scaling metrics name per_image split truth"


def _evaluation(**given: object) -> Evaluation:
    info = CheckpointInfo(
        split="test", truth="exact", data="d", median_scaling=False, flip_average=False
    )
    for name, value in given.items():
        setattr(info, name, value)
    return Evaluation("run", METRICS, 1, {"a.png": METRICS}, info)


def test_unset_fields_are_left_out_and_the_keys_sorted() -> None:
    body = json.loads(_evaluation().to_json())
    assert list(body) == sorted(body)
    assert set(body) == set(KEYS.split())
    settings = {"engine": "openvino", "precision": "bf16", "threads": None, "static_batch": True}
    engine = EngineSettings.model_validate(settings)
    text = _evaluation(engine=engine, psnr_fp32=None, psnr_change_vs_fp32=-0.25).to_json()
    body = json.loads(text)
    assert body["engine"] == settings  # the engine's own keys kept
    assert body["psnr_fp32"] is None and body["psnr_change_vs_fp32"] == -0.25
    assert "checkpoint" not in body and "photometric_psnr" not in body


def test_assignment_is_validated() -> None:
    info = _evaluation().info
    assert isinstance(info, CheckpointInfo)
    with pytest.raises(ValueError, match="psnr_fp32"):
        info.psnr_fp32 = "high"  # type: ignore[assignment]


def test_the_file_reads_back_typed(tmp_path: Path) -> None:
    path = tmp_path / "e.json"
    evaluation = _evaluation(checkpoint="run/best.pt")
    write_json(evaluation, str(path))
    typed = read_eval_json(path)
    assert isinstance(typed, CheckpointEval) and typed.checkpoint == "run/best.pt"
    assert typed.metrics == METRICS and typed.engine is None
    assert json.dumps(typed.given(), indent=2, sort_keys=True) + "\n" == path.read_text()
    path.write_text(json.dumps({**json.loads(path.read_text()), "images": "two"}))
    with pytest.raises(ModelError, match="'images' is invalid"):
        read_eval_json(path)

"""spdnnc export and spdnnc bench as a user runs them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch
from click.testing import CliRunner

from spdnn_compiler.cli import main
from spdnn_compiler.runtime.train.model import load_for_inference


def test_export_writes_onnx_that_agrees_with_the_checkpoint(tiny_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "m.onnx"
    result = CliRunner().invoke(main, ["export", str(tiny_run / "last.pt"), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "ONNX Runtime agrees with torch" in result.output
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    x = np.random.default_rng(0).random((3, 1, 32, 96), dtype=np.float32)  # another batch size
    (got,) = session.run(None, {session.get_inputs()[0].name: x})
    with torch.inference_mode():
        expected = load_for_inference([str(tiny_run / "last.pt")]).model(torch.from_numpy(x))
    assert np.abs(got - expected.numpy()).max() < 1e-4


def test_bench_prints_and_writes_records(tiny_spec: Path, tmp_path: Path) -> None:
    out = tmp_path / "b.json"
    args = [
        "bench",
        str(tiny_spec),
        "--batch",
        "1,2",
        "--repeats",
        "2",
        "--threads",
        "1",
        "--json",
        str(out),
    ]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    assert "of matmul" in result.output
    records = json.loads(out.read_text())
    assert {(r["backend"], r["batch"]) for r in records} >= {("eager", 1), ("eager", 2)}
    for r in records:
        assert r["fps"] > 0 and r["seconds_per_megapixel"] > 0 and 0 < r["fraction_of_matmul"]


def test_bench_and_export_errors(tmp_path: Path) -> None:
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"junk")
    for args in (
        ["bench", str(bad)],
        ["export", str(bad), "-o", str(tmp_path / "x.onnx")],
        ["bench", "nothing.yaml", "--batch", "0"],
    ):
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 2, result.output
        assert "Traceback" not in result.output

"""spdnnc export and spdnnc bench as a user runs them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest
import torch
from click.testing import CliRunner

from spdnn_compiler.cli import main
from spdnn_compiler.runtime.model.load import load_for_inference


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
    args = ["bench", str(tiny_spec), "--batch", "1,2", "--repeats", "2", "--threads", "1",
            "--engine", "torch", "--json", str(out)]  # fmt: skip
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    assert "of matmul" in result.output and "load average:" in result.output
    assert "goal fp32 batch 1 >= 0.65 of matmul" in result.output
    body = json.loads(out.read_text())
    assert set(body) == {"meta", "records", "warnings"}
    records = body["records"]
    assert {(r["backend"], r["batch"]) for r in records} == {
        ("eager", 1), ("eager", 2), ("folded", 1), ("folded", 2)
    }  # fmt: skip
    for r in records:
        assert r["fps"] >= r["fps_median"] > 0 and 0 < r["fraction_of_matmul"]
        assert r["spread"] >= 0 and r["settings"]["engine"] == "torch"
    meta = body["meta"]
    assert meta["threads"] == 1 and meta["versions"]["torch"] == torch.__version__
    assert meta["cpu"]["model"] and isinstance(meta["cpu"]["flags"], list)
    assert meta["flops_per_sample"] == load_for_inference([str(tiny_spec)]).plan.flops


def test_bench_refuses_a_size_memory_cannot_hold(tiny_spec: Path) -> None:
    args = ["bench", str(tiny_spec), "--size", "4096x4096", "--batch", "1024"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 2 and "GB available" in result.output
    assert "Traceback" not in result.output


def test_eval_engine_and_bf16_psnr_change(tiny_run: Path, train_data: Path, tmp_path: Path) -> None:
    from spdnn_compiler.runtime.model.device import bf16_is_fast

    base = ["eval", str(tiny_run / "last.pt"), "--data", str(train_data)]
    torch_json, ort_json = tmp_path / "t.json", tmp_path / "o.json"
    for engine, path in (("torch", torch_json), ("onnxruntime", ort_json)):
        result = CliRunner().invoke(main, [*base, "--engine", engine, "--json", str(path)])
        assert result.exit_code == 0, result.output
    t, o = json.loads(torch_json.read_text()), json.loads(ort_json.read_text())
    assert t["engine"]["engine"] == "torch" and o["engine"]["engine"] == "onnxruntime"
    for key in ("mse", "abs_rel", "a1"):  # engines agree to 1e-4: the metrics agree closely
        assert abs(t["metrics"][key] - o["metrics"][key]) < 1e-3
    result = CliRunner().invoke(main, [*base, "--engine", "torch", "--precision", "bf16",
                                       "--json", str(tmp_path / "b.json")])  # fmt: skip
    if not bf16_is_fast(torch.device("cpu")):
        assert result.exit_code == 2 and "needs fast bf16 hardware" in result.output
        return
    assert result.exit_code == 0, result.output
    body = json.loads((tmp_path / "b.json").read_text())
    assert body["psnr_fp32"] == pytest.approx(t["metrics"]["psnr"], abs=1e-3)
    assert body["psnr_change_vs_fp32"] == pytest.approx(body["metrics"]["psnr"] - body["psnr_fp32"])
    assert "bf16 vs fp32 (torch): PSNR" in result.output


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

"""ONNX export: dynamic batch, agreement with torch, atomic writes, quiet, clear errors."""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from spdnn_compiler.errors import ModelError, OutputError
from spdnn_compiler.runtime.infer import bench, export
from spdnn_compiler.runtime.model.load import Loaded, load_for_inference

pytest.importorskip("onnxruntime")


@pytest.fixture(scope="module")
def tiny(tiny_spec_path: str) -> Loaded:
    loaded = load_for_inference([tiny_spec_path])
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():  # trained-looking batch norms, so that the export must carry them
        for m in loaded.model.modules():
            if isinstance(m, nn.BatchNorm2d):
                m.running_mean.copy_(torch.randn(m.num_features, generator=g))
                m.running_var.copy_(torch.rand(m.num_features, generator=g) + 0.5)
    return loaded


@contextlib.contextmanager
def captured_fds(sink: Path) -> Iterator[None]:
    """Send the process's stdout and stderr (file descriptors 1 and 2) to ``sink``."""
    sys.stdout.flush(), sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with sink.open("wb") as handle:
        os.dup2(handle.fileno(), 1), os.dup2(handle.fileno(), 2)
        try:
            yield
        finally:
            sys.stdout.flush(), sys.stderr.flush()
            os.dup2(saved[0], 1), os.dup2(saved[1], 2)
            os.close(saved[0]), os.close(saved[1])


@pytest.fixture(scope="module")
def exported(tiny: Loaded, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, float, str]:
    """The tiny model exported once (the slow part), with what the export printed."""
    root = tmp_path_factory.mktemp("onnx")
    path = root / "out" / "tiny.onnx"  # the folder is created
    with (
        captured_fds(root / "console.txt"),
        contextlib.redirect_stdout(sys.__stdout__),
        contextlib.redirect_stderr(sys.__stderr__),
    ):
        diff = export.export_onnx(tiny.model, path, tiny.channels, tiny.size)
    return path, diff, (root / "console.txt").read_text(errors="replace")


def test_export_is_quiet(exported: tuple[Path, float, str]) -> None:
    assert exported[2] == ""


def test_export_agrees_with_torch_at_any_batch(
    tiny: Loaded, exported: tuple[Path, float, str]
) -> None:
    path, diff, _ = exported
    assert tiny.channels == 1 and tiny.size == (16, 32)
    assert 0 <= diff <= 1e-4
    assert [p.name for p in path.parent.iterdir()] == ["tiny.onnx"]  # no temporary file left
    session = export.ort_session(path, threads=1)
    assert session.get_inputs()[0].name == "x"
    for batch in (1, 3, 7):  # the batch axis is dynamic
        x = torch.rand(batch, 1, 16, 32)
        with torch.inference_mode():
            expected = tiny.model(x).numpy()
        got = export.run_onnx(session, x.numpy())
        assert got.shape == (batch, 1, 16, 32)
        np.testing.assert_allclose(got, expected, atol=1e-4, rtol=0)


def test_a_disagreeing_export_is_refused_and_not_written(
    tiny: Loaded, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(export, "onnx_bytes", lambda *a: b"")  # the export itself is tested above
    monkeypatch.setattr(export, "ort_session", lambda *a: None)
    monkeypatch.setattr(export, "max_difference", lambda *a, **k: 0.01)
    path = tmp_path / "bad.onnx"
    with pytest.raises(ModelError, match=r"ONNX Runtime disagrees with torch by 0\.01"):
        export.export_onnx(tiny.model, path, 1, (16, 32))
    monkeypatch.setattr(export, "max_difference", lambda *a, **k: float("nan"))
    with pytest.raises(ModelError, match="disagrees"):
        export.export_onnx(tiny.model, path, 1, (16, 32))
    assert list(tmp_path.iterdir()) == []


def test_an_unwritable_output_is_an_output_error(tiny: Loaded, tmp_path: Path) -> None:
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="is not a folder") as info:
        export.export_onnx(tiny.model, blocker / "sub" / "m.onnx", 1, (16, 32))
    assert info.value.location is not None and info.value.location.file.endswith("m.onnx")
    with pytest.raises(OutputError, match="it is a folder"):
        export.export_onnx(tiny.model, tmp_path, 1, (16, 32))
    assert blocker.read_text() == "x"


class NotExportable(nn.Module):
    """Data-dependent control flow, which torch.export cannot capture."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x if float(x.sum()) > 0 else -x


def test_a_model_that_cannot_be_exported_is_a_model_error(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="cannot be exported to ONNX") as info:
        export.export_onnx(NotExportable(), tmp_path / "m.onnx", 1, (4, 4))
    assert "\n" not in info.value.message
    assert list(tmp_path.iterdir()) == []


def test_an_unreadable_onnx_file_is_a_model_error(tmp_path: Path) -> None:
    path = tmp_path / "junk.onnx"
    path.write_bytes(b"not onnx")
    with pytest.raises(ModelError, match="ONNX Runtime cannot load the model"):
        export.ort_session(path)


def test_bench_runs_onnx_runtime(
    tiny: Loaded, exported: tuple[Path, float, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    data = exported[0].read_bytes()
    monkeypatch.setattr(export, "onnx_bytes", lambda *a: data)  # exported once, above
    run = bench.bench(
        tiny.model,
        1,
        (16, 32),
        batches=(2,),
        threads=1,
        backends=("onnx",),  # the old name of the onnxruntime backend
        repeats=2,
        warmup=1,
        matmul_size=128,
    )
    (rec,) = run.records
    assert rec.backend == "onnxruntime" and rec.batch == 2
    assert rec.settings["graph_optimization_level"] == "ORT_ENABLE_ALL"
    assert rec.fps > 0 and rec.fraction_of_matmul > 0
    assert rec.max_abs_diff is not None and rec.max_abs_diff <= 1e-4

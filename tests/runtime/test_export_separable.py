"""ONNX export of an emitted model with depthwise-separable convs (``kD``): the project's export
path writes it, and ONNX Runtime's output equals torch's within the export tolerance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import import_source
from torch import nn

from spdnn_compiler.emit import emit_model
from spdnn_compiler.pipeline import compile_specs
from spdnn_compiler.runtime.infer import export
from spdnn_compiler.spec import parse_spec

pytest.importorskip("onnxruntime", reason="the ONNX check needs onnxruntime (pip install .[onnx])")

SPEC = """\
name: sep
input: {channels: 1, height: 16, width: 32}
defaults: {filters: 4}
layers:
  - {id: a, label: 3C}
  - {id: b, label: 3D2P}
  - {id: c, label: 5D, batch_norm: false, from: [a, b]}
"""


def test_exported_separable_model_agrees_with_torch(tmp_path: Path) -> None:
    spec = parse_spec(SPEC, "sep.yaml")
    source = emit_model(compile_specs([spec]).merge.contracted, [spec])
    model = import_source(source, tmp_path, "separable_onnx").SPDNN()
    assert any(isinstance(m, nn.Conv2d) and m.groups == 4 for m in model.modules())
    generator = torch.Generator().manual_seed(0)
    with torch.no_grad():  # trained-looking batch norms, so that the export must carry them
        for m in model.modules():
            if isinstance(m, nn.BatchNorm2d):
                m.running_mean.copy_(torch.randn(m.num_features, generator=generator))
                m.running_var.copy_(torch.rand(m.num_features, generator=generator) + 0.5)
    path = tmp_path / "sep.onnx"
    diff = export.export_onnx(model, path, 1, (16, 32))
    assert 0 <= diff <= export.TOLERANCE
    session = export.ort_session(path, threads=1)
    x = torch.rand(3, 1, 16, 32, generator=generator)
    with torch.inference_mode():
        expected = model.eval()(x).numpy()
    got = export.run_onnx(session, x.numpy())
    assert got.shape == (3, 1, 16, 32)
    np.testing.assert_allclose(got, expected, rtol=0, atol=export.TOLERANCE)

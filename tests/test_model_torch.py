"""The emitted model runs: shapes, range, fx, TorchScript, torch.compile, ONNX, equivalence."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
import torch
from helpers import PAPER_SPECS, import_source
from torch import nn
from torch.nn import functional as F

from spdnn_compiler.emit import emit_model
from spdnn_compiler.pipeline import compile_paths
from spdnn_compiler.shapes import graph_cost


@pytest.fixture(scope="module")
def paper(tmp_path_factory: pytest.TempPathFactory) -> ModuleType:
    compiled = compile_paths(PAPER_SPECS)
    source = emit_model(compiled.merge.contracted, list(compiled.specs))
    return import_source(source, tmp_path_factory.mktemp("paper"), "paper_model")


def _model(module: ModuleType) -> nn.Module:
    torch.manual_seed(0)
    return module.SPDNN().eval()


def test_forward_shape_and_range(paper: ModuleType) -> None:
    x = torch.rand(3, 1, 80, 264)
    y = _model(paper)(x)
    assert y.shape == (3, 1, 80, 264)
    assert torch.all((y > 0) & (y < 1))
    assert paper.INPUT_SHAPE == (1, 80, 264) and paper.OUTPUT_SHAPE == (1, 80, 264)


def test_parameter_count_matches_the_compiler(paper: ModuleType) -> None:
    expected = graph_cost(compile_paths(PAPER_SPECS).merge.contracted).params
    assert sum(p.numel() for p in _model(paper).parameters()) == expected


def test_graph_constants_describe_the_model(paper: ModuleType) -> None:
    ids = [row[0] for row in paper.NODES]
    assert ids[0] == "input" and ids[-1] == "output" and "K" in ids
    assert ("K", "N", "unpool", 2, "repeat") in paper.EDGES
    model = _model(paper)
    for node_id, label, *_ in paper.NODES[1:]:
        assert hasattr(model, f"{node_id}_{label}")


def test_symbolic_trace(paper: ModuleType) -> None:
    model = _model(paper)
    traced = torch.fx.symbolic_trace(model)
    x = torch.rand(2, 1, 80, 264)
    assert torch.equal(traced(x), model(x))
    ops = {n.target for n in traced.graph.nodes if n.op == "call_function"}
    assert {torch.cat, torch.flatten, F.interpolate} <= ops
    modules = {n.target for n in traced.graph.nodes if n.op == "call_module"}
    assert "K_3C2P.0" in modules  # submodules keep their letter_label names


def test_torchscript(paper: ModuleType) -> None:
    model = _model(paper)
    scripted = torch.jit.script(model)
    x = torch.rand(2, 1, 80, 264)
    assert torch.equal(scripted(x), model(x))


def test_torch_compile(paper: ModuleType) -> None:
    model = _model(paper)
    compiled = torch.compile(model)
    x = torch.rand(2, 1, 80, 264)
    with torch.no_grad():
        torch.testing.assert_close(compiled(x), model(x), atol=1e-5, rtol=1e-4)


def test_onnx_export_agrees_with_torch(paper: ModuleType, tmp_path: Path) -> None:
    ort = pytest.importorskip("onnxruntime")
    model = _model(paper)
    x = torch.rand(2, 1, 80, 264)
    path = tmp_path / "model.onnx"
    batch = torch.export.Dim("batch")
    torch.onnx.export(model, (x,), str(path), dynamo=True, dynamic_shapes={"x": {0: batch}})
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    for n in (2, 5):  # the batch axis stays dynamic
        xs = torch.rand(n, 1, 80, 264)
        (got,) = session.run(None, {"x": xs.numpy()})
        np.testing.assert_allclose(got, model(xs).detach().numpy(), atol=1e-4, rtol=0)


class HandWrittenNet6(nn.Module):
    """net6 of the paper written by hand: 2×2 pooling, then the auto-encoder (Fig 18)."""

    def __init__(self) -> None:
        super().__init__()

        def conv(cin: int, cout: int = 16) -> nn.Sequential:
            return nn.Sequential(
                nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU()
            )

        self.c1, self.c2, self.c3, self.c4 = conv(1), conv(16), conv(16), conv(16)
        self.c5, self.c6 = conv(16), conv(16)
        self.f7 = nn.Sequential(nn.Linear(16 * 10 * 33, 30), nn.ReLU(), nn.Dropout(0.5))
        self.f8 = nn.Sequential(nn.Linear(30, 5280), nn.ReLU(), nn.Dropout(0.5))
        self.c9, self.c10 = conv(16), conv(16)
        self.out = nn.Sequential(nn.Conv2d(16, 1, 3, padding=1), nn.Sigmoid())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.c1(x)  # (N, 16, 80, 264)
        x = self.c4(self.c3(self.c2(F.max_pool2d(x, 2))))  # (N, 16, 40, 132)
        x = self.c6(self.c5(F.max_pool2d(x, 4)))  # (N, 16, 10, 33)
        x = self.f8(self.f7(torch.flatten(x, 1)))  # (N, 5280)
        x = self.c9(x.view(-1, 16, 10, 33))
        x = self.c10(F.interpolate(x, scale_factor=8.0, mode="nearest"))  # (N, 16, 80, 264)
        return self.out(x)


def test_single_network_merge_equals_a_hand_written_module(tmp_path: Path) -> None:
    net6 = [p for p in PAPER_SPECS if p.stem == "net6"]
    compiled = compile_paths(net6)
    module = import_source(
        emit_model(compiled.merge.contracted, list(compiled.specs)), tmp_path, "net6"
    )
    emitted = module.SPDNN()
    reference = HandWrittenNet6()
    count = sum(p.numel() for p in reference.parameters())
    assert sum(p.numel() for p in emitted.parameters()) == count
    assert graph_cost(compiled.merge.contracted).params == count
    # Same registration order, so copying the state dict in order copies every weight.
    state = emitted.state_dict()
    assert [v.shape for v in state.values()] == [v.shape for v in reference.state_dict().values()]
    reference.load_state_dict(dict(zip(reference.state_dict(), state.values(), strict=True)))
    emitted.eval(), reference.eval()
    x = torch.rand(2, 1, 80, 264)
    torch.testing.assert_close(emitted(x), reference(x), atol=0, rtol=0)


def test_training_step_reduces_the_loss(paper: ModuleType) -> None:
    model = paper.SPDNN().train()
    opt = torch.optim.SGD(model.parameters(), lr=0.01, momentum=0.9, nesterov=True)
    x, target = torch.rand(4, 1, 80, 264), torch.rand(4, 1, 80, 264)
    losses = []
    for _ in range(5):
        opt.zero_grad()
        loss = F.mse_loss(model(x), target)
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0]

"""Inference engines: each installed one agrees with eager torch to 1e-4 in fp32; bf16 where the
CPU has it; auto picks the fastest installed; impossible choices are refused clearly."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from spdnn_compiler.errors import ModelError
from spdnn_compiler.runtime.infer import engines
from spdnn_compiler.runtime.infer.engines.base import Engine, finite
from spdnn_compiler.runtime.infer.engines.factory import make_engine
from spdnn_compiler.runtime.model.device import bf16_is_fast, pick_device
from spdnn_compiler.runtime.model.load import Loaded, load_for_inference

BF16 = bf16_is_fast(torch.device("cpu"))


@pytest.fixture(scope="module")
def tiny(tiny_spec_path: str) -> Loaded:
    loaded = load_for_inference([tiny_spec_path])
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():  # trained-looking batch norms and weights: the output is not flat
        for m in loaded.model.modules():
            if isinstance(m, nn.BatchNorm2d):
                assert m.running_mean is not None and m.running_var is not None
                m.running_mean.copy_(torch.randn(m.num_features, generator=g) * 0.3)
                m.running_var.copy_(torch.rand(m.num_features, generator=g) + 0.5)
                m.weight.copy_(torch.randn(m.num_features, generator=g))
    return loaded


def _installed(name: str) -> object:
    reason = f"{name} is not installed (pip install 'spdnn-compiler[openvino]' or [onnx])"
    return pytest.param(name, marks=pytest.mark.skipif(not engines.installed(name), reason=reason))


@pytest.fixture(scope="module")
def built(tiny: Loaded) -> dict[tuple[str, str], Engine]:
    """Each engine built once (ONNX export is the slow part)."""
    return {}


def _engine(
    built: dict[tuple[str, str], Engine], tiny: Loaded, name: str, precision: str
) -> Engine:
    key = (name, precision)
    if key not in built:
        built[key] = make_engine(tiny.model, 1, tiny.size, name, precision, "cpu", 1)
    return built[key]


def _reference(tiny: Loaded, x: np.ndarray) -> np.ndarray:
    with torch.inference_mode():
        return tiny.model(torch.from_numpy(x)).numpy()


@pytest.mark.parametrize("name", [_installed(n) for n in engines.ENGINES])
def test_each_engine_agrees_with_torch_in_fp32(
    built: dict[tuple[str, str], Engine], tiny: Loaded, name: str
) -> None:
    engine = _engine(built, tiny, name, "fp32")
    assert engine.name == name and engine.precision == "fp32"
    x = np.random.default_rng(1).random((3, 1, 16, 32), dtype=np.float32)
    expected = _reference(tiny, x)
    assert float(np.std(expected)) > 1e-3  # the output varies, so agreement means something
    for batch in (1, 3):  # one compiled shape per batch size in OpenVINO
        got = engine(x[:batch])
        assert got.shape == (batch, 1, 16, 32) and got.dtype == np.float32
        assert np.abs(got - expected[:batch]).max() <= 1e-4
    streamed = list(engine.stream((f"k{i}", x[i : i + 1]) for i in range(3)))
    assert [k for k, _ in streamed] == ["k0", "k1", "k2"]  # in order, even from a queue
    for i, (_, out) in enumerate(streamed):
        assert np.abs(out - expected[i : i + 1]).max() <= 1e-4


@pytest.mark.skipif(not engines.installed("openvino"), reason="openvino is not installed")
def test_openvino_states_f32_and_threads(
    built: dict[tuple[str, str], Engine], tiny: Loaded
) -> None:
    engine = _engine(built, tiny, "openvino", "fp32")
    engine(np.zeros((1, 1, 16, 32), np.float32))
    settings = engine.settings()
    assert settings["properties"]["INFERENCE_PRECISION_HINT"] == "f32"
    assert settings["properties"]["PERFORMANCE_HINT"] == "LATENCY"
    assert settings["stream_properties"]["PERFORMANCE_HINT"] == "THROUGHPUT"
    compiled = engine.compiled[1]  # type: ignore[attr-defined]
    assert compiled.get_property("INFERENCE_PRECISION_HINT").get_type_name() == "f32"
    assert int(compiled.get_property("INFERENCE_NUM_THREADS")) == 1


@pytest.mark.skipif(not BF16, reason="this CPU has neither AMX nor AVX-512 BF16")
@pytest.mark.parametrize("name", ["torch", _installed("openvino")])
def test_bf16_is_close_to_fp32(
    built: dict[tuple[str, str], Engine], tiny: Loaded, name: str
) -> None:
    engine = _engine(built, tiny, name, "bf16")
    x = np.random.default_rng(2).random((2, 1, 16, 32), dtype=np.float32)
    diff = np.abs(engine(x) - _reference(tiny, x)).max()
    assert 0 < diff <= 2e-2  # bf16 keeps 8 bits of mantissa: close, but not equal


@pytest.mark.skipif(BF16, reason="this CPU has fast bf16, so bf16 is not refused")
def test_bf16_is_refused_where_the_cpu_lacks_it(tiny: Loaded) -> None:
    with pytest.raises(ModelError, match="needs fast bf16 hardware"):
        make_engine(tiny.model, 1, tiny.size, "torch", "bf16")


def test_bf16_refusal_message(monkeypatch: pytest.MonkeyPatch, tiny: Loaded) -> None:
    import spdnn_compiler.runtime.model.device as device

    monkeypatch.setattr(device, "bf16_is_fast", lambda device: False)
    with pytest.raises(ModelError, match="this CPU has neither AMX nor AVX-512 BF16"):
        make_engine(tiny.model, 1, tiny.size, "torch", "bf16")


def test_auto_picks_the_fastest_installed(monkeypatch: pytest.MonkeyPatch) -> None:
    cpu = torch.device("cpu")
    have = {"torch", "onnxruntime", "openvino"}
    monkeypatch.setattr(engines, "installed", lambda name: name in have)
    assert engines.pick("auto", cpu) == "openvino"
    have.discard("openvino")
    assert engines.pick("auto", cpu) == "onnxruntime"
    assert engines.pick("auto", cpu, "bf16") == "torch"  # ONNX Runtime has no bf16
    have.discard("onnxruntime")
    assert engines.pick("auto", cpu) == "torch"
    assert engines.pick("auto", torch.device("cuda")) == "torch"
    with pytest.raises(ModelError, match="openvino is not installed"):
        engines.pick("openvino", cpu)


def test_impossible_choices_are_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(engines, "installed", lambda name: True)
    with pytest.raises(ModelError, match="runs on the CPU only"):
        engines.pick("openvino", torch.device("cuda"))
    with pytest.raises(ModelError, match="ONNX Runtime runs this model in fp32 only"):
        engines.pick("onnxruntime", torch.device("cpu"), "bf16")
    with pytest.raises(ModelError, match="unknown engine 'tvm'"):
        engines.pick("tvm", torch.device("cpu"))


@pytest.mark.skipif(torch.cuda.is_available(), reason="a CUDA device is present")
def test_cuda_without_a_device_is_refused() -> None:
    with pytest.raises(ModelError, match="no CUDA device is available"):
        pick_device("cuda")
    assert pick_device("auto").type == "cpu"


def test_a_non_finite_output_is_refused() -> None:
    with pytest.raises(ModelError, match="1 non-finite value"):
        finite(np.array([0.5, np.nan], np.float32), "x.png")
    out = np.array([0.5, 0.25], np.float32)
    assert finite(out, "x.png") is out


def test_no_page_fault_tax_per_forward() -> None:
    import resource
    from pathlib import Path

    paper = Path(__file__).resolve().parents[2] / "generated" / "model.py"
    loaded = load_for_inference([str(paper)])  # 1.4 MB activations: glibc would unmap them
    engine = make_engine(loaded.model, 1, loaded.size, "torch", "fp32", "cpu", 1)
    x = np.random.default_rng(0).random((1, 1, 80, 264), dtype=np.float32)
    engine(x), engine(x)  # warm-up
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(3):
        engine(x)
    per_forward = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 3
    assert per_forward < 1000  # without keep_heap: ~6,900 page faults per forward


class _Offset(Engine):
    """A test engine: eager torch plus a constant (so the agreement check has something to see)."""

    name = "offset"

    def __init__(self, model: nn.Module, offset: float) -> None:
        super().__init__("fp32", None)
        self.model, self.offset = model, offset

    def run(self, x: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return self.model(torch.from_numpy(x)).numpy() + self.offset


def test_a_new_engine_is_one_module_and_one_registry_line(
    monkeypatch: pytest.MonkeyPatch, tiny: Loaded
) -> None:
    import sys
    import types

    for offset, agrees in ((0.0, True), (1e-3, False)):
        module = types.ModuleType(f"{engines.__name__}.offset_engine")
        module.build = lambda model, *rest, offset=offset: _Offset(model, offset)  # type: ignore[attr-defined]
        monkeypatch.setitem(sys.modules, module.__name__, module)
        offset_kind = engines.EngineKind("Offset", "", False, False, ("offset",))
        monkeypatch.setattr(engines, "ENGINES", {"offset": offset_kind, **engines.ENGINES})
        monkeypatch.setattr(engines, "installed", lambda name: name in ("offset", "torch"))
        cpu = torch.device("cpu")
        assert engines.pick("offset", cpu) == "offset"
        assert engines.pick("auto", cpu) == "offset"  # the registry's order: installed, first
        assert engines.pick("auto", cpu, "bf16") == "torch"  # it has no bf16
        if agrees:
            engine = make_engine(tiny.model, 1, tiny.size, "offset", "fp32", "cpu")
            x = np.random.default_rng(0).random((2, 1, *tiny.size), dtype=np.float32)
            np.testing.assert_array_equal(engine(x), _reference(tiny, x))
        else:  # checked against eager torch like every engine
            with pytest.raises(ModelError, match="the offset engine disagrees with torch by 0.001"):
                make_engine(tiny.model, 1, tiny.size, "offset", "fp32", "cpu")
        monkeypatch.undo()

"""Batch-norm folding, FLOP counting and the benchmark records."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import torch
from torch import nn
from torch.nn import functional as F

from spdnn_compiler.errors import ModelError
from spdnn_compiler.pipeline import compile_paths
from spdnn_compiler.runtime.infer import bench, fold
from spdnn_compiler.runtime.infer.benchrecords import BenchMeta, BenchRecord, CpuInfo, MatmulRate
from spdnn_compiler.runtime.model.load import Loaded, load_for_inference
from spdnn_compiler.shapes import graph_cost

ROOT = Path(__file__).resolve().parents[2]
PAPER_SPECS = sorted(str(p) for p in (ROOT / "specs" / "paper").glob("net*.yaml"))


@pytest.fixture(scope="module")
def tiny(tiny_spec_path: str) -> Loaded:
    return load_for_inference([tiny_spec_path])


@pytest.fixture(scope="module")
def paper() -> Loaded:
    return load_for_inference([str(ROOT / "generated" / "model.py")])


def trained_looking(model: nn.Module, seed: int = 0) -> nn.Module:
    """Give every batch norm random statistics and affine weights, as after training."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, nn.BatchNorm2d):
                n = m.num_features
                m.running_mean.copy_(torch.randn(n, generator=g) * 0.5)
                m.running_var.copy_(torch.rand(n, generator=g) * 2 + 0.1)
                m.weight.copy_(torch.randn(n, generator=g))
                m.bias.copy_(torch.randn(n, generator=g) * 0.2)
    return model.eval()


def max_diff(a: nn.Module, b: nn.Module, x: torch.Tensor) -> float:
    with torch.inference_mode():
        return float((a(x) - b(x)).abs().max())


def test_folding_the_paper_model_keeps_its_output(paper: Loaded) -> None:
    model = trained_looking(paper.model, seed=1)
    folded = fold.inference_model(model)
    assert fold.batchnorm_count(model) == 20 and fold.batchnorm_count(folded) == 0
    x = torch.rand(2, 1, 80, 264, generator=torch.Generator().manual_seed(0))
    xc = x.contiguous(memory_format=torch.channels_last)
    with torch.inference_mode():
        assert float((folded(xc) - model(x)).abs().max()) <= 1e-4
    assert fold.batchnorm_count(model) == 20  # the original is left alone


def test_folding_the_tiny_model_with_trained_statistics(tiny: Loaded) -> None:
    model = trained_looking(tiny.model, seed=2)
    folded = fold.fold_batchnorm(model)
    conv = folded.A_3C[0]
    assert conv.bias is not None and isinstance(folded.A_3C[1], nn.Identity)
    x = torch.rand(3, 1, 16, 32, generator=torch.Generator().manual_seed(0))
    assert max_diff(folded, model, x) <= 1e-5
    # The folded conv is conv(x) * gamma / sqrt(var + eps) + (beta - gamma * mean / sqrt(...)).
    bn = model.A_3C[1]
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    with torch.no_grad():
        reference = (
            F.conv2d(x, model.A_3C[0].weight, padding=1) * scale[:, None, None]
            + (bn.bias - bn.running_mean * scale)[:, None, None]
        )
        torch.testing.assert_close(conv(x), reference, atol=1e-5, rtol=1e-5)


class Loose(nn.Module):
    """Conv and batch norm as separate attributes (no nn.Sequential), one bn not after a conv."""

    def __init__(self) -> None:
        super().__init__()
        self.conv = nn.Conv2d(2, 3, 3, padding=1)
        self.bn = nn.BatchNorm2d(3)
        self.other = nn.BatchNorm2d(3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.bn(self.conv(x)))
        return self.other(y)


def test_folding_a_model_without_sequential_blocks() -> None:
    model = trained_looking(Loose(), seed=3)
    folded = fold.fold_batchnorm(model)
    assert fold.batchnorm_count(folded) == 1  # `other` follows a ReLU: kept
    x = torch.rand(2, 2, 8, 8)
    assert not hasattr(folded, "bn") and hasattr(folded, "other")
    assert not torch.equal(folded.conv.weight, model.conv.weight)
    assert max_diff(folded, model, x) <= 1e-5


def test_count_flops_equals_the_compiler(paper: Loaded, tiny: Loaded) -> None:
    expected = graph_cost(compile_paths(PAPER_SPECS).merge.contracted).flops
    assert expected == 1_097_015_040
    assert bench.count_flops(paper.model, 1, (80, 264)) == expected
    assert bench.model_flops(paper.model, 1, (80, 264), paper.plan.spec_yaml) == expected
    # By hand: 2 * 9 * cin * cout * 16 * 32 for 1->4, 4->4 and the 4->1 output conv.
    by_hand = 2 * 9 * 16 * 32 * (1 * 4 + 4 * 4 + 4 * 1)
    assert bench.count_flops(tiny.model, 1, (16, 32)) == by_hand
    assert bench.spec_flops(str(tiny.plan.spec_yaml)) == by_hand
    # At another size the compiler's figure (for the spec's size) is not used: counted instead.
    assert bench.model_flops(tiny.model, 1, (8, 16), tiny.plan.spec_yaml, (16, 32)) == by_hand // 4


def test_count_flops_counts_dense_layers() -> None:
    model = nn.Sequential(nn.Flatten(), nn.Linear(12, 5), nn.ReLU(), nn.Linear(5, 2))
    assert bench.count_flops(model, 3, (2, 2)) == 2 * (12 * 5 + 5 * 2)


KEYS = {
    "backend",
    "precision",
    "batch",
    "fps",
    "fps_median",
    "seconds_per_megapixel",
    "gflops",
    "fraction_of_matmul",
    "matmul_gflops",
    "threads",
    "seconds",
    "seconds_median",
    "spread",
}


def test_bench_records(tiny: Loaded) -> None:
    lines: list[str] = []
    run = bench.bench(
        tiny.model,
        1,
        (16, 32),
        batches=(1, 3),
        threads=1,
        backends=("eager", "folded"),
        train=True,
        repeats=3,
        warmup=1,
        matmul_size=256,
        log=lines.append,
    )
    records = run.records
    assert [(r.backend, r.batch) for r in records] == [
        ("eager", 1),
        ("eager", 3),
        ("folded", 1),
        ("folded", 3),
        ("train", 1),
        ("train", 3),
    ]
    mm = run.meta.matmul
    for r in records:
        written = r.to_json()  # the --json record: these keys at least, settings beside
        assert KEYS <= set(written) and "settings" in written
        for key in KEYS - {"backend", "batch", "precision", "spread"}:
            assert written[key] > 0, key
        assert r.threads == 1 and r.precision == "fp32"
        assert r.seconds <= r.seconds_median <= r.seconds_max  # best, median, worst
        assert r.fps == pytest.approx(r.batch / r.seconds)
        assert r.seconds_per_megapixel == pytest.approx(r.seconds / (r.batch * 512e-6))
        # The denominator is the best-of matmul rate, the same for every record.
        assert r.matmul_gflops == mm.best_gflops >= mm.median_gflops
        assert r.fraction_of_matmul == pytest.approx(r.gflops / mm.best_gflops)
    flops = 2 * 9 * 512 * 24
    assert records[0].gflops == pytest.approx(flops / records[0].seconds / 1e9)
    assert records[4].train_samples_per_s == records[4].fps
    assert records[4].gflops == pytest.approx(3 * flops / records[4].seconds / 1e9)
    assert records[2].max_abs_diff is not None and records[2].max_abs_diff <= 1e-4
    # What does not apply is left out of the JSON: eager's difference, training rates elsewhere.
    assert "max_abs_diff" not in records[0].to_json() and "models" not in records[2].to_json()
    assert records[4].to_json()["models"] == 1 and "train_samples_per_s" in records[4].to_json()
    assert len(lines) == 6 and lines[0].startswith("eager fp32 batch 1:")
    meta = run.meta
    assert meta.repeats == 3 and meta.threads == 1 and meta.clock == "wall clock"
    assert meta.load_before >= 0 and meta.versions["torch"] == torch.__version__
    assert meta.cpu.logical_cpus is not None and meta.cpu.logical_cpus >= 1
    table = bench.format_table(records, meta)
    assert table.splitlines()[0].split()[:5] == ["backend", "prec", "batch", "fps", "median"]
    assert "of matmul" in table and "load average:" in table and "1 threads" in table


def test_bench_train_models_steps_each_copy_in_turn(
    tiny: Loaded, monkeypatch: pytest.MonkeyPatch
) -> None:
    """--train --seeds 3: one timed round steps three model copies (three runners called), fps
    is per model, model-samples/s three times it, GFLOP/s counts all three."""
    made: list[int] = []
    runner = bench.train_runner

    def counting(model: torch.nn.Module, x: torch.Tensor) -> bench.Runner:
        step = runner(model, x)
        index = len(made)
        made.append(0)

        def counted() -> None:
            made[index] += 1
            step()

        return counted

    monkeypatch.setattr(bench, "train_runner", counting)
    run = bench.bench(
        tiny.model,
        1,
        (16, 32),
        batches=(2,),
        threads=1,
        backends=("eager",),
        train=True,
        train_models=3,
        repeats=2,
        warmup=1,
        matmul_size=128,
    )
    train = next(r for r in run.records if r.backend == "train")
    assert len(made) == 3 and len(set(made)) == 1 and made[0] == 3  # warm-up + 2 rounds each
    assert train.models == 3 and train.fps == pytest.approx(2 / train.seconds)
    assert train.model_samples_per_s == pytest.approx(3 * train.fps)
    flops = 2 * 9 * 512 * 24
    assert train.gflops == pytest.approx(3 * 3 * 2 * flops / train.seconds / 1e9)
    assert "train x3" in bench.format_table(run.records, run.meta)


def test_rounds_interleave_the_matmul_and_every_backend(
    tiny: Loaded, monkeypatch: pytest.MonkeyPatch
) -> None:
    order: list[str] = []
    timed = bench.timed

    def spy(run: bench.Runner, clock: object) -> float:
        order.append(getattr(run, "__qualname__", "?"))
        return timed(run, clock)  # type: ignore[arg-type]

    monkeypatch.setattr(bench, "timed", spy)
    bench.bench(
        tiny.model, 1, (16, 32), batches=(1,), threads=1, backends=("eager", "folded"),
        repeats=3, warmup=0, matmul_size=64,
    )  # fmt: skip
    assert len(order) == 9  # 3 rounds of (matmul, eager, folded)
    rounds = [order[i : i + 3] for i in range(0, 9, 3)]
    assert rounds[0] == rounds[1] == rounds[2] and "matmul" in rounds[0][0]


def record(**fields: Any) -> BenchRecord:
    """A record with the given fields, the others 1 (or their defaults)."""
    base = dict.fromkeys(BenchRecord.model_fields, 1)
    base |= {"size": "1x1", "settings": {}, "models": None, "max_abs_diff": None}
    base |= {"train_samples_per_s": None, "model_samples_per_s": None}
    return BenchRecord.model_validate({**base, **fields})


def test_warnings_for_spread_and_load() -> None:
    mm = MatmulRate(size=64, best_gflops=1.0, median_gflops=1.0, spread=0.05)
    cpu = CpuInfo(model="x", logical_cpus=2, flags=[])
    meta = BenchMeta(
        clock="wall clock", threads=2, size="1x1", flops_per_sample=1, repeats=1, warmup=0,
        malloc="", matmul=mm, load_before=3.5, load_after=1.0, cpu=cpu, versions={},
    )  # fmt: skip
    records = [record(backend="eager", precision="fp32", batch=1, spread=0.3)]
    found = bench.warnings(records, meta)
    assert len(found) == 2
    assert "eager fp32 batch 1" in found[0] and "above 20%" in found[0]
    assert "load average 3.50 before" in found[1]
    meta = meta.model_copy(update={"load_before": 0.5})
    records = [records[0].model_copy(update={"spread": 0.1})]
    assert bench.warnings(records, meta) == []
    assert bench.benchinfo.spread([1.0, 1.0, 1.0, 1.0]) == 0.0
    assert bench.benchinfo.spread([1.0, 2.0, 3.0, 4.0, 5.0]) == pytest.approx(2.0 / 3.0)


def test_goals_take_the_best_engine_at_batch_1() -> None:
    rows = [
        record(backend="eager", precision="fp32", batch=1, fraction_of_matmul=0.3),
        record(backend="openvino", precision="fp32", batch=1, fraction_of_matmul=0.7),
        record(backend="openvino", precision="fp32", batch=8, fraction_of_matmul=0.9),
        record(backend="openvino", precision="bf16", batch=1, fraction_of_matmul=1.2),
    ]
    goals = bench.goals(rows)
    assert goals["fp32"].backend == "openvino" and goals["fp32"].met
    assert goals["fp32"].fraction_of_matmul == 0.7
    assert not goals["bf16"].met and goals["bf16"].goal == 1.5


def test_cpu_clock_times_one_thread(tiny: Loaded) -> None:
    run = bench.bench(
        tiny.model, 1, (16, 32), batches=(1,), backends=("eager",), repeats=2, warmup=0,
        matmul_size=64, clock="cpu",
    )  # fmt: skip
    assert run.meta.threads == 1 and run.meta.clock == "process CPU time, 1 thread"
    with pytest.raises(ModelError, match="--clock cpu times one thread"):
        bench.bench(tiny.model, 1, (16, 32), threads=2, clock="cpu", matmul_size=64)


def test_bench_refuses_what_memory_cannot_hold(paper: Loaded) -> None:
    estimate = bench.benchinfo.estimate_memory(paper.model, 1, (80, 264), (80, 264), 1)
    # At least the input and the first 16-channel layer's output, float32, per sample.
    assert estimate > 4 * 80 * 264 * (1 + 16)
    # The estimate scales with pixels and batch (the weights aside).
    big = bench.benchinfo.estimate_memory(paper.model, 1, (80, 264), (160, 528), 8)
    weights = 2 * sum(p.numel() * 4 for p in paper.model.parameters())
    assert big - weights == pytest.approx(32 * (estimate - weights), rel=1e-6)
    with pytest.raises(ModelError, match=r"needs about [\d,.]+ GB .* available"):
        bench.bench(paper.model, 1, (4096, 4096), batches=(1024,), own_size=(80, 264))


def test_bench_restores_threads(tiny: Loaded) -> None:
    before = torch.get_num_threads()
    bench.bench(
        tiny.model,
        1,
        (16, 32),
        batches=(1,),
        threads=1,
        backends=("eager",),
        repeats=1,
        warmup=0,
        matmul_size=64,
    )
    assert torch.get_num_threads() == before


def test_matmul_rate_is_positive() -> None:
    assert bench.matmul_gflops(threads=1, repeats=2, n=128) > 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"backends": ("eager", "tvm")}, "unknown backend 'tvm'"),
        ({"batches": (0,)}, "batch sizes must be at least 1"),
        ({"batches": ()}, "batch sizes must be at least 1"),
        ({"threads": 0}, "--threads must be at least 1"),
        ({"repeats": 0}, "repeats must be at least 1"),
        ({"clock": "sundial"}, "unknown clock 'sundial'"),
    ],
)
def test_bench_refuses_bad_arguments(tiny: Loaded, kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ModelError, match=message):
        args = {"size": (16, 32), "matmul_size": 64, **kwargs}
        bench.bench(tiny.model, 1, **args)  # type: ignore[arg-type]


def test_bench_refuses_a_size_the_model_cannot_take(paper: Loaded) -> None:
    with pytest.raises(ModelError, match=r"does not accept input of shape \(N, 1, 40, 132\)"):
        bench.bench(paper.model, 1, (40, 132), matmul_size=64, repeats=1)


def test_a_backend_that_disagrees_is_an_error(
    tiny: Loaded, monkeypatch: pytest.MonkeyPatch
) -> None:
    from spdnn_compiler.runtime.infer.engines import torch_engine

    def broken(model: nn.Module, channels: int, size: tuple[int, int]) -> nn.Module:
        wrong = fold.fold_batchnorm(model)
        with torch.no_grad():
            wrong.output_3C[0].bias.add_(1.0)
        return wrong

    monkeypatch.setattr(torch_engine, "rewrite", broken)
    with pytest.raises(ModelError, match="the torch engine disagrees with torch by"):
        bench.bench(
            tiny.model,
            1,
            (16, 32),
            batches=(1,),
            backends=("folded",),
            repeats=1,
            warmup=0,
            matmul_size=64,
        )


@pytest.mark.parametrize(
    ("cin", "cout", "k", "bias"), [(32, 1, 3, True), (4, 2, 5, True), (3, 1, 3, False)]
)
def test_tap_sum_equals_the_conv(cin: int, cout: int, k: int, bias: bool) -> None:
    torch.manual_seed(cin + cout + k)
    conv = nn.Conv2d(cin, cout, k, padding=k // 2, bias=bias)
    tapped = fold.TapSumConv(conv)
    x = torch.randn(2, cin, 7, 11)
    with torch.no_grad():
        torch.testing.assert_close(tapped(x), conv(x), atol=1e-5, rtol=1e-5)
        xc = x.contiguous(memory_format=torch.channels_last)
        torch.testing.assert_close(fold.channels_last(tapped)(xc), conv(x), atol=1e-5, rtol=1e-5)


def test_only_small_same_convs_become_tap_sums() -> None:
    model = nn.Sequential(
        nn.Conv2d(3, 1, 3, padding=1),  # replaced
        nn.Conv2d(1, 2, 3, padding=1, stride=2),  # strided: kept
        nn.Conv2d(2, 16, 3, padding=1),  # many outputs: kept
        nn.Conv2d(16, 1, 1),  # 1×1: kept
    )
    fold.tap_sum_small_convs(model)
    assert [type(m).__name__ for m in model] == ["TapSumConv", "Conv2d", "Conv2d", "Conv2d"]


def test_the_folded_backend_model(tiny: Loaded) -> None:
    model = fold.inference_model(trained_looking(tiny.model, seed=4))
    assert isinstance(model.output_3C[0], fold.TapSumConv) and fold.batchnorm_count(model) == 0
    x = torch.rand(2, 1, 16, 32)
    assert max_diff(model, tiny.model, x) <= 1e-5


def test_split_concat_convs_keeps_the_paper_models_output(paper: Loaded) -> None:
    from spdnn_compiler.runtime.infer import split
    from spdnn_compiler.runtime.infer.engines import common

    model = trained_looking(paper.model, seed=5)
    x = torch.rand(2, 1, 80, 264, generator=torch.Generator().manual_seed(3))
    rewritten = common.rewrite(model, 1, (80, 264))
    kinds = [m for m in rewritten.modules() if isinstance(m, split.SplitConv)]
    assert [len(m.parts) for m in kinds] == [4, 4]  # N (64 -> 16) and O (64 -> 16); not output
    assert str(rewritten.code).count("torch.cat(") == 1  # only the output conv's 32 channels
    assert max_diff(rewritten, model, x) <= 1e-5
    assert fold.batchnorm_count(rewritten) == 0


def test_split_conv_equals_the_conv_over_the_concatenation() -> None:
    from spdnn_compiler.runtime.infer.split import SplitConv, split_concat_convs

    torch.manual_seed(0)
    conv = nn.Conv2d(7, 5, 3, padding=1)
    a, b = torch.randn(2, 3, 6, 9), torch.randn(2, 4, 6, 9)
    with torch.no_grad():
        torch.testing.assert_close(SplitConv(conv, [3, 4])(a, b), conv(torch.cat([a, b], 1)))

    class Net(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.a, self.b, self.c = nn.Conv2d(1, 3, 1), nn.Conv2d(1, 4, 1), conv

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return self.c(torch.cat([self.a(x), self.b(x)], dim=1))

    net, x = Net().eval(), torch.randn(1, 1, 6, 9)
    out = split_concat_convs(net, x)
    assert any(isinstance(m, SplitConv) for m in out.modules())
    assert max_diff(out, net, x) <= 1e-5
    assert split_concat_convs(net, x, min_outputs=6) is net  # 5 outputs: left alone

"""benchmarks/step_profile.py, run for one round on the tiny spec: its record reads back as
written, its phases add up to its step, its rates, fractions and levers are consistent with its
timings; its census counts the conversions, syncs and convolutions it is shown; a child's page
fault report is well formed; and the committed record reads and writes back byte for byte."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest
import torch
from helpers import ROOT
from torch import nn

from spdnn_compiler.runtime.model.build import instantiate
from spdnn_compiler.runtime.model.device import bf16_is_fast
from spdnn_compiler.runtime.model.plan import plan_from_specs
from spdnn_compiler.runtime.model.toolrecords import StepProfile

COMMITTED = ROOT / "results/bench/step_profile-avx2.json"


@pytest.fixture(scope="module")
def script() -> ModuleType:
    """The script as a module (registered first: its dataclasses look their module up)."""
    spec = importlib.util.spec_from_file_location(
        "step_profile", ROOT / "benchmarks/step_profile.py"
    )
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    sys.modules["step_profile"] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def record(
    script: ModuleType, tiny_spec: Path, tmp_path_factory: pytest.TempPathFactory
) -> tuple[StepProfile, Path]:
    """One round of one step per setup on the tiny model, batch 2, no child processes."""
    out = tmp_path_factory.mktemp("profile") / "profile.json"
    threads = torch.get_num_threads()
    args = ["--model", str(tiny_spec), "--rounds", "1", "--steps", "1", "--batch-size", "2"]
    try:
        made = script.main([*args, "--threads", "1", "--fault-rounds", "0", "--json", str(out)])
    finally:
        torch.set_num_threads(threads)
    return made, out


def test_the_record_reads_back_as_written(record: tuple[StepProfile, Path]) -> None:
    made, out = record
    assert StepProfile.read(out) == made
    assert StepProfile.read(out).text() == out.read_text()
    assert "--rounds 1" in made.command and made.rounds == 1 and made.threads == 1


def test_the_phases_add_up_to_the_step(
    script: ModuleType, record: tuple[StepProfile, Path]
) -> None:
    made, _ = record
    assert list(made.phases) == list(script.PHASES)
    # one round: each phase's best is the one step's, and the phases tile the step
    assert sum(p.best_s for p in made.phases.values()) == pytest.approx(made.step.best_s)
    assert sum(p.share or 0 for p in made.phases.values()) == pytest.approx(1.0)
    assert all(p.best_s <= p.median_s for p in [*made.phases.values(), made.step, made.ceiling])
    assert made.ssim_term.share == pytest.approx(made.ssim_term.median_s / made.step.median_s)


def test_rates_and_fractions_follow_from_the_timings(record: tuple[StepProfile, Path]) -> None:
    made, _ = record
    step, ceiling = made.step.best_s, made.ceiling.best_s
    assert made.samples_per_s == pytest.approx(made.batch_size / step)
    assert made.ceiling_samples_per_s() == pytest.approx(made.batch_size / ceiling)
    assert made.fraction_of_ceiling == pytest.approx(ceiling / step)
    work = 3 * made.forward_flops_per_sample * made.batch_size
    assert made.gflops == pytest.approx(work / step / 1e9)
    assert made.fraction_of_matmul == pytest.approx(made.gflops / max(made.matmul_gflops))
    assert 0 < made.fraction_of_matmul < 1 and made.fraction_of_ceiling > 0
    assert len(made.matmul_gflops) == made.rounds and made.faults == {}


def test_the_ceiling_times_every_convolution_of_the_model(
    tiny_spec: Path, record: tuple[StepProfile, Path]
) -> None:
    made, _ = record
    model = instantiate(plan_from_specs([str(tiny_spec)]))
    assert made.convs == sum(isinstance(m, nn.Conv2d) for m in model.modules()) > 0
    assert made.census["convs_not_cl"] == 0  # the trainer's layout throughout


def test_each_lever_is_timed_against_the_default(
    script: ModuleType, record: tuple[StepProfile, Path]
) -> None:
    made, _ = record
    fast = bf16_is_fast(torch.device("cpu"))
    assert set(made.levers) == set(script.LEVERS) | ({"bf16 autocast"} if fast else set())
    assert (made.bf16_skipped is None) == fast
    for lever in made.levers.values():
        assert lever.speedup_best == pytest.approx(made.step.best_s / lever.step.best_s)
        assert lever.identical_weights == (lever.max_weight_difference == 0.0)
    assert not made.levers["SSIM term off"].identical_weights  # another loss, other gradients


def test_the_profile_ranks_ops_and_names_where_copies_come_from(
    record: tuple[StepProfile, Path],
) -> None:
    made, _ = record
    shares = [op.share for op in made.top_ops]
    assert shares == sorted(shares, reverse=True) and 0 < sum(shares) <= 1 + 1e-9
    assert all(op.calls >= 1 and op.name for op in [*made.top_ops, *made.copies])
    # the loss turns the bool mask into floats once per term (mse, rel, ssim)
    assert made.census["dtype"] == 3


def test_the_census_counts_what_it_is_shown(script: ModuleType) -> None:
    x = torch.rand(2, 3, 4, 5).contiguous(memory_format=torch.channels_last)
    conv = nn.Conv2d(3, 4, 3)
    with script.Census() as census:
        nchw = x.contiguous()  # channels-last to NCHW: a layout conversion
        x.double()  # a dtype conversion, the layout kept
        x.sum().item()  # a host sync
        conv(nchw)  # a convolution not channels-last
        conv(x)
        torch.rand(2, 1, 4, 4).clone(memory_format=torch.channels_last)  # one channel: both
    assert census.counts == {"dtype": 1, "layout": 1, "host_syncs": 1, "convs_not_cl": 1}


def test_a_child_reports_its_page_faults_and_steps(script: ModuleType, tiny_spec: Path) -> None:
    report = script.fault_child(plan_from_specs([str(tiny_spec)]), 2, 3)
    assert report["faults_per_step"] >= 0
    assert len(report["steps"]) == 3 and all(s > 0 for s in report["steps"])


def test_the_committed_record_reads_and_writes_back_byte_for_byte() -> None:
    if not COMMITTED.is_file():
        pytest.skip("results/bench/step_profile-avx2.json not committed")
    assert StepProfile.read(COMMITTED).text() == COMMITTED.read_text()

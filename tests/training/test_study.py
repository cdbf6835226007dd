"""spdnnc experiment run: a tiny study end to end, skipping and resuming, and study-file errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from click.testing import CliRunner
from conftest import make_data, spdnnc

from spdnn_compiler.cli import main
from spdnn_compiler.runtime.infer.metrics import METRIC_KEYS

SPEC = """\
name: {name}
input: {{channels: 1, height: 32, width: 96}}
defaults: {{filters: 4}}
layers: [3C, 3C{pool}P, 3C]
"""

STUDY = """\
name: tiny
specs: [a.yaml, b.yaml]
train: {epochs: 2, batch_size: 4}
seeds: [0]
runs:
  - {name: exp1, label: Exp. 1, input: gray+seg, target: post}
  - {name: exp2, label: Exp. 2, input: gray, target: raw}
  - {name: warm, label: Warm, input: gray, target: raw, kind: warm}
ablation: {run: exp2}
examples: 2
"""


@pytest.fixture(scope="module")
def study_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """40 small synthetic scenes with targets (28 train, 8 val, 4 test)."""
    return make_data(tmp_path_factory.mktemp("study") / "data", 40, "48x160", 11, jobs=2)


def _study(folder: Path, text: str = STUDY) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "a.yaml").write_text(SPEC.format(name="a", pool=2))
    (folder / "b.yaml").write_text(SPEC.format(name="b", pool=4))
    (folder / "study.yaml").write_text(text)
    return folder / "study.yaml"


@pytest.fixture(scope="module")
def study_out(study_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The finished tiny study, with its ablation."""
    base = tmp_path_factory.mktemp("tiny_study")
    out = base / "out"
    result = spdnnc(
        "experiment",
        "run",
        str(_study(base / "spec")),
        "--data",
        str(study_data),
        "--out",
        str(out),
        "--ablation",
        "--threads",
        "1",
    )
    assert "Table 2" in result.stdout and "Ablation" in result.stdout
    return out


def test_results_hold_every_table_input(study_out: Path) -> None:
    results = json.loads((study_out / "results.json").read_text())
    assert results["format"] == "spdnnc-study" and results["study"] == "tiny"
    assert list(results["runs"]) == ["exp1", "exp2", "warm"]
    assert results["runs"]["warm"]["kind"] == "warm"
    assert (study_out / "runs" / "warm" / "parts" / "a" / "seed0" / "best.pt").is_file()
    warm_init = torch.load(study_out / "runs" / "warm" / "init-seed0.pt", weights_only=True)
    assert set(warm_init["parts"]) == {"a", "b"}
    exp1 = results["runs"]["exp1"]
    assert exp1["input"] == "gray+seg" and len(exp1["seeds"]["0"]["history"]) == 2
    for truth in ("exact", "lidar", "stereo"):
        assert set(exp1["mean"][truth]) == set(METRIC_KEYS)
        assert exp1["mean"][truth] == exp1["seeds"]["0"]["eval"][truth]  # one seed: the mean
        assert all(v is None for v in exp1["std"][truth].values())
    assert set(results["baselines"]) == {"row_mean", "constant"}
    assert 0 < results["stereo"]["raw"]["coverage"] < 1 == results["stereo"]["post"]["coverage"]
    assert results["data"]["train"] == 28 and results["data"]["test"] == 4
    assert results["best"] in results["runs"]
    ablation = results["ablation"]
    assert set(ablation["networks"]) == {"a", "b"} and ablation["setting"] == "exp2"
    assert ablation["merged"]["parameters"] > ablation["networks"]["a"]["parameters"]
    assert ablation["step_time"]["ratio"] > 0
    warm = ablation["warm"]  # the merged model started from the trained parts (spdnnc inherit)
    assert len(warm["history"]) == 2 and set(warm["eval"]["exact"]) == set(METRIC_KEYS)
    assert warm["scratch_best_val_loss"] == min(
        r["val_loss"] for r in ablation["merged"]["history"]
    )
    assert warm["epochs_to_scratch_best"] in (None, 1, 2)
    init = torch.load(study_out / "ablation" / "warm" / "init.pt", weights_only=True)
    assert init["format"] == "spdnnc-init" and set(init["parts"]) == {"a", "b"}
    assert len(results["examples"]) == 2
    for example in results["examples"]:
        assert (study_out / example["truth"]).is_file()
        assert set(example["predictions"]) == {"exp1", "exp2", "warm"}
    tables = (study_out / "tables.txt").read_text()
    assert "Table 5" in tables and "[paper]" in tables and "Row-mean prior" in tables
    assert "SPDNN (warm start)" in tables and "warm start from the trained parts" in tables


def test_the_row_mean_prior_is_what_its_name_says(study_out: Path, study_data: Path) -> None:
    import numpy as np
    import torch

    from spdnn_compiler.runtime.data.dataset import DepthDataset
    from spdnn_compiler.runtime.study.baselines import prior_baselines

    train = DepthDataset(study_data, "train", "gray", "post", (32, 96))
    targets = torch.stack([train[i]["target"] for i in range(len(train))]) * 80
    valid = torch.stack([train[i]["target_valid"] for i in range(len(train))])
    rows = (targets * valid).sum((0, 1, 3)) / valid.sum((0, 1, 3))
    test = DepthDataset(study_data, "test", "gray", "post", (32, 96))
    # MSE on normalised depth of the prior against the exact truth, by hand.
    errors = []
    for i in range(len(test)):
        gt, ok = test[i]["depth"][0], test[i]["valid"][0]
        pred = rows[:, None].expand(32, 96)
        diff = (pred / 80).clamp(0, 1) - (gt / 80).clamp(0, 1)  # metrics clip both to [0, 1]
        errors.append(float((diff[ok] ** 2).mean()))
    ours = prior_baselines(str(study_data), (32, 96))["row_mean"]["eval"]["exact"]["mse"]
    assert ours == pytest.approx(np.mean(errors), rel=1e-4)


def test_finished_runs_are_skipped(study_out: Path, study_data: Path) -> None:
    before = (study_out / "runs" / "exp1" / "seed0" / "last.pt").stat().st_mtime_ns
    result = spdnnc(
        "experiment",
        "run",
        str(study_out.parent / "spec" / "study.yaml"),
        "--data",
        str(study_data),
        "--out",
        str(study_out),
        "--threads",
        "1",
    )
    assert result.stdout.count("finished, skipped") == 5  # exp1, exp2, warm's two parts, warm
    assert (study_out / "runs" / "exp1" / "seed0" / "last.pt").stat().st_mtime_ns == before


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("epochs: 2", "epochs: 0"), "study.yaml:3: train.epochs: Input should be greater"),
        (("examples: 2", "examples: 2\nextra: 1"), "study.yaml:11: unknown key 'extra'"),
        (("{run: exp2}", "{run: exp9}"), "ablation.run 'exp9' is not one of the runs"),
        (("b.yaml]", "c.yaml]"), "study.yaml:2: spec file not found: c.yaml"),
        (("name: exp2", "name: exp1"), "run names must be unique: exp1 is repeated"),
        (("input: gray,", "input: rgb,"), "study.yaml:7: runs.1.input: Input should be 'gray'"),
    ],
)
def test_study_file_errors(
    tmp_path: Path, study_data: Path, change: tuple[str, str], message: str
) -> None:
    path = _study(tmp_path, STUDY.replace(*change))
    result = CliRunner().invoke(
        main,
        ["experiment", "run", str(path), "--data", str(study_data), "--out", str(tmp_path / "o")],
    )
    assert result.exit_code == 2 and message in result.output, result.output


def test_the_tiny_study_report_renders_in_chromium(study_out: Path, tmp_path: Path) -> None:
    """The report of the real tiny study: every image loads in headless Chromium, no error."""
    from test_report import WRAPPER, Page, chromium, console_errors, run_chromium

    from spdnn_compiler.runtime.study.report import write_report

    binary = chromium()
    page = tmp_path / "page"
    page.mkdir()
    report = write_report(study_out, page / "report.html")
    text = report.read_text(encoding="utf-8")
    assert "Table 2" in text and "SPDNN against its parts" in text
    images = sum(1 for tag, _ in Page(text).tags if tag == "img")
    assert images >= 8  # graph, loss curves, depth maps, ablation and speed charts
    (page / "wrapper.html").write_text(WRAPPER)
    dom = run_chromium(binary, tmp_path / "profile", "--allow-file-access-from-files",
                       "--virtual-time-budget=10000", "--dump-dom",
                       (page / "wrapper.html").as_uri())  # fmt: skip
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert f"<title>ok {images}</title>" in dom.stdout, dom.stdout[:300]
    assert console_errors(dom.stderr) == []

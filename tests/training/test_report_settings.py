"""What the report says of how the study trained: its settings filled from the recipe, each
run's loss read from its stamp, and runs that converged only at the epoch cap named so."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from study_fixture import make_study

from spdnn_compiler.runtime.model.config import RECIPES, Recipe
from spdnn_compiler.runtime.study.charts import loss_charts
from spdnn_compiler.runtime.study.convergence import runs_table
from spdnn_compiler.runtime.study.results import StudyResults, Training


def _results(root: Path, **settings: Any) -> StudyResults:
    root.mkdir(exist_ok=True)
    data = make_study(root)
    data["settings"] = {**data["settings"], **settings}
    return StudyResults.model_validate(data)


def test_unset_settings_show_the_recipes_values(tmp_path: Path) -> None:
    """None -> the recipe's value (enums as their text); given values and unknown keys stay."""
    results = _results(tmp_path, recipe="default", loss=None, lr=None, schedule=None, epochs=7)
    shown = results.resolved_settings()
    default = RECIPES[Recipe.DEFAULT]
    assert shown["loss"] == default["loss"].value == "mse+rel+ssim"
    assert shown["lr"] == default["lr"] == 2e-3 and shown["schedule"] == "cosine"
    assert shown["epochs"] == 7 and shown["limit"] is None  # limit: in no recipe
    paper = _results(tmp_path / "paper", recipe="paper", loss=None).resolved_settings()
    assert paper["loss"] == "mse"


def test_an_unknown_recipe_leaves_the_settings_as_stored(tmp_path: Path) -> None:
    results = _results(tmp_path, recipe="<b>nonsense</b>", loss=None)
    assert results.resolved_settings()["loss"] is None


@pytest.mark.parametrize(
    ("stamp", "want"),
    [
        ({"settings": json.dumps({"loss": "mse+log+ssim", "lr": 0.1})}, "mse+log+ssim"),
        ({"settings": "not json"}, None),
        ({"settings": "[" * 100_000 + "]" * 100_000}, None),  # past the recursion limit
        ({"settings": json.dumps({"loss": 3})}, None),  # not text
        ({"settings": "[1, 2]"}, None),
        ({}, None),
    ],
)
def test_a_runs_setting_comes_from_its_stamp(stamp: dict[str, str], want: str | None) -> None:
    training = Training(
        dir="runs/a/seed0", history=[], train_seconds=1.0, samples_per_s=1.0, stamp=stamp
    )
    assert training.setting("loss") == want


def test_converged_at_the_cap_is_not_an_early_stop(tmp_path: Path) -> None:
    """A run converged by the rule only at its last allowed epoch reads so; one that stopped
    before it reads early stop."""
    data = make_study(tmp_path)
    seeds = data["runs"]["exp1"]["seeds"]
    seeds["1"]["training"]["epochs"] = 30  # 3 epochs run of 30: stopped early, converged
    results = StudyResults.model_validate(data)
    rows = {(r.name, r.cells[2].text): r.cells for r in runs_table(results).groups[0].rows}
    label = results.runs["exp1"].label
    assert rows[(label, "0")][5].text == "converged at the last epoch"  # 3 of 3
    assert rows[(label, "1")][5].text == "converged (early stop)"


def test_the_loss_chart_names_the_runs_loss(tmp_path: Path, monkeypatch: Any) -> None:
    """The y axis names the loss the seeds' stamps record, or just "loss" when they disagree."""
    data = make_study(tmp_path)
    for run in data["runs"].values():
        for seed in run["seeds"].values():
            seed["training"]["stamp"]["settings"] = json.dumps({"loss": "mse+rel+ssim"})
    data["runs"]["exp2"]["seeds"]["1"]["training"]["stamp"]["settings"] = '{"loss": "mse"}'
    seen: list[str] = []

    def fake(curves: Any, title: str = "", loss: str = "") -> bytes:
        seen.append(loss)
        return b"\x89PNG\r\n\x1a\n"

    monkeypatch.setattr("spdnn_compiler.runtime.plots.loss_curves", fake)
    results = StudyResults.model_validate(data)
    loss_charts(results)
    runs = list(results.runs)
    assert seen[: len(runs)] == ["" if r == "exp2" else "mse+rel+ssim" for r in runs]

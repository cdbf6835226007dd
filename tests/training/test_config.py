"""The one training config: recipes, overrides, the resume rule, the generated CLI options."""

from __future__ import annotations

import math

import pytest
from click.testing import CliRunner
from pydantic import ValidationError

from spdnn_compiler.cli import main
from spdnn_compiler.runtime.data.inputs import Inputs
from spdnn_compiler.runtime.model.config import (
    MAY_CHANGE_ON_RESUME,
    RECIPES,
    Optimizer,
    Recipe,
    Schedule,
    TrainConfig,
    resume_conflicts,
)


def _cfg(**values: object) -> TrainConfig:
    return TrainConfig.model_validate({"data": "d", "out": "o", "model": ["a.yaml"], **values})


def test_a_recipe_fills_only_what_was_not_given() -> None:
    paper = _cfg(recipe="paper").resolved()
    assert paper.optimizer is Optimizer.SGD and paper.lr == 0.01 and paper.momentum == 0.9
    assert paper.schedule is Schedule.CONSTANT and paper.augment == "none"
    tuned = _cfg(recipe="paper", lr=0.005).resolved()
    assert tuned.lr == 0.005 and tuned.optimizer is Optimizer.SGD
    default = _cfg().resolved()
    assert {k: getattr(default, k) for k in RECIPES[Recipe.DEFAULT]} == RECIPES[Recipe.DEFAULT]


def test_the_input_mode_knows_its_channels() -> None:
    assert _cfg(input="gray+seg").input is Inputs.GRAY_SEG
    assert Inputs.GRAY_SEG.channels == 2 and Inputs.GRAY.channels == 1


@pytest.mark.parametrize(
    "field, value",
    [("lr", math.nan), ("lr", 0.0), ("lr", -1.0), ("momentum", 1.0), ("epochs", 0),
     ("batch_size", 0), ("optimizer", "adam"), ("input", "rgb"), ("unknown", 1)],
)  # fmt: skip
def test_bad_values_are_refused(field: str, value: object) -> None:
    with pytest.raises(ValidationError):
        _cfg(**{field: value})


def test_overrides_keep_what_they_do_not_name() -> None:
    base = _cfg(recipe="paper", epochs=5, batch_size=4)
    over = base.overridden(epochs=9, lr=None)
    assert over.epochs == 9 and over.batch_size == 4 and over.recipe is Recipe.PAPER


def test_resume_may_change_how_a_run_runs_but_not_what_it_computes() -> None:
    old = _cfg(recipe="paper", epochs=5)
    assert resume_conflicts(old, _cfg(recipe="paper", epochs=9, workers=2, threads=1)) == []
    assert resume_conflicts(old, _cfg(recipe="paper", epochs=5, lr=0.1)) == ["lr"]
    assert resume_conflicts(old, _cfg(recipe="paper", seed=3, target="raw")) == [
        "seed",
        "target",
    ]
    # the same values spelled through the recipe or explicitly are the same run
    assert resume_conflicts(old, _cfg(recipe="paper", epochs=5, optimizer="sgd")) == []
    # under a schedule that spans the run, its length is part of what it computes
    cosine = _cfg(epochs=5)
    assert resume_conflicts(cosine, _cfg(epochs=9)) == ["epochs"]
    # the plateau schedule follows the validation losses, not the run's length
    assert resume_conflicts(_cfg(schedule="plateau", epochs=5), _cfg(schedule="plateau")) == []
    fixed = set(TrainConfig.model_fields) - MAY_CHANGE_ON_RESUME - {"data"}
    assert {"lr", "seed", "input", "batch_size", "augment", "task", "init"} <= fixed


def test_train_help_is_made_from_the_config_fields() -> None:
    result = CliRunner().invoke(main, ["train", "--help"])
    assert result.exit_code == 0
    for name, info in TrainConfig.model_fields.items():
        if name in ("data", "out", "model"):
            continue
        flag = "--" + name.replace("_", "-")
        assert flag in result.output, flag
        assert str(info.description).split()[0] in result.output


def test_the_cli_refuses_non_finite_numbers() -> None:
    result = CliRunner().invoke(main, ["train", "x.yaml", "--data", ".", "--out", "o",
                                       "--lr", "nan"])  # fmt: skip
    assert result.exit_code == 2 and "not a finite number" in result.output


def test_a_segmentation_run_needs_no_stereo_target() -> None:
    """Its target defaults to the exact depth (every synth folder has it), not post."""
    base = {"data": "d", "out": "o", "model": ["m.yaml"]}
    seg = TrainConfig.model_validate({**base, "task": "segmentation"})
    assert seg.target == "exact"
    given = TrainConfig.model_validate({**base, "task": "segmentation", "target": "raw"})
    assert given.target == "raw"
    assert TrainConfig.model_validate(base).target == "post"  # depth: as before

"""The inference commands' click parameters are made from their options models' fields."""

from __future__ import annotations

import enum
from typing import Any

import click
import pytest
from click.testing import CliRunner
from pydantic import BaseModel, ValidationError

from spdnn_compiler.cli import main
from spdnn_compiler.runtime.infer.bench_cli import bench_command, export_command
from spdnn_compiler.runtime.infer.cli import eval_command, predict_command
from spdnn_compiler.runtime.infer.clifields import OneOf, click_default, takes, validated
from spdnn_compiler.runtime.infer.options import (
    BenchOptions,
    EvalOptions,
    ExportOptions,
    PredictRunOptions,
    Truth,
)

COMMANDS: list[tuple[click.Command, type[BaseModel]]] = [
    (eval_command, EvalOptions),
    (predict_command, PredictRunOptions),
    (bench_command, BenchOptions),
    (export_command, ExportOptions),
]
# The fewest arguments each command takes (the rest: the fields' defaults).
LEAST = {"eval": [], "predict": ["ck.pt", "a.png", "-o", "out"], "bench": ["m.yaml"]}
LEAST["export"] = ["ck.pt", "-o", "m.onnx"]


def _choices(info: Any) -> list[str] | None:
    one_of = next((m for m in info.metadata if isinstance(m, OneOf)), None)
    if one_of is not None:
        return list(one_of.values)
    plain = info.annotation
    plain = next((a for a in getattr(plain, "__args__", ()) if a is not type(None)), plain)
    if isinstance(plain, type) and issubclass(plain, enum.Enum):
        return [m.value for m in plain]
    return None


@pytest.mark.parametrize(("command", "model"), COMMANDS, ids=lambda c: getattr(c, "name", ""))
def test_each_field_is_one_parameter_with_its_default_help_and_choices(
    command: click.Command, model: type[BaseModel]
) -> None:
    params = {p.name: p for p in command.params if p.name != "help"}
    assert list(params) == list(model.model_fields)  # the fields' order is the options'
    for name, info in model.model_fields.items():
        param = params[name]
        assert param.required == info.is_required(), name
        if isinstance(param, click.Option):
            assert param.help == info.description, name
            if not info.is_required() and info.default not in (None, False, ()):
                assert param.default == click_default(info.default), name
                assert param.show_default, name
        choices = _choices(info)
        if choices is not None and param.callback is None:  # a parsed list: checked by both
            assert isinstance(param.type, click.Choice), name
            assert list(param.type.choices) == choices, name


@pytest.mark.parametrize(("command", "model"), COMMANDS, ids=lambda c: getattr(c, "name", ""))
def test_the_command_line_defaults_are_the_models(
    command: click.Command, model: type[BaseModel]
) -> None:
    """Given only what is required, the command gets the model of the fields' defaults."""
    got: list[BaseModel] = []
    probe = click.command()(takes(model)(got.append))
    result = CliRunner().invoke(probe, LEAST[command.name or ""])
    assert result.exit_code == 0, result.output
    (opts,) = got
    required = {n: getattr(opts, n) for n, i in model.model_fields.items() if i.is_required()}
    assert opts == model.model_validate(required)
    assert isinstance(opts, model)


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["eval", "--truth", "bogus"], "'--truth'"),
        (["eval", "--max-depth", "nan"], "'--max-depth'"),
        (["eval", "--batch-size", "0"], "'--batch-size'"),
        (["predict", "ck.pt", "a.png", "-o", "o", "--engine", "x"], "'--engine'"),
        (["bench", "m.yaml", "--precision", "fp16"], "'--precision'"),
        (["bench", "m.yaml", "--seeds", "65"], "'--seeds'"),
        (["bench", "m.yaml", "--batch", "0"], "'--batch'"),
    ],
)
def test_an_invalid_value_is_a_usage_error(args: list[str], flag: str) -> None:
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 2, result.output
    assert f"Invalid value for {flag}" in result.output


def test_the_model_refuses_what_click_would() -> None:
    with pytest.raises(ValidationError):
        EvalOptions(engine="bogus")
    with pytest.raises(ValidationError):
        BenchOptions(model=("m",), engine_names=("all", "bogus"))
    assert EvalOptions(truth="lidar").truth is Truth.LIDAR  # type: ignore[arg-type]
    with pytest.raises(click.UsageError, match="Invalid value for '--precision'"):
        validated(BenchOptions, {"model": ("m",), "precisions": ("fp16",)})

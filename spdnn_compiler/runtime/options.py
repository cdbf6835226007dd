"""Click options shared by the runtime's commands, each defined once.

:func:`settings_options` makes the options of :class:`~.model.config.TrainConfig`'s fields from
the fields themselves (type, bounds, choices, help), so the command line, a study's ``train:``
block and ``config.json`` cannot disagree. Every generated option defaults to None ("not
given"): the value then comes from the study file, the recipe or the field's default, in that
order, and ``--help`` shows the field's default.

Late imports: tqdm and torch inside the functions that use them: the CLI loads this module on
start-up, and ``spdnnc --help`` must not pay torch's ~4.6 s (nor tqdm's ~10 ms).
"""

from __future__ import annotations

import enum
import math
import re
import types
from collections.abc import Callable
from typing import Annotated, Any, Union, get_args, get_origin

import annotated_types
import click
from pydantic import BaseModel
from pydantic.fields import FieldInfo

from ..errors import ModelError, printable
from .model.config import RECIPES, Device, Recipe

F = Callable[..., Any]


def echo(text: str) -> None:
    """A line on stdout that does not break a live progress bar; a control character in it
    (from a file name) is written as an escape, line by line, so it cannot reach the terminal."""
    from tqdm import tqdm

    tqdm.write("\n".join(printable(line) for line in text.split("\n")))


MAX_MEMBERS = 64  # members of one process (each holds a model, its optimizer and gradients)
MAX_SEED = 2**31 - 1
_PART = re.compile(r"\s*(\d{1,10})\s*(?:-\s*(\d{1,10})\s*)?")


def parse_seeds(text: str, name: str = "--seeds") -> list[int]:
    """``"0-9"``, ``"0,3,7"`` or ``"0-3,8"`` as the seeds in the order given, each once; ``name``
    is where the list was written (``--seeds``, or a train config's ``seeds:``)."""
    seeds: list[int] = []
    for part in text.split(","):
        match = _PART.fullmatch(part)
        if match is None:
            raise ModelError(
                f"{name} {printable(text[:60])!s}: {printable(part[:30])!r} is not a seed or a "
                "range of seeds",
                hint=f"write e.g. {name} 0-9 or {name} 0,3,7",
            )
        first = int(match.group(1))
        last = int(match.group(2)) if match.group(2) is not None else first
        if last < first or last > MAX_SEED:
            raise ModelError(
                f"{name.rstrip(':')}: {first}-{last} is not a range of seeds from 0 to {MAX_SEED}",
                hint=f"write the smaller seed first, e.g. {name} 0-9",
            )
        if last - first + 1 + len(seeds) > MAX_MEMBERS:
            raise ModelError(
                f"{name} asks for more than {MAX_MEMBERS} models in one process",
                hint="split the seeds over several commands (each its own --out)",
            )
        seeds += [s for s in range(first, last + 1) if s not in seeds]
    return seeds


def set_threads(threads: int | None) -> None:
    """Intra-op threads for torch (default: torch's own choice)."""
    if threads is not None:
        import torch

        torch.set_num_threads(threads)


class FiniteFloatRange(click.FloatRange):
    """A float range that also refuses nan and inf (which compare false with any bound)."""

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        number = super().convert(value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return number


def field_bounds(info: FieldInfo) -> dict[str, Any]:
    """A field's numeric bounds as click's range arguments: ``min``/``max`` and, for ``gt``/``lt``,
    ``min_open``/``max_open`` (the field's own metadata and an ``Annotated`` inside ``X | None``,
    a ``Field`` in it too)."""
    found: dict[str, Any] = {}
    inner = _base(info.annotation)
    extra = list(getattr(inner, "__metadata__", ())) if get_origin(inner) is Annotated else []
    extra = [m for e in extra for m in (e.metadata if isinstance(e, FieldInfo) else [e])]
    for item in [*info.metadata, *extra]:
        for attr, key in (("ge", "min"), ("gt", "min"), ("le", "max"), ("lt", "max")):
            if isinstance(item, getattr(annotated_types, attr.capitalize())):
                found[key] = getattr(item, attr)
                if attr in ("gt", "lt"):
                    found[f"{key}_open"] = True
    return found


def _base(annotation: Any) -> Any:
    """``int | None`` -> int; ``Annotated[float, ...] | None`` -> ``Annotated[float, ...]``."""
    if get_origin(annotation) in (Union, types.UnionType):
        annotation = next(a for a in get_args(annotation) if a is not type(None))
    return annotation


def plain_type(annotation: Any) -> Any:
    """The bare type: ``Annotated[float, ...] | None`` -> float."""
    base = _base(annotation)
    return get_args(base)[0] if get_origin(base) is Annotated else base


def _click_type(info: FieldInfo) -> Any:
    base = plain_type(info.annotation)
    bounds = field_bounds(info)
    if isinstance(base, type) and issubclass(base, enum.Enum):
        return click.Choice([m.value for m in base])
    if base is int:
        return click.IntRange(bounds.get("min"), bounds.get("max"))
    if base is float:
        return FiniteFloatRange(
            bounds.get("min"),
            bounds.get("max"),
            min_open=bounds.get("min_open", False),
            max_open=bounds.get("max_open", False),
        )
    return click.STRING


def _shown(name: str, default: Any) -> str:
    if isinstance(default, enum.Enum):
        return str(default.value)
    if default is None:
        return "from --recipe" if name in RECIPES[Recipe.DEFAULT] else "none"
    return str(default)


def settings_options(model: type[BaseModel], names: list[str]) -> Callable[[F], F]:
    """A decorator adding ``--name`` options for the model's fields ``names``."""

    def decorate(func: F) -> F:
        for name in reversed(names):
            info = model.model_fields[name]
            flag = "--" + name.replace("_", "-")
            help_text = f"{info.description} [default: {_shown(name, info.default)}]"
            if plain_type(info.annotation) is bool:
                option = click.option(f"{flag}/--no-{flag[2:]}", name, default=None, help=help_text)
            else:
                option = click.option(
                    flag, name, type=_click_type(info), default=None, help=help_text
                )
            func = option(func)
        return func

    return decorate


def given(values: dict[str, Any], names: list[str]) -> dict[str, Any]:
    """The options of ``names`` that were given on the command line."""
    return {k: values[k] for k in names if values.get(k) is not None}


threads_option = click.option(
    "--threads", type=click.IntRange(1, 1024), help="torch (and engine) intra-op threads."
)
device_option = click.option(
    "--device",
    type=click.Choice([d.value for d in Device]),
    default=Device.AUTO.value,
    show_default=True,
    help="Where to run: cpu, cuda, or auto (CUDA when available).",
)


# Parsers of the list-valued options (spdnnc bench).
def parse_size(ctx: click.Context, param: click.Parameter, value: str | None) -> Any:
    """``--size HxW``."""
    if value is None:
        return None
    try:
        h, w = (int(v) for v in value.lower().split("x"))
    except ValueError:
        raise click.BadParameter("expected HxW such as 80x264", ctx, param) from None
    if not (1 <= h <= 4096 and 1 <= w <= 4096):
        raise click.BadParameter("height and width must be 1 to 4096", ctx, param)
    return h, w


def parse_batches(ctx: click.Context, param: click.Parameter, value: str) -> tuple[int, ...]:
    """``--batch 1,8``."""
    try:
        batches = tuple(int(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter("expected batch sizes such as 1,8", ctx, param) from None
    if not batches or any(not 1 <= b <= 1024 for b in batches):
        raise click.BadParameter("batch sizes must be 1 to 1024", ctx, param)
    return batches

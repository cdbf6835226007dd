"""A command's click parameters made from a pydantic model's fields, and the model it gets.

Each field is one parameter: its name is the parameter's, its ``description`` the help, its
default the default (shown unless None, False or empty), its type the click type (an enum or
:class:`OneOf`: a choice; int and float bounds: a range; bool: a flag). :class:`Cli` in the
field's metadata says the rest (flags, a path, a parser, repeatable, an argument). The command's
function takes the validated model: ``@click.command() @takes(EvalOptions) def run(opts)``.
"""

from __future__ import annotations

import enum
import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Any, TypeVar, get_args, get_origin

import click
from pydantic import BaseModel, GetCoreSchemaHandler, ValidationError
from pydantic.fields import FieldInfo
from pydantic_core import core_schema

from ...validation import problem
from ..options import FiniteFloatRange, field_bounds, plain_type

M = TypeVar("M", bound=BaseModel)
Parser = Callable[[click.Context, click.Parameter, Any], Any]


class PathKind(enum.Enum):
    """What a path parameter may name."""

    ANY = "any"
    FILE = "file"
    DIR = "dir"


@dataclass(frozen=True)
class Cli:
    """How a field is offered beyond what its type and ``Field`` say."""

    flags: tuple[str, ...] = ()  # default: --field-name
    path: PathKind | None = None
    parse: Parser | None = None  # a click callback reading the text (the type is then TEXT)
    multiple: bool = False
    argument: bool = False


@dataclass(frozen=True)
class OneOf:
    """A string (or each string of a tuple) from ``values``: a click choice, checked by the
    model too."""

    values: tuple[str, ...]

    def __get_pydantic_core_schema__(
        self, source: Any, handler: GetCoreSchemaHandler
    ) -> core_schema.CoreSchema:
        return core_schema.no_info_after_validator_function(self.check, handler(source))

    def check(self, value: Any) -> Any:
        """``value`` if it is one of the values (each of them, for a tuple)."""
        for item in value if isinstance(value, tuple) else (value,):
            if item is not None and item not in self.values:
                raise ValueError(f"{item!r} is not one of {', '.join(self.values)}")
        return value


def _metadata(info: FieldInfo) -> list[Any]:
    """The field's metadata, with that of an ``Annotated`` inside ``X | None``."""
    found = list(info.metadata)
    for arg in get_args(info.annotation):
        if get_origin(arg) is Annotated:
            found += list(arg.__metadata__)
    return found


def _found(info: FieldInfo, kind: type[Any]) -> Any:
    return next((m for m in _metadata(info) if isinstance(m, kind)), None)


def click_type(info: FieldInfo, cli: Cli) -> Any:
    """The click type of a field (None: click's own, TEXT)."""
    base, one_of = plain_type(info.annotation), _found(info, OneOf)
    if cli.path is not None:
        return click.Path(file_okay=cli.path != PathKind.DIR, dir_okay=cli.path != PathKind.FILE)
    if cli.parse is not None:
        return None
    if one_of is not None:
        return click.Choice(one_of.values)
    if isinstance(base, type) and issubclass(base, enum.Enum):
        return click.Choice([m.value for m in base])
    bounds = field_bounds(info)
    if base is int and bounds:
        return click.IntRange(bounds.get("min"), bounds.get("max"))
    if base is float and bounds:
        return FiniteFloatRange(
            bounds.get("min"),
            bounds.get("max"),
            min_open=bounds.get("min_open", False),
            max_open=bounds.get("max_open", False),
        )
    return None


def click_default(value: Any) -> Any:
    """A field's default as click takes it: an enum's value, a parsed list as its text."""
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, tuple):
        return ",".join(str(v) for v in value)
    return value


def parameter(name: str, info: FieldInfo) -> Callable[[Any], Any]:
    """The click decorator adding the field's parameter."""
    cli = _found(info, Cli) or Cli()
    kwargs: dict[str, Any] = {}
    if (kind := click_type(info, cli)) is not None:
        kwargs["type"] = kind
    if cli.argument:
        variadic = get_origin(plain_type(info.annotation)) is tuple
        return click.argument(
            name, nargs=-1 if variadic else 1, required=info.is_required(), **kwargs
        )
    if plain_type(info.annotation) is bool:
        kwargs["is_flag"] = True
    elif info.is_required():
        kwargs["required"] = True
    elif info.default is not None and not cli.multiple:
        kwargs.update(default=click_default(info.default), show_default=True)
    if cli.parse is not None:
        kwargs["callback"] = cli.parse
    if cli.multiple:
        kwargs["multiple"] = True
    flags = cli.flags or ("--" + name.replace("_", "-"),)
    return click.option(*flags, name, help=info.description, **kwargs)


def takes(model: type[M]) -> Callable[[Callable[[M], None]], Callable[..., None]]:
    """A decorator giving a command the parameters of ``model``'s fields (in their order) and
    calling it with the validated model."""

    def decorate(func: Callable[[M], None]) -> Callable[..., None]:
        @functools.wraps(func)
        def command(**values: Any) -> None:
            func(validated(model, values))

        for name, info in reversed(model.model_fields.items()):
            command = parameter(name, info)(command)
        return command

    return decorate


def validated(model: type[M], values: dict[str, Any]) -> M:
    """The model of a command's parsed values; a value click let through but the model
    refuses is a usage error naming its option."""
    try:
        return model.model_validate(values)
    except ValidationError as exc:
        first = problem(exc)
        name = str(first.loc[0]) if first.loc else ""
        raise click.UsageError(first.option(_flag(name, model.model_fields.get(name)))) from None


def _flag(name: str, info: FieldInfo | None) -> str:
    """The option (or argument) a field is given by on the command line."""
    cli = (_found(info, Cli) if info is not None else None) or Cli()
    if cli.argument:
        return name.upper()
    return cli.flags[-1] if cli.flags else "--" + name.replace("_", "-")

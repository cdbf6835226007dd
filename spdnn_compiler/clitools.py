"""Pieces shared by every command: error reporting and common options (no heavy imports)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from functools import wraps
from typing import Any, TypeVar, get_args

import click

from .contract import Policy
from .errors import SpdnnError

F = TypeVar("F", bound=Callable[..., Any])


def reports_errors(func: F) -> F:
    """Print a :class:`SpdnnError` as ``file:line: message`` plus hint, and exit with status 2."""

    @wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except SpdnnError as exc:
            click.echo(f"error: {exc.format()}" if exc.location is None else exc.format(), err=True)
            sys.exit(2)

    return wrapper  # type: ignore[return-value]


input_channels_option = click.option(
    "--input-channels",
    type=click.IntRange(min=1),
    help="Override the specs' input channels (2 = gray image + segmentation map).",
)


on_conflict_option = click.option(
    "--on-conflict",
    type=click.Choice(get_args(Policy)),
    default="error",
    show_default=True,
    help="When contracted layers disagree on options: stop with an error, or keep the options "
    "of the first spec given.",
)

"""Command-line wiring only: every command calls into the pipeline modules."""

from __future__ import annotations

import sys
from collections.abc import Callable
from functools import wraps
from typing import Any, TypeVar

import click

from . import __version__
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


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="spdnnc")
def main() -> None:
    """spdnnc: merge candidate networks (SPDNN) and train the merged depth model.

    \b
    spdnnc merge specs/paper/*.yaml -o model.py   merge specs into one PyTorch model
    spdnnc explain specs/paper/*.yaml             print the contracted graph as a table
    spdnnc render specs/paper/*.yaml -o figures/  draw the paper's figures
    spdnnc schema                                 JSON Schema of the spec language
    """

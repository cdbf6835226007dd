"""The runtime's commands, one module per wing (``train/cli.py``, ``infer/cli.py``,
``study/cli.py``); nothing heavy at import time."""

from __future__ import annotations

from typing import Any

from .infer import cli as infer_cli
from .study import cli as study_cli
from .train import cli as train_cli


def runtime_commands() -> list[Any]:
    """Every runtime command, for the top-level CLI."""
    return [*train_cli.commands(), *infer_cli.commands(), *study_cli.commands()]


__all__ = ["runtime_commands"]

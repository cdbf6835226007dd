"""The runtime's commands, one module per wing (``train/cli.py``, ``infer/cli.py``,
``study/cli.py``); nothing heavy at import time. ``spdnnc data labels`` (the training wing's:
it predicts with a model, which the data wing never imports) joins the ``data`` group here."""

from __future__ import annotations

from typing import Any

from .data.cli import data_group
from .infer import cli as infer_cli
from .study import cli as study_cli
from .train import cli as train_cli
from .train.labels_cli import labels_command

data_group.add_command(labels_command)


def runtime_commands() -> list[Any]:
    """Every runtime command, for the top-level CLI."""
    return [*train_cli.commands(), *infer_cli.commands(), *study_cli.commands()]


__all__ = ["runtime_commands"]
